"""Smooth surrogates of hard limits, for training only (docs/tuning.md, "Smooth surrogates for training").

A hard clip has a zero derivative on its saturated side: a gain whose effect on the cost passes
through a saturated limit gets no gradient. :func:`soft_clip` replaces ``clip(x, lo, hi)`` by a
softplus saturation whose sharpness is a traced ``softness`` ``τ ≥ 0`` *relative to the half-width
of the limit*:

    w = (hi − lo) / 2,   s = τ · w
    soft_clip(x) = x − s · softplus((x − hi) / s) + s · softplus((lo − x) / s)        (τ > 0)
    soft_clip(x) = clip(x, lo, hi)                                                   (τ = 0, exactly)

Properties (τ > 0, both limits finite): strictly inside ``(lo, hi)`` (so a hard clip behind it,
such as a fin actuator's, never engages), increasing, with derivative
``σ((hi − x)/s) − σ((lo − x)/s) ∈ (0, 1)`` — never zero; the distance to ``clip`` is at most
``s · log 2`` (at ``x = lo`` or ``hi``) and decays as ``s · exp(−d/s)`` at a distance ``d`` from
the limits. Relative units let one temperature serve limits of any unit (rate commands [rad/s],
per-sample increments, fin angles [rad]).

A limit with an infinite side (``lo = −inf`` or ``hi = inf``, the controllers' default "none")
has no finite width: it is applied exactly (the infinite side passes ``x`` through unchanged, a
finite other side is a hard clip) whatever ``τ``. ``τ ≤ 0`` is the exact clip.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array


def soft_clip(x: Array, lo: Array, hi: Array, softness: Array) -> Array:
    """``clip(x, lo, hi)``, softened by ``softness`` τ (relative to ``(hi − lo)/2``) where τ > 0
    and both limits are finite; exactly ``jnp.clip`` otherwise (see the module docstring).
    Broadcasts like ``jnp.clip``; NaN-free value and gradient on both branches."""
    x, lo, hi, tau = jnp.asarray(x), jnp.asarray(lo), jnp.asarray(hi), jnp.asarray(softness)
    hard = jnp.clip(x, lo, hi)
    soft_on = (tau > 0) & jnp.isfinite(lo) & jnp.isfinite(hi)
    # double where: the soft branch is evaluated on safe stand-ins where it is not taken, so that
    # neither its value nor its gradient can be NaN there (τ = 0 → s = 0, infinite width → s = inf)
    lo_s = jnp.where(soft_on, lo, x - 1)
    hi_s = jnp.where(soft_on, hi, x + 1)
    s = jnp.where(soft_on, tau, jnp.ones_like(tau)) * (hi_s - lo_s) / 2
    soft = x - s * jax.nn.softplus((x - hi_s) / s) + s * jax.nn.softplus((lo_s - x) / s)
    return jnp.where(soft_on, soft, hard)
