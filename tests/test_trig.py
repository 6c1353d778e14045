"""The vector trigonometry of mfacjax.trig against float64 NumPy, its derivatives, and the dtype rule."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import trig


@pytest.mark.parametrize("span", [1.0, 1e2, 1e4, 3e4])
def test_sincos_float32_error_bound(span):
    # the bound the module docstring states: <= 1.2e-7 absolute against float64 of the same input
    x = np.random.default_rng(0).uniform(-span, span, 100_000).astype(np.float32)
    s, c = jax.jit(trig.sincos)(jnp.asarray(x))
    assert s.dtype == jnp.float32
    xd = x.astype(np.float64)
    assert np.max(np.abs(np.asarray(s, np.float64) - np.sin(xd))) <= 1.2e-7
    assert np.max(np.abs(np.asarray(c, np.float64) - np.cos(xd))) <= 1.2e-7


def test_sincos_quadrants_and_special_values():
    x = jnp.asarray([0.0, np.pi / 2, np.pi, -np.pi / 2, 3 * np.pi / 2, 1e3, -1e3], jnp.float32)
    s, c = trig.sincos(x)
    xd = np.asarray(x, np.float64)
    np.testing.assert_allclose(np.asarray(s), np.sin(xd), atol=2e-7)
    np.testing.assert_allclose(np.asarray(c), np.cos(xd), atol=2e-7)
    s, c = trig.sincos(jnp.asarray([np.inf, -np.inf, np.nan], jnp.float32))
    assert np.all(np.isnan(s)) and np.all(np.isnan(c))


def test_atan2_float32_error_bound_and_octants():
    rng = np.random.default_rng(1)
    y = (rng.normal(size=100_000) * 10.0 ** rng.integers(-3, 3, 100_000)).astype(np.float32)
    x = rng.normal(size=100_000).astype(np.float32)
    a = np.asarray(jax.jit(trig.atan2)(jnp.asarray(y), jnp.asarray(x)), np.float64)
    assert np.max(np.abs(a - np.arctan2(y.astype(np.float64), x.astype(np.float64)))) <= 3e-7
    f = np.float32
    got = [float(trig.atan2(f(yy), f(xx))) for yy, xx in ((0, 0), (0, -1), (-1, 0), (1, 0), (1, 1), (-1, -1))]
    np.testing.assert_allclose(got, [0.0, np.pi, -np.pi / 2, np.pi / 2, np.pi / 4, -3 * np.pi / 4], atol=3e-7)
    assert np.isnan(float(trig.atan2(f(np.nan), f(1.0)))) and np.isnan(float(trig.atan2(f(1.0), f(np.nan))))
    v = np.linspace(-50, 50, 1001, dtype=np.float32)
    np.testing.assert_allclose(
        np.asarray(trig.arctan(jnp.asarray(v)), np.float64), np.arctan(v.astype(np.float64)), atol=3e-7
    )


def test_wrap_pi_range_and_accuracy():
    x = np.random.default_rng(2).uniform(-1e3, 1e3, 100_000).astype(np.float32)
    w = np.asarray(jax.jit(trig.wrap_pi)(jnp.asarray(x)), np.float64)
    ref = np.pi - np.mod(np.pi - x.astype(np.float64), 2 * np.pi)
    d = np.abs(w - ref)
    assert np.max(np.minimum(d, 2 * np.pi - d)) <= 2e-7  # fmod in float32 was 3.7e-5 off here
    assert np.all(w > -np.float32(np.pi)) and np.all(w <= np.float32(np.pi))
    assert float(trig.wrap_pi(jnp.float32(-np.pi))) == float(jnp.float32(np.pi))


def test_float64_keeps_the_library_functions_bit_for_bit():
    x = jnp.asarray(np.random.default_rng(3).uniform(-1e3, 1e3, 1000))
    with jax.enable_x64(True):
        x = jnp.asarray(np.random.default_rng(3).uniform(-1e3, 1e3, 1000), jnp.float64)
        s, c = trig.sincos(x)
        assert s.dtype == jnp.float64
        assert np.array_equal(s, jnp.sin(x)) and np.array_equal(c, jnp.cos(x))
        assert np.array_equal(trig.atan2(x, x[::-1]), jnp.arctan2(x, x[::-1]))
        assert np.array_equal(trig.wrap_pi(x), jnp.pi - jnp.mod(jnp.pi - x, 2 * jnp.pi))


def test_derivatives_are_the_exact_ones_in_both_modes():
    x = jnp.float32(0.7)
    f = lambda v: trig.sin(v) * trig.cos(2 * v) + trig.atan2(v, 2 * v + 1) + trig.wrap_pi(v + 7.0)  # noqa: E731
    want = (
        np.cos(0.7) * np.cos(1.4)
        - 2 * np.sin(0.7) * np.sin(1.4)
        + ((2 * 0.7 + 1) - 2 * 0.7) / ((2 * 0.7 + 1) ** 2 + 0.49)
        + 1.0
    )
    np.testing.assert_allclose(float(jax.grad(f)(x)), want, atol=3e-7)
    np.testing.assert_allclose(float(jax.jvp(f, (x,), (jnp.float32(1.0),))[1]), want, atol=3e-7)


def test_the_lv2_step_calls_no_scalar_trig():
    # the compiled vehicle + ocean step holds no sine, cosine, atan2 or remainder instruction
    # (each a scalar C-library call per element on XLA:CPU): every one is a polynomial kernel
    from mfacjax.ocean import Waves
    from mfacjax.plants.auv import AUV, AUVInputs

    v = AUV("tsea1")
    p = v.params(dtype=jnp.float32)
    x0 = v.init(p)
    inp = AUVInputs(*(jnp.zeros((), jnp.float32) for _ in AUVInputs._fields))
    w = Waves()
    wp = w.params(dtype=jnp.float32)
    ws = w.init(wp, jax.random.key(0))

    def step(x):
        x, _ = v.step(p, x, inp)
        return x, w.kinematics(wp, ws, jnp.float32(1.0), x.north, x.east, x.down)

    hlo = jax.jit(jax.vmap(step)).lower(jax.tree.map(lambda a: jnp.stack([a] * 8), x0)).compile().as_text()
    for op in ("sine(", "cosine(", "atan2(", "remainder("):
        assert op not in hlo, op
