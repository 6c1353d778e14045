"""Eager validation of configuration values.

Checks run when parameters are *constructed* (with concrete numbers), never inside traced code:
when a value is a tracer (under ``jit``/``grad``/``vmap``) the check is skipped, so the same
constructors can be used inside transformed functions.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from jax.core import Tracer


def _concrete(value: Any) -> np.ndarray | None:
    # Any traced leaf (a vector in its native layout is a tuple of scalars) skips the check.
    import jax

    if any(isinstance(x, Tracer) for x in jax.tree.leaves(value)):
        return None
    return np.asarray(value, dtype=float)


def check_interval(
    name: str,
    value: Any,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    lo_open: bool = True,
    hi_open: bool = True,
) -> None:
    """Raise ``ValueError`` naming ``name`` unless every element of ``value`` lies in the interval
    (``TypeError`` naming it for a value that is not numbers: ``None``, a string, an object)."""
    if value is None or isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be a real number (or an array of them), got {type(value).__name__} {value!r}")
    try:
        v = _concrete(value)
    except (TypeError, ValueError):
        raise TypeError(
            f"{name} must be a real number (or an array of them), got {type(value).__name__} {value!r:.60}"
        ) from None
    if v is None:
        return
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    interval = f"{left}{lo:g}, {hi:g}{right}"
    if not np.all(np.isfinite(v) | np.isinf(v)) or np.any(np.isnan(v)):
        raise ValueError(f"{name} must lie in {interval}, got {value!r} (NaN)")
    ok_lo = (v > lo) if lo_open else (v >= lo)
    ok_hi = (v < hi) if hi_open else (v <= hi)
    if not (np.all(ok_lo) and np.all(ok_hi)):
        raise ValueError(f"{name} must lie in {interval}, got {np.array2string(v, precision=6)}")


def check_int(name: str, value: Any, lo: int) -> int:
    """Static integer configuration (window lengths, steps, seeds): must be an int ≥ ``lo``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer >= {lo}, got {value!r}")
    if value < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {value}")
    return int(value)


#: Seeds below which a confidence interval over seeds is refused (a t-interval needs n − 1 ≥ 1).
MIN_CI_SEEDS_HARD = 2
#: Seeds below which a confidence interval over seeds warns (:class:`FewSeedsWarning`): with
#: n < 10 the 95 % t-quantile is > 2.26 (n = 10) and the interval is wide and itself noisy.
MIN_CI_SEEDS = 10


class FewSeedsWarning(UserWarning):
    """A confidence interval is taken over fewer than :data:`MIN_CI_SEEDS` seeds."""


def check_ci_seeds(name: str, n: Any, *, minimum: int = MIN_CI_SEEDS, stacklevel: int = 2) -> int:
    """``n`` seeds meant for a confidence interval (held-out, validation, test seeds): ``TypeError``
    unless an integer, ``ValueError`` naming ``name`` below :data:`MIN_CI_SEEDS_HARD` (no interval
    can be formed), :class:`FewSeedsWarning` naming ``name`` below ``minimum`` (default
    :data:`MIN_CI_SEEDS`). Returns ``n``."""
    import warnings

    n = check_int(name, n, 1)
    if n < MIN_CI_SEEDS_HARD:
        raise ValueError(f"{name} must be an integer >= {MIN_CI_SEEDS_HARD} for a confidence interval over seeds "
                         f"(a t-interval has n - 1 degrees of freedom), got {n}; use >= {minimum}")
    if n < minimum:
        warnings.warn(f"{name}={n}: a confidence interval over fewer than {minimum} seeds is wide and itself noisy "
                      f"(95 % t-quantile {_t975(n):.2f} vs 1.96); use >= {minimum} seeds", FewSeedsWarning,
                      stacklevel=stacklevel + 1)
    return n


def _t975(n: int) -> float:
    from scipy.stats import t

    return float(t.ppf(0.975, n - 1))


def check_bool(name: str, value: Any) -> bool:
    """A static switch: ``TypeError`` naming ``name`` unless a ``bool`` (a string ``"False"`` is truthy)."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a bool (True or False), got {type(value).__name__} {value!r}")
    return bool(value)


def check_shape(name: str, value: Any, shape: tuple[int, ...]) -> None:
    got = np.shape(value)
    if got != shape:
        raise ValueError(f"{name} must have shape {shape}, got {got}")


def check_order(lo_name: str, lo: Any, hi_name: str, hi: Any) -> None:
    a, b = _concrete(lo), _concrete(hi)
    if a is None or b is None:
        return
    if np.any(np.isnan(a)) or np.any(np.isnan(b)):
        raise ValueError(
            f"{lo_name} and {hi_name} must not be NaN (use -inf/inf for no limit), got {lo_name}={a}, {hi_name}={b}"
        )
    if np.any(a >= b):
        raise ValueError(f"{lo_name} must be < {hi_name}, got {lo_name}={a}, {hi_name}={b}")


def number(name: str, value: Any, dtype: Any) -> Any:
    """``jnp.asarray(value, dtype)`` of a numeric configuration value, or ``TypeError`` naming
    ``name`` for one that is not numbers (a string, ``None``, an object): JAX's own message would
    name neither the argument nor what it expects. Traced values pass through (as in every check)."""
    import jax.numpy as jnp

    if isinstance(value, Tracer):
        return jnp.asarray(value, dtype)
    if value is None or isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be a real number (or an array of them), got {type(value).__name__} {value!r}")
    try:
        return jnp.asarray(value, dtype)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{name} must be a real number (or an array of them), got {type(value).__name__} {value!r:.60} "
                        f"({e})") from None


def numbers(dtype: Any, **values: Any) -> list:
    """:func:`number` of each keyword argument, in order (``*numbers(dt, kp=kp, ki=ki)``)."""
    return [number(k, v, dtype) for k, v in values.items()]


def float_dtype(dtype=None):
    """``dtype`` or JAX's default float (float32, or float64 with x64 enabled), never weak.

    Parameters built from Python floats would otherwise be *weakly typed*, and ``jit`` would
    compile again the first time the same gain arrives as a NumPy or JAX array.
    """
    import jax.numpy as jnp

    return jnp.result_type(float) if dtype is None else dtype
