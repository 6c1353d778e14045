"""The NumPy and numba autopilots of the benchmark (benchmarks/autopilot_numpy.py,
benchmarks/autopilot_numba.py) compute the same loop as the JAX autopilot: float64, the same ocean
realisation and sensor draws (the numba port draws them itself from the same streams), so the
comparisons of benchmarks/autopilot.py are between implementations of one algorithm."""

from __future__ import annotations

import os
import sys

import jax.numpy as jnp
import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks"))

import autopilot_numba as AB  # noqa: E402
import autopilot_numpy as AN  # noqa: E402

from mfacjax import rng  # noqa: E402
from mfacjax.base import Status  # noqa: E402
from mfacjax.guidance import waypoints  # noqa: E402
from mfacjax.scenarios.lv2_controllers import build_autopilot as autopilot  # noqa: E402
from mfacjax.sim import SaveAt, seed_keys, simulate  # noqa: E402

REC = ("north", "east", "down", "roll", "pitch", "yaw", "u", "q", "r", "r_cmd", "q_cmd", "rudder_cmd", "stern_cmd",
       "cross_track", "depth_error", "flag")


def _record(out):
    return {k: getattr(out, k) for k in REC}


def _compare(r, out, K, B):
    np.testing.assert_array_equal(out["status"], np.asarray(r.status))
    np.testing.assert_array_equal(out["k_fail"], np.asarray(r.k_fail))
    for k in REC:
        a, b = np.asarray(r.trajectory[k]), out["trajectory"][k]
        assert a.shape == b.shape == (B, K), (k, a.shape, b.shape)
        if k == "flag":
            np.testing.assert_array_equal(b, a)
        else:
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-9, err_msg=k)
    # every metric the ports compute; metrics added to the JAX loop later are not ported yet
    assert set(out["metrics"]) <= set(r.metrics), set(out["metrics"]) - set(r.metrics)
    assert len(out["metrics"]) >= 24
    for k in out["metrics"]:
        val = r.metrics[k]
        np.testing.assert_allclose(out["metrics"][k], np.asarray(val), rtol=1e-9, atol=1e-12, equal_nan=True, err_msg=k)


def _cases(K: int, B: int):
    """The JAX loop, run twice with one compiled program (default limits; a 2 m corridor)."""
    loop = autopilot("ieso_ffdl")
    p = loop.params(waypoints(), dtype=jnp.float64)
    keys = seed_keys(0, B)
    xs = loop.inputs(K, dtype=jnp.float64)
    tight = dict(p, safety=p["safety"]._replace(corridor=jnp.asarray(2.0, jnp.float64)))
    for params, expect_ok in ((p, True), (tight, False)):
        r = simulate(loop, params, keys, xs, save=SaveAt(fn=_record))
        status = np.asarray(r.status)
        if expect_ok:
            assert np.all(status == Status.NOT_COMPLETED), status
            assert float(np.max(np.asarray(r.trajectory["north"]))) > 20.0  # the vehicles did move
        else:
            assert np.all(status == Status.LEFT_CORRIDOR), status
            assert len(set(np.asarray(r.k_fail).tolist())) > 1, r.k_fail  # flagged at different steps
        yield loop, params, keys, r


def _port_args(loop):
    v = loop.loop.vehicle
    return dict(Ly=loop.heading.controller.Ly, Lu=loop.heading.controller.Lu, n_sub=v.n_sub, n_strips=v.n_strips,
                actuators=v.actuators)


@pytest.mark.slow  # 15 s: the benchmark yardstick's agreement; run with make test-slow and before a benchmark
def test_numpy_autopilot_equals_jax_autopilot():
    """3 seeds x 300 steps (30 s from rest at the surface, dive to the first leg), noise on: every
    recorded signal to 1e-9 (absolute, of signals up to ~40 m), every metric to 1e-9 relative,
    identical statuses and failure steps. Run twice with the same compiled program: the default
    safety limits (no seed fails in 300 steps: not completed), then a 2 m corridor, so that the
    monitors flag the seeds at different steps and the guard's freeze is compared too."""
    import jax

    K, B = 300, 3
    for loop, params, keys, r in _cases(K, B):
        ocean = AN.ocean_from_jax(loop, params, keys)
        assert ocean.amplitude.shape == (64, B) and ocean.heading.shape == (B,)
        z = AN.noise_from_jax(loop, params, keys, K)
        assert z.shape == (K, 12, B)
        npl = AN.NumpyAutopilot(jax.device_get(loop.resolve(params)), **_port_args(loop))
        _compare(r, npl.run(ocean, K, noise=lambda k: z[k], record=REC), K, B)


@pytest.mark.slow  # ~60 s: numba compiles the whole step (~40 s) and its prange driver (~16 s)
def test_numba_autopilot_equals_jax_autopilot():
    """The numba port (its own noise draws from the JAX loop's streams, prange over the seeds),
    the same two cases and tolerances as the NumPy port: 3 seeds x 300 steps, float64."""
    import jax

    K, B = 300, 3
    for loop, params, keys, r in _cases(K, B):
        nbl = AB.NumbaAutopilot(jax.device_get(loop.resolve(params)), **_port_args(loop))
        out = nbl.run(AN.ocean_from_jax(loop, params, keys), AB.sensor_streams(loop, params, keys), K, record=True)
        _compare(r, out, K, B)


def test_numba_port_draws_the_jax_loop_sensor_noise():
    """The numba port's counter-based draws equal the JAX loop's sensor draws: float64 (two Halley
    steps: to rounding) and float32 (23-bit grid, one Halley step against XLA's float32 erfinv)."""
    K, B = 40, 5
    loop = autopilot("ieso_ffdl")
    keys = seed_keys(3, B)
    w0, w1 = AB.sensor_streams(loop, loop.params(waypoints(), dtype=jnp.float64), keys)  # the words: not of the dtype
    for dt, f64, atol in ((jnp.float64, True, 1e-13), (jnp.float32, False, 2e-6)):
        s = rng.Stream(
            jnp.asarray(np.broadcast_to(w0, (K, B)), jnp.uint32), jnp.asarray(np.broadcast_to(w1, (K, B)), jnp.uint32)
        )
        k = jnp.broadcast_to(jnp.arange(K)[:, None], (K, B))
        z = np.stack([np.asarray(rng.normal(s, k, i, 12, dt)) for i in range(12)], axis=1)  # (K, 12, B), as the loop
        assert z.dtype == dt and z.shape == (K, 12, B)
        zn = np.array(
            [[[AB.normal(w0[b], w1[b], k, i, 12, f64) for b in range(B)] for i in range(12)] for k in range(K)]
        )
        assert np.all(np.isfinite(zn)) and 0.8 < np.std(zn) < 1.2
        np.testing.assert_allclose(zn, z, rtol=0, atol=atol * max(1.0, float(np.max(np.abs(z)))))
