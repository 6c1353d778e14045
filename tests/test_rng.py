"""The per-step stream (mfacjax/rng.py): bits by hand, the normal transform, statistics."""

from __future__ import annotations

import math
from statistics import NormalDist

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import rng

MASK = 0xFFFFFFFF


def _h(x: int) -> int:
    x ^= x >> 16
    x = (x * 0x7FEB352D) & MASK
    x ^= x >> 15
    x = (x * 0x846CA68B) & MASK
    return x ^ (x >> 16)


def _bits(w0: int, w1: int, c: int) -> int:
    return _h(_h(((c * 0x9E3779B9) + w1) & MASK) ^ w0)


def _words(s):
    return int(s.w0), int(s.w1)


def test_bits_equal_the_stated_hash_by_hand():
    s = rng.stream(jax.random.key(3))
    w0, w1 = _words(s)
    c = np.array([0, 1, 2, 12345, 2**31, MASK], np.uint32)
    got = np.asarray(rng.bits(s, jnp.asarray(c)))
    assert [int(x) for x in got] == [_bits(w0, w1, int(x)) for x in c]


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_normal_is_the_stated_quantile_of_the_bits(dtype):
    """z = √2 erfinv(u), u = (2m + 1) 2^-p − 1, i.e. z = Φ⁻¹((2m + 1) 2^-(p+1)) — checked against
    Python's exact inverse normal CDF."""
    s = rng.stream(jax.random.key(11), tag=5)
    w0, w1 = _words(s)
    n, i = 3, 2
    for k in (0, 1, 7, 999):
        c = k * n + i
        if dtype == jnp.float32:
            m, p = _bits(w0, w1, c) >> 9, 23
        else:
            m, p = _bits(w0, w1, 2 * c) * 2**20 + (_bits(w0, w1, 2 * c + 1) >> 12), 52
        want = NormalDist().inv_cdf((2 * m + 1) / 2 ** (p + 1))
        got = float(rng.normal(s, jnp.asarray(k, jnp.int32), i, n, dtype))
        tol = 1e-5 * max(1.0, abs(want)) if dtype == jnp.float32 else 1e-12 * max(1.0, abs(want))
        assert abs(got - want) <= tol, (k, got, want)


def _draws(n_runs: int, K: int, width: int = 1, i: int = 0, dtype=jnp.float32, seed: int = 0) -> np.ndarray:
    keys = jax.vmap(lambda j: jax.random.fold_in(jax.random.key(seed), j))(jnp.arange(n_runs, dtype=jnp.uint32))
    f = jax.jit(jax.vmap(lambda key: rng.normal(rng.stream(key), jnp.arange(K, dtype=jnp.int32), i, width, dtype)))
    return np.asarray(f(keys), np.float64)  # (runs, K)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_moments_and_kolmogorov_smirnov(dtype):
    z = _draws(200, 2500, dtype=dtype).ravel()  # 5e5 draws
    n = z.size
    se = 1 / math.sqrt(n)
    assert abs(z.mean()) < 5 * se
    assert abs(z.var() - 1) < 5 * math.sqrt(2) * se
    assert abs(np.mean(z**3)) < 5 * math.sqrt(15) * se
    assert abs(np.mean(z**4) - 3) < 5 * math.sqrt(96) * se
    zs = np.sort(z)
    cdf = 0.5 * (1 + np.vectorize(math.erf)(zs / math.sqrt(2)))
    d = max(np.max(np.arange(1, n + 1) / n - cdf), np.max(cdf - np.arange(n) / n))
    assert d < 1.95 / math.sqrt(n)  # KS at the 0.1 % level


def test_serial_cross_stream_and_cross_draw_correlation_vanish():
    z = _draws(256, 2000)
    n = z.size
    lim = 5 / math.sqrt(n)
    for lag in (1, 2, 3, 7, 64):
        r = np.mean(z[:, lag:] * z[:, :-lag]) / np.mean(z * z)
        assert abs(r) < lim * 1.1, (lag, r)
    # neighbouring seeds (keys fold_in(key, j), fold_in(key, j+1)) at the same step
    r = np.mean(z[1:] * z[:-1])
    assert abs(r) < lim * 1.1
    # draws 0 and 1 of the same step of one stream (width 2)
    a, b = _draws(256, 2000, width=2, i=0), _draws(256, 2000, width=2, i=1)
    assert abs(np.mean(a * b)) < lim * 1.1


def test_a_tag_gives_another_stream_and_a_stream_is_deterministic():
    key = jax.random.key(0)
    k = jnp.arange(100, dtype=jnp.int32)
    a = np.asarray(rng.normal(rng.stream(key), k))
    assert np.array_equal(a, np.asarray(rng.normal(rng.stream(key), k)))
    b = np.asarray(rng.normal(rng.stream(key, tag=1), k))
    assert np.corrcoef(a, b)[0, 1] < 0.5 and not np.allclose(a, b)


def test_bad_arguments_are_refused():
    s = rng.stream(jax.random.key(0))
    with pytest.raises(ValueError, match="typed PRNG key"):
        rng.stream(jnp.zeros(2, jnp.uint32))
    with pytest.raises(ValueError, match="0 <= i < n"):
        rng.normal(s, 0, 2, 2)
    with pytest.raises(ValueError, match="0 <= i < n"):
        rng.normal(s, 0, 0, 0)
    with pytest.raises(ValueError, match="float32 or float64"):
        rng.normal(s, 0, 0, 1, jnp.float16)
