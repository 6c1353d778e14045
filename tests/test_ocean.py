"""Ocean: wave statistics and depth decay, current direction statistics, Gauss–Markov bounds,
sensor noise, one key = one ocean, and the vehicle in the ocean."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import rng
from mfacjax.ocean import Current, Ocean, OceanInputs, Sensors, Waves, pm_spectrum, jonswap_spectrum
from mfacjax.plants.auv import AUV


def _series(waves, p, s, t, north=0.0, east=0.0, depth=0.0):
    return jax.jit(jax.vmap(lambda tt: waves.kinematics(p, s, tt, north, east, depth)))(t)


@pytest.mark.parametrize("spectrum", ["pm", "jonswap"])
def test_spectrum_zeroth_moment(spectrum):
    """∫S dω = H_s²/16 (PM exactly; JONSWAP with DNV's normalisation within 5 %)."""
    w = jnp.linspace(0.05, 40.0, 400001)
    f = pm_spectrum if spectrum == "pm" else jonswap_spectrum
    m0 = float(jnp.trapezoid(f(w, 0.5, 3.5), w))
    assert abs(4 * math.sqrt(m0) - 0.5) < (1e-3 if spectrum == "pm" else 0.05 * 0.5)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_significant_height_over_long_window(seed):
    """4·std(ζ) over 1 h at one point matches the spectrum's H_s = 0.5 m within 5 %."""
    w = Waves(64)
    p = w.params()
    s = w.init(p, jax.random.key(seed))
    t = jnp.arange(0.0, 3600.0, 0.25)
    zeta = np.asarray(_series(w, p, s, t).elevation)
    hs = 4.0 * zeta.std()
    assert abs(hs - 0.5) < 0.05 * 0.5, hs
    # and not a trivial realisation: the peak period is near T_p
    assert (
        0.8 * 2 * math.pi / 3.5
        < float(jnp.sum(s.amplitude**2 * s.omega) / jnp.sum(s.amplitude**2))
        < 1.6 * 2 * math.pi / 3.5
    )


@pytest.mark.parametrize("spectrum", ["pm", "jonswap"])
def test_energy_bands_keep_variance_and_peak(spectrum):
    """``bands="energy"``: every realisation holds exactly the band's variance ``m0,band``
    (Σ a²/2), its components crowd at the spectral peak (half of them within ±25 % of ω_p)
    and its energy-weighted mean frequency is the spectrum's ``m1/m0`` over the band."""
    w = Waves(16, spectrum, bands="energy")
    p = w.params()
    wp = 2 * math.pi / 3.5
    grid = jnp.linspace(0.5 * wp, 3.5 * wp, 200001)
    S = w.density(p, grid)
    m0 = float(jnp.trapezoid(S, grid))
    m1 = float(jnp.trapezoid(S * grid, grid))
    for seed in range(3):
        s = w.init(p, jax.random.key(seed))
        assert abs(float(jnp.sum(s.amplitude**2)) / 2 - m0) < 1e-4 * m0
        om = np.asarray(s.omega)
        assert np.all(np.diff(om) > 0) and om[0] > 0.5 * wp and om[-1] < 3.5 * wp
        assert np.sum(np.abs(om / wp - 1.0) < 0.25) >= 8
        assert abs(float(np.mean(om)) / (m1 / m0) - 1.0) < 0.03
    u = Waves(64, spectrum, bands="uniform")
    su = u.init(p, jax.random.key(0))
    assert np.mean(np.abs(np.asarray(su.omega) / wp - 1.0) < 0.25) < 0.25  # equal widths: a sixth near the peak


def test_bad_band_layout_raises():
    with pytest.raises(ValueError, match="bands"):
        Waves(bands="geometric")


def test_orbital_velocity_decays_as_exp_minus_kz():
    """One component: the orbital speed |(u_h, w)| is a ω e^{−kz} at every instant, for any z;
    the acceleration is the time derivative of the velocity."""
    w = Waves(1)
    p = w.params()
    s = w.init(p, jax.random.key(3))
    t = jnp.linspace(0.0, 20.0, 201)
    a, om, k = float(s.amplitude[0]), float(s.omega[0]), float(s.wavenumber[0])
    assert abs(k - om**2 / 9.81) < 1e-12  # deep water
    for z in (0.0, 1.0, 5.0, 12.0):
        kin = _series(w, p, s, t, depth=z)
        speed = np.sqrt(np.asarray(kin.vn) ** 2 + np.asarray(kin.ve) ** 2 + np.asarray(kin.vd) ** 2)
        np.testing.assert_allclose(speed, a * om * math.exp(-k * z), rtol=1e-10)
    h = 1e-5
    kp, km = _series(w, p, s, t + h, depth=2.0), _series(w, p, s, t - h, depth=2.0)
    k0 = _series(w, p, s, t, depth=2.0)
    np.testing.assert_allclose((np.asarray(kp.vn) - np.asarray(km.vn)) / (2 * h), np.asarray(k0.an), atol=1e-7)
    np.testing.assert_allclose((np.asarray(kp.vd) - np.asarray(km.vd)) / (2 * h), np.asarray(k0.ad), atol=1e-7)


def test_significant_orbital_velocity_at_depth():
    """Sea state 2: the rms horizontal orbital velocity is ≈ 0.3 m/s at the surface (theory
    √m2 = 0.316 m/s for the untruncated PM spectrum) and ≈ 0.04 m/s at 5 m (the e^{−kz}
    decay filters the high frequencies)."""
    w = Waves(64)
    p = w.params()
    s = w.init(p, jax.random.key(0))
    t = jnp.arange(0.0, 1800.0, 0.25)
    def sig(z):
        k = _series(w, p, s, t, depth=z)
        uh = np.asarray(k.vn) * math.cos(float(s.heading)) + np.asarray(k.ve) * math.sin(float(s.heading))
        return uh.std()

    u0, u5 = sig(0.0), sig(5.0)
    assert 0.25 < u0 < 0.36 and 0.025 < u5 < 0.05 and u5 < u0 / 5, (u0, u5)


def test_current_direction_statistics():
    """Directions drawn per seed are uniform on [0, 2π); the speed is the parameter."""
    c = Current()
    p = c.params(0.2)
    keys = jax.random.split(jax.random.key(0), 4000)
    st = jax.vmap(lambda k: c.init(p, k))(keys)
    beta = np.asarray(st.direction)
    assert np.all((beta >= 0) & (beta < 2 * math.pi))
    assert abs(np.mean(np.cos(beta))) < 0.04 and abs(np.mean(np.sin(beta))) < 0.04
    hist, _ = np.histogram(beta, bins=8, range=(0, 2 * math.pi))
    assert np.all(np.abs(hist - 500) < 4 * math.sqrt(500)), hist
    _, (vn, ve, vd) = jax.vmap(lambda s: c.step(p, s, 0))(st)
    np.testing.assert_allclose(np.hypot(vn, ve), 0.2, rtol=1e-12)
    np.testing.assert_allclose(np.arctan2(ve, vn) % (2 * math.pi), beta, atol=1e-9)
    assert np.all(np.asarray(vd) == 0)


def test_gauss_markov_current_varies_within_bounds():
    c = Current(varying=True)
    p = c.params(0.2, sigma_speed=0.05, speed_min=0.1, speed_max=0.3, sigma_dir=0.05, dir_max=0.2)
    s0 = c.init(p, jax.random.key(1))

    def body(s, k):
        s, v = c.step(p, s, k)
        return s, (s.speed, s.direction)

    _, (V, b) = jax.lax.scan(body, s0, jnp.arange(5000))
    V, b = np.asarray(V), np.asarray(b)
    assert V.min() >= 0.1 - 1e-12 and V.max() <= 0.3 + 1e-12 and V.std() > 0.01
    assert np.all(np.abs(b - float(s0.mean_direction)) <= 0.2 + 1e-12) and b.std() > 0.01


def test_one_key_one_ocean():
    o = Ocean()
    p = o.params()
    run = jax.jit(lambda key: o.step(p, o.init(p, key), OceanInputs(7, 1.0, 2.0, 0.5))[1])
    a, b, c = run(jax.random.key(5)), run(jax.random.key(5)), run(jax.random.key(6))
    assert all(float(x) == float(y) for x, y in zip(a, b))
    assert any(float(x) != float(y) for x, y in zip(a, c))


def test_sensor_noise_has_stated_std():
    v = AUV()
    pv = v.params()
    y = v.output(pv, v.init(pv))
    sn = Sensors()
    ps = sn.params(sigma_position=0.5, sigma_depth=0.05, sigma_attitude=0.01, sigma_rate=0.002, sigma_velocity=0.01)
    ys = jax.vmap(lambda k: sn.measure(ps, rng.stream(jax.random.key(0)), k, y))(jnp.arange(20000))
    for f, sd in (("north", 0.5), ("down", 0.05), ("yaw", 0.01), ("q", 0.002), ("u", 0.01)):
        assert abs(np.asarray(getattr(ys, f)).std() / sd - 1) < 0.03, f
    assert np.all(np.asarray(ys.speed) == 0)


def test_bad_ocean_configuration():
    with pytest.raises(ValueError, match="hs"):
        Waves().params(hs=-0.5)
    with pytest.raises(ValueError, match="tp"):
        Waves().params(tp=0.0)
    with pytest.raises(ValueError, match="speed"):
        Current().params(-0.2)
    with pytest.raises(ValueError, match="spectrum"):
        Waves(spectrum="bretschneider")
    with pytest.raises(ValueError, match="sigma_depth"):
        Sensors().params(sigma_depth=-1.0)


def test_vehicle_in_waves_near_surface():
    """The loop step of the docs (ocean → vehicle), as the open loop run by the driver: waves at
    1 m depth move a passive vehicle; at 30 m they barely do."""
    from mfacjax.loops.open_loop import OpenLoop
    from mfacjax.sim import SaveAt, rollout

    v, o = AUV(), Ocean(current=False, noise=False)
    pv, po = v.params(), o.params()
    loop = OpenLoop(v, o)
    xs = loop.inputs(np.zeros(600), np.zeros(600), np.zeros(600))
    run = jax.jit(lambda p: rollout(loop, p, jax.random.key(0), xs, save=SaveAt(fn=lambda out: out.y.speed)).trajectory)
    near, deep = (np.asarray(run(loop.params(pv, po, v.init(pv, down=d)))) for d in (1.0, 30.0))
    assert np.all(np.isfinite(near))
    assert near.max() > 0.05 and deep.max() < 0.1 * near.max()
