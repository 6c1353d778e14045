"""The PG drift diagnostic in every result (issue 31 item 2): the SISO, MIMO and decentralised
loops stream ``pg_motion`` and ``pg_drift`` (:func:`mfacjax.loops.wrappers.pg_metrics`, one
definition each in :mod:`mfacjax.metrics`), the :class:`~mfacjax.sim.Result` prints the drift line,
:func:`mfacjax.design.drift` and :func:`mfacjax.tuning.adaptation.pg_motion` read the metric."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import design as D
from mfacjax import metrics as M
from mfacjax.controllers import PID, cfdl, ffdl
from mfacjax.sim import Result, seed_keys, simulate
from mfacjax.tuning import adaptation

F64 = jnp.float64
T = 0.5
SEEDS = 4
K = 300


def _ref():
    return jnp.asarray(D.ship_reference(K, T=T), F64)


def _run(controller, noise_std=0.2, **gains):
    loop = D.ship_loop(controller, T=T)
    p = D.ship_params(loop, controller.params(dtype=F64, **gains), noise_std=noise_std)
    xs = loop.inputs(_ref())
    return loop, p, xs, simulate(loop, p, seed_keys(3, SEEDS), xs)


# a loop that tracks (every seed valid to the end) with a PG that adapts
GOOD = dict(lam=100.0, rho=0.5, mu=1e-6, eta=1.0, phi1=jnp.asarray([1.0, 0.05]))
# tiny μ, huge λ on a noisy ship: Δu ≈ 0, so φ̂ ≈ Δy/Δu blows up (×1e4 within 300 steps)
DRIFTING = dict(lam=1e4, mu=1e-8, eta=1.0)


def test_streamed_pg_metrics_equal_the_recorded_phi_trajectory():
    """(a) FFDL(1,1), 4 seeds, 300 steps: the streamed running maxima equal the per-sample
    definitions applied to the recorded φ̂(k) against φ̂(1) (all seeds valid to the end)."""
    c = ffdl(1, 1)
    loop, p, xs, r = _run(c, **GOOD)
    assert np.all(np.asarray(r.status) == 0)
    phi = np.asarray(r.trajectory.phi)  # (B, K, L)
    phi1 = np.asarray(p.controller.pg.phi1_vec)
    mag, mag1 = np.max(np.abs(phi), axis=-1), np.max(np.abs(phi1))
    motion = np.max(np.max(np.abs(phi - phi1) / np.abs(phi1), axis=-1), axis=-1)
    growth = np.max(np.maximum(mag / mag1, mag1 / mag), axis=-1)
    np.testing.assert_allclose(np.asarray(r.metrics["pg_motion"]), motion, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(r.metrics["pg_drift"]), growth, rtol=1e-12)
    assert np.all(motion > M.FIXED_GAIN_THRESHOLD) and np.all(growth > 1.0)
    # the same numbers through design.drift and tuning.adaptation (no second definition)
    d = D.drift(r, p)
    np.testing.assert_array_equal(d.factor, np.asarray(r.metrics["pg_drift"]))
    assert d.drifted == 0 and not d.fixed_gain and d.worst == pytest.approx(growth.max(), rel=1e-12)
    assert adaptation.pg_motion(loop, p, seed_keys(3, SEEDS), xs) == pytest.approx(motion.max(), rel=1e-12)
    assert adaptation.pg_motion(None, p, None, None, run=r) == pytest.approx(motion.max(), rel=1e-12)
    assert "PG: moved up to" in repr(r) and "no drift beyond ×1000" in repr(r)


def test_per_sample_definitions():
    phi1 = jnp.asarray([2.0, -0.5, 0.0])
    phi = jnp.asarray([[2.0, -0.5, 3.0], [4.0, -0.25, 0.0], [2e-3, 0.0, 0.0]])
    np.testing.assert_allclose(np.asarray(M.pg_deviation(phi, phi1)), [0.0, 1.0, 1.0], rtol=1e-12)
    # ‖φ̂‖_∞ / ‖φ̂(1)‖_∞ = 3/2, 4/2, and 2 / 2e-3 down
    np.testing.assert_allclose(np.asarray(M.pg_growth(phi, phi1)), [1.5, 2.0, 1000.0], rtol=1e-12)
    assert float(M.pg_growth(jnp.zeros((0,)), jnp.zeros((0,)))) == 1.0  # no data model
    assert float(M.pg_growth(jnp.zeros((2,)), jnp.ones((2,)))) == np.inf
    assert M.drifted(1000.5) and not M.drifted(1000.0)


def test_eta_on_its_floor_and_a_pid_read_fixed_gain():
    """(b) η on its floor: the PG did not move (pg_motion < 2 %, pg_drift ≈ 1), the Result says
    fixed-gain and design.drift flags it; a PID streams 0 and 1 exactly."""
    c = ffdl(1, 1)
    loop, p, xs, r = _run(c, **{**GOOD, "eta": 1e-4, "mu": 1.0})
    assert float(np.max(r.metrics["pg_motion"])) < M.FIXED_GAIN_THRESHOLD
    assert "PG: fixed-gain (moved < 2 %)" in repr(r) and "fixed-gain" in r._repr_html_()
    d = D.drift(r, p)
    assert d.fixed_gain and d.drifted == 0 and "FIXED-GAIN" in d.text()
    v = adaptation.check(p, loop=loop, keys=seed_keys(3, SEEDS), xs=xs)
    assert v.fixed and v.pg_motion < M.FIXED_GAIN_THRESHOLD

    pid = PID()
    loop = D.ship_loop(pid, T=T)
    pp = D.ship_params(loop, pid.params(dtype=F64))
    rp = simulate(loop, pp, seed_keys(3, SEEDS), loop.inputs(_ref()))
    np.testing.assert_array_equal(np.asarray(rp.metrics["pg_motion"]), 0.0)
    np.testing.assert_array_equal(np.asarray(rp.metrics["pg_drift"]), 1.0)
    assert rp.pg_line() == "PG: fixed-gain (moved < 2 %)"
    assert D.drift(rp, pp) is None  # no PG estimator in the params: nothing for design.drift


def test_a_forced_drift_is_flagged_in_the_result_text():
    """(c) tiny μ and huge λ on the noisy ship: every seed's PG grows beyond ×1000; the Result's
    repr, HTML and design.drift say so."""
    c = cfdl()
    loop, p, xs, r = _run(c, noise_std=0.5, **DRIFTING)
    dr = np.asarray(r.metrics["pg_drift"])
    assert np.all(dr > M.DRIFT_FACTOR), dr
    text = repr(r)
    assert f"drifted beyond ×1000 in {SEEDS}/{SEEDS} seeds (worst ×{dr.max():.3g})" in text
    assert "drifted beyond ×1000" in r._repr_html_()
    # the drift line replaces the two metrics' rows: one line more than before, not three
    assert not any(line.startswith(("pg_motion", "pg_drift")) for line in text.splitlines())
    d = D.drift(r, p)
    assert d.drifted == SEEDS and d.worst == pytest.approx(dr.max()) and f"{SEEDS}/{SEEDS} seeds drifted" in d.text()


def test_the_metrics_round_trip_through_npz_under_their_tree_path(tmp_path):
    c = cfdl()
    _, _, _, r = _run(c, noise_std=0.5, **DRIFTING)
    path = r._replace(trajectory=None).save(tmp_path / "r.npz")
    with np.load(path) as z:
        assert {"metrics/pg_motion", "metrics/pg_drift"} <= set(z.files)
    back = Result.load(path)
    assert back.pg_line() == r.pg_line()


def test_mimo_and_decentralized_loops_stream_their_pg():
    """The MIMO loop's PPJM and each decentralised channel's PG give pg_motion / pg_drift equal
    to the recorded Φ̂ (flattened) and φ̂ trajectories."""
    from mfacjax.controllers.mimo import MIMOMFAC
    from mfacjax.loops import decentralized_mimo, mimo
    from mfacjax.plants.mimo import HouCoupled2x2

    plant = HouCoupled2x2()
    ctrl = MIMOMFAC(m=2)
    loop = mimo(plant, ctrl, noise=True)
    p = loop.params(ctrl.params(dtype=F64), noise_std=0.05)
    kk = np.arange(201)
    ref = jnp.asarray(np.stack([np.where(kk >= 10, 1.0, 0.0), np.where(kk >= 50, 0.5, 0.0)], -1), F64)
    r = simulate(loop, p, seed_keys(1, 3), loop.inputs(ref))
    ok = np.asarray(r.status) == 0
    assert ok.any()
    Phi = np.asarray(r.trajectory.Phi).reshape(3, 200, -1)
    Phi1 = np.asarray(p.controller.Phi1).reshape(-1)
    nz = Phi1 != 0
    motion = np.max(np.abs(Phi[..., nz] - Phi1[nz]) / np.abs(Phi1[nz]), axis=(-1, -2))
    mag = np.max(np.abs(Phi), axis=-1)
    m1 = np.max(np.abs(Phi1))
    growth = np.max(np.maximum(mag / m1, m1 / mag), axis=-1)
    np.testing.assert_allclose(np.asarray(r.metrics["pg_motion"])[ok], motion[ok], rtol=1e-12)
    np.testing.assert_allclose(np.asarray(r.metrics["pg_drift"])[ok], growth[ok], rtol=1e-12)

    dloop = decentralized_mimo(plant, cfdl())
    dp = dloop.params()
    dxs = dloop.inputs({"y1": ref[:, 0], "y2": ref[:, 1]})
    dr = simulate(dloop, dp, seed_keys(1, 3), dxs)
    ok = np.asarray(dr.status) == 0
    assert ok.any()
    mo, gr = [], []
    for n in ("y1", "y2"):
        phi = np.asarray(dr.trajectory.channel[n].phi)
        phi1 = np.asarray(dp[n].controller.pg.phi1_vec)
        mo.append(np.max(np.abs(phi - phi1) / np.abs(phi1), axis=(-1, -2)))
        mag = np.max(np.abs(phi), axis=-1)
        gr.append(np.max(np.maximum(mag / np.max(np.abs(phi1)), np.max(np.abs(phi1)) / mag), axis=-1))
    np.testing.assert_allclose(np.asarray(dr.metrics["pg_motion"])[ok], np.maximum(*mo)[ok], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(dr.metrics["pg_drift"])[ok], np.maximum(*gr)[ok], rtol=1e-6)


def _small_error(out):
    """Active-mask selector: the samples with |e| < 5° (module level: one compilation)."""
    return jnp.abs(out.e) < 5.0


def test_the_pg_metrics_count_only_the_active_samples():
    """A Metrics wrapper with an ``active`` mask (as the autopilot's, until path completion):
    pg_motion / pg_drift are the maxima over the active samples only."""
    from mfacjax.loops import Guard, Metrics, SISOLoop
    from mfacjax.loops.siso import EXTRA_METRICS

    c = ffdl(1, 1)
    base = D.ship_loop(c, T=T)
    loop = Guard(Metrics(SISOLoop(base.plant, c, None, base.env), T=T, active=_small_error, extra=EXTRA_METRICS),
                 bound=720.0)
    p = D.ship_params(base, c.params(dtype=F64, **GOOD))
    r = simulate(loop, p, seed_keys(3, SEEDS), loop.inputs(_ref()))
    assert np.all(np.asarray(r.status) == 0)
    act = np.abs(np.asarray(r.trajectory.e)) < 5.0
    assert act.any(axis=1).all() and not act.all()
    phi = np.asarray(r.trajectory.phi)
    phi1 = np.asarray(p.controller.pg.phi1_vec)
    dev = np.max(np.abs(phi - phi1) / np.abs(phi1), axis=-1)
    mag, mag1 = np.max(np.abs(phi), axis=-1), np.max(np.abs(phi1))
    gr = np.maximum(mag / mag1, mag1 / mag)
    np.testing.assert_allclose(np.asarray(r.metrics["pg_motion"]), np.where(act, dev, 0.0).max(axis=1), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(r.metrics["pg_drift"]), np.where(act, gr, 1.0).max(axis=1), rtol=1e-12)
    assert np.any(np.where(act, dev, 0.0).max(axis=1) < dev.max(axis=1))  # the mask matters here
