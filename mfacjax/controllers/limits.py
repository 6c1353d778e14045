"""Actuator limits shared by every controller: rate limit, then saturation.

    u(k) = clip( clip(u_raw(k), u(k−1) − Δu_max, u(k−1) + Δu_max), u_min, u_max )

The controller's memory (MFAC's ΔH, PID's integral) is then built from the *applied* ``u(k)``:
the estimator learns from what the plant received, and the PID's incremental form cannot wind up
beyond the limits (docs/equations.md §3).

For training only, ``softness`` τ > 0 replaces both clips by :func:`mfacjax.smooth.soft_clip`
(a softplus saturation of sharpness τ relative to each limit's half-width: ``Δu_max`` for the
rate limit, ``(u_max − u_min)/2`` for the saturation); τ = 0, the default, is the exact clip above.
``softness`` is not a gain: it declares no range in ``constraints()``, so the tuners never list
it (:func:`mfacjax.tuning.tunable_paths`), and :func:`limits` checks it (finite, ≥ 0); it is set
for a whole params tree by :func:`mfacjax.tuning.surrogate.with_softness`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax._validate import check_order, numbers
from mfacjax.smooth import soft_clip


class Limits(NamedTuple):
    """Saturation ``[u_min, u_max]`` and rate limit ``|u(k) − u(k−1)| ≤ du_max`` per sample
    [units of u]; ±inf / inf for none. ``softness`` τ ≥ 0 (dimensionless, relative to each
    limit's half-width; 0 = exact): the smooth surrogate of training. Shape () each (the MIMO
    controller: (m,))."""

    u_min: Array
    u_max: Array
    du_max: Array
    softness: Array | float = 0.0

    def constraints(self) -> dict[str, C.Interval]:
        # softness is deliberately not declared: it is a property of the training surrogate, not a gain
        return {"du_max": C.Interval(0.0, math.inf, hi_open=False)}


def limits(u_min: float = -math.inf, u_max: float = math.inf, du_max: float = math.inf, *, softness: float = 0.0,
           dtype) -> Limits:
    """Validated :class:`Limits` (``u_min < u_max``, ``du_max > 0``, none NaN; ``softness``
    finite and ≥ 0, shaped like ``u_min``)."""
    check_order("u_min", u_min, "u_max", u_max)
    C.Interval(0.0, math.inf, lo_open=False).check("softness", jnp.asarray(softness))
    lim = Limits(*numbers(dtype, u_min=u_min, u_max=u_max, du_max=du_max),
                 softness=jnp.broadcast_to(jnp.asarray(softness, dtype=dtype), jnp.shape(u_min)))
    return C.validate(lim)


def apply_limits(lim: Limits, u_raw: Array, u_prev: Array) -> Array:
    """The applied input: ``u_raw`` rate-limited around ``u_prev``, then saturated (softly where
    ``lim.softness`` > 0, see the module docstring)."""
    u = soft_clip(u_raw, u_prev - lim.du_max, u_prev + lim.du_max, lim.softness)
    return saturate(lim, u)


def saturate(lim: Limits, u: Array) -> Array:
    """``u`` clipped to ``[u_min, u_max]`` (the saturation alone, the second clip of :func:`apply_limits`)."""
    return soft_clip(u, lim.u_min, lim.u_max, lim.softness)
