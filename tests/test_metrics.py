"""Tracking metrics: hand-computed values, masking, streaming vs trajectory, sliding variance."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import metrics as M
from mfacjax.controllers import ffdl
from mfacjax.environment import Environment
from mfacjax.plants import PaperBenchmark
from mfacjax.loops import siso
from mfacjax.sim import METRICS_ONLY, seed_keys, simulate


def test_metrics_by_hand():
    """e = [0.5, −1, 2, 0], Δu = [1, −0.5, 0.25, 0], T = 0.1.

    Σe² = 0.25 + 1 + 4 + 0 = 5.25, Σ|e| = 3.5, max|e| = 2, Σ|Δu| = 1.75;
    rmse = √(5.25/4), iae = 0.35, ise = 0.525, max_abs_e = 2, effort = 1.75.
    """
    e = jnp.array([0.5, -1.0, 2.0, 0.0])
    du = jnp.array([1.0, -0.5, 0.25, 0.0])
    m = M.from_trajectory(e, du, T=0.1)
    assert set(m) == set(M.METRIC_NAMES)
    assert abs(float(m["rmse"]) - math.sqrt(1.3125)) < 1e-15
    assert abs(float(m["iae"]) - 0.35) < 1e-15
    assert abs(float(m["ise"]) - 0.525) < 1e-15
    assert float(m["max_abs_e"]) == 2.0
    assert float(m["effort"]) == 1.75


def test_metrics_mask_excludes_invalid_and_non_finite_samples():
    e = jnp.array([0.5, -1.0, jnp.nan, jnp.inf])
    du = jnp.array([1.0, -0.5, jnp.inf, jnp.nan])
    valid = jnp.array([True, True, False, False])
    m = M.from_trajectory(e, du, valid, T=1.0)
    assert abs(float(m["rmse"]) - math.sqrt(1.25 / 2)) < 1e-15
    assert float(m["iae"]) == 1.5 and float(m["ise"]) == 1.25
    assert float(m["max_abs_e"]) == 1.0 and float(m["effort"]) == 1.5
    # gradients are not poisoned by masked samples that are non-finite, or that overflow when
    # squared while depending on the differentiated parameter (rmse is linear in the scale s)
    def f(s):
        e_s = jnp.concatenate([s * jnp.array([0.5, -1.0]), jnp.array([jnp.nan, jnp.inf])])
        e_big = s * jnp.array([0.5, -1.0, 1e300, -1e300])
        return M.from_trajectory(e_s, du, valid)["rmse"] + M.from_trajectory(e_big, du, valid)["ise"]

    value, g = jax.value_and_grad(f)(1.0)
    assert abs(float(value) - (math.sqrt(1.25 / 2) + 1.25)) < 1e-15
    assert abs(float(g) - (math.sqrt(1.25 / 2) + 2 * 1.25)) < 1e-14


def test_empty_accumulator_has_no_metric():
    """No valid sample → no metric (NaN by the stated rule), never a plausible 0.0 (issue 7)."""
    m = M.summarize(M.init(jnp.float64))
    assert all(math.isnan(float(v)) for v in m.values())
    one = M.summarize(M.accumulate(M.init(jnp.float64), jnp.array(0.0), jnp.array(0.0)))
    assert all(float(v) == 0.0 for v in one.values())


def test_streaming_accumulate_equals_batch():
    rng = np.random.default_rng(0)
    e = rng.normal(size=50)
    du = rng.normal(size=50)
    acc = M.init(jnp.float64)
    for i in range(50):
        acc = M.accumulate(acc, jnp.array(e[i]), jnp.array(du[i]))
    batch = M.accumulate(M.init(jnp.float64), jnp.asarray(e), jnp.asarray(du))
    np.testing.assert_allclose(jnp.stack(acc), jnp.stack(batch), rtol=1e-13)
    np.testing.assert_allclose(
        jnp.stack(acc), [50, np.sum(e**2), np.sum(np.abs(e)), np.max(np.abs(e)), np.sum(np.abs(du))], rtol=1e-13
    )


def test_batched_from_trajectory():
    """Leading batch axes: metrics per row."""
    e = jnp.array([[1.0, -1.0, 1.0], [0.0, 3.0, -4.0]])
    du = jnp.array([[0.1, 0.1, 0.1], [1.0, -1.0, 0.0]])
    m = M.from_trajectory(e, du, T=2.0)
    np.testing.assert_allclose(m["rmse"], [1.0, math.sqrt(25 / 3)], rtol=1e-15)
    np.testing.assert_allclose(m["iae"], [6.0, 14.0], rtol=1e-15)
    np.testing.assert_allclose(m["ise"], [6.0, 50.0], rtol=1e-15)
    np.testing.assert_allclose(m["max_abs_e"], [1.0, 4.0], rtol=1e-15)
    np.testing.assert_allclose(m["effort"], [0.3, 2.0], rtol=1e-15)


def test_streaming_metrics_equal_trajectory_metrics(paper_ref):
    """record='metrics' (accumulated in the scan) ≡ from_trajectory on the recorded run.

    e(k+1) = y*(k+1) − y(k+1) for k = 0 … K−1 (true output), Δu(k) = u(k) − u(k−1), u(−1) = 0.
    """
    K = 300
    ctrl = ffdl(1, 2)
    loop = siso(PaperBenchmark(), ctrl, env=Environment(noise=True), T=0.5)
    p = loop.params(ctrl.params(), env=loop.env.params(noise_std=1e-3))
    y_ref = jnp.asarray(paper_ref(K))
    keys = seed_keys(0, 3)
    lean = simulate(loop, p, keys, loop.inputs(y_ref), save=METRICS_ONLY)
    full = simulate(loop, p, keys, loop.inputs(y_ref))
    y = np.asarray(loop.y_record(full.trajectory))
    u = np.asarray(full.trajectory.u)
    e = np.asarray(y_ref)[None, 1:] - y[:, 1:]
    du = np.diff(np.concatenate([np.zeros((3, 1)), u], axis=1), axis=1)
    traj = M.from_trajectory(jnp.asarray(e), jnp.asarray(du), T=0.5)
    for name in M.METRIC_NAMES:
        np.testing.assert_allclose(lean.metrics[name], traj[name], rtol=1e-12, err_msg=name)
    # and independently with numpy
    np.testing.assert_allclose(lean.metrics["rmse"], np.sqrt(np.mean(e**2, axis=1)), rtol=1e-12)
    np.testing.assert_allclose(lean.metrics["iae"], 0.5 * np.sum(np.abs(e), axis=1), rtol=1e-12)
    np.testing.assert_allclose(lean.metrics["effort"], np.sum(np.abs(du), axis=1), rtol=1e-12)
    assert float(jnp.min(lean.metrics["rmse"])) > 0


@pytest.mark.parametrize("window", [1, 5, 40])
def test_sliding_variance_matches_numpy(window):
    rng = np.random.default_rng(window)
    e = rng.normal(size=(2, 3, 100)) * 0.1 + 5.0  # offset: a naive E[e²] − E[e]² would lose digits
    got = np.asarray(M.sliding_variance(jnp.asarray(e), window))
    want = np.lib.stride_tricks.sliding_window_view(e, window, axis=-1).var(axis=-1)
    assert got.shape == (2, 3, 100 - window + 1)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-15)
    if window == 1:
        assert np.all(got == 0.0)


def test_sliding_variance_float32_settled_error():
    """float32, tiny variance on a large offset: two-pass variance keeps the digits."""
    rng = np.random.default_rng(1)
    e = (1.0 + 1e-4 * rng.normal(size=200)).astype(np.float32)
    got = np.asarray(M.sliding_variance(jnp.asarray(e), 20))
    want = np.lib.stride_tricks.sliding_window_view(e.astype(np.float64), 20).var(axis=-1)
    np.testing.assert_allclose(got, want, rtol=1e-2)


@pytest.mark.parametrize("window", [0, 101])
def test_sliding_variance_rejects_bad_window(window):
    with pytest.raises(ValueError, match="window"):
        M.sliding_variance(jnp.zeros(100), window)


def test_effort_is_the_total_variation_of_u_not_its_energy():
    """``effort`` = Σ|Δu| (how much the actuator moves): a constant non-zero u costs 0, u = ±1
    alternating costs 2 per change; the definition and the label say so."""
    e = jnp.zeros(4)
    constant_u = jnp.array([1.0, 0.0, 0.0, 0.0])  # u jumps to 1 once, then stays (Σu² would be 4)
    assert float(M.from_trajectory(e, constant_u)["effort"]) == 1.0
    alternating = jnp.array([1.0, -2.0, 2.0, -2.0])  # u = 1, −1, 1, −1
    assert float(M.from_trajectory(e, alternating)["effort"]) == 7.0
    assert "total variation" in M.METRIC_DEFINITIONS["effort"] and "sum(|du|)" in M.METRIC_DEFINITIONS["effort"]
    assert "Σ|Δu|" in M.METRIC_LABELS["effort"] and set(M.METRIC_LABELS) == set(M.METRIC_NAMES)
