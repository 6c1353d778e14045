"""The map between a gain's declared interval and the unconstrained real the optimizer moves.

A closed bound must be reachable *with a non-zero derivative*: a gain that sits on it (η = 1 of
the pseudo-gradient estimator, ρ = 1, γ = 0) has to move inward as soon as the cost asks for it.
A sigmoid reaches a closed bound only in the limit, where its derivative vanishes (on the cost
``(η − 0.5)²``, 40 Adam steps of 0.05 from η = 1 moved η by 1e-5). So each side of the interval gets its own map, with
``w = hi − lo`` and the *fold* ``|z|₊ = z if z ≥ 0 else −z`` (derivative +1 at ``z = 0``):

====================  ===========================================  ===================================
interval              ``x(z)``                                     canonical ``z`` (:func:`project`)
====================  ===========================================  ===================================
``(lo, hi)``          ``lo + w σ(z)``            (unchanged)       all reals
``(lo, ∞)``           ``lo + softplus(z)``       (unchanged)       all reals
``(lo, hi]``          ``hi − w tanh(|z|₊ / 2)``                    ``z ≥ 0``
``[lo, hi)``          ``lo + w tanh(|z|₊ / 2)``                    ``z ≥ 0``
``[lo, hi]``          ``lo + w tri(z / 2)``                        ``0 ≤ z ≤ 2``
``[lo, ∞)``           ``lo + |z|₊``                                ``z ≥ 0``
``(−∞, hi]``          ``hi − |z|₊``                                ``z ≥ 0``
``(−∞, ∞)``           ``z``                                        all reals
====================  ===========================================  ===================================

with the triangle wave ``tri(u) = 1 − |(u mod 2) − 1|₊`` (0 at even ``u``, 1 at odd ``u``).
An infinite bound is always open. Every real ``z`` maps inside the interval (so random search
and any user optimizer may step anywhere), and ``x(z)`` is continuous; on its canonical domain
each map is a bijection onto the interval, with slope ``w/2`` (bounded) or 1 (half-line) at the
closed bound. Open bounds keep the smooth maps that never reach them (kept 1e-6 of the width
inside a bounded interval, and the dtype's least step above the bound of a half-line,
:func:`mfacjax.constraints.half_line_floor` — scale-aware, no absolute floor —, as
:meth:`mfacjax.constraints.Interval.forward` does; a value put on that floor warns
:class:`mfacjax.constraints.FloorWarning`).

The tuning loops (:func:`mfacjax.tuning.tune`, :func:`mfacjax.tuning.train`) *project* ``z`` onto
its canonical domain after every optimizer step: a gain on a closed bound that the cost pushes
outward stays exactly on it (``z = 0``), and moves inward on the first step whose gradient asks
for it (the one-sided derivative at ``z = 0`` is that of the inner branch, non-zero). A tuned gain
that ends on a bound raises a :class:`BoundWarning` (:func:`warn_on_bounds`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from mfacjax.constraints import Interval, concrete_float

# As mfacjax.constraints: distance kept from an open bound of a bounded interval (fraction of the width).
_INSIDE = 1e-6
#: An open bound counts as reached within this fraction of the width (bounded interval) or of the
#: gain's starting distance from it (half-line).
OPEN_BOUND_RTOL = 1e-3
#: A closed bound counts as reached within this many ulps (the projection puts a gain exactly on it).
_CLOSED_ULPS = 8


class BoundWarning(UserWarning):
    """A tuned gain ended on a bound of its declared range (the optimum may lie at or beyond it)."""


def _inf(x: Any) -> bool:
    return isinstance(x, (int, float)) and math.isinf(x)


def kind(c: Interval) -> str:
    """Which map of the module table ``c`` gets: ``"open"`` (no finite closed side: the
    interval's own map), ``"hi"`` / ``"lo"`` (closed at the finite upper / lower bound only),
    ``"both"`` (closed and finite at both)."""
    lo_closed = not c.lo_open and not _inf(c.lo)
    hi_closed = not c.hi_open and not _inf(c.hi)
    if lo_closed and hi_closed:
        return "both"
    if hi_closed:
        return "hi"
    if lo_closed:
        return "lo"
    return "open"


def _fold(z: Array) -> Array:
    # where, not abs: the derivative at z = 0 is +1 (abs's is 0, which would pin a gain on its bound)
    return jnp.where(z >= 0, z, -z)


def _half(z: Array) -> Array:
    """``tanh(|z|₊ / 2)`` ∈ [0, 1), kept ``_INSIDE`` off the open far bound."""
    return jnp.minimum(jnp.tanh(_fold(z) / 2), 1.0 - _INSIDE)


def forward(c: Interval, z: Array) -> Array:
    """Unconstrained ``z`` → a value in ``c`` (the module table)."""
    k = kind(c)
    if k == "open":
        return c.forward(z)
    if k == "both":
        u = jnp.mod(z / 2, 2.0)
        return c.lo + (c.hi - c.lo) * (1.0 - _fold(u - 1.0))
    if k == "hi":
        return c.hi - _fold(z) if _inf(c.lo) else c.hi - (c.hi - c.lo) * _half(z)
    return c.lo + _fold(z) if _inf(c.hi) else c.lo + (c.hi - c.lo) * _half(z)


def inverse(c: Interval, x: Array) -> Array:
    """A value in ``c`` → its canonical ``z`` (``forward(c, inverse(c, x)) = x``; a closed bound
    maps to ``z = 0`` (or 2), from where the derivative is non-zero)."""
    k = kind(c)
    if k == "open":
        return c.inverse(x)
    if k == "both":
        return 2.0 * jnp.clip((x - c.lo) / (c.hi - c.lo), 0.0, 1.0)
    d = c.hi - x if k == "hi" else x - c.lo  # distance from the closed bound, ≥ 0
    if (k == "hi" and _inf(c.lo)) or (k == "lo" and _inf(c.hi)):
        return jnp.maximum(d, 0.0)
    return 2.0 * jnp.arctanh(jnp.clip(d / (c.hi - c.lo), 0.0, 1.0 - _INSIDE))


def project(c: Interval, z: Array) -> Array:
    """``z`` onto the canonical domain of ``c``'s map (the module table): a step that would
    cross a closed bound stops on it."""
    k = kind(c)
    if k == "open":
        return z
    if k == "both":
        return jnp.clip(z, 0.0, 2.0)
    return jnp.maximum(z, 0.0)


# ----------------------------------------------------------------------------- on a bound
def on_bound(c: Interval, x: Any, x0: Any | None = None) -> list[tuple[int, str, bool, float]]:
    """The elements of the concrete gain ``x`` (scalar or array) that lie on a bound of ``c``:
    ``(flat index, "lower" | "upper", closed, bound)`` each. Closed: within a few ulps (the
    tuners' projection puts a gain exactly on it). Open: within :data:`OPEN_BOUND_RTOL` of the
    width, or, on a half-line, of the distance of the starting value ``x0`` from the bound.
    Traced bounds are read from their concrete values; nothing is reported for a bound that is
    not concrete."""
    xs = np.ravel(np.asarray(x, np.float64))
    x0s = None if x0 is None else np.broadcast_to(np.ravel(np.asarray(x0, np.float64)), xs.shape)
    lo, hi = _scalar(c.lo), _scalar(c.hi)
    width = hi - lo if lo is not None and hi is not None and math.isfinite(lo) and math.isfinite(hi) else None
    eps = float(np.finfo(np.asarray(x).dtype if np.issubdtype(np.asarray(x).dtype, np.floating) else np.float32).eps)
    out = []
    for side, b, is_open in (("lower", lo, c.lo_open), ("upper", hi, c.hi_open)):
        if b is None or not math.isfinite(b):
            continue
        for i, xi in enumerate(xs):
            d = abs(xi - b)
            if not is_open:
                hit = d <= _CLOSED_ULPS * eps * max(1.0, abs(b), width or 0.0)
            else:
                scale = width if width is not None else (abs(x0s[i] - b) if x0s is not None else None)
                hit = scale is not None and d <= OPEN_BOUND_RTOL * scale
            if hit:
                out.append((i, side, not is_open, b))
    return out


def _scalar(v: Any) -> float | None:
    f = concrete_float(v)
    if f is not None:
        return f
    try:
        a = np.asarray(jax.device_get(v), np.float64)
    except Exception:  # a traced bound: nothing to compare now
        return None
    return float(a.reshape(-1)[0]) if a.size == 1 else None


def warn_on_bounds(checks: Iterable[tuple[str, Interval, Any, Any]], stacklevel: int = 3) -> list[str]:
    """Emit one :class:`BoundWarning` per tuned gain on a bound. ``checks``: ``(path name,
    interval, final value, starting value)``. Returns the messages (for a study's report)."""
    msgs = []
    for name, c, x, x0 in checks:
        n = np.size(np.asarray(x))
        for i, side, closed, b in on_bound(c, x, x0):
            label = name if n == 1 else f"{name}[{i}]"
            v = float(np.ravel(np.asarray(x, np.float64))[i])
            msgs.append(f"tuned gain {label!r} ended at {v:.6g}, on its {'closed' if closed else 'open'} {side} bound "
                        f"{b:g} (declared range {c.describe()}): the cost did not move it inward, so the best value "
                        "may lie at the bound or beyond the declared range")
    for m in msgs:
        warnings.warn(m, BoundWarning, stacklevel=stacklevel)
    return msgs
