"""Where a parameter may lie: one declaration per params type, used to validate and to tune.

A params type (a ``NamedTuple`` of array leaves) declares its ranges with a method
``constraints(self) -> dict[str, Interval]`` mapping field names to intervals. The same
declaration serves

* validation at construction (:func:`validate`: ``ValueError`` naming the field and the range),
* the tuner (:mod:`mfacjax.tuning`), which optimizes an unconstrained variable ``z`` and maps it
  into the interval with :meth:`Interval.forward` (so every optimizer step is a valid
  configuration), and back with :meth:`Interval.inverse` (a closed bound gets a map that reaches
  it with a non-zero slope: :mod:`mfacjax.tuning.bounds`).

Bounds may depend on other fields (the ESO's ``0 < ω0 < 2/T``): the interval is built from the
params value itself, so it is traced along with it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
from jax import Array

from mfacjax._validate import check_interval

# Distance kept from an excluded bound of a *bounded* interval, as a fraction of its width (so it
# scales with the declared range): in floating point sigmoid(z) reaches 0 or 1 for large |z|.
_INSIDE = 1e-6


class FloorWarning(UserWarning):
    """A gain was put on (or lifted to) the floor kept above an excluded bound: the optimizer asked for
    a value the map cannot represent closer to the bound (:func:`half_line_floor`)."""


def half_line_floor(lo: Any, dtype: Any) -> Array:
    """The least distance kept above the open bound ``lo`` of a half-line ``(lo, inf)``:
    ``max(tiny, eps · |lo|)`` of ``dtype`` — the smallest step above ``lo`` the dtype can hold, so
    that ``lo + softplus(z)`` never rounds onto the excluded bound.

    Scale-aware, not an absolute number: a positive gain declared on ``(0, inf)`` (``ε`` of the PG
    reset, default 1e-5; ``μ``; ``λ``) may move down by as many decades as the dtype allows (the
    former floor was an absolute 1e-6, silently one decade below ``ε``'s default). A gain that
    ends near its open bound — relative to its starting distance from it — is reported by the
    tuners' :class:`mfacjax.tuning.BoundWarning`; one set on the floor here warns
    :class:`FloorWarning` when the values are concrete."""
    fi = jnp.finfo(dtype)
    return jnp.maximum(jnp.asarray(fi.tiny, dtype), jnp.asarray(fi.eps, dtype) * jnp.abs(jnp.asarray(lo, dtype)))


def _warn_floor(what: str, values: Any, floor: Any, lo: Any) -> None:
    from jax.core import Tracer

    if any(isinstance(v, Tracer) for v in (values, floor, lo)):
        return  # traced (inside a tuner's jit): the final-value BoundWarning reports it
    import warnings

    import numpy as np

    if np.any(np.asarray(values) <= np.asarray(floor)):
        warnings.warn(
            f"{what}: a value reached the floor {float(np.max(floor)):.3g} kept above the open lower bound "
            f"{float(np.max(lo)):g} of (lo, inf) (the least step the dtype holds above it); the gain cannot move "
            "closer to the bound",
            FloorWarning,
            stacklevel=3,
        )


@dataclasses.dataclass(frozen=True)
class Interval:
    """``lo < x < hi`` (or ``≤`` on a closed side); ``hi = inf`` for a half-line.

    ``lo``/``hi`` may be arrays (traced bounds). The bijection from the reals is
    ``lo + softplus(z)`` for a half-line and ``lo + (hi − lo) sigmoid(z)`` for a bounded interval;
    closed bounds are reached only in the limit.
    """

    lo: Any = -math.inf
    hi: Any = math.inf
    lo_open: bool = True
    hi_open: bool = True

    def check(self, name: str, value: Any) -> None:
        """Raise ``ValueError`` naming ``name`` unless every element of ``value`` lies inside."""
        lo, hi = concrete_float(self.lo), concrete_float(self.hi)
        if lo is None or hi is None:
            return
        check_interval(name, value, lo, hi, lo_open=self.lo_open, hi_open=self.hi_open)

    def describe(self) -> str:
        left = "(" if self.lo_open else "["
        right = ")" if self.hi_open else "]"
        return f"{left}{_fmt(self.lo)}, {_fmt(self.hi)}{right}"

    def forward(self, z: Array) -> Array:
        """Unconstrained ``z`` → a value inside the interval."""
        lo, hi = self.lo, self.hi
        # Open bounds are kept _INSIDE away: in floating point sigmoid(z) reaches 1 (and softplus
        # 0) for large |z|, which would land an optimizer exactly on an excluded bound.
        if _is_inf(hi):
            if _is_inf(lo):
                return z
            t = jax.nn.softplus(z)
            if not self.lo_open:
                return lo + t
            floor = half_line_floor(lo, jnp.result_type(t))
            _warn_floor("Interval.forward", t, floor, lo)
            return lo + jnp.maximum(t, floor)
        s = jax.nn.sigmoid(z)
        s = jnp.clip(s, _INSIDE if self.lo_open else 0.0, 1.0 - _INSIDE if self.hi_open else 1.0)
        return lo + (hi - lo) * s

    def inverse(self, x: Array) -> Array:
        """A value inside the interval → unconstrained ``z`` (closed bounds: just inside)."""
        lo, hi = self.lo, self.hi
        if _is_inf(hi):
            if _is_inf(lo):
                return x
            x = jnp.asarray(x)
            dt = x.dtype if jnp.issubdtype(x.dtype, jnp.floating) else jnp.result_type(float)
            floor = half_line_floor(lo, dt)
            _warn_floor("Interval.inverse", x - lo, floor, lo)
            t = jnp.maximum(x - lo, floor)
            return t + jnp.log(-jnp.expm1(-t))  # softplus⁻¹
        s = jnp.clip((x - lo) / (hi - lo), _INSIDE, 1.0 - _INSIDE)
        return jnp.log(s) - jnp.log1p(-s)


def positive() -> Interval:
    """``(0, inf)``: λ, μ, ε, periods, masses."""
    return Interval(0.0, math.inf)


def unit(lo_open: bool = True, hi_open: bool = False) -> Interval:
    """``(0, 1]`` by default: ρ, η; ``unit(False, False)`` is ``[0, 1]`` (γ)."""
    return Interval(0.0, 1.0, lo_open, hi_open)


def nonnegative() -> Interval:
    """``[0, inf)``: noise levels, rate limits."""
    return Interval(0.0, math.inf, lo_open=False)


def constraints_of(params: Any) -> dict[str, Interval]:
    """The declared intervals of a params node (``{}`` when it declares none)."""
    fn = getattr(params, "constraints", None)
    return fn() if callable(fn) else {}


def validate(params: Any, prefix: str = "") -> Any:
    """Check every declared field of ``params`` (recursively through nested params); return it.

    Field values that are tuples of scalars (a vector in its native layout) are checked element by
    element. Traced values are skipped (see :mod:`mfacjax._validate`).
    """
    for name, interval in constraints_of(params).items():
        value = getattr(params, name)
        if value is None:  # an optional field left unset (e.g. a wave block's sample_time before a loop sets it)
            continue
        interval.check(prefix + name, value)
    if hasattr(params, "_fields"):
        for field in params._fields:
            child = getattr(params, field)
            if hasattr(child, "_fields"):
                validate(child, prefix)
    return params


def concrete_float(x: Any) -> float | None:
    """``float(x)``, or ``None`` for a traced (or non-scalar) value that cannot be checked now."""
    from jax.core import Tracer

    if isinstance(x, Tracer):
        return None
    try:
        return float(x)
    except TypeError:
        return None


def _is_inf(x: Any) -> bool:
    return isinstance(x, (int, float)) and math.isinf(x)


def _fmt(x: Any) -> str:
    v = concrete_float(x)
    return "traced" if v is None else f"{v:g}"
