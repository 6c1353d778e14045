"""The single closed loop S beside the multi closed loop M (docs/equations.md §5.1, docs/autopilot.md "Single loop"):
the attitude controllers command the fins directly, through the same Autopilot step."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.guidance import waypoints
from mfacjax.loops.autopilot import Autopilot
from mfacjax.scenarios.lv2_controllers import PHI1_S, controller
from mfacjax.sim import seed_keys, simulate

from helpers import attitude_gradient, small_autopilot

F32 = jnp.float32


_small = small_autopilot


@pytest.mark.slow  # 8-18 s, one compile: `make test-slow` (default run under 10 min, 2 cores)
def test_single_loop_commands_the_fins_with_fin_limits_and_nomoto_phi1():
    loop = _small("ieso_ffdl_s")
    ap = loop.loop.loop
    assert isinstance(ap, Autopilot) and ap.architecture == "S" and controller("ieso_ffdl_s").architecture == "S"
    p = loop.params(waypoints(), dtype=F32)
    c = p["heading"].controller
    fin = float(p["vehicle"].fin_max)
    assert float(c.limits.u_max) == pytest.approx(fin) and float(c.limits.du_max) == pytest.approx(
        float(p["vehicle"].fin_rate_max) * 0.1
    )
    np.testing.assert_allclose([float(x) for x in c.pg.phi1], PHI1_S["heading"], rtol=1e-6)
    np.testing.assert_allclose([float(x) for x in p["pitch"].controller.pg.phi1], PHI1_S["pitch"], rtol=1e-6)
    tr = simulate(loop, p, seed_keys(0, 1), loop.inputs(200, dtype=F32)).trajectory
    # the heading channel's output is the rudder command, the pitch channel's is −δs; no rate command
    assert np.all(np.asarray(tr.r_cmd) == 0.0) and np.all(np.asarray(tr.q_cmd) == 0.0)
    np.testing.assert_allclose(np.asarray(tr.rudder_du), np.asarray(tr.heading_du), atol=0)
    np.testing.assert_allclose(np.asarray(tr.stern_du), -np.asarray(tr.pitch_du), atol=0)
    assert np.max(np.abs(np.asarray(tr.rudder_cmd))) <= fin + 1e-6 and np.ptp(np.asarray(tr.rudder_cmd)) > 0
    with pytest.raises(ValueError, match="architecture must be one of"):
        Autopilot(ap.heading, ap.pitch, architecture="X")


@pytest.mark.slow  # 13-40 s, one Lv.2 or tuner compile: `make test-slow` (default run under 10 min, 2 cores)
def test_single_loop_runs_through_simulate_with_finite_gradients():
    """S (FFDL, no observer; 2 seeds, 40 steps): d cost / d (heading λ, pitch λ) by forward mode
    through ``simulate`` is finite and non-zero."""
    loop = _small("ffdl_s")
    p0 = loop.params(waypoints(), dtype=F32)
    theta = [float(p0["heading"].controller.lam), float(p0["pitch"].controller.lam)]
    g = attitude_gradient(loop, p0, 40, "controller", "lam", theta)
    assert np.all(np.isfinite(g)) and np.all(g != 0.0), g
