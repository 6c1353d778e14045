"""Per-step random draws: a counter-based stream carried as two 32-bit words.

A block that draws noise at every step (measurement noise, random walks, sensor noise, a
Gauss–Markov current) derives, once at ``init``, a :class:`Stream` from the run's typed PRNG key
and at step ``k`` draws ``normal(stream, k, i, n)``, the ``i``-th of its ``n`` standard normals
of that step: a pure function of ``(stream, k, i, n)``. Nothing of size ``O(K)`` is
pre-generated, a run's draws do not depend on the batch it runs in, and the same run key gives
the same draws on every backend.

The stream (``w0``, ``w1`` are the two uint32 words of the derived key)::

    c        = k · n + i                                  counter of draw i at step k, uint32
    b(c)     = h( h(c · 0x9E3779B9 + w1) XOR w0 )          32 random bits
    h(x)     = lowbias32: x ^= x >> 16; x *= 0x7FEB352D; x ^= x >> 15; x *= 0x846CA68B; x ^= x >> 16
    float32: m = b(c) >> 9 (23 bits)
    float64: m = b(2c)·2^20 + (b(2c+1) >> 12) (52 bits)
    u        = (2m + 1)·2^−p − 1                          p = 23 | 52; u ∈ (−1, 1), symmetric
    z        = √2 · erfinv(u)                               standard normal

Every step of ``b`` is a bijection of 32-bit words, so one stream never repeats a value for
``k · n < 2³²`` (float32; ``2³¹`` in float64). ``h`` is C. Wellons' "lowbias32" integer hash
(strong avalanche: each input bit flips each output bit with probability close to 1/2). The
normals are exact quantiles of a ``2^p``-point grid: tails end at ``|z| ≈ 5.3`` in float32 and
``≈ 8.2`` in float64.

Why not ``jax.random.normal(jax.random.fold_in(key, k), (n,))`` (what the project drew before):
two Threefry-2x32 evaluations (20 rounds each) per step and a typed key of two words carried in the
scan cost the paper benchmark 2.7x its noise-free throughput on XLA:CPU; this stream costs
1.15–1.2x in the Monte Carlo study's loop and 1.3–1.5x in the bare loop (docs/scale.md, "Random
draws per step"). The typed key still seeds every run
(:func:`mfacjax.sim.seed_keys`), so the runs of a study stay independent Threefry streams; only
the per-step expansion inside a run is this hash. Statistical checks (moments, Kolmogorov–Smirnov,
serial and cross-stream correlation) are in ``tests/test_rng.py``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

_GOLDEN = 0x9E3779B9
_M1 = 0x7FEB352D
_M2 = 0x846CA68B


class Stream(NamedTuple):
    """The two uint32 words (shape () each) of one run's per-step stream."""

    w0: Array
    w1: Array


def stream(key: Array, tag: int | None = None) -> Stream:
    """The stream of a typed PRNG key (``jax.random.key``), or of ``fold_in(key, tag)``.

    Blocks that draw several independent kinds of noise give each its own ``tag``."""
    if not (hasattr(key, "dtype") and jnp.issubdtype(key.dtype, jax.dtypes.prng_key)):
        raise ValueError(f"key must be a typed PRNG key (jax.random.key), got {type(key).__name__}")
    if tag is not None:
        key = jax.random.fold_in(key, tag)
    w = jax.random.key_data(key).reshape(-1)
    w0 = w[0]
    for x in list(w[2:]):  # keys of wider implementations: fold their extra words in
        w0 = w0 ^ x
    return Stream(w0, w[1])


def _h(x: Array) -> Array:
    x = x ^ (x >> 16)
    x = x * jnp.uint32(_M1)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(_M2)
    return x ^ (x >> 16)


def bits(s: Stream, c: Array) -> Array:
    """``b(c)``: 32 random bits (uint32) for counter(s) ``c`` of stream ``s``."""
    c = jnp.asarray(c).astype(jnp.uint32)
    return _h(_h(c * jnp.uint32(_GOLDEN) + s.w1) ^ s.w0)


def normal(s: Stream, k: Array, i: int = 0, n: int = 1, dtype=jnp.float32) -> Array:
    """Draw ``i`` of the ``n`` standard normals of step ``k`` of stream ``s`` (shape of ``k``).

    ``n`` is the stream's width, the number of draws it makes per step (static): a block that
    draws several kinds of noise gives each its index, so that turning one kind on or off does
    not move the others."""
    if not (isinstance(n, int) and isinstance(i, int) and 0 <= i < n):
        raise ValueError(f"need integers 0 <= i < n, got i={i!r}, n={n!r}")
    dt = jnp.dtype(dtype)
    c = jnp.asarray(k).astype(jnp.uint32) * jnp.uint32(n) + jnp.uint32(i)
    if dt == jnp.float64:
        hi, lo = bits(s, c * jnp.uint32(2)), bits(s, c * jnp.uint32(2) + jnp.uint32(1))
        m = hi.astype(dt) * 2.0**20 + (lo >> 12).astype(dt)
        u = (2.0 * m + 1.0) * 2.0**-52 - 1.0
    elif dt == jnp.float32:
        m = (bits(s, c) >> 9).astype(dt)
        u = (2.0 * m + 1.0) * jnp.float32(2.0**-23) - 1.0
    else:
        raise ValueError(f"dtype must be float32 or float64, got {dt}")
    return jnp.sqrt(jnp.asarray(2.0, dt)) * jax.lax.erf_inv(u)


def normals(s: Stream, k: Array, n: int, dtype=jnp.float32) -> tuple[Array, ...]:
    """All ``n`` draws of step ``k``, as a tuple of scalars (the blocks' vector layout)."""
    return tuple(normal(s, k, i, n, dtype) for i in range(n))
