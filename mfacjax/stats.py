"""Paired comparisons on common random numbers and the verdict rule of the claims study.

Two controllers (or one controller in two conditions) run on the same seed keys, so run ``i`` of
each sees the same current, waves and noise. The effect is the mean of the per-key paired
differences ``d_i = a_i − b_i`` over the keys valid in both (a failed run has no metric), and
its 95 % confidence interval is Student's t-interval of that mean:

    d̄ ± t_{1−α/2, n−1} · s_d / √n,     s_d² = Σ (d_i − d̄)² / (n − 1)

(``α = 1 − level``). Pairing removes the between-key spread that both runs share (the current's
direction decides most of a mission's error), so the interval is that of the *difference*, not
of two overlapping means.

**Verdict rule** (:func:`verdict`): a claim states the sign of its effect (``"negative"``: ``a``
below ``b``, e.g. a smaller error; ``"positive"``: above). It is *supported* when the whole 95 %
interval lies on the claimed side of 0, *contradicted* when the whole interval lies on the other
side, and *inconclusive* when the interval contains 0 (or cannot be formed: fewer than 2 valid
pairs, a non-finite bound).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

#: the verdicts of a claim
VERDICTS = ("supported", "contradicted", "inconclusive")
#: the claimed sign of an effect
DIRECTIONS = ("negative", "positive")
#: the rule, as every result states it
VERDICT_RULE = ("supported if the 95 % t-interval of the mean paired difference lies entirely on the claimed side of 0, "
                "contradicted if it lies entirely on the opposite side, inconclusive if it contains 0 or has fewer than 2 pairs")


class PairedEffect(NamedTuple):
    """The mean paired difference ``effect`` with its ``level`` t-interval ``[lo, hi]`` over ``n``
    pairs valid in both runs; ``dropped``: keys left out because either run failed."""

    effect: float
    lo: float
    hi: float
    n: int
    dropped: int
    level: float = 0.95

    @property
    def ci(self) -> tuple[float, float]:
        return (self.lo, self.hi)


def _valid(x: np.ndarray, valid: Any) -> np.ndarray:
    ok = np.isfinite(x)
    return ok if valid is None else ok & np.asarray(valid, bool).reshape(x.shape)


def paired_differences(a: Any, b: Any, valid_a: Any = None, valid_b: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """``(d, keep)``: ``d = a[keep] − b[keep]`` over the keys where both values are finite and
    both runs are valid (``valid_*``: bool per key, ``None``: every finite value). ``a`` and
    ``b`` are per-key values of the same keys, shape (n,)."""
    a = np.asarray(a, np.float64).reshape(-1)
    b = np.asarray(b, np.float64).reshape(-1)
    if a.shape != b.shape:
        raise ValueError(f"a and b must hold the same keys (same shape), got {a.shape} and {b.shape}")
    keep = _valid(a, valid_a) & _valid(b, valid_b)
    return a[keep] - b[keep], keep


def t_interval(x: Any, level: float = 0.95) -> tuple[float, float, float]:
    """``(mean, lo, hi)``: Student's ``level`` t-interval of the mean of the samples ``x``
    (``lo = hi = NaN`` for fewer than 2 samples; ``mean`` NaN for none; a
    :class:`mfacjax.sim.montecarlo.FewSeedsWarning` for 2 to 9 samples)."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    x = np.asarray(x, np.float64).reshape(-1)
    n = x.size
    if n == 0:
        return math.nan, math.nan, math.nan
    m = float(np.mean(x))
    if n < 2:
        return m, math.nan, math.nan
    if n < 10:  # formed, but say so: a CI over a handful of seeds looks as firm as one over hundreds
        from mfacjax._validate import MIN_CI_SEEDS, check_ci_seeds

        check_ci_seeds("t_interval: number of samples n", n, minimum=MIN_CI_SEEDS, stacklevel=3)
    from scipy.stats import t

    half = float(t.ppf(0.5 + level / 2.0, n - 1)) * float(np.std(x, ddof=1)) / math.sqrt(n)
    return m, m - half, m + half


def mean_interval(x: Any, valid: Any = None, level: float = 0.95) -> dict[str, float | int | None]:
    """``{"mean", "lo", "hi", "n"}``: :func:`t_interval` of the finite values of ``x`` where
    ``valid`` (``None``: all), as a JSON-ready record (a bound that cannot be formed is ``None``)."""
    x = np.asarray(x, np.float64).reshape(-1)
    x = x[_valid(x, valid)]
    m, lo, hi = t_interval(x, level)
    f = lambda v: float(v) if math.isfinite(v) else None  # noqa: E731
    return {"mean": f(m), "lo": f(lo), "hi": f(hi), "n": int(x.size)}


def paired_effect(a: Any, b: Any, valid_a: Any = None, valid_b: Any = None, level: float = 0.95) -> PairedEffect:
    """The mean paired difference ``a − b`` on the same keys and its t-interval (module docstring)."""
    d, keep = paired_differences(a, b, valid_a, valid_b)
    m, lo, hi = t_interval(d, level)
    return PairedEffect(m, lo, hi, int(d.size), int(keep.size - d.size), level)


def verdict(ci: tuple[float, float], direction: str) -> str:
    """The verdict of a claim whose effect has the claimed sign ``direction`` (``"negative"`` or
    ``"positive"``) from the interval ``ci = (lo, hi)`` (rule in the module docstring)."""
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {DIRECTIONS}, got {direction!r}")
    lo, hi = (float(v) for v in ci)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "inconclusive"
    if lo > hi:
        raise ValueError(f"ci must be (lo, hi) with lo <= hi, got {ci!r}")
    below, above = hi < 0.0, lo > 0.0
    if (below and direction == "negative") or (above and direction == "positive"):
        return "supported"
    if below or above:
        return "contradicted"
    return "inconclusive"
