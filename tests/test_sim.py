"""Benchmark plants, closed loop, rollout/simulate: batching, determinism, chunking, dtypes, divergence."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.base import Status
from mfacjax.controllers import cfdl, ffdl, pfdl
from mfacjax.environment import Environment
from mfacjax.loops import SISOParams, siso
from mfacjax.metrics import PG_METRIC_NAMES
from mfacjax.plants import HouSwitched, HouSwitchedState, PaperBenchmark, PaperBenchmarkState, PlantInputs, get_plant
from mfacjax.sim import METRICS_ONLY, NEVER, SaveAt, rollout, run_trials, seed_keys, simulate

from helpers import assert_trees_equal


def _noisy_loop(ctrl, noise_std=1e-3, **kw):
    loop = siso(PaperBenchmark(), ctrl, env=Environment(noise=True))
    return loop, loop.params(ctrl.params(**kw), env=loop.env.params(noise_std=noise_std))


def _xs(loop, y_ref, f_ff=None):
    return loop.inputs(jnp.asarray(y_ref), f_ff)


def _y_full(loop, r):
    """``y(0…K)`` of a saved SISO trajectory (was ``Rollout.y_full()``)."""
    return loop.y_record(r.trajectory)


# ----------------------------------------------------------------------------- plants
@pytest.mark.parametrize(
    "y,u,k,d",
    [(0.0, 0.3, 0, 0.0), (0.5, -0.2, 375, 0.01), (-1.2, 0.7, 1125, 0.0), (2.0, 0.1, 1000, -0.05)],
)
def test_paper_benchmark_equation(y, u, k, d):
    """y(k+1) = y/(1+y²) + u² + a(k) u + d,  a(k) = 1 + sin(2πk/1500)  (paper 4.1)."""
    plant = PaperBenchmark()
    p = plant.params()
    st = PaperBenchmarkState(y=jnp.array(y))
    new, y_next = plant.step(p, st, PlantInputs(jnp.array(u), jnp.array(k, jnp.int32), jnp.array(d)))
    a = 1.0 + math.sin(2 * math.pi * k / 1500)
    expected = y / (1 + y * y) + u * u + a * u + d
    assert abs(float(y_next) - expected) < 1e-15
    assert float(plant.output(p, new)) == float(y_next)


def test_paper_benchmark_a_of_k_values():
    """a(375) = 2 (maximum), a(1125) = 0 (the input gain 2u + a can change sign there)."""
    plant = PaperBenchmark()
    p = plant.params()
    st = PaperBenchmarkState(y=jnp.array(0.0))
    step = lambda u, k: float(plant.step(p, st, PlantInputs(jnp.array(u), jnp.array(k, jnp.int32), jnp.array(0.0)))[1])
    assert abs(step(0.1, 375) - (0.01 + 2 * 0.1)) < 1e-15
    assert abs(step(0.1, 1125) - 0.01) < 1e-15
    assert abs(step(0.1, 0) - (0.01 + 0.1)) < 1e-15


def test_hou_switched_both_sides_of_switch():
    """Hou & Jin's switched plant: first structure at k ≤ 500, second at k > 500, a(k) = round(k/500)
    with MATLAB's round (halves away from zero)."""
    plant = HouSwitched()
    p = plant.params()
    # state (y(k), y(k−1), y(k−2), u(k−1))
    y0, y1, y2, u1 = 0.6, -0.4, 0.3, 0.2
    st = HouSwitchedState(*(jnp.array(v) for v in (y0, y1, y2, u1)))
    u, d = 0.5, 0.0

    # k = 500: y(k+1) = y/(1+y²) + u³ = 0.6/1.36 + 0.125
    new, y_next = plant.step(p, st, PlantInputs(jnp.array(u), jnp.array(500, jnp.int32), jnp.array(d)))
    first = 0.6 / 1.36 + 0.125
    assert abs(float(y_next) - first) < 1e-15
    np.testing.assert_allclose([new.y, new.y1, new.y2, new.u1], [first, y0, y1, u], rtol=0, atol=1e-15)
    assert float(plant.output(p, new)) == float(y_next)

    # k = 501: a = round(501/500) = 1;
    # y(k+1) = [y0 y1 y2 u1 (y2 − 1) + a u] / (1 + y1² + y2²)
    #        = [0.6·(−0.4)·0.3·0.2·(−0.7) + 0.5] / (1 + 0.16 + 0.09) = (0.01008 + 0.5) / 1.25
    _, y_next = plant.step(p, st, PlantInputs(jnp.array(u), jnp.array(501, jnp.int32), jnp.array(d)))
    assert abs(float(y_next) - 0.510080 / 1.25) < 1e-15

    # k = 800: a = round(1.6) = 2; with an additive disturbance d = 0.1
    _, y_next = plant.step(p, st, PlantInputs(jnp.array(u), jnp.array(800, jnp.int32), jnp.array(0.1)))
    assert abs(float(y_next) - ((0.01008 + 1.0) / 1.25 + 0.1)) < 1e-15

    # Behaviour changed with the redesign (documented in HouSwitched): MATLAB rounding, so at the
    # half-way points a(750) = round(1.5) = 2 and a(1250) = round(2.5) = 3 (half-to-even gave 2).
    for k, a in ((750, 2.0), (1250, 3.0), (1249, 2.0)):
        _, y_next = plant.step(p, st, PlantInputs(jnp.array(u), jnp.array(k, jnp.int32), jnp.array(d)))
        assert abs(float(y_next) - (0.01008 + a * u) / 1.25) < 1e-15, k

    assert [float(v) for v in plant.init(p, y0=0.7)] == [0.7, 0.0, 0.0, 0.0]


def test_get_plant():
    assert isinstance(get_plant("paper"), PaperBenchmark)
    assert isinstance(get_plant("hou_switched"), HouSwitched)
    with pytest.raises(ValueError, match="plant"):
        get_plant("nope")


def test_closed_loop_on_hou_switched_tracks():
    """CFDL on the switched plant stays bounded and tracks a square wave on both sides of the switch."""
    K = 1000
    k = np.arange(K)
    y_ref = np.concatenate([[0.0], 0.5 * (-1.0) ** np.round(k / 200)])
    ctrl = cfdl()
    loop = siso(HouSwitched(), ctrl)
    p = loop.params(ctrl.params(lam=1.0, rho=0.6, mu=1.0, eta=1.0, phi_p1=2.0))
    r = rollout(loop, p, jax.random.key(0), _xs(loop, y_ref))
    assert not bool(r.failed) and int(r.status) == Status.OK and int(r.k_fail) == NEVER
    e = y_ref[1:] - np.asarray(_y_full(loop, r))[1:]
    # settled error at the end of plateaus, before and after the switch at k = 500
    assert np.max(np.abs(e[380:399])) < 0.05
    assert np.max(np.abs(e[980:999])) < 0.05


# ----------------------------------------------------------------------------- closed loop
def test_closed_loop_measurement_noise_path(paper_ref):
    """The controller sees y_meas = y + v; the plant evolves with the true y."""
    ctrl = cfdl()
    loop, p = _noisy_loop(ctrl, noise_std=0.01)
    r = rollout(loop, p, jax.random.key(5), _xs(loop, paper_ref(50)))
    y, ym, u = (np.asarray(x) for x in (r.trajectory.y, r.trajectory.y_meas, r.trajectory.u))
    v = ym - y
    assert 0.004 < np.std(v) < 0.02
    # u(0) = φ̂_p ρ (y*(1) − y_meas(0)) / (λ + φ̂_p²), y*(1) = 0
    assert abs(u[0] - 1.0 * 0.6 * (0.0 - ym[0]) / 2.0) < 1e-15
    # true-output recursion of the benchmark
    a = 1 + np.sin(2 * np.pi * np.arange(50) / 1500)
    yf = np.asarray(_y_full(loop, r))
    np.testing.assert_allclose(yf[1:], yf[:-1] / (1 + yf[:-1] ** 2) + u**2 + a * u, rtol=0, atol=1e-15)
    # y(k+1) of step k is y(k) of step k + 1
    np.testing.assert_array_equal(np.asarray(r.trajectory.y_next)[:-1], y[1:])


_SAVE_Y = SaveAt(fn=lambda o: o.y)  # defined once: a SaveAt is static configuration


def test_record_metrics_mode_equals_full(paper_ref):
    """METRICS_ONLY (was record="metrics") keeps no trajectory and the same metrics, status and
    final state; a selector (SaveAt(fn=...)) and every-n-th-step saving keep exactly the selected
    part of the full record."""
    ctrl = ffdl(1, 2)
    loop, p = _noisy_loop(ctrl)
    keys = seed_keys(1, 3)
    xs = _xs(loop, paper_ref(120))
    full = simulate(loop, p, keys, xs)
    lean = simulate(loop, p, keys, xs, save=METRICS_ONLY)
    assert lean.trajectory is None
    assert_trees_equal(full.metrics, lean.metrics)
    assert_trees_equal((full.status, full.k_fail), (lean.status, lean.k_fail))
    assert_trees_equal(full.final, lean.final)
    # y(K) (was y_final): the last y(k+1) of the record = the output of the final plant state
    y_final = loop.plant.output(p.plant, lean.final.loop.loop.plant)
    np.testing.assert_array_equal(full.trajectory.y_next[:, -1], y_final)
    sel = simulate(loop, p, keys, xs, save=_SAVE_Y)
    np.testing.assert_array_equal(sel.trajectory, full.trajectory.y)
    assert_trees_equal(full.metrics, sel.metrics)
    every = simulate(loop, p, keys, xs, save=SaveAt(every=7))  # 120 = 17·7 + 1: a tail step too
    assert every.trajectory.y.shape == (3, 17)
    assert_trees_equal(every.trajectory, jax.tree.map(lambda a: a[:, 6::7][:, :17], full.trajectory))
    assert_trees_equal(full.final, every.final)
    with pytest.raises(ValueError, match="every"):
        SaveAt(every=0)


# ----------------------------------------------------------------------------- batches and seeds
def test_vmapped_batch_equals_per_seed_rollouts(paper_ref):
    """simulate over B keys ≡ B separate rollouts (noise on, so the seeds really differ)."""
    ctrl = ffdl(2, 2)
    loop, p = _noisy_loop(ctrl)
    keys = seed_keys(7, 4)
    xs = _xs(loop, paper_ref(150))
    batch = simulate(loop, p, keys, xs)
    one = jax.jit(rollout, static_argnums=0)
    for i in range(4):
        single = one(loop, p, keys[i], xs)
        np.testing.assert_allclose(batch.trajectory.y[i], single.trajectory.y, rtol=0, atol=1e-13)
        np.testing.assert_allclose(batch.trajectory.u[i], single.trajectory.u, rtol=0, atol=1e-13)
        np.testing.assert_allclose(batch.trajectory.phi[i], single.trajectory.phi, rtol=0, atol=1e-12)
        for name in batch.metrics:
            np.testing.assert_allclose(batch.metrics[name][i], single.metrics[name], rtol=1e-12)
        assert int(batch.status[i]) == int(single.status) == Status.OK
    # the seeds differ
    assert np.max(np.abs(np.asarray(batch.trajectory.y_meas[0] - batch.trajectory.y_meas[1]))) > 1e-4
    assert len(set(np.asarray(batch.metrics["rmse"]).tolist())) == 4


def test_same_key_is_bit_identical_and_keys_are_stable(paper_ref):
    ctrl = cfdl()
    loop, p = _noisy_loop(ctrl)
    xs = _xs(loop, paper_ref(100))
    a = simulate(loop, p, seed_keys(11, 3), xs)
    b = simulate(loop, p, seed_keys(11, 3), xs)
    assert_trees_equal(a, b)
    # key i depends only on (seed, i): a batch of 5 starts with the same 3 runs
    c = simulate(loop, p, seed_keys(11, 5), xs)
    np.testing.assert_array_equal(jax.random.key_data(seed_keys(11, 5)[:3]), jax.random.key_data(seed_keys(11, 3)))
    np.testing.assert_array_equal(c.trajectory.y_meas[:3], a.trajectory.y_meas)
    # another seed gives other noise
    d = simulate(loop, p, seed_keys(12, 3), xs)
    assert np.max(np.abs(np.asarray(d.trajectory.y_meas - a.trajectory.y_meas))) > 1e-4


@pytest.mark.parametrize("case", ["shared_params", "shared_params_metrics", "params_axis", "params_axis_per_run_xs"])
def test_chunked_equals_unchunked(case, paper_ref):
    """chunk_size=c runs B/c sequential chunks; the result must equal the unchunked batch exactly."""
    ctrl = pfdl(2)
    loop, p = _noisy_loop(ctrl)
    B = 6
    keys = seed_keys(2, B)
    y_ref = jnp.asarray(paper_ref(100))
    xs = _xs(loop, y_ref)
    kw = {}
    if case.startswith("params_axis"):
        plist = [loop.params(ctrl.params(lam=0.5 + 0.25 * i), env=loop.env.params(noise_std=1e-3)) for i in range(B)]
        p = jax.tree.map(lambda *x: jnp.stack(x), *plist)
        kw["params_axis"] = 0
    if case.endswith("per_run_xs"):
        # per-run inputs (was a per-run f_ff of shape (B, K)): a scaled reference per run
        xs = jax.tree.map(lambda *x: jnp.stack(x), *[_xs(loop, (1.0 - 0.05 * i) * y_ref) for i in range(B)])
        kw["xs_axis"] = 0
    if case.endswith("metrics"):
        kw["save"] = METRICS_ONLY
    whole = simulate(loop, p, keys, xs, **kw)
    for cs in (2, 3) if case == "shared_params" else (3,):
        chunked = simulate(loop, p, keys, xs, chunk_size=cs, **kw)
        assert_trees_equal(whole, chunked)
    if case.endswith("per_run_xs"):
        assert len(set(np.asarray(whole.metrics["rmse"]).tolist())) == B


def test_default_unroll_is_chosen_per_loop_and_changes_no_result(paper_ref, monkeypatch):
    """``unroll=None`` (the default) unrolls the small benchmark loop twice in a long call and
    leaves a loop with a large state, a checkpointed step or a short call at 1; every unroll
    gives bit-identical runs."""
    from mfacjax.sim import _xla_cpu

    ctrl = ffdl(3, 3)
    loop, p = _noisy_loop(ctrl)
    keys = seed_keys(4, 5)
    xs = _xs(loop, jnp.asarray(paper_ref(60)))
    carry, _ = _xla_cpu.split_carry(loop.init(p, keys[0]))
    assert _xla_cpu.auto_unroll(carry, checkpoint=False) == 2
    assert _xla_cpu.auto_unroll(carry, checkpoint=True) == 1
    assert _xla_cpu.auto_unroll(carry + [jnp.zeros(())] * _xla_cpu.UNROLL_MAX_LEAVES, checkpoint=False) == 1
    seen = []
    real = _xla_cpu.scan_blocks
    monkeypatch.setattr(
        _xla_cpu,
        "scan_blocks",
        lambda body, c, x, K, unroll, block, **kw: seen.append(unroll) or real(body, c, x, K, unroll, block, **kw),
    )
    short = simulate(loop, p, keys, xs)
    monkeypatch.setattr(_xla_cpu, "UNROLL_MIN_SEED_STEPS", 5 * 60)  # this call counts as long
    auto = simulate(loop, p, keys, xs)
    assert seen == [1, 2]
    assert_trees_equal(auto, short)


def test_chunk_size_must_divide_batch(paper_ref):
    ctrl = pfdl(2)
    loop, p = _noisy_loop(ctrl)
    with pytest.raises(ValueError, match="chunk_size"):
        simulate(loop, p, seed_keys(2, 6), _xs(loop, paper_ref(20)), chunk_size=4)


def test_params_axis_sweep_equals_individual_runs(paper_ref):
    """params_axis=0: one gain set per key ≡ separate runs with those gains; a SISOParams prefix
    batching only the controller gives the same."""
    ctrl = cfdl()
    loop = siso(PaperBenchmark(), ctrl, env=Environment(noise=True))
    lams = [0.5, 1.0, 2.0, 4.0]
    plist = [loop.params(ctrl.params(lam=l), env=loop.env.params(noise_std=1e-3)) for l in lams]
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *plist)
    keys = seed_keys(0, 4)
    xs = _xs(loop, paper_ref(120))
    sweep = simulate(loop, stacked, keys, xs, params_axis=0)
    for i, pi in enumerate(plist):
        single = simulate(loop, pi, keys[i : i + 1], xs)
        np.testing.assert_allclose(sweep.trajectory.u[i], single.trajectory.u[0], rtol=0, atol=1e-13)
        np.testing.assert_allclose(sweep.metrics["rmse"][i], single.metrics["rmse"][0], rtol=1e-12)
    assert len(set(np.round(np.asarray(sweep.metrics["effort"]), 8).tolist())) == 4
    # only the controller batched; plant, (no) observer and environment shared
    prefix = SISOParams(plant=None, controller=0, observer=None, env=None)
    mixed = plist[0]._replace(controller=stacked.controller)
    part = simulate(loop, mixed, keys, xs, params_axis=prefix)
    # σ shared (broadcast) or batched: XLA may contract y + σ·z into a fused multiply-add in one and
    # not the other, so the two agree to a rounding (docs/equations.md on FMA), not bit for bit
    np.testing.assert_allclose(part.trajectory.u, sweep.trajectory.u, rtol=1e-14, atol=1e-18)
    for name in sweep.metrics:
        np.testing.assert_allclose(part.metrics[name], sweep.metrics[name], rtol=1e-12, atol=0)


def test_run_trials_without_observer_are_independent_runs(paper_ref):
    """No observer, carry_pg=False: trial j of seed s ≡ a single run with key fold_in(s, j)."""
    ctrl = cfdl()
    loop, p = _noisy_loop(ctrl)
    keys = seed_keys(4, 2)
    xs = _xs(loop, paper_ref(80))
    tr = run_trials(loop, p, keys, xs, 3, learner=loop.learner())
    assert tr.metrics["rmse"].shape == (2, 3) and tr.status.shape == (2, 3)
    one = jax.jit(rollout, static_argnums=0)
    for s in range(2):
        for j in range(3):
            single = one(loop, p, jax.random.fold_in(keys[s], j), xs)
            np.testing.assert_allclose(tr.metrics["rmse"][s, j], single.metrics["rmse"], rtol=1e-12)
    np.testing.assert_array_equal(tr.learned[0], np.zeros((2, 80)))  # the learned f_ff (was tr.f_ff)
    np.testing.assert_array_equal(tr.status, 0)


# ----------------------------------------------------------------------------- dtypes
@pytest.mark.parametrize("ctrl", [cfdl(), pfdl(3), ffdl(2, 2)], ids=lambda c: c.name)
def test_float32_agrees_with_float64(ctrl, paper_ref):
    """700 noise-free steps of the paper's benchmark in float32 vs float64.

    Measured (jax 0.10.2, CPU): max |Δy|, |Δu| ≈ 1e-7, max |Δφ̂| ≈ 1.3e-6, metric relative
    differences ≤ 3.2e-7. Asserted with about 10× margin: trajectories y, u abs 1e-6, φ̂ abs 1e-5,
    metrics relative 1e-5. (With measurement noise the two dtypes draw different Gaussian samples
    from the same key, so that comparison is not element-wise meaningful.)
    """
    loop = siso(PaperBenchmark(), ctrl)
    y_ref = paper_ref(700)
    keys = seed_keys(0, 1)
    r64 = simulate(loop, loop.params(ctrl.params()), keys, _xs(loop, y_ref))
    p32 = loop.params(ctrl.params(dtype=jnp.float32))
    assert {x.dtype for x in jax.tree.leaves(p32)} == {jnp.dtype(jnp.float32)}  # plant, env follow the controller
    r32 = simulate(loop, p32, keys, loop.inputs(jnp.asarray(y_ref, jnp.float32)))
    assert r32.trajectory.y.dtype == jnp.float32 and r32.trajectory.phi.dtype == jnp.float32
    assert r32.metrics["rmse"].dtype == jnp.float32 and r64.trajectory.y.dtype == jnp.float64
    assert not bool(r32.failed[0]) and not bool(r64.failed[0])
    f = lambda x: np.asarray(x, np.float64)
    assert np.max(np.abs(f(r32.trajectory.y) - f(r64.trajectory.y))) < 1e-6
    assert np.max(np.abs(f(r32.trajectory.u) - f(r64.trajectory.u))) < 1e-6
    assert np.max(np.abs(f(r32.trajectory.phi) - f(r64.trajectory.phi))) < 1e-5
    for name in r64.metrics:
        # the PG diagnostics are ratios to φ̂_i(1) of a φ̂ that agrees to 1e-5 (absolute): 1e-4
        rtol = 1e-4 if name in PG_METRIC_NAMES else 1e-5
        np.testing.assert_allclose(f(r32.metrics[name]), f(r64.metrics[name]), rtol=rtol, err_msg=name)


# ----------------------------------------------------------------------------- divergence (docs/equations.md §6)
def test_long_run_flags_divergence_without_nan(paper_ref):
    """1500 steps of the paper's benchmark with the default gains (λ=1, ρ=0.6, μ=1, η=1, φ̂_p(1)=1).

    The loop loses controllability (2u + a(k) changes sign as a(k) falls, docs/equations.md §6) and |y|
    exceeds the default y_bound = 1e3 at k_fail = 925 (measured). The run must be flagged (status
    BOUND_EXCEEDED), with finite metrics and trajectories, and the samples after divergence excluded.
    """
    K = 1500
    ctrl = cfdl()
    loop = siso(PaperBenchmark(), ctrl)
    p = loop.params(ctrl.params(lam=1.0, rho=0.6, mu=1.0, eta=1.0, phi_p1=1.0))
    y_ref = jnp.asarray(paper_ref(K))
    r = simulate(loop, p, seed_keys(0, 1), loop.inputs(y_ref))
    assert bool(r.failed[0]) and int(r.status[0]) == Status.BOUND_EXCEEDED
    kd = int(r.k_fail[0])
    assert 800 < kd < K
    for name, v in r.metrics.items():
        assert np.isfinite(float(v[0])), name
    y_final = loop.plant.output(p.plant, jax.tree.map(lambda x: x[0], r.final.loop.loop.plant))
    for leaf in (r.trajectory.y, r.trajectory.u, r.trajectory.phi, r.trajectory.y_meas, y_final):
        assert np.all(np.isfinite(np.asarray(leaf)))
    # the recorded y(k+1) is valid (|y| ≤ bound) before the failing step k_fail − 1
    assert np.all(np.abs(np.asarray(r.trajectory.y_next[0, : kd - 1])) <= 1e3)
    # only the valid samples e(1 … kd−1) enter the metrics
    assert float(r.final.loop.acc.n[0]) == kd - 1
    # after divergence the state is frozen at its last valid value
    y = np.asarray(r.trajectory.y[0])
    assert np.all(y[kd - 1 :] == y[kd - 1])
    assert abs(y[kd - 1]) <= 1e3 and float(y_final) == y[kd - 1]
    # causality: the first 900 steps are those of a 900-step run, which does not diverge
    short = simulate(loop, p, seed_keys(0, 1), loop.inputs(y_ref[:901]))
    assert not bool(short.failed[0])
    np.testing.assert_array_equal(short.trajectory.y[0], r.trajectory.y[0, :900])
    # the 700-step default horizon is sound (docs/equations.md §6)
    r700 = simulate(loop, p, seed_keys(0, 1), loop.inputs(y_ref[:701]))
    assert not bool(r700.failed[0]) and float(r700.metrics["rmse"][0]) < 0.05
    assert int(r700.k_fail[0]) == np.iinfo(np.int32).max == NEVER
    assert int(r700.status[0]) == Status.OK


def test_divergence_by_non_finite_output_is_flagged(paper_ref):
    """With y_bound = 1e300 the bound never trips first: the output overflows to inf and the
    non-finite branch flags the run (status NONFINITE_OUTPUT, measured k_fail = 932). The state
    stays finite (frozen) and no metric is NaN.

    Note: ``ise``/``rmse`` are +inf here (e² of |e| ≈ 3e155 overflows float64 before the bound
    is reached); with the default y_bound = 1e3 all metrics are finite (test above).
    """
    ctrl = cfdl()
    loop = siso(PaperBenchmark(), ctrl, y_bound=1e300)  # y_bound: static on the Guard now
    p = loop.params(ctrl.params())
    r = rollout(loop, p, jax.random.key(0), loop.inputs(jnp.asarray(paper_ref(1500))))
    assert bool(r.failed) and int(r.status) == Status.NONFINITE_OUTPUT
    kd = int(r.k_fail)
    assert 900 < kd < 1500
    y_final = loop.plant.output(p.plant, r.final.loop.loop.plant)  # y(K) of the frozen run (was y_final)
    for leaf in (r.trajectory.y, r.trajectory.u, r.trajectory.phi, y_final):
        assert np.all(np.isfinite(np.asarray(leaf)))
    assert np.all(np.isfinite(np.asarray(r.trajectory.y_next[: kd - 1])))
    assert float(y_final) == float(r.trajectory.y[kd - 1])
    for name, v in r.metrics.items():
        assert not np.isnan(float(v)), name
    assert np.isfinite(float(r.metrics["effort"])) and np.isfinite(float(r.metrics["max_abs_e"]))
    assert float(r.final.loop.acc.n) == kd - 1
    # After the failure the state is frozen and finite; the step outputs are recomputed from it
    # (documented in Guard) and are masked by k_fail: the valid part is finite.
    assert np.all(np.isfinite(np.asarray(r.trajectory.y)[: kd]))


def test_run_trials_host_loop_equals_the_scan_of_trials():
    """A concrete ``run_trials`` (host loop over one compiled trial) gives the numbers of the
    traced one (one program, an outer ``lax.scan``): metrics, statuses, the last trial's
    trajectory, every trial's with ``keep="all"`` and the learned profile (float64, to rounding:
    the trial compiles as its own program)."""
    from mfacjax.observers import ieso
    from mfacjax.references import paper_reference
    from mfacjax.sim import trials as TR

    c = ffdl(2, 2)
    env = Environment("sine", noise=True)
    loop = siso(PaperBenchmark(), c, ieso(), env)
    p = loop.params(c.params(), observer=ieso().params(omega0=0.5, gamma=0.5),
                    env=env.params(noise_std=1e-3, amplitude=0.05, period=60.0))
    xs = loop.inputs(jnp.asarray(paper_reference(120)))
    keys = seed_keys(3, 4)
    learner = loop.learner(lead=3, q_window=5)
    for keep in ("last", "all"):
        host = run_trials(loop, p, keys, xs, 4, learner=learner, keep=keep)
        scan = TR._run_trials_batch(loop, learner, p, keys, xs, n_trials=4, save=SaveAt(), keep=keep,
                                    checkpoint=False)
        assert host.metrics["rmse"].shape == (4, 4)
        curve = np.asarray(host.metrics["rmse"]).mean(0)
        assert curve[-1] < curve[0]  # it learned: the check compares a moving profile
        for a, b in zip(jax.tree.leaves(host), jax.tree.leaves(scan)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-9, atol=1e-12)
    # inside a user's jit the traced driver runs, with the same numbers
    jitted = jax.jit(lambda q: run_trials(loop, q, keys, xs, 4, learner=learner).metrics["rmse"])(p)
    np.testing.assert_allclose(np.asarray(jitted), np.asarray(host.metrics["rmse"]), rtol=1e-9)
