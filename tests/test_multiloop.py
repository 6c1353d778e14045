"""Several MFAC loops of the same windows stack along a leading axis and step together under vmap
(the shape the AUV's heading and pitch loops take inside one closed-loop step)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.controllers import MFACInputs, ffdl


def test_stacked_loops_equal_separate_loops():
    c = ffdl(2, 2)
    pa = c.params(lam=1.0, rho=0.6)
    pb = c.params(lam=3.0, rho=0.9, eta=0.5, mu=2.0, phi_p1=-0.5)
    stack = lambda *t: jax.tree.map(lambda *x: jnp.stack(x), *t)
    p2 = stack(pa, pb)
    s2 = stack(c.init(pa), c.init(pb))
    sa, sb = c.init(pa), c.init(pb)
    step2 = jax.jit(jax.vmap(c.step))
    rng = np.random.default_rng(0)
    for k in range(6):
        y = rng.normal(size=2)
        r = rng.normal(size=2)
        s2, o2 = step2(p2, s2, MFACInputs(jnp.asarray(y), jnp.asarray(r), jnp.zeros(2)))
        sa, oa = c.step(pa, sa, MFACInputs(jnp.asarray(y[0]), jnp.asarray(r[0]), jnp.asarray(0.0)))
        sb, ob = c.step(pb, sb, MFACInputs(jnp.asarray(y[1]), jnp.asarray(r[1]), jnp.asarray(0.0)))
        np.testing.assert_allclose(np.asarray(o2.u), [float(oa.u), float(ob.u)], rtol=1e-12)
        np.testing.assert_allclose(np.asarray(o2.phi), np.stack([oa.phi, ob.phi]), rtol=1e-12)
    # The stacked state is the two separate states side by side (state layout: tuples of
    # scalars, here each of shape (2,) under the stack; phi_vec is the (2, L) view).
    np.testing.assert_allclose(np.asarray(s2.phi_vec), np.stack([sa.phi_vec, sb.phi_vec]), rtol=1e-12)
    # The two loops really are different (different gains, opposite pivot sign).
    assert np.sign(float(s2.phi_vec[1, 2])) == -1.0
    assert not np.allclose(np.asarray(s2.phi_vec[0]), np.asarray(s2.phi_vec[1]))


# ----------------------------------------------------------------------------- inner loops by a rule (docs/autopilot.md)
def test_rule_rate_loops_follow_the_identified_fin_response():
    """``rate_loops="rule"``: a low-passed PI on each rate with ``k_i/k_p = 1/T`` (T identified:
    yaw T_N ≈ 0.6 s), ``k_p`` for a rate-loop bandwidth ≥ 5 × the attitude bandwidth; the same
    inner loops for every attitude controller; the shipped loops stay the default. The recorded
    identification is reproduced from the vehicle (3° fin steps)."""
    import math

    from mfacjax.controllers import PID
    from mfacjax.controllers.base import LowPass
    from mfacjax.guidance import waypoints
    from mfacjax.scenarios import lv2_controllers as L

    wn = L._design()[2]
    for name in ("ieso_ffdl", "pid", "cfdl"):
        ap = L.autopilot(name, rate_loops="rule")
        assert ap.yaw_rate == LowPass(PID()) and ap.pitch_rate == LowPass(PID())
        p = ap.params(waypoints())
        for part, axis in (("yaw_rate", "yaw"), ("pitch_rate", "pitch")):
            K, Tn = L.FIN_RESPONSE[axis]
            kp, ki = float(p[part].inner.kp), float(p[part].inner.ki)
            assert ki / kp == pytest.approx(1.0 / Tn) and float(p[part].tau) == pytest.approx(L.RATE_FILTER_TAU)
            assert kp * K / Tn >= 5.0 * wn  # yaw: the rate-loop bandwidth; pitch: the static loop gain
    assert L.autopilot("pid").yaw_rate == PID() and L.DEFAULT_RATE_LOOPS == "shipped"
    assert L.default_gains("pid")["yaw_rate"] == dict(kp=4.0, ki=1.0, kd=0.0)
    K_yaw, T_yaw = L.identify_fin_response("yaw")
    K_th, T_th = L.identify_fin_response("pitch")
    assert (K_yaw, T_yaw) == pytest.approx(L.FIN_RESPONSE["yaw"], rel=0.05) and 0.5 < T_yaw < 0.7
    assert (K_th, T_th) == pytest.approx(L.FIN_RESPONSE["pitch"], rel=0.05)
    assert L.PHI1_S["pitch"] == pytest.approx((math.exp(-0.1 / 3.0), 0.93 * (1.0 - math.exp(-0.1 / 3.0))))


def test_low_pass_wrapper_filters_the_measurement():
    """:class:`LowPass` with τ = 0 is its controller; with τ > 0 the controller sees
    ``y_f(k) = a y_f(k−1) + (1 − a) y(k)``, ``a = τ/(τ + T)``."""
    import jax

    from mfacjax.controllers import PID
    from mfacjax.controllers.base import ControllerInputs, LowPass

    pid, lp = PID(), LowPass(PID())
    y = jnp.asarray(np.random.default_rng(0).normal(size=50))
    def run(c, p):
        def body(s, yk):
            s, o = c.step(p, s, ControllerInputs(yk, jnp.zeros(()), jnp.zeros(())))
            return s, o.u
        return np.asarray(jax.lax.scan(body, c.init(p), y)[1])
    g = dict(kp=0.7, ki=0.4, T=0.1)
    assert np.array_equal(run(lp, lp.params(**g, tau=0.0)), run(pid, pid.params(**g)))
    a = 0.2 / 0.3
    yf = np.zeros(50)
    for k in range(50):
        yf[k] = y[k] if k == 0 else a * yf[k - 1] + (1 - a) * y[k]
    def run_on(yy):
        def body(s, yk):
            s, o = pid.step(pid.params(**g), s, ControllerInputs(yk, jnp.zeros(()), jnp.zeros(())))
            return s, o.u
        return np.asarray(jax.lax.scan(body, pid.init(pid.params(**g)), jnp.asarray(yy))[1])
    np.testing.assert_allclose(run(lp, lp.params(**g, tau=0.2)), run_on(yf), rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match="tau"):
        lp.params(tau=-1.0)
