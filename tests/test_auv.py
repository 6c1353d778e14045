"""The 6-DOF AUV block: physics sanity, integrator order, oracle agreement, gradients, validation."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.plants.auv import AUV, AUVInputs, AUVState, mass_matrix
from mfacjax.plants.auv.vehicle import crossflow_integrals, lag_rate_exact
from mfacjax.sim import rollout as sim_rollout
from oracles.remus100_fossen import Remus100, jax_overrides

REMUS = AUV("remus100")


@dataclasses.dataclass(frozen=True)
class _Held:
    """The vehicle alone, its inputs held over the run: a loop of the protocol for the drivers
    (params ``(vehicle params, initial state, inputs)``)."""

    vehicle: AUV

    def init(self, params, key):
        return params[1]

    def step(self, params, state, k):
        return self.vehicle.step(params[0], state, params[2])


def rollout(vehicle, params, state, inputs, n):
    """``n`` samples of ``vehicle`` from ``state`` with ``inputs`` held, by :func:`mfacjax.sim.rollout`:
    ``(final state, outputs stacked along time)``."""
    res = sim_rollout(_Held(vehicle), (params, state, inputs), jax.random.key(0), n)
    return res.final, res.trajectory


def _run(vehicle, params, state, inputs, n):
    return jax.jit(lambda p, s, u: rollout(vehicle, p, s, u, n))(params, state, inputs)


@pytest.mark.parametrize("preset", ["remus100", "tsea1"])
def test_rest_stays_at_rest(preset):
    """Neutrally buoyant (B = W), CG below CB, calm water, no input: nothing moves in 50 s."""
    v = AUV(preset)
    p = v.params()
    s, out = _run(v, p, v.init(p), AUVInputs.calm(0.0, 0.0, 0.0), 500)
    assert float(p.buoyancy) == float(p.mass * p.g)
    for leaf in s:
        assert abs(float(leaf)) < 1e-12


def _mech_energy(vehicle, p, s):
    """Kinetic energy relative to still water plus the restoring potential ``(z_g W − z_b B)(1 − cos φ cos θ)``."""
    ke = vehicle.kinetic_energy_relative(p, s)
    pe = (p.z_g * p.mass * p.g - p.z_b * p.buoyancy) * (1.0 - jnp.cos(s.roll) * jnp.cos(s.pitch))
    return ke, ke + pe


@pytest.mark.parametrize("z_g", [0.0, 0.02])
def test_energy_decays_without_thrust(z_g):
    """No thrust, fins at zero: the energy relative to the water never increases (60 s).

    With the CG on the CB (z_g = 0) there is no restoring potential and the kinetic energy itself
    decays monotonically; with the CG below the CB the pendulum exchanges kinetic and potential
    energy, and their sum decays monotonically.
    """
    v = REMUS
    p = v.params(z_g=z_g)
    s0 = v.init(p, u=2.0, v=0.3, w=-0.2, p=0.3, q=0.2, r=0.4)
    step = jax.jit(lambda s: v.step(p, s, AUVInputs.calm(0.0, 0.0, 0.0))[0])
    energy = jax.jit(lambda s: jnp.stack(_mech_energy(v, p, s)))
    s = s0
    E = [np.asarray(energy(s))]
    for _ in range(600):
        s = step(s)
        E.append(np.asarray(energy(s)))
    E = np.array(E)
    which = 0 if z_g == 0.0 else 1
    d = np.diff(E[:, which])
    assert np.all(d <= 1e-12 * E[0, which]), d.max()
    assert E[-1, which] < 0.05 * E[0, which]


def _turn(rudder_deg, **over):
    v = REMUS
    p = v.params(**over)
    s0 = v.init(p, u=2.5)
    return _run(v, p, s0, AUVInputs.calm(math.radians(rudder_deg), 0.0, 1525.0), 400)[1]


def test_mirror_turns():
    """±rudder give mirror-image turns: exactly with the propeller torque off (the only
    port/starboard asymmetry), and within 2 % in yaw rate with it."""
    a, b = _turn(10.0, prop_roll_scale=0.0), _turn(-10.0, prop_roll_scale=0.0)
    np.testing.assert_allclose(a.north, b.north, atol=1e-9)
    np.testing.assert_allclose(a.east, -b.east, atol=1e-9)
    np.testing.assert_allclose(a.yaw, -b.yaw, atol=1e-12)
    np.testing.assert_allclose(a.roll, -b.roll, atol=1e-12)
    np.testing.assert_allclose(a.down, b.down, atol=1e-9)
    assert float(a.r[-1]) > 0.05  # positive rudder turns to starboard
    a, b = _turn(10.0), _turn(-10.0)
    assert abs(float(a.r[-1]) + float(b.r[-1])) < 0.02 * abs(float(a.r[-1]))


def test_passive_vehicle_drifts_with_current():
    """No thrust, uniform current 0.3 m/s towards 40°: after 400 s the vehicle moves with it."""
    v = REMUS
    p = v.params()
    vc = (0.3 * math.cos(math.radians(40)), 0.3 * math.sin(math.radians(40)), 0.0)
    u = AUVInputs(0.0, 0.0, 0.0, *vc, 0.0, 0.0, 0.0)
    s, out = _run(v, p, v.init(p), u, 4000)
    R = np.asarray(jax.jit(lambda s: jnp.stack([s.u, s.v, s.w]))(s))
    from mfacjax.plants.auv.vehicle import _rot

    vel = np.asarray(_rot(s.roll, s.pitch, s.yaw)) @ R
    np.testing.assert_allclose(vel, vc, atol=0.01 * 0.3)


def test_rk4_converges_at_fourth_order():
    """Halving the sub-step divides the error by ≈ 16 (RK4), from a smooth transient (no
    actuator rate limit active), against a 256-sub-step reference."""
    def final(n_sub):
        v = AUV("remus100", n_sub=n_sub)
        p = v.params(0.5, fin_rate_max=100.0, rpm_rate_max=1e6)
        s0 = v.init(p, u=1.5, v=0.2, w=0.1, p=0.3, q=0.1, r=0.2, roll=0.1, pitch=0.05)
        s, _ = _run(v, p, s0, AUVInputs.calm(0.1, -0.05, 1200.0), 10)
        return np.array([float(x) for x in s])

    ref = final(256)
    errs = [np.max(np.abs(final(n) - ref)) for n in (4, 8, 16)]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    for r in ratios:
        assert 12.0 < r < 20.0, (errs, ratios)


def test_rhs_matches_fossen_oracle():
    """The right-hand side equals that of the independent NumPy oracle of Fossen's REMUS 100
    (``tests/oracles/remus100_fossen.py``) at random states, with the oracle's coefficients.
    Cross-flow is off in both (the strip rules differ, see docs/vehicle.md); in the current cases
    attitude level and p = q = 0 (the oracle rotates the current with ψ only and keeps only the
    yaw part of ``−ω × ν_c``; the block uses ``Rᵀ`` and the full cross product)."""
    rm = Remus100(cd2d=0.0)
    v = AUV("remus100")
    p = v.params(**{**jax_overrides(rm), "cd_crossflow": 0.0})
    f = jax.jit(lambda s, u: v.derivatives(p, s, u))
    rng = np.random.default_rng(0)
    for trial in range(6):
        nu = rng.normal(0, [1.0, 0.3, 0.3, 0.3, 0.2, 0.3]) + [1.5, 0, 0, 0, 0, 0]
        eta = rng.normal(0, [5, 5, 5, 0.2, 0.2, 1.0])
        ui = (rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-1500, 1500))
        Vc, beta = (0.0, 0.0) if trial < 3 else (0.3, rng.uniform(0, 2 * math.pi))
        if Vc:  # the oracle's current: rotated by ψ only, ν̇_c = (r v_c, −r u_c, 0) (exact for p = q = 0)
            eta[3:5] = 0.0
            nu[3:5] = 0.0
        x = np.concatenate([nu, eta])
        xd_ref = rm.xdot(x, ui, Vc, beta)
        s = AUVState(*[jnp.asarray(z) for z in (*eta, *nu, ui[0], ui[1], ui[2])])
        u = AUVInputs(0.0, 0.0, 0.0, Vc * math.cos(beta), Vc * math.sin(beta), 0.0, 0.0, 0.0, 0.0)
        d = f(s, u)
        got = np.array(
            [float(z) for z in (d.u, d.v, d.w, d.p, d.q, d.r, d.north, d.east, d.down, d.roll, d.pitch, d.yaw)]
        )
        np.testing.assert_allclose(got, xd_ref, rtol=1e-9, atol=1e-9)


def test_crossflow_strips_converge_to_integral():
    """The midpoint strips of the cross-flow drag (``n_strips``) converge to the closed-form
    integral of ``−½ρDC_d |v + x r|(v + x r)`` over the length (the default model)."""
    p = REMUS.params(added_u=0.0)
    s = REMUS.init(p, u=0.0, v=0.3, r=0.5, w=-0.1, q=0.4)
    u0 = AUVInputs.calm(0.0, 0.0, 0.0)
    exact = AUV().derivatives(p, s, u0)
    for n, tol in ((20, 0.01), (400, 1e-4)):
        a = AUV(n_strips=n).derivatives(p, s, u0)
        for f in ("v", "r", "w", "q"):
            assert abs(float(getattr(a, f)) - float(getattr(exact, f))) < tol * abs(float(getattr(exact, f))), (n, f)


@pytest.mark.parametrize("a, b", [(0.3, 0.1), (0.1, 0.5), (-0.05, 0.4), (0.0, 0.3), (0.2, -0.25), (-0.3, -0.1),
                                  (0.24, 0.3), (1e-9, 1e-9), (0.0, 0.0), (0.5, 0.0)])
def test_crossflow_closed_form_equals_quadrature(a, b):
    """``∫|a + bx|(a + bx) dx`` and ``∫ x|a + bx|(a + bx) dx`` over [−L/2, L/2] in closed form
    equal a 10⁶-point midpoint sum, with and without a sign change on the hull."""
    L, n = 1.6, 1_000_000
    x = ((np.arange(n) + 0.5) / n - 0.5) * L
    s = a + b * x
    ref_f, ref_m = np.sum(np.abs(s) * s) * L / n, np.sum(x * np.abs(s) * s) * L / n
    f, m = crossflow_integrals(jnp.float64(a), jnp.float64(b), jnp.float64(L))
    scale = (abs(a) + abs(b) * L) ** 2 * L
    assert abs(float(f) - ref_f) < 1e-9 * scale + 1e-30
    assert abs(float(m) - ref_m) < 1e-9 * scale * L + 1e-30


def test_crossflow_closed_form_gradient_finite_at_zero():
    g = jax.grad(lambda a, b: sum(crossflow_integrals(a, b, 1.6)), argnums=(0, 1))
    for ab in ((0.0, 0.0), (0.1, 0.125), (1e-8, 0.0)):
        assert all(np.isfinite(float(x)) for x in g(*map(jnp.float64, ab)))


@pytest.mark.parametrize("x0, c", [(0.0, 0.2), (0.1, 0.105), (0.0, -0.5), (0.05, 0.0), (0.2, 0.2)])
def test_lag_rate_exact_matches_fine_integration(x0, c):
    """The closed-form fin lag with rate limit and saturation equals a 10⁵-step Euler
    integration of ``ẋ = clip((clip(c) − x)/T, ±rate)`` at h/2 and h (slew, kink, decay)."""
    T, R, lim, h, n = 0.1, math.radians(30.0), math.radians(15.0), 0.1, 100_000
    x, dt = x0, h / n
    for i in range(n):
        x += dt * float(np.clip((np.clip(c, -lim, lim) - x) / T, -R, R))
        if i == n // 2 - 1:
            x_half = x
    for t, ref in ((0.5 * h, x_half), (h, x)):
        assert abs(float(lag_rate_exact(x0, c, lim, T, R, t)) - ref) < 1e-6, t


def test_exact_lags_stay_stable_when_the_lag_is_faster_than_the_step():
    """A fin time constant of 0.02 s at h = 0.1 s: RK4 on the lag is unstable (λh = −5), the
    closed form is not (the fin reaches its command)."""
    p = REMUS.params(fin_time_constant=0.02, fin_rate_max=10.0)
    cmd = AUVInputs.calm(0.1, -0.1, 1000.0)
    s_ex, _ = _run(AUV(n_sub=1), p, REMUS.init(p), cmd, 20)
    s_rk, _ = _run(AUV(n_sub=1, actuators="rk4"), p, REMUS.init(p), cmd, 20)
    assert abs(float(s_ex.rudder) - 0.1) < 1e-9 and abs(float(s_ex.stern) + 0.1) < 1e-9
    assert not abs(float(s_rk.rudder) - 0.1) < 1e-3


def test_mass_matrix_symmetric_positive():
    M = np.asarray(mass_matrix(REMUS.params()))
    np.testing.assert_allclose(M, M.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)


def _cross_track(p, rudder, n=150):
    v = REMUS
    s, _ = rollout(v, p, v.init(p), AUVInputs.calm(rudder, 0.0, 1525.0), n)
    return s.east


@pytest.mark.slow  # ~10 s; run by make test-slow (the default run stays under 10 min)
def test_grad_of_cross_track_matches_central_differences():
    """∂(final east offset)/∂(cross-flow coefficient) and ∂/∂(rudder angle) after 15 s from rest
    (float64) agree with central differences."""
    p = REMUS.params()
    rud = jnp.asarray(math.radians(5.0))
    g = jax.jit(jax.grad(lambda c, d: _cross_track(p._replace(cd_crossflow=c), d), argnums=(0, 1)))
    gc, gd = g(p.cd_crossflow, rud)
    f = jax.jit(lambda c, d: _cross_track(p._replace(cd_crossflow=c), d))
    hc, hd = 1e-5, 1e-6
    fd_c = (f(p.cd_crossflow + hc, rud) - f(p.cd_crossflow - hc, rud)) / (2 * hc)
    fd_d = (f(p.cd_crossflow, rud + hd) - f(p.cd_crossflow, rud - hd)) / (2 * hd)
    assert np.isfinite(float(gc)) and np.isfinite(float(gd))
    assert float(gd) > 0  # more starboard rudder, more starboard offset
    np.testing.assert_allclose(float(gc), float(fd_c), rtol=1e-5)
    np.testing.assert_allclose(float(gd), float(fd_d), rtol=1e-5)


@pytest.mark.slow  # ~10–35 s: the default run stays near 10 min on 2 cores
def test_grad_finite_from_rest():
    """Gradients w.r.t. every parameter are finite from rest, with and without commands."""
    p = REMUS.params()

    def f(p, cmd):
        s, _ = rollout(REMUS, p, REMUS.init(p), AUVInputs.calm(*cmd), 20)
        return s.east + s.down + s.north + s.yaw

    g = jax.jit(jax.grad(f))
    for cmd in ((0.0, 0.0, 0.0), (0.1, 0.1, 800.0)):
        gp = g(p, jnp.asarray(cmd))
        for path, val in jax.tree_util.tree_leaves_with_path(gp):
            assert np.isfinite(float(val)), jax.tree_util.keystr(path)


def test_float32_and_vmap():
    """The dtype comes from the params; a batch of perturbed vehicles vmaps."""
    v = REMUS
    p32 = v.params(dtype=jnp.float32)
    s, y = v.step(p32, v.init(p32), AUVInputs.calm(0.1, 0.0, 1000.0))
    assert all(x.dtype == jnp.float32 for x in s) and y.u.dtype == jnp.float32
    p = v.params()
    masses = jnp.asarray([31.0, 31.9, 33.0])
    pb = jax.tree.map(lambda x: jnp.broadcast_to(x, (3,)), p)._replace(mass=masses)
    sb = jax.vmap(v.init)(pb)
    s2, y2 = jax.vmap(lambda pp, ss: v.step(pp, ss, AUVInputs.calm(0.0, 0.0, 1525.0)))(pb, sb)
    assert y2.u.shape == (3,)
    assert float(y2.w[0]) < 0 < float(y2.w[2])  # light one rises, heavy one sinks (B fixed)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(mass=-1.0), "mass"),
        (dict(fin_max=0.0), "fin_max"),
        (dict(fin_max=-0.1), "fin_max"),
        (dict(Ix=0.0), "Ix"),
        (dict(sample_time=-0.1), "sample_time"),
        (dict(sample_time=0.1, substep=0.2), "substep"),
        (dict(sample_time=0.1, substep=0.03), "substep"),
        (dict(rpm_max=0.0), "rpm_max"),
    ],
)
def test_bad_configuration_raises_naming_it(kwargs, match):
    with pytest.raises(ValueError, match=match):
        REMUS.params(**kwargs)


def test_bad_static_configuration():
    with pytest.raises(ValueError, match="preset"):
        AUV("nautilus")
    with pytest.raises(ValueError, match="n_sub"):
        AUV(n_sub=0)
    with pytest.raises(ValueError, match="n_strips"):
        AUV(n_strips=0)
    with pytest.raises(ValueError, match="actuators"):
        AUV(actuators="euler")
    with pytest.raises(TypeError, match="unknown AUV parameter"):
        REMUS.params(mas=31.9)
    assert AUV(n_sub=5).params(0.1, substep=0.02).sample_time == 0.1
