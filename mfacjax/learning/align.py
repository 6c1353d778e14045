"""The operators of learning over trials on the arc-length grid (docs/learning.md §1).

Every learned profile ``x`` lives on a grid along the path, ``s_i = i Δs``, ``i = 0 … N−1``
(:mod:`mfacjax.learning.base`: ``Δs`` is trial 1's mean progress per sample, ``N = K``), not on the
sample index: the vehicle does not reach the same point of the path at the same sample in every
trial, so a profile indexed by time would be applied at the wrong place. A trial's samples go onto
the grid by :func:`mfacjax.guidance.to_grid` (arc length of each sample's nearest path point, made
monotone) and a profile comes back at ``s_j(k)`` by :func:`mfacjax.guidance.from_grid`.

``S_ℓ`` (:func:`lead`): ``(S_ℓ x)_i = x_{i+ℓ}`` for ``i + ℓ < N``, else 0 (``ℓ`` may be traced).
``Q`` (:func:`zero_phase_average`): the centred moving average of ``q`` (odd) points, edge-padded:
zero phase, ``Q(e^{iω}) = sin(qω/2) / (q sin(ω/2))`` (:func:`average_response`); its cut-off
(:func:`cutoff`) is where ``|Q| = 1/√2``.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
from jax import Array


def lead(x: Array, ell: Array) -> Array:
    """``S_ℓ x``: ``x_{i+ℓ}`` for ``i + ℓ < N``, else 0 (``ℓ ≥ 0``, may be traced)."""
    N = x.shape[-1]
    i = jnp.arange(N, dtype=jnp.int32) + jnp.asarray(ell, jnp.int32)
    return jnp.where(i < N, x[jnp.clip(i, 0, N - 1)], jnp.zeros((), x.dtype))


def zero_phase_average(x: Array, q: int) -> Array:
    """``Q x``: centred moving average of ``q`` points (odd, static), edge-padded."""
    if q < 1 or q % 2 == 0:
        raise ValueError(f"q_window must be an odd integer >= 1, got {q}")
    if q == 1:
        return x
    h = q // 2
    c = jnp.cumsum(jnp.pad(jnp.pad(x, (h, h), mode="edge"), (1, 0)))
    return (c[q:] - c[:-q]) / q


def average_response(q: int, w: Array) -> Array:
    """``Q(e^{iω})`` of :func:`zero_phase_average` (real: zero phase)."""
    w = jnp.asarray(w)
    s = jnp.sin(w / 2)
    return jnp.where(jnp.abs(s) < 1e-12, 1.0, jnp.sin(q * w / 2) / (q * jnp.where(jnp.abs(s) < 1e-12, 1.0, s)))


def cutoff(q: int) -> float:
    """Q's cut-off [rad/sample]: the frequency where ``|Q(e^{iω})| = 1/√2`` (bisection; ≈ 2.78/q)."""
    if q == 1:
        return math.pi
    lo, hi = 0.0, 2 * math.pi / q
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        val = math.sin(q * mid / 2) / (q * math.sin(mid / 2))
        lo, hi = (mid, hi) if val > 2 ** -0.5 else (lo, mid)
    return 0.5 * (lo + hi)
