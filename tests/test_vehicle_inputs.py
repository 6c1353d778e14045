"""The vehicle's external force/moment, parameter jumps and fin bias (mfacjax.plants.auv.vehicle),
and the ocean's position-dependent yaw moment (mfacjax.ocean.yaw_moment): defaults change
nothing, a jump acts from its time on only, τ_ext and the bias act as forces/angles, everything
is reachable by path and differentiable through the closed loop."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.ocean import Ocean, OceanInputs, bumps_along, yaw_moment, yaw_moment_params
from mfacjax.plants.auv import AUV, AUVInputs
from mfacjax.plants.auv.vehicle import NO_BIAS, NO_JUMP

V = AUV("tsea1")
T_JUMP = 5.0  # [s]: sample 50 at T = 0.1 s


def _run(params, rudder, stern, tau, K=120):
    """K samples from 1.3 m/s straight ahead with constant commands, ``AUVInputs.t = kT``."""
    def body(s, k):
        u = AUVInputs(rudder, stern, 1500.0, tau_ext=tau, t=k * params.sample_time)
        return V.step(params, s, u)

    s0 = V.init(params, u=1.3, rpm=1500.0)
    return jax.lax.scan(body, s0, jnp.arange(K, dtype=params.mass.dtype))[1]


_run_batch = jax.jit(jax.vmap(_run))
N_CASES = 5  # one compiled program for every test here


def _many(*cases):
    """Run the cases ``(params, rudder, stern, tau (6,))`` as one batch (padded to N_CASES)."""
    cases = list(cases) + [cases[0]] * (N_CASES - len(cases))
    p = jax.tree.map(lambda *x: jnp.stack(x), *[c[0] for c in cases])
    args = [jnp.asarray([c[i] for c in cases], jnp.float32) for i in (1, 2)]
    tau = jnp.stack([jnp.broadcast_to(jnp.asarray(c[3], jnp.float32), (6,)) for c in cases])
    return _run_batch(p, *args, tau)


def test_the_defaults_are_no_jump_and_no_bias():
    p = V.params()
    assert {k: float(v) for k, v in p.jump._asdict().items()} == NO_JUMP
    assert {k: float(v) for k, v in p.bias._asdict().items()} == NO_BIAS
    # an explicit "no jump" at a finite time (factors 1) and τ_ext = 0 give the same samples bit for bit
    q = V.params(jump={"t": 1.0})
    out = _many((p, 0.1, 0.05, 0.0), (q, 0.1, 0.05, 0.0))
    for x in out:
        np.testing.assert_array_equal(np.asarray(x)[0], np.asarray(x)[1])
    # and the same as the vehicle stepped with the inputs of before (no τ_ext, no time; eager, so
    # to rounding)
    s = V.init(p, u=1.3, rpm=1500.0)
    for _ in range(3):
        s, y = V.step(p, s, AUVInputs(0.1, 0.05, 1500.0))
    np.testing.assert_allclose(np.asarray(y.r), np.asarray(out.r)[0, 2], rtol=1e-5)


def test_each_jump_changes_the_response_only_after_its_time():
    names = ("rudder", "stern", "inertia", "shaft")
    values = {"rudder": 0.5, "stern": 0.5, "inertia": 1.3, "shaft": 1100.0 / 1500.0}
    out = _many(
        *[(p, 0.1, 0.05, 0.0) for p in [V.params()] + [V.params(jump={"t": T_JUMP, n: values[n]}) for n in names]]
    )
    k = int(round(T_JUMP / 0.1))
    signal = {"rudder": out.r, "stern": out.q, "inertia": out.r, "shaft": out.rpm}
    for i, n in enumerate(names, start=1):
        sig = np.asarray(signal[n])
        np.testing.assert_array_equal(sig[i, :k], sig[0, :k], err_msg=n)  # identical before t_jump
        assert np.max(np.abs(sig[i, k + 1:] - sig[0, k + 1:])) > 1e-4, n  # different after
    r, rpm = np.asarray(out.r), np.asarray(out.rpm)
    assert abs(r[1, -1]) < abs(r[0, -1])  # half the rudder effectiveness: a slower turn
    assert rpm[4, -1] == pytest.approx(1100.0, rel=1e-3)  # the shaft speed goes to 1100 rpm


def test_tau_ext_and_fin_bias_act_as_a_moment_and_a_fin_angle():
    p, d3 = V.params(), math.radians(3.0)
    N = 0.5  # [N m], yaw moment to starboard (about a 3° rudder's)
    out = _many((p, 0.0, 0.0, 0.0), (p, 0.0, 0.0, [0, 0, 0, 0, 0, N]), (V.params(bias={"rudder": d3}), 0.0, 0.0, 0.0),
                (p, d3, 0.0, 0.0), (p, 0.0, 0.0, [5.0, 0, 0, 0, 0, 0]))
    r, u = np.asarray(out.r), np.asarray(out.u)
    assert abs(r[0, -1]) < 1e-6 and r[1, -1] > 1e-3  # N > 0 turns to starboard
    # a 3° rudder bias with zero command turns the vehicle as a 3° rudder command does once the
    # commanded fin has moved there (the bias acts at once), and the actual fin (the state) stays
    # at its command: only its effect is offset
    assert r[2, 0] > 2.0 * r[3, 0] > 0.0
    np.testing.assert_allclose(r[2, -1], r[3, -1], rtol=1e-3)
    assert np.all(np.asarray(out.rudder)[2] == 0.0)
    assert u[4, -1] > u[0, -1] + 0.01  # a surge force speeds it up


def test_jump_and_bias_ranges_are_declared_and_checked_by_path():
    with pytest.raises(ValueError, match=r"jump\.rudder must lie in \[0, 2\]"):
        V.params(jump={"rudder": 3.0})
    with pytest.raises(ValueError, match=r"bias\.stern must lie in \[-0\.2, 0\.2\]"):
        V.params(bias={"stern": 0.5})
    with pytest.raises(TypeError, match="unknown jump field"):
        V.params(jump={"rpm": 0.5})
    from mfacjax.studies.settings import set_value

    p = {"vehicle": V.params()}
    q = set_value(p, "vehicle.jump.rudder", 0.7)
    assert float(q["vehicle"].jump.rudder) == pytest.approx(0.7)
    with pytest.raises(ValueError, match=r"vehicle\.jump\.inertia.*\[0\.5, 2\]"):
        set_value(p, "vehicle.jump.inertia", 3.0)


def test_the_ocean_yaw_moment_is_a_sum_of_bumps_handed_to_the_vehicle():
    wp = ((0.0, 0.0, 5.0), (200.0, 0.0, 5.0))
    c = bumps_along(wp, [50.0, 150.0])
    np.testing.assert_allclose(c, [[50.0, 0.0], [150.0, 0.0]])
    yp = yaw_moment_params(4.0, c, width=10.0, weight=(1.0, -0.5))
    assert float(yaw_moment(yp, 50.0, 0.0)) == pytest.approx(4.0 * (1.0 - 0.5 * math.exp(-50.0)))
    assert float(yaw_moment(yp, 150.0, 10.0)) == pytest.approx(-2.0 * math.exp(-0.5), rel=1e-6)
    assert float(yaw_moment(yaw_moment_params(), 50.0, 0.0)) == 0.0  # no bumps, no moment
    oc = Ocean(current=False, waves=False, noise=False)
    po = oc.params(yaw_moment={"amplitude": 4.0, "centers": c, "width": 10.0})
    _, fl = oc.step(po, oc.init(po, jax.random.key(0)), OceanInputs(0, 50.0, 0.0, 5.0))
    assert float(fl.yaw_moment) == pytest.approx(4.0)
    u = AUVInputs.with_fluid(0.0, 0.0, 1500.0, fl, t=3.0)
    np.testing.assert_allclose(np.asarray(u.tau_ext), [0, 0, 0, 0, 0, 4.0])
    assert float(u.t) == 3.0


@pytest.mark.slow  # ~1 min on two loaded cores: one forward-mode program of the Lv.2 autopilot, five parameter sets
def test_jumps_bias_and_tau_ext_through_simulate_have_finite_gradients():
    """Through mfacjax.sim.simulate (ieso_ffdl, 300 steps, jump at 10 s, a yaw-moment bump on the
    first leg): each jump, the bias and N_d change the cross-track ISE, and its derivative w.r.t.
    the heading λ is finite."""
    from mfacjax.guidance import LV2_WAYPOINTS, waypoints
    from mfacjax.scenarios.lv2_controllers import build_autopilot
    from mfacjax.sim import METRICS_ONLY, seed_keys, simulate
    from mfacjax.studies.settings import set_value

    loop = build_autopilot("ieso_ffdl")
    p0 = loop.params(waypoints(), dtype=jnp.float32)
    p0 = dict(p0, ocean=p0["ocean"]._replace(yaw_moment=yaw_moment_params(0.0, bumps_along(LV2_WAYPOINTS, [20.0]), 8.0,
                                                                       dtype=jnp.float32)))
    keys = seed_keys(3, 1)
    xs = loop.inputs(300, dtype=jnp.float32)

    def cost(lam, p):
        p = dict(p, heading=p["heading"]._replace(controller=p["heading"].controller._replace(lam=lam)))
        return simulate(loop, p, keys, xs, save=METRICS_ONLY).metrics["cross_track_ise"][0]

    f = jax.jit(lambda lam, p: jax.jvp(lambda x: cost(x, p), (lam,), (jnp.ones_like(lam),)))
    lam = p0["heading"].controller.lam
    cases = {"none": p0}
    for path, v in (("vehicle.jump.rudder", 0.5), ("vehicle.jump.stern", 0.5), ("vehicle.jump.inertia", 1.3),
                    ("vehicle.jump.shaft", 0.7333), ("vehicle.bias.rudder", math.radians(3.0)),
                    ("ocean.yaw_moment.amplitude", 1.0)):
        cases[path] = set_value(set_value(p0, "vehicle.jump.t", 10.0), path, v)
    base = None
    for name, p in cases.items():
        val, der = f(lam, p)
        assert np.isfinite(float(val)) and np.isfinite(float(der)), name
        if base is None:
            base = float(val)
        else:
            assert float(val) != base, name


def test_the_lv2_yaw_moment_profile_sits_on_the_path():
    from mfacjax import scenarios
    from mfacjax.scenarios.lv2 import YAW_BUMPS_S, with_yaw_moment
    from mfacjax.studies.settings import set_value

    sc = scenarios.get("lv2", turn_radius_m=50.0)
    p = sc.build("pid", steps=10).params
    q = with_yaw_moment(sc, p)
    ym = q["ocean"].yaw_moment
    assert ym.centers.shape == (3, 2) and float(ym.amplitude) == 0.5
    for s, c in zip(YAW_BUMPS_S, np.asarray(ym.centers)):
        np.testing.assert_allclose(c, sc.waypoints.point(s)[:2], atol=1e-4)
    assert float(yaw_moment(ym, *np.asarray(ym.centers)[1])) == pytest.approx(-0.5, rel=1e-4)
    assert float(set_value(q, "ocean.yaw_moment.amplitude", 1.5)["ocean"].yaw_moment.amplitude) == 1.5
    assert p["ocean"].yaw_moment.centers.shape == (0, 2)  # the default mission has none
