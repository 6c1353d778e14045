"""Environment: disturbance shapes, SNR noise level, repeatability across trials."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.environment import Environment, noise_std_from_snr
from mfacjax.references import paper_reference


def _run(env, params, key, K):
    def body(s, k):
        s, out = env.step(params, s, k)
        return s, out

    _, out = jax.lax.scan(body, env.init(params, key), jnp.arange(K, dtype=jnp.int32))
    return out


def test_snr_formula():
    # 90 dB relative to a power of 0.125: sigma^2 = 0.125e-9.
    assert noise_std_from_snr(90.0, 0.125) == pytest.approx(math.sqrt(0.125e-9), rel=1e-12)
    assert noise_std_from_snr(0.0, 4.0) == pytest.approx(2.0)
    with pytest.raises(ValueError, match="signal_power"):
        noise_std_from_snr(10.0, -1.0)


def test_reference_power_used_by_studies():
    y = paper_reference(700)
    assert y.shape == (701,)
    assert y[1] == pytest.approx(0.0)  # y*(1) = 0.5 sin(0)
    assert y[362] == pytest.approx(0.5 * math.sin(361 / 30) + 0.3 * math.cos(361 / 20))
    assert y[361] == pytest.approx(0.5 * math.sin(360 / 20))


def test_step_and_sine_shapes():
    K = 50
    e = Environment("step")
    out = _run(e, e.params(amplitude=0.3, k0=20), jax.random.key(0), K)
    np.testing.assert_array_equal(np.asarray(out.d), np.where(np.arange(K) >= 20, 0.3, 0.0))
    np.testing.assert_array_equal(np.asarray(out.v), 0.0)
    e = Environment("sine")
    out = _run(e, e.params(amplitude=0.2, period=25.0), jax.random.key(0), K)
    np.testing.assert_allclose(np.asarray(out.d), 0.2 * np.sin(2 * np.pi * np.arange(K) / 25.0), atol=1e-12)


def test_noise_level_and_key_dependence():
    K = 20000
    e = Environment("none", noise=True)
    p = e.params(noise_std=0.01)
    v1 = np.asarray(_run(e, p, jax.random.key(1), K).v)
    v1b = np.asarray(_run(e, p, jax.random.key(1), K).v)
    v2 = np.asarray(_run(e, p, jax.random.key(2), K).v)
    np.testing.assert_array_equal(v1, v1b)
    assert not np.allclose(v1, v2)
    assert np.std(v1) == pytest.approx(0.01, rel=0.03)
    assert abs(np.mean(v1)) < 4 * 0.01 / math.sqrt(K)


def test_random_walk_statistics():
    K, N = 400, 256
    e = Environment("random_walk")
    p = e.params(walk_std=0.01)
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(0), i))(jnp.arange(N))
    d = np.asarray(jax.vmap(lambda k: _run(e, p, k, K).d)(keys))
    assert np.all(d[:, 0] == 0.0)
    # Var w(k) = k sigma^2 for a walk started at 0.
    assert np.var(d[:, -1]) == pytest.approx((K - 1) * 1e-4, rel=0.25)
    inc = np.diff(d, axis=1)
    assert np.std(inc) == pytest.approx(0.01, rel=0.02)


def test_bad_environment_config():
    with pytest.raises(ValueError, match="disturbance"):
        Environment("gust")
    with pytest.raises(ValueError, match="noise_std"):
        Environment().params(noise_std=-1.0)
    with pytest.raises(ValueError, match="period"):
        Environment("sine").params(period=0.0)
    with pytest.raises(ValueError, match="walk_std"):
        Environment("random_walk").params(walk_std=-0.1)
