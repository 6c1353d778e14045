"""The NumPy autopilot of the benchmark (benchmarks/autopilot_numpy.py) computes the same loop as
the JAX autopilot: float64, the same ocean realisation and sensor draws, so the comparison of
benchmarks/autopilot.py is between two implementations of one algorithm."""

from __future__ import annotations

import os
import sys

import jax.numpy as jnp
import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks"))

import autopilot_numpy as AN  # noqa: E402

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
    for k, val in r.metrics.items():
        np.testing.assert_allclose(out["metrics"][k], np.asarray(val), rtol=1e-9, atol=1e-12, equal_nan=True, err_msg=k)


@pytest.mark.slow  # 15 s: the benchmark yardstick's agreement; run with make test-slow and before a benchmark
def test_numpy_autopilot_equals_jax_autopilot():
    """3 seeds x 300 steps (30 s from rest at the surface, dive to the first leg), noise on: every
    recorded signal to 1e-9 (absolute, of signals up to ~40 m), every metric to 1e-9 relative,
    identical statuses and failure steps. Run twice with the same compiled program: the default
    safety limits (no seed fails in 300 steps: not completed), then a 2 m corridor, so that the
    monitors flag the seeds at different steps and the guard's freeze is compared too."""
    import jax

    K, B = 300, 3
    loop = autopilot("ieso_ffdl")
    p = loop.params(waypoints(), dtype=jnp.float64)
    keys = seed_keys(0, B)
    xs = loop.inputs(K, dtype=jnp.float64)
    ocean = AN.ocean_from_jax(loop, p, keys)
    assert ocean.amplitude.shape == (64, B) and ocean.heading.shape == (B,)
    z = AN.noise_from_jax(loop, p, keys, K)
    assert z.shape == (K, 12, B)
    v = loop.loop.vehicle
    tight = dict(p, safety=p["safety"]._replace(corridor=jnp.asarray(2.0, jnp.float64)))
    for params, expect_ok in ((p, True), (tight, False)):
        r = simulate(loop, params, keys, xs, save=SaveAt(fn=_record))
        npl = AN.NumpyAutopilot(jax.device_get(loop.resolve(params)), Ly=loop.heading.controller.Ly, Lu=loop.heading.controller.Lu, n_sub=v.n_sub, n_strips=v.n_strips, actuators=v.actuators)
        out = npl.run(ocean, K, noise=lambda k: z[k], record=REC)
        status = np.asarray(r.status)
        if expect_ok:
            assert np.all(status == Status.NOT_COMPLETED), status
            assert float(np.max(np.asarray(r.trajectory["north"]))) > 20.0  # the vehicles did move
        else:
            assert np.all(status == Status.LEFT_CORRIDOR), status
            assert len(set(np.asarray(r.k_fail).tolist())) > 1, r.k_fail  # flagged at different steps
        _compare(r, out, K, B)
