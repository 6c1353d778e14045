"""Tracking metrics, computed either inside the scan (streaming) or from trajectories.

One accumulator serves both: :func:`accumulate` reduces over the last axis, so the closed-loop
step feeds it one sample at a time (cheap for large batches: nothing of size ``K`` is stored),
and :func:`from_trajectory` feeds it a whole recorded trajectory. ``e = y* − y`` [units of y],
``Δu`` [units of u], ``T`` sample period [s].

Accumulator layout (one array leaf, shape (5,)): ``[n, Σe², Σ|e|, max|e|, Σ|Δu|]``.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

N_ACC = 5
METRIC_NAMES = ("rmse", "iae", "ise", "max_abs_e", "effort")


def init(dtype=None) -> Array:
    """Empty accumulator, shape (5,)."""
    return jnp.zeros((N_ACC,), dtype=dtype)


def accumulate(acc: Array, e: Array, du: Array, valid: Array | bool = True) -> Array:
    """Add samples ``e``, ``du`` (shape (..., n) or ()) where ``valid`` (same shape) is true."""
    # One split of the accumulator rather than five index ops (see mfacjax.estimators.unstack).
    parts = [jnp.squeeze(a, -1) for a in jnp.split(acc, N_ACC, axis=-1)]
    return jnp.stack(accumulate_elems(parts, e, du, valid), axis=-1)


def accumulate_elems(acc: list, e: Array, du: Array, valid: Array | bool = True) -> list:
    """:func:`accumulate` on the accumulator as a list of its five elements (returns a list)."""
    e = jnp.atleast_1d(e)
    du = jnp.atleast_1d(du)
    valid = jnp.broadcast_to(jnp.asarray(valid), e.shape)
    # Masked samples are replaced by 0 *before* squaring so that non-finite values of a diverged
    # run never reach the sums (and never poison their gradients).
    e0 = jnp.where(valid, e, 0.0)
    du0 = jnp.where(valid, du, 0.0)
    ae = jnp.abs(e0)
    n, s2, s1, mx, eff = acc
    return [
        n + jnp.sum(valid, axis=-1).astype(n.dtype),
        s2 + jnp.sum(e0 * e0, axis=-1),
        s1 + jnp.sum(ae, axis=-1),
        jnp.maximum(mx, jnp.max(ae, axis=-1)),
        eff + jnp.sum(jnp.abs(du0), axis=-1),
    ]


def summarize(acc: Array, T: float | Array = 1.0) -> dict[str, Array]:
    """Metrics from an accumulator.

    rmse = sqrt(Σe²/n); iae = T Σ|e|; ise = T Σe²; max_abs_e = max|e|; effort = Σ|Δu|.
    """
    n = jnp.maximum(acc[..., 0], 1.0)
    return {
        "rmse": jnp.sqrt(acc[..., 1] / n),
        "iae": T * acc[..., 2],
        "ise": T * acc[..., 1],
        "max_abs_e": acc[..., 3],
        "effort": acc[..., 4],
    }


def from_trajectory(e: Array, du: Array, valid: Array | None = None, T: float | Array = 1.0) -> dict[str, Array]:
    """Metrics of recorded trajectories ``e``, ``du`` of shape (..., K)."""
    if valid is None:
        valid = jnp.ones(e.shape, bool)
    return summarize(accumulate(init(e.dtype), e, du, valid), T)


def sliding_variance(e: Array, window: int) -> Array:
    """Variance of ``e`` over a sliding window of ``window`` samples along the last axis.

    Shape (..., K − window + 1); element ``i`` covers samples ``i … i + window − 1``
    (figures 3c/4c of the paper: dispersion of the tracking error).
    """
    if window < 1 or window > e.shape[-1]:
        raise ValueError(f"window must lie in [1, {e.shape[-1]}], got {window}")
    # Gather the windows explicitly and use the two-pass variance: a running-sum formula
    # (E[e²] − E[e]²) loses all digits in float32 once the error has settled.
    idx = jnp.arange(e.shape[-1] - window + 1)[:, None] + jnp.arange(window)[None, :]
    return jnp.var(e[..., idx], axis=-1)
