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


# -------------------------------------------------------------------------- inner loops by a rule (docs/autopilot.md)
def test_rule_rate_loops_follow_the_identified_fin_response():
    """``rate_loops="rule"``: a PI on each rate with ``k_i/k_p = 1/T`` (T identified: yaw
    T_N ≈ 0.6 s), ``k_p`` for a rate-loop bandwidth ≥ 5 × the attitude bandwidth and a low-pass
    on the measured rate; the same inner loops for every attitude controller; the former loops
    stay selectable. The recorded identification is reproduced from the vehicle (3° fin steps)."""
    import math

    from mfacjax.guidance import waypoints
    from mfacjax.scenarios import lv2_controllers as L

    wn = L._design()[2]
    for name in ("ieso_ffdl", "pid", "cfdl"):
        p = L.autopilot(name, rate_loops="rule").params(waypoints())
        for part, axis in (("yaw_rate", "yaw"), ("pitch_rate", "pitch")):
            K, Tn = L.FIN_RESPONSE[axis]
            kp, ki = float(p[part].kp), float(p[part].ki)
            assert ki / kp == pytest.approx(1.0 / Tn) and float(p[part].tm) == pytest.approx(L.RATE_FILTER_TAU)
            assert kp * K / Tn >= 5.0 * wn  # yaw: the rate-loop bandwidth; pitch: the static loop gain
    former = L.autopilot("pid", rate_loops="shipped").params(waypoints())["yaw_rate"]
    assert former.tm is None and (float(former.kp), float(former.ki)) == (4.0, 1.0)
    K_yaw, T_yaw = L.identify_fin_response("yaw")
    K_th, T_th = L.identify_fin_response("pitch")
    assert (K_yaw, T_yaw) == pytest.approx(L.FIN_RESPONSE["yaw"], rel=0.05) and 0.5 < T_yaw < 0.7
    assert (K_th, T_th) == pytest.approx(L.FIN_RESPONSE["pitch"], rel=0.05)
    assert L.PHI1_S["pitch"] == pytest.approx((math.exp(-0.1 / 3.0), 0.93 * (1.0 - math.exp(-0.1 / 3.0))))


def test_pid_measurement_low_pass():
    """The PID's ``tm``: ``None`` is the PID without filter, bit for bit (and so is ``tm = 0``);
    with ``tm > 0`` the law sees ``y_f(k) = a y_f(k−1) + (1 − a) y(k)``, ``a = tm/(tm + T)``."""
    import jax

    from mfacjax.controllers import PID
    from mfacjax.controllers.base import ControllerInputs

    pid = PID()
    y = jnp.asarray(np.random.default_rng(0).normal(size=50))
    g = dict(kp=0.7, ki=0.4, T=0.1)

    def run(p, yy):
        def body(s, yk):
            s, o = pid.step(p, s, ControllerInputs(yk, jnp.zeros(()), jnp.zeros(())))
            return s, o.u
        return np.asarray(jax.lax.scan(body, pid.init(p), jnp.asarray(yy))[1])

    plain = run(pid.params(**g), y)
    assert pid.params(**g).tm is None and np.array_equal(run(pid.params(**g, tm=0.0), y), plain)
    a = 0.2 / 0.3
    yf = np.zeros(50)
    for k in range(50):
        yf[k] = y[k] if k == 0 else a * yf[k - 1] + (1 - a) * y[k]
    np.testing.assert_allclose(run(pid.params(**g, tm=0.2), y), run(pid.params(**g), yf), rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match="tm"):
        pid.params(tm=-1.0)
