"""Benchmark plants, closed loop, rollout/simulate: batching, determinism, chunking, dtypes, divergence."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.controllers import cfdl, ffdl, pfdl
from mfacjax.environment import Environment
from mfacjax.plants import HouSwitched, PaperBenchmark, PlantInputs, PlantState, get_plant
from mfacjax.sim import ClosedLoop, rollout, run_trials, seed_keys, simulate

from helpers import assert_trees_equal




def _noisy_loop(ctrl, noise_std=1e-3, **kw):
    loop = ClosedLoop(PaperBenchmark(), ctrl, env=Environment(noise=True))
    return loop, loop.params(ctrl.params(**kw), env=loop.env.params(noise_std=noise_std))


# ----------------------------------------------------------------------------- plants
@pytest.mark.parametrize(
    "y,u,k,d",
    [(0.0, 0.3, 0, 0.0), (0.5, -0.2, 375, 0.01), (-1.2, 0.7, 1125, 0.0), (2.0, 0.1, 1000, -0.05)],
)
def test_paper_benchmark_equation(y, u, k, d):
    """y(k+1) = y/(1+y²) + u² + a(k) u + d,  a(k) = 1 + sin(2πk/1500)  (paper 4.1)."""
    plant = PaperBenchmark()
    p = plant.params()
    st = PlantState(x=jnp.array([y]))
    new, y_next = plant.step(p, st, PlantInputs(jnp.array(u), jnp.array(k, jnp.int32), jnp.array(d)))
    a = 1.0 + math.sin(2 * math.pi * k / 1500)
    expected = y / (1 + y * y) + u * u + a * u + d
    assert abs(float(y_next) - expected) < 1e-15
    assert float(plant.output(new)) == float(y_next)


def test_paper_benchmark_a_of_k_values():
    """a(375) = 2 (maximum), a(1125) = 0 (the input gain 2u + a can change sign there)."""
    plant = PaperBenchmark()
    p = plant.params()
    st = PlantState(x=jnp.array([0.0]))
    step = lambda u, k: float(plant.step(p, st, PlantInputs(jnp.array(u), jnp.array(k, jnp.int32), jnp.array(0.0)))[1])
    assert abs(step(0.1, 375) - (0.01 + 2 * 0.1)) < 1e-15
    assert abs(step(0.1, 1125) - 0.01) < 1e-15
    assert abs(step(0.1, 0) - (0.01 + 0.1)) < 1e-15


def test_hou_switched_both_sides_of_switch():
    """Hou & Jin's switched plant: first structure at k ≤ 500, second at k > 500, a(k) = round(k/500)."""
    plant = HouSwitched()
    p = plant.params()
    # state x = [y(k), y(k−1), y(k−2), u(k−1)]
    y0, y1, y2, u1 = 0.6, -0.4, 0.3, 0.2
    st = PlantState(x=jnp.array([y0, y1, y2, u1]))
    u, d = 0.5, 0.0

    # k = 500: y(k+1) = y/(1+y²) + u³ = 0.6/1.36 + 0.125
    new, y_next = plant.step(p, st, PlantInputs(jnp.array(u), jnp.array(500, jnp.int32), jnp.array(d)))
    first = 0.6 / 1.36 + 0.125
    assert abs(float(y_next) - first) < 1e-15
    np.testing.assert_allclose(new.x, [first, y0, y1, u], rtol=0, atol=1e-15)

    # k = 501: a = round(501/500) = 1;
    # y(k+1) = [y0 y1 y2 u1 (y2 − 1) + a u] / (1 + y1² + y2²)
    #        = [0.6·(−0.4)·0.3·0.2·(−0.7) + 0.5] / (1 + 0.16 + 0.09) = (0.01008 + 0.5) / 1.25
    _, y_next = plant.step(p, st, PlantInputs(jnp.array(u), jnp.array(501, jnp.int32), jnp.array(d)))
    assert abs(float(y_next) - 0.510080 / 1.25) < 1e-15

    # k = 800: a = round(1.6) = 2; with an additive disturbance d = 0.1
    _, y_next = plant.step(p, st, PlantInputs(jnp.array(u), jnp.array(800, jnp.int32), jnp.array(0.1)))
    assert abs(float(y_next) - ((0.01008 + 1.0) / 1.25 + 0.1)) < 1e-15

    assert plant.init(p, y0=0.7).x.tolist() == [0.7, 0.0, 0.0, 0.0]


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
    loop = ClosedLoop(HouSwitched(), ctrl)
    r = rollout(loop, loop.params(ctrl.params(lam=1.0, rho=0.6, mu=1.0, eta=1.0, phi_p1=2.0)), jax.random.key(0), jnp.asarray(y_ref))
    assert not bool(r.diverged)
    e = y_ref[1:] - np.asarray(r.y_full())[1:]
    # settled error at the end of plateaus, before and after the switch at k = 500
    assert np.max(np.abs(e[380:399])) < 0.05
    assert np.max(np.abs(e[980:999])) < 0.05


# ----------------------------------------------------------------------------- closed loop
def test_closed_loop_measurement_noise_path(paper_ref):
    """The controller sees y_meas = y + v; the plant evolves with the true y."""
    ctrl = cfdl()
    loop, p = _noisy_loop(ctrl, noise_std=0.01)
    r = rollout(loop, p, jax.random.key(5), jnp.asarray(paper_ref(50)))
    y, ym, u = (np.asarray(x) for x in (r.traj.y, r.traj.y_meas, r.traj.u))
    v = ym - y
    assert 0.004 < np.std(v) < 0.02
    # u(0) = φ̂_p ρ (y*(1) − y_meas(0)) / (λ + φ̂_p²), y*(1) = 0
    assert abs(u[0] - 1.0 * 0.6 * (0.0 - ym[0]) / 2.0) < 1e-15
    # true-output recursion of the benchmark
    a = 1 + np.sin(2 * np.pi * np.arange(50) / 1500)
    yf = np.asarray(r.y_full())
    np.testing.assert_allclose(yf[1:], yf[:-1] / (1 + yf[:-1] ** 2) + u**2 + a * u, rtol=0, atol=1e-15)


def test_record_metrics_mode_equals_full(paper_ref):
    ctrl = ffdl(1, 2)
    loop, p = _noisy_loop(ctrl)
    keys = seed_keys(1, 3)
    y_ref = jnp.asarray(paper_ref(120))
    full = simulate(loop, p, keys, y_ref)
    lean = simulate(loop, p, keys, y_ref, record="metrics")
    assert lean.traj is None
    assert_trees_equal(full.metrics, lean.metrics)
    np.testing.assert_array_equal(full.y_final, lean.y_final)
    with pytest.raises(ValueError, match="record"):
        simulate(loop, p, keys, y_ref, record="everything")


# ----------------------------------------------------------------------------- batches and seeds
def test_vmapped_batch_equals_per_seed_rollouts(paper_ref):
    """simulate over B keys ≡ B separate rollouts (noise on, so the seeds really differ)."""
    ctrl = ffdl(2, 2)
    loop, p = _noisy_loop(ctrl)
    keys = seed_keys(7, 4)
    y_ref = jnp.asarray(paper_ref(150))
    batch = simulate(loop, p, keys, y_ref)
    one = jax.jit(rollout, static_argnums=0)
    for i in range(4):
        single = one(loop, p, keys[i], y_ref)
        np.testing.assert_allclose(batch.traj.y[i], single.traj.y, rtol=0, atol=1e-13)
        np.testing.assert_allclose(batch.traj.u[i], single.traj.u, rtol=0, atol=1e-13)
        np.testing.assert_allclose(batch.traj.phi[i], single.traj.phi, rtol=0, atol=1e-12)
        for name in batch.metrics:
            np.testing.assert_allclose(batch.metrics[name][i], single.metrics[name], rtol=1e-12)
    # the seeds differ
    assert np.max(np.abs(np.asarray(batch.traj.y_meas[0] - batch.traj.y_meas[1]))) > 1e-4
    assert len(set(np.asarray(batch.metrics["rmse"]).tolist())) == 4


def test_same_key_is_bit_identical_and_keys_are_stable(paper_ref):
    ctrl = cfdl()
    loop, p = _noisy_loop(ctrl)
    y_ref = jnp.asarray(paper_ref(100))
    a = simulate(loop, p, seed_keys(11, 3), y_ref)
    b = simulate(loop, p, seed_keys(11, 3), y_ref)
    assert_trees_equal(a, b)
    # key i depends only on (seed, i): a batch of 5 starts with the same 3 runs
    c = simulate(loop, p, seed_keys(11, 5), y_ref)
    np.testing.assert_array_equal(jax.random.key_data(seed_keys(11, 5)[:3]), jax.random.key_data(seed_keys(11, 3)))
    np.testing.assert_array_equal(c.traj.y_meas[:3], a.traj.y_meas)
    # another seed gives other noise
    d = simulate(loop, p, seed_keys(12, 3), y_ref)
    assert np.max(np.abs(np.asarray(d.traj.y_meas - a.traj.y_meas))) > 1e-4


@pytest.mark.parametrize("case", ["shared_params", "shared_params_metrics", "params_axis", "params_axis_per_run_ff"])
def test_chunked_equals_unchunked(case, paper_ref):
    """chunk_size=c runs B/c sequential chunks; the result must equal the unchunked batch exactly."""
    ctrl = pfdl(2)
    loop, p = _noisy_loop(ctrl)
    B = 6
    keys = seed_keys(2, B)
    y_ref = jnp.asarray(paper_ref(100))
    kw = {}
    if case.startswith("params_axis"):
        plist = [loop.params(ctrl.params(lam=0.5 + 0.25 * i), env=loop.env.params(noise_std=1e-3)) for i in range(B)]
        p = jax.tree.map(lambda *xs: jnp.stack(xs), *plist)
        kw["params_axis"] = 0
    if case.endswith("per_run_ff"):
        kw["f_ff"] = jnp.zeros((B, 100))
    if case.endswith("metrics"):
        kw["record"] = "metrics"
    whole = simulate(loop, p, keys, y_ref, **kw)
    for cs in (2, 3) if case == "shared_params" else (3,):
        chunked = simulate(loop, p, keys, y_ref, chunk_size=cs, **kw)
        assert_trees_equal(whole, chunked)


def test_chunk_size_must_divide_batch(paper_ref):
    ctrl = pfdl(2)
    loop, p = _noisy_loop(ctrl)
    with pytest.raises(ValueError, match="chunk_size"):
        simulate(loop, p, seed_keys(2, 6), jnp.asarray(paper_ref(20)), chunk_size=4)


def test_params_axis_sweep_equals_individual_runs(paper_ref):
    """params_axis=0: one gain set per key ≡ separate runs with those gains."""
    ctrl = cfdl()
    loop = ClosedLoop(PaperBenchmark(), ctrl, env=Environment(noise=True))
    lams = [0.5, 1.0, 2.0, 4.0]
    plist = [loop.params(ctrl.params(lam=l), env=loop.env.params(noise_std=1e-3)) for l in lams]
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *plist)
    keys = seed_keys(0, 4)
    y_ref = jnp.asarray(paper_ref(120))
    sweep = simulate(loop, stacked, keys, y_ref, params_axis=0)
    for i, pi in enumerate(plist):
        single = simulate(loop, pi, keys[i : i + 1], y_ref)
        np.testing.assert_allclose(sweep.traj.u[i], single.traj.u[0], rtol=0, atol=1e-13)
        np.testing.assert_allclose(sweep.metrics["rmse"][i], single.metrics["rmse"][0], rtol=1e-12)
    assert len(set(np.round(np.asarray(sweep.metrics["effort"]), 8).tolist())) == 4


def test_run_trials_without_observer_are_independent_runs(paper_ref):
    """No observer, carry_pg=False: trial j of seed s ≡ a single run with key fold_in(s, j)."""
    ctrl = cfdl()
    loop, p = _noisy_loop(ctrl)
    keys = seed_keys(4, 2)
    y_ref = jnp.asarray(paper_ref(80))
    tr = run_trials(loop, p, keys, y_ref, 3)
    assert tr.metrics["rmse"].shape == (2, 3)
    one = jax.jit(rollout, static_argnums=0)
    for s in range(2):
        for j in range(3):
            single = one(loop, p, jax.random.fold_in(keys[s], j), y_ref)
            np.testing.assert_allclose(tr.metrics["rmse"][s, j], single.metrics["rmse"], rtol=1e-12)
    np.testing.assert_array_equal(tr.f_ff, np.zeros((2, 80)))


# ----------------------------------------------------------------------------- dtypes
@pytest.mark.parametrize("ctrl", [cfdl(), pfdl(3), ffdl(2, 2)], ids=lambda c: c.name)
def test_float32_agrees_with_float64(ctrl, paper_ref):
    """700 noise-free steps of the paper's benchmark in float32 vs float64.

    Measured (jax 0.10.2, CPU): max |Δy|, |Δu| ≈ 1e-7, max |Δφ̂| ≈ 1.3e-6, metric relative
    differences ≤ 3.2e-7. Asserted with about 10× margin: trajectories y, u abs 1e-6, φ̂ abs 1e-5,
    metrics relative 1e-5. (With measurement noise the two dtypes draw different Gaussian samples
    from the same key, so that comparison is not element-wise meaningful.)
    """
    loop = ClosedLoop(PaperBenchmark(), ctrl)
    y_ref = paper_ref(700)
    keys = seed_keys(0, 1)
    r64 = simulate(loop, loop.params(ctrl.params()), keys, jnp.asarray(y_ref))
    r32 = simulate(loop, loop.params(ctrl.params(dtype=jnp.float32)), keys, jnp.asarray(y_ref, jnp.float32))
    assert r32.traj.y.dtype == jnp.float32 and r32.traj.phi.dtype == jnp.float32
    assert r32.metrics["rmse"].dtype == jnp.float32 and r64.traj.y.dtype == jnp.float64
    assert not bool(r32.diverged[0]) and not bool(r64.diverged[0])
    f = lambda x: np.asarray(x, np.float64)
    assert np.max(np.abs(f(r32.traj.y) - f(r64.traj.y))) < 1e-6
    assert np.max(np.abs(f(r32.traj.u) - f(r64.traj.u))) < 1e-6
    assert np.max(np.abs(f(r32.traj.phi) - f(r64.traj.phi))) < 1e-5
    for name in r64.metrics:
        np.testing.assert_allclose(f(r32.metrics[name]), f(r64.metrics[name]), rtol=1e-5)


# ----------------------------------------------------------------------------- divergence (SPEC §6)
def test_long_run_flags_divergence_without_nan(paper_ref):
    """1500 steps of the paper's benchmark with the default gains (λ=1, ρ=0.6, μ=1, η=1, φ̂_p(1)=1).

    The loop loses controllability (2u + a(k) changes sign as a(k) falls, SPEC §6) and |y|
    exceeds the default y_bound = 1e3 at k_diverged = 925 (measured). The run must be flagged,
    with finite metrics and trajectories, and the samples after divergence excluded.
    """
    K = 1500
    ctrl = cfdl()
    loop = ClosedLoop(PaperBenchmark(), ctrl)
    p = loop.params(ctrl.params(lam=1.0, rho=0.6, mu=1.0, eta=1.0, phi_p1=1.0))
    y_ref = jnp.asarray(paper_ref(K))
    r = simulate(loop, p, seed_keys(0, 1), y_ref)
    assert bool(r.diverged[0])
    kd = int(r.k_diverged[0])
    assert 800 < kd < K
    for name, v in r.metrics.items():
        assert np.isfinite(float(v[0])), name
    for leaf in (r.traj.y, r.traj.u, r.traj.phi, r.traj.y_meas, r.y_final):
        assert np.all(np.isfinite(np.asarray(leaf)))
    # only the valid samples e(1 … kd−1) enter the metrics
    assert float(r.final.acc[0, 0]) == kd - 1
    # after divergence the state is frozen at its last valid value
    y = np.asarray(r.traj.y[0])
    assert np.all(y[kd - 1 :] == y[kd - 1])
    assert abs(y[kd - 1]) <= 1e3
    # causality: the first 900 steps are those of a 900-step run, which does not diverge
    short = simulate(loop, p, seed_keys(0, 1), y_ref[:901])
    assert not bool(short.diverged[0])
    np.testing.assert_array_equal(short.traj.y[0], r.traj.y[0, :900])
    # the 700-step default horizon is sound (SPEC §6)
    r700 = simulate(loop, p, seed_keys(0, 1), y_ref[:701])
    assert not bool(r700.diverged[0]) and float(r700.metrics["rmse"][0]) < 0.05
    assert int(r700.k_diverged[0]) == np.iinfo(np.int32).max


def test_divergence_by_non_finite_output_is_flagged(paper_ref):
    """With y_bound = 1e300 the bound never trips first: the output overflows to inf and the
    non-finite branch flags the run (measured k_diverged = 932). Trajectories stay finite (frozen
    state) and no metric is NaN.

    Note: ``ise``/``rmse`` are +inf here (e² of |e| ≈ 3e155 overflows float64 before the bound
    is reached); with the default y_bound = 1e3 all metrics are finite (test above).
    """
    ctrl = cfdl()
    loop = ClosedLoop(PaperBenchmark(), ctrl)
    p = loop.params(ctrl.params(), y_bound=1e300)
    r = rollout(loop, p, jax.random.key(0), jnp.asarray(paper_ref(1500)))
    assert bool(r.diverged)
    assert 900 < int(r.k_diverged) < 1500
    for leaf in (r.traj.y, r.traj.u, r.traj.phi, r.y_final):
        assert np.all(np.isfinite(np.asarray(leaf)))
    for name, v in r.metrics.items():
        assert not np.isnan(float(v)), name
    assert np.isfinite(float(r.metrics["effort"])) and np.isfinite(float(r.metrics["max_abs_e"]))
