"""One Monte Carlo summary, used alike by results, JSON files, figures and the CLI.

Per-seed values are summarised over the *valid* seeds only (status 0): a failed run's metrics
cover the samples before its failure and would bias every statistic; how many failed, and why,
is reported beside them.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable
from typing import Any

import numpy as np

from mfacjax.base import STATUS_NAMES

QUANTILES = (0.05, 0.5, 0.95)
#: Quantiles of a large Monte Carlo summary (:mod:`mfacjax.sim.streaming`): the tail to p99.
TAIL_QUANTILES = (0.05, 0.5, 0.95, 0.99)


def cvar(values: np.ndarray, alpha: float = 0.95) -> float:
    """Conditional value at risk: the mean of the worst ``1 − α`` fraction (upper tail) of
    ``values`` — the mean of the ``ceil((1 − α) n)`` largest values."""
    v = np.sort(np.asarray(values, dtype=float))
    if v.size == 0:
        return math.nan
    m = max(1, int(math.ceil((1.0 - alpha) * v.size - 1e-12)))
    return float(v[-m:].mean())


def _qname(q: float) -> str:
    return f"p{round(q * 100):02d}"


def summarize_seeds(
    values: Any,
    valid: Any | None = None,
    *,
    alpha: float = 0.95,
    quantiles: tuple[float, ...] = QUANTILES,
    missing: float | None = None,
) -> dict[str, float | int | None]:
    """``{n, mean, std, p05, p50, p95, cvar95, max}`` of ``values`` (shape (B,)) over ``valid``
    seeds; statistics are ``missing`` when no seed is valid (``None``, the JSON files' ``null``,
    by default; :meth:`mfacjax.sim.Result.summary` asks for NaN, which formats in an f-string).
    ``quantiles`` chooses the ``pXX`` keys (e.g. :data:`TAIL_QUANTILES` adds ``p99``); they are
    ``np.quantile`` (linear interpolation)."""
    v = np.asarray(values, dtype=float).reshape(-1)
    ok = np.ones(v.shape, bool) if valid is None else np.asarray(valid, bool).reshape(-1)
    v = v[ok & np.isfinite(v)]
    out: dict[str, float | int | None] = {"n": int(v.size)}
    names = ("mean", "std", *map(_qname, quantiles), f"cvar{int(alpha * 100)}", "max")
    if v.size == 0:
        out.update({k: missing for k in names})
        return out
    q = np.quantile(v, quantiles)
    out.update(mean=float(v.mean()), std=float(v.std()), **{_qname(a): float(b) for a, b in zip(quantiles, q)})
    out.update({f"cvar{int(alpha * 100)}": cvar(v, alpha), "max": float(v.max())})
    return out


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion ``k / n`` at two-sided ``confidence``:

    ``(p̂ + z²/2n ± z sqrt(p̂(1 − p̂)/n + z²/4n²)) / (1 + z²/n)``, ``z`` the ``(1 + confidence)/2``
    normal quantile (Wilson, "Probable inference, the law of succession, and statistical
    inference", 1927). Unlike the Wald interval it stays inside [0, 1] and is not empty at
    ``k = 0``: with no failure in ``n`` runs the upper bound is ``z²/(n + z²)`` (≈ 3.84/n)."""
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"n (number of runs) must be an integer >= 1, got {n!r}")
    if not (isinstance(k, (int, np.integer)) and 0 <= k <= n):
        raise ValueError(f"k (number of failures) must be an integer in [0, n={n}], got {k!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    z = statistics.NormalDist().inv_cdf(0.5 + confidence / 2.0)
    p = k / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / den
    # Exact ends: at k = 0 (k = n) the lower (upper) bound is 0 (1) analytically.
    return (0.0 if k == 0 else max(0.0, mid - half)), (1.0 if k == n else min(1.0, mid + half))


def failure_probability(
    status: Any, confidence: float = 0.95, *, statuses: Iterable[int] | None = None
) -> dict[str, Any]:
    """Failure probability of the runs in ``status`` with its Wilson interval, overall (any
    status ≠ ok) and per failure status: ``{"any": {k, n, p, lo, hi}, "<status>": {…}, "confidence"}``.
    ``statuses``: the codes to list one by one (see :func:`failure_counts`). With no run at all
    ``p``, ``lo`` and ``hi`` are NaN."""
    s = np.asarray(status).reshape(-1)
    n = int(s.size)

    def one(k: int) -> dict[str, Any]:
        if n == 0:
            return {"k": 0, "n": 0, "p": math.nan, "lo": math.nan, "hi": math.nan}
        lo, hi = wilson_interval(k, n, confidence)
        return {"k": k, "n": n, "p": k / n, "lo": lo, "hi": hi}

    out: dict[str, Any] = {"confidence": confidence, "interval": "wilson", "any": one(int(np.sum(s != 0)))}
    out.update({name: one(k) for name, k in failure_counts(s, statuses).items()})
    return out


def failure_counts(status: Any, statuses: Iterable[int] | None = None) -> dict[str, int]:
    """Number of runs per failure status (names of :class:`mfacjax.base.Status`, ``ok`` excluded).

    ``statuses``: the codes a loop can raise (:func:`mfacjax.base.statuses_of`): only those are
    listed, zeros included, and any other code that did occur is listed too (a declaration that
    left a code out must not hide a failure). ``None``: every code of :class:`~mfacjax.base.Status`."""
    s = np.asarray(status).reshape(-1)
    if statuses is None:
        codes = [c for c in STATUS_NAMES if c != 0]
    else:
        seen = {int(c) for c in np.unique(s)}
        codes = sorted(({int(c) for c in statuses} | seen) - {0})
    return {STATUS_NAMES.get(c, f"status_{c}"): int(np.sum(s == c)) for c in codes}


def summarize_metrics(
    metrics: dict[str, Any],
    status: Any,
    *,
    quantiles: tuple[float, ...] = QUANTILES,
    statuses: Iterable[int] | None = None,
    missing: float | None = None,
) -> dict[str, Any]:
    """Every metric summarised over the valid seeds (:func:`summarize_seeds`), plus counts and
    ``failures`` by status (the codes in ``statuses``, see :func:`failure_counts`)."""
    s = np.asarray(status).reshape(-1)
    valid = s == 0
    out: dict[str, Any] = {
        name: summarize_seeds(v, valid, quantiles=quantiles, missing=missing) for name, v in metrics.items()
    }
    out["seeds"] = int(s.size)
    out["failed"] = int(np.sum(~valid))
    out["failures"] = failure_counts(s, statuses)
    return out
