"""E-B (claims C2a/C2b, ``mfacjax/studies/claims/observer.py``): the grid's arm set and the record
it writes, the noise-budget switches, the pitch data-model residual of the autopilot and the
single-loop Gao-ESO row."""

from __future__ import annotations

import zlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import scenarios
from mfacjax.guidance import waypoints
from mfacjax.ocean import OceanInputs
from mfacjax.scenarios.lv2_controllers import default_gains
from mfacjax.sim import seed_keys, simulate
from mfacjax.studies.claims import observer as OB
from mfacjax.studies.claims.core import Sizes, SeedSets
from mfacjax.studies.claims.experiment import Context
from mfacjax.studies.claims.fair import StatedOnly
from mfacjax.studies.settings import set_value

from helpers import attitude_gradient, small_autopilot

F32 = jnp.float32


_small = small_autopilot


# ----------------------------------------------------------------------------- the grid
def test_grid_is_observer_by_kappa_by_omega0_with_one_no_observer_arm():
    full = OB.grid(64)
    tags = [a.tag for a in full]
    assert tags[0] == "none" and len(tags) == len(set(tags)) == 1 + 2 * 2 * 3
    assert {(a.observer, a.kappa, a.omega0) for a in full[1:]} == {
        (o, k, w) for o in ("ieso", "gao") for k in (0.0, 1.0) for w in (0.3, 1.0, 2.0)}
    assert {a.row for a in full} == {"ffdl_s", "ieso_ffdl_s", "gao_eso_ffdl_s"}
    # the claims' arms: IESO at the row's own omega0 (the shipped one; run() adds them to the grid when it is not a
    # grid point)
    w = OB.row_omega0("ieso")
    assert OB.claim_arms() == (OB.Arm("ieso", 1.0, w), OB.Arm("ieso", 0.0, w))
    quick = OB.grid(16)  # --quick: each row's own omega0
    wg = OB.row_omega0("gao")
    assert [a.tag for a in quick] == [
        "none",
        f"ieso_k0_w{w:g}",
        f"ieso_k1_w{w:g}",
        f"gao_k0_w{wg:g}",
        f"gao_k1_w{wg:g}",
    ]


def _fake_arm(sc, arm, keys, *, gains=None, settings=()):
    """What :func:`observer.run_arm` returns, from the arm and its settings (no simulation)."""
    B = keys.shape[0]
    rng = np.random.default_rng(zlib.crc32(repr((arm.tag, settings, float(OB.waypoints_of(sc)[1, 2]))).encode()))
    off = {p for p, _ in settings}
    f_std = 0.01 + 0.01 * ("ocean.sensors.sigma_attitude" not in off) + 0.001 * rng.random(B)
    t = np.arange(1, 301) * 0.1
    nan = np.full(B, np.nan)
    obs = arm.observer != "none"
    return OB.ArmResult(ok=np.arange(B) != 1, status=np.where(np.arange(B) != 1, 0, 5), heading=5.0 + rng.random(B),
                        cross=2.0 + rng.random(B), fin=3.0 + rng.random(B), corr=rng.random(B) if obs else nan,
                        rel=1.0 + rng.random(B) if obs else nan, corr_pitch=rng.random(B) if obs else nan,
                        rel_pitch=rng.random(B) if obs else nan, corr_own=rng.random(B) if obs else nan,
                        rel_own=rng.random(B) if obs else nan, f_std=f_std, r_std=0.002 + 0.001 * rng.random(B),
                        t=t, f_hat=rng.normal(size=(2, t.size)) * 0.01, residual=rng.normal(size=(2, t.size)) * 1e-3)


def _fake_arm_estimate(sc, arm, keys, *, gains=None, settings=(), on=True):
    """What :func:`observer.run_arm_estimate` returns (no simulation): the fake arm and an estimate
    that follows an injected bump when ``on`` (the same noise draw per key, a new one for the second draw)."""
    r = _fake_arm(sc, arm, keys, gains=gains, settings=settings)
    B, K = keys.shape[0], 300
    draw = int(np.asarray(jax.random.key_data(keys)).sum() % 1000)
    rng = np.random.default_rng(draw)
    noise = rng.normal(size=(B, K)) * 1e-3
    bump = np.exp(-0.5 * ((np.arange(K) - 150) / 20.0) ** 2)[None, :] * 5e-3 * on
    resid = noise + bump
    return r, OB.Estimate(resid / 0.1, resid, np.ones((B, K), bool), r.ok, 0.1)


def _fake_multi(ctx, sc, held):
    B = held.shape[0]
    rng = np.random.default_rng(7)
    h = {k: 3.0 + rng.random(B) for k in ("ieso", "ieso_kappa1", "no_observer")}
    ok = {k: np.ones(B, bool) for k in h}
    pe = OB.stats.paired_effect(h["ieso"], h["no_observer"])
    rec = OB.MultiLoop({k: k for k in h}, {k: 0 for k in h}, {k: 3.0 for k in h}, {k: 2.0 for k in h}, pe, pe, pe, pe)
    return rec, OB.MultiArrays(h, h, ok), StatedOnly("fake")


def test_the_record_holds_every_arm_effect_budget_and_surface_pair(monkeypatch, tmp_path):
    monkeypatch.setattr(OB, "run_arm_estimate", _fake_arm_estimate)
    monkeypatch.setattr(OB, "multi_loop", _fake_multi)
    sc = scenarios.get("lv2", steps=300, turn_radius_m=50.0)
    ctx = Context(SeedSets(0, Sizes(train=2, validation=2, held_out=4)), tune=False, lv2_factory=lambda: sc)
    rows = OB.run(ctx)
    assert [o.spec.id for o in rows] == [s.id for s in OB.SPECS]
    by = {o.spec.id: o for o in rows}
    a, b = by["C2a"], by["C2b-S-k1"]
    # C2a: the fake estimate follows its injected bump exactly (corr 1) and its control, two noise draws, does not
    ok = a.valid_a
    assert np.allclose(a.a[ok], 1.0) and np.all(np.abs(a.b[ok]) < 0.5)
    np.testing.assert_array_equal(by["C2a-control"].a, a.b)
    assert by["C2a-control"].spec.role == "control" and by["C2a"].spec.role == "primary"
    np.testing.assert_array_equal(by["C2b"].a, _fake_multi(None, None, jnp.zeros(4))[1].heading["ieso"])
    arms = a.arms
    tags = {x.tag for x in OB.grid(4)}
    assert set(arms.grid) == tags
    for tag, rec in arms.grid.items():
        assert rec.failed == 1 and rec.failures == {"SURFACED": 1}, tag
        assert rec.heading_rmse_deg.n == 3
    assert set(arms.grid_vs_no_observer) == tags - {"none"}
    wi, wg = (f"{OB.row_omega0(o):g}" for o in ("ieso", "gao"))  # held_out 4: each row's own omega0
    assert set(arms.grid_kappa1_minus_kappa0) == {f"ieso_w{wi}", f"gao_w{wg}"}
    eff = arms.grid_kappa1_minus_kappa0[f"ieso_w{wi}"].heading_rmse_deg
    assert eff.n == 3 and eff.dropped == 1 and eff.lo <= eff.effect <= eff.hi
    nb = arms.noise_budget
    assert list(nb.runs) == ["all on", "sensor noise off", "waves off", "current off", "all off"]
    # the fake's sensor noise carries 0.01 of the 0.02 f_hat std: its share of the variance is about 3/4, the others' 0
    assert nb.runs["sensor noise off"].share_of_f_hat_variance == pytest.approx(0.75, abs=0.1)
    assert abs(nb.runs["waves off"].share_of_f_hat_variance) < 0.2
    assert nb.runs["all on"].f_hat_variance_on_minus_off is None  # nothing off
    assert nb.noise_driven_T_f_hat_std == pytest.approx(0.1 * nb.runs["sensor noise off"].f_hat_std_attributed)
    ns = arms.near_surface
    assert ns.depth_m == OB.SURFACE_DEPTH_M and all(p[2] == OB.SURFACE_DEPTH_M for p in ns.path_waypoints_ned_m[1:])
    assert set(ns.by_kappa) == {"kappa 1", "kappa 0"} and set(arms.claim_arms) == {"kappa 1", "kappa 0"}
    # the former C2b (now C2b-S-k1): kappa 1 - kappa 0 heading RMSE on the single loop
    on, off = (x.tag for x in OB.claim_arms())
    assert (a.arrays.on, a.arrays.off) == (on, off)
    np.testing.assert_array_equal(b.a - b.b, a.arrays.grid[on].heading - a.arrays.grid[off].heading)
    assert b.record().n_seeds == 3
    from mfacjax.studies.claims.records import arrays_of, to_json

    assert "C2a/grid/none/heading" in arrays_of("C2a", a.arrays)  # claims.npz: the tree path of the record
    assert to_json(a.record())["arms"]["setup"]["yaw_moment"] == to_json(OB.BUMPS._asdict())
    fig = a.figure(a.arrays)  # the figure draws the claims' row and the grid's from these arrays
    assert len(fig.axes) == 7  # the claims row (the estimate over two columns) and the grid row
    fig.savefig(tmp_path / "c2.png")


# ----------------------------------------------------------------------------- C2a and its negative control
def _lowpass(x, a=0.5):
    """A synthetic observer that shares the residual's noise: f̂(k) = a f̂(k−1) + (1 − a) r(k)/T (T = 0.1 s)."""
    out = np.zeros_like(x)
    out[:, 0] = (1 - a) * x[:, 0] / 0.1
    for k in range(1, x.shape[1]):
        out[:, k] = a * out[:, k - 1] + (1 - a) * x[:, k] / 0.1
    return out


def _estimate(r, f):
    return OB.Estimate(f, r, np.ones(r.shape, bool), np.ones(r.shape[0], bool), 0.1)


def test_the_negative_control_falls_to_zero_for_an_observer_fed_no_disturbance():
    """The old statistic corr(f̂, r) is as high without the disturbance as with it (both follow the noise);
    the disturbance-attributable statistic is high only with the cause, its control ~0 (within ±0.1)."""
    rng = np.random.default_rng(0)
    B, K = 16, 3000
    k = np.arange(K)
    d = 2e-3 * (np.exp(-0.5 * ((k - 800) / 120.0) ** 2) - np.exp(-0.5 * ((k - 2000) / 120.0) ** 2))[None, :]
    n1, n2 = (rng.normal(size=(B, K)) * 1e-3 for _ in range(2))
    on, off, off2 = (_estimate(r, _lowpass(r)) for r in (n1 + d, n1, n2))
    use = np.ones((B, K), bool)
    old_on, old_off = OB.correlation(on.f_hat, on.residual, use), OB.correlation(off.f_hat, off.residual, use)
    assert abs(np.mean(old_on) - np.mean(old_off)) < 0.2  # the old C2a could not fail
    corr, _ = OB.attributable_score(on, off)
    ctrl, rel = OB.control_score(on, off, off2)
    assert np.mean(corr) > 0.5
    assert abs(np.mean(ctrl)) < 0.1 and np.all(rel > 0.9)
    # an observer that does not see the disturbance: its estimate is the same with and without it
    blind = _estimate(n1 + d, off.f_hat)
    c_blind, _ = OB.attributable_score(blind, off)
    assert np.all(np.isnan(c_blind))  # Δf̂ = 0: no correlation to report, no pair, the row cannot be supported
    # the verdicts the rule gives: supported for the statistic over its control, equivalent for the control
    from mfacjax import stats

    assert stats.refereed(corr - ctrl, OB.C2A.delta, "positive").verdict == "supported"
    assert stats.refereed(ctrl, OB.C2A_CONTROL.delta, "positive").verdict == "equivalent"


def test_gao_residual_recovers_the_disturbance_of_gaos_model():
    """On a heading that follows Gao's model exactly, ψ(k+1) = ψ(k) + T (b0 u(k) + f(k)) (wrapped
    through ±π), :func:`gao_residual` is T f(k) for k ≥ 1."""
    rng = np.random.default_rng(0)
    T, b0, K = 0.1, 0.22, 400
    u, f = rng.normal(size=K) * 0.2, np.sin(np.arange(K) * 0.05)
    psi = np.cumsum(T * (b0 * u + f)) + 3.0  # ψ(k+1), crossing π
    wrapped = (psi + np.pi) % (2 * np.pi) - np.pi
    got = OB.gao_residual(wrapped[None], u[None], T, b0)[0]
    np.testing.assert_allclose(got[1:], T * f[1:], atol=1e-12)
    assert got[0] == 0.0


# ----------------------------------------------------------------------------- the noise budget's switches
def test_each_noise_budget_source_is_switched_off_by_its_paths():
    sc = scenarios.get("lv2", steps=10, turn_radius_m=50.0)
    loop, p, _ = sc.build(OB.CONTROLLER, steps=10)
    ap = loop.loop.loop
    ocean = ap.ocean

    def fluid_and_noise(params):
        po = ap.resolve(params)["ocean"]
        s = ocean.init(po, jax.random.key(3))
        y = ap.vehicle.output(ap.resolve(params)["vehicle"], ap.vehicle.init(ap.resolve(params)["vehicle"]))
        y = y._replace(down=jnp.asarray(1.5, F32))
        _, f = ocean.step(po, s, OceanInputs(jnp.int32(5), y.north, y.east, y.down))
        m = ocean.measure(po, s, jnp.int32(5), y)
        noise = max(float(jnp.max(jnp.abs(a - b))) for a, b in zip(m[:12], y[:12]))
        return np.asarray([f.vn, f.ve, f.vd]), np.asarray([f.an, f.ae, f.ad]), noise

    def off(*names):
        q = p
        for n in names:
            for path in next(src.paths for src in OB.SOURCES if src.name == n):
                q = set_value(q, path, 0.0)
        return q

    v, acc, noise = fluid_and_noise(p)
    assert noise > 0 and np.linalg.norm(acc) > 0 and np.linalg.norm(v) > 0
    assert fluid_and_noise(off("sensor noise"))[2] == 0.0
    v_w, acc_w, _ = fluid_and_noise(off("waves"))
    assert np.all(acc_w == 0.0) and v_w[2] == 0.0 and np.linalg.norm(v_w[:2]) > 0  # the current alone
    v_c, _, _ = fluid_and_noise(off("current"))
    np.testing.assert_allclose(v_c, v - v_w, atol=1e-6)  # the waves alone
    v0, acc0, noise0 = fluid_and_noise(off(*(src.name for src in OB.SOURCES)))
    assert np.all(v0 == 0.0) and np.all(acc0 == 0.0) and noise0 == 0.0


# ----------------------------------------------------------------------------- the autopilot's pitch residual
@pytest.mark.slow  # 13-40 s, one Lv.2 or tuner compile: `make test-slow` (default run under 10 min, 2 cores)
def test_residual_pitch_is_the_pitch_data_model_residual_on_the_true_pitch():
    """``residual_pitch(k) = θ(k+1) − θ(k) − φ̂(k)ᵀΔH_true(k)``, ΔH_true = (Δθ_true(k), Δu(k)) for
    FFDL(1, 1) (single loop: u = −δs), from the recorded trajectory (k ≥ 2, where θ(k−1) is recorded)."""
    loop = _small("ieso_ffdl_s")
    p = loop.params(waypoints(), dtype=F32)
    tr = simulate(loop, p, seed_keys(0, 2), loop.inputs(300, dtype=F32)).trajectory
    for b in range(2):
        th = np.asarray(tr.pitch[b], float)  # θ(1…K)
        phi = np.asarray(tr.phi_pitch[b], float)
        du = np.asarray(tr.pitch_du[b], float)
        k = np.arange(2, th.size)  # residual(k) needs θ(k+1), θ(k), θ(k−1): tr.pitch[k], [k−1], [k−2]
        want = (th[k] - th[k - 1]) - phi[k, 0] * (th[k - 1] - th[k - 2]) - phi[k, 1] * du[k]
        res = np.asarray(tr.residual_pitch[b], float)[k]
        np.testing.assert_allclose(res, want, atol=2e-6)
        assert np.std(res) > 1e-5  # not trivially zero


# ----------------------------------------------------------------------------- the single-loop Gao row
@pytest.mark.slow  # 13-40 s, one Lv.2 or tuner compile: `make test-slow` (default run under 10 min, 2 cores)
def test_gao_single_loop_row_runs_with_its_channel_b0_and_a_finite_omega0_gradient():
    """``gao_eso_ffdl_s``: Gao's ESO on the fins with b0 = φ_2(1)/T of each channel, κ = 1; d cost /
    d (heading ω0, pitch ω0) by forward mode through ``simulate`` (2 seeds, 60 steps) is finite
    and non-zero."""
    from mfacjax.scenarios.lv2_controllers import PHI1_S

    g = default_gains("gao_eso_ffdl_s")
    for part in ("heading", "pitch"):
        assert g[part]["observer"]["b0"] == pytest.approx(PHI1_S[part][1] / 0.1) and g[part]["kappa"] == 1.0
    assert g["heading"]["observer"]["b0"] == pytest.approx(0.22)
    loop = _small("gao_eso_ffdl_s")
    assert loop.loop.loop.architecture == "S" and loop.loop.loop.heading.observer.model == "gao"
    p0 = loop.params(waypoints(), dtype=F32)
    grad = attitude_gradient(loop, p0, 60, "observer", "omega0", [1.0, 1.0])
    assert np.all(np.isfinite(grad)) and np.all(grad != 0.0), grad


# ----------------------------------------------------------------------------- at test size (slow)
@pytest.mark.slow
def test_e_b_at_test_size_runs_every_arm_on_the_real_loop():
    """The whole E-B (grid at --quick's reduction, budget, surface pair) on 2 keys over 400 steps:
    every arm ran, the all-off residual is smaller than the all-on one, the no-noise f̂ differs."""
    sc = scenarios.get("lv2", steps=400, turn_radius_m=50.0)
    a, *_ = OB.run(Context(SeedSets(0, Sizes(train=2, validation=2, held_out=2)), tune=False, lv2_factory=lambda: sc))
    bud = (
        a.arrays.budget
    )  # per key, before the (unfinished: 40 s) mission's end; the record keeps completed missions only
    assert np.all(bud["all off"].r_std < bud["all on"].r_std)
    assert np.all(bud["sensor noise off"].f_std != bud["all on"].f_std)
    assert set(a.arms.grid) == {x.tag for x in OB.grid(2)}
