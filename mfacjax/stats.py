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
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

#: the verdicts of a claim
VERDICTS = ("supported", "contradicted", "inconclusive")
#: the claimed sign of an effect
DIRECTIONS = ("negative", "positive")
#: the rule, as every result states it
VERDICT_RULE = ("supported if the 95 % t-interval of the mean paired difference lies entirely on the claimed side "
                "of 0, contradicted if it lies entirely on the opposite side, inconclusive if it contains 0 or has "
                "fewer than 2 pairs")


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


def t_interval(x: Any, level: float = 0.95, *, warn_few: bool = True) -> tuple[float, float, float]:
    """``(mean, lo, hi)``: Student's ``level`` t-interval of the mean of the samples ``x``
    (``lo = hi = NaN`` for fewer than 2 samples; ``mean`` NaN for none; a
    :class:`mfacjax.sim.montecarlo.FewSeedsWarning` for 2 to 9 samples unless ``warn_few`` is off:
    an interval over a few tuning draws, whose count the caller states, is small by design)."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    x = np.asarray(x, np.float64).reshape(-1)
    n = x.size
    if n == 0:
        return math.nan, math.nan, math.nan
    m = float(np.mean(x))
    if n < 2:
        return m, math.nan, math.nan
    if n < 10 and warn_few:  # formed, but say so: a CI over a handful of seeds looks as firm as one over hundreds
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


# --------------------------------------------------------------------------- the refereed rule (docs/claims.md)
#
# The rule above can never say "no effect": an interval around 0 is always "inconclusive". The
# refereed rule declares, before any run, a smallest effect of interest δ > 0 in the metric's
# units, and tests three one-sided hypotheses of the mean paired difference μ = E[a − b] with the
# t statistic of the paired differences (se = s_d/√n, n − 1 degrees of freedom):
#
#   on the claimed side beyond δ      H0: μ ≥ −δ  (claimed "negative"), p_claimed  = F_t((d̄ + δ)/se)
#   on the opposite side beyond δ     H0: μ ≤ +δ  (claimed "negative"), p_opposite = 1 − F_t((d̄ − δ)/se)
#   inside the margin (TOST)          H0: |μ| ≥ δ,                      p_equiv    = max of the two one-sided p
#
# (mirrored for a claimed "positive" effect). Over the primary rows of a study, Holm's step-down
# adjustment is applied to each of the three families of p-values; a row is *supported* /
# *contradicted* / *equivalent* when its adjusted p lies below α, else *inconclusive*. With one
# row the rule reads: supported when the one-sided (1 − α) bound lies beyond −δ, i.e. the
# two-sided (1 − 2α) interval lies entirely below −δ.

#: the verdicts of the refereed rule
REFEREED_VERDICTS = ("supported", "contradicted", "equivalent", "inconclusive")
#: the refereed rule, as every result states it
REFEREED_RULE = ("with the declared smallest effect of interest delta: supported / contradicted when the "
                 "one-sided paired t-test puts the mean difference beyond delta on the claimed / opposite side, "
                 "equivalent when both one-sided tests (TOST) put it inside (-delta, delta); each family of "
                 "p-values Holm-adjusted over the primary rows, alpha = 0.05; otherwise inconclusive")


class Refereed(NamedTuple):
    """One row of the refereed rule: the mean paired difference ``effect`` [metric units] over
    ``n`` pairs with its two-sided 95 % t-interval ``[lo, hi]``, the smallest effect of interest
    ``delta`` [metric units], the claimed sign ``direction``, the raw one-sided p-values
    ``p_claimed`` / ``p_opposite`` / ``p_equivalent`` and the ``verdict`` (after Holm where
    :func:`referee` adjusted them)."""

    effect: float
    lo: float
    hi: float
    n: int
    delta: float
    direction: str
    p_claimed: float
    p_opposite: float
    p_equivalent: float
    verdict: str = "inconclusive"


def _tcdf(x: float, df: int) -> float:
    from scipy.stats import t

    return float(t.cdf(x, df))


def refereed(d: Any, delta: float, direction: str, *, warn_few: bool = True) -> Refereed:
    """The three one-sided tests of the paired differences ``d`` (shape (n,), non-finite values
    dropped) against the margin ``delta`` > 0, for a claimed sign ``direction``; the verdict is
    that of a study of this one row (:func:`referee` for several)."""
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {DIRECTIONS}, got {direction!r}")
    if not (isinstance(delta, (int, float)) and math.isfinite(delta) and delta > 0):
        raise ValueError(f"delta (the smallest effect of interest) must be a finite number > 0, got {delta!r}")
    d = np.asarray(d, np.float64).reshape(-1)
    d = d[np.isfinite(d)]
    n = int(d.size)
    m, lo, hi = t_interval(d, warn_few=warn_few) if n else (math.nan, math.nan, math.nan)
    if n < 2:
        return referee_rows([Refereed(m, lo, hi, n, float(delta), direction, 1.0, 1.0, 1.0)])[0]
    s = float(np.std(d, ddof=1))
    # x: the effect measured towards the claimed side (> 0 when it lies there), so one set of
    # formulas serves both directions
    x = -m if direction == "negative" else m
    if s == 0.0:  # every pair differs by the same amount: the tests are exact
        p_claim = 0.0 if x > delta else 1.0
        p_opp = 0.0 if -x > delta else 1.0
        p_eq = 0.0 if abs(x) < delta else 1.0
    else:
        se = s / math.sqrt(n)
        p_claim = 1.0 - _tcdf((x - delta) / se, n - 1)  # H0: x ≤ δ
        p_opp = _tcdf((x + delta) / se, n - 1)  # H0: −x ≤ δ
        p_eq = max(1.0 - _tcdf((x + delta) / se, n - 1), _tcdf((x - delta) / se, n - 1))  # H0: x ≤ −δ, H0: x ≥ δ
    return referee_rows([Refereed(m, lo, hi, n, float(delta), direction, p_claim, p_opp, p_eq)])[0]


def holm(p: Any) -> np.ndarray:
    """Holm's step-down adjusted p-values of ``p`` (shape (m,)): the i-th smallest becomes
    ``max_{j ≤ i} min(1, (m − j + 1) p_(j))``; reject where the adjusted value is below α."""
    p = np.asarray(p, np.float64).reshape(-1)
    m = p.size
    if m == 0:
        return p
    if np.any(~np.isfinite(p)) or np.any(p < 0) or np.any(p > 1):
        raise ValueError(f"p-values must lie in [0, 1], got {p.tolist()}")
    order = np.argsort(p, kind="stable")
    adj = np.minimum(1.0, (m - np.arange(m)) * p[order])
    adj = np.maximum.accumulate(adj)
    out = np.empty(m)
    out[order] = adj
    return out


def referee_rows(rows: list[Refereed], alpha: float = 0.05) -> list[Refereed]:
    """``rows`` (the primary rows of one study) with their verdicts after Holm's adjustment of each
    family of p-values over the rows. A row can be at most one of supported / contradicted /
    equivalent (the tests exclude each other for δ > 0 at α < 0.5)."""
    if not 0.0 < alpha < 0.5:
        raise ValueError(f"alpha must be in (0, 0.5), got {alpha!r}")
    if not rows:
        return []
    pc, po, pe = (holm([getattr(r, f) for r in rows]) for f in ("p_claimed", "p_opposite", "p_equivalent"))
    out = []
    for r, a, b, c in zip(rows, pc, po, pe):
        v = "supported" if a < alpha else "contradicted" if b < alpha else "equivalent" if c < alpha else "inconclusive"
        out.append(r._replace(verdict=v if r.n >= 2 else "inconclusive"))
    return out


class OverDraws(NamedTuple):
    """An effect over independent tuning draws: per draw pair the paired effect over seeds
    (``per_draw``: :class:`Refereed` rows, each refereed alone), the pooled effect with the
    t-interval over the draw-pair means (``pooled``: n = number of draws; its spread holds the
    tuning variance and the seeds' alike), the within-draw standard error of each mean
    (``within_se``), the share of draws whose verdict equals the pooled one (``agreement``) and the
    ``verdict`` over the draws (:func:`over_verdict`)."""

    per_draw: tuple[Refereed, ...]
    pooled: Refereed
    within_se: tuple[float, ...]
    agreement: float
    verdict: str


#: a claim's effect is claimed only when this share of its tuning draws gives the same verdict
MIN_DRAW_AGREEMENT = 0.8


def over_verdict(per: Sequence[str], pooled: str, dependent: str, min_agreement: float = MIN_DRAW_AGREEMENT) -> str:
    """The verdict of a row over its units (tuning draws, R15; paths, R16): ``per`` the verdict of
    each unit alone, ``pooled`` the verdict of the test over the unit means.

    A claim of the pooled test (supported, contradicted, equivalent) holds when at least
    ``min_agreement`` of the units give it, else the row reads ``dependent`` (``"draw-dependent"``,
    ``"path-dependent"``). An inconclusive pooled test stays *inconclusive* when the units agree
    among themselves (one verdict in at least ``min_agreement`` of them: every draw supported, say,
    and the interval over the few draw means still reaching inside δ), and reads ``dependent`` when
    they do not (what the draws or paths say depends on which one is looked at)."""
    if not per:
        raise ValueError("over_verdict needs the verdict of at least one unit")
    share = {v: sum(p == v for p in per) / len(per) for v in set(per)}
    if pooled != "inconclusive":
        return pooled if share.get(pooled, 0.0) >= min_agreement else dependent
    return "inconclusive" if max(share.values()) >= min_agreement else dependent


def over_draws(diffs: list[Any], delta: float, direction: str, *,
               min_agreement: float = MIN_DRAW_AGREEMENT) -> OverDraws:
    """The rule over tuning draw pairs: ``diffs[j]`` holds the paired differences (over the held-out seeds)
    of draw pair ``j``. The pooled interval is Student's t over the draw means (``len(diffs) − 1``
    degrees of freedom), so it covers draws × seeds; each draw is also refereed on its own."""
    if len(diffs) < 2:
        raise ValueError(f"over_draws needs at least 2 tuning draws, got {len(diffs)}")
    per = tuple(refereed(d, delta, direction) for d in diffs)
    means = np.array([r.effect for r in per])
    pooled = refereed(means, delta, direction, warn_few=False)  # over the draws: their count is pooled.n
    finite = [np.asarray(d, float)[np.isfinite(np.asarray(d, float))] for d in diffs]
    se = tuple(float(np.std(f, ddof=1) / math.sqrt(f.size)) if f.size >= 2 else math.nan for f in finite)
    agree = float(np.mean([r.verdict == pooled.verdict for r in per]))
    return OverDraws(per, pooled, se, agree,
                     over_verdict([r.verdict for r in per], pooled.verdict, "draw-dependent", min_agreement))
