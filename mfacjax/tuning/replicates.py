"""Replicated tuning runs: the statistics of ``mfacjax tune --replicates R --starts N``.

Pure host-side functions on plain numbers (no JAX, no dicts of a study):

* :func:`replicate_seed` — the base seed of replicate ``r``: replicate 0 is the run's own seed
  (so ``R = 1`` is the former run), replicate ``r`` adds ``r · REPLICATE_STRIDE``; every key set
  of the tuner is derived from its base seed (``fold_in(key(seed), set)``), so replicates draw
  their training keys, restart designs and search draws from different roots.
* :func:`poor_starts` — ``N`` starting points drawn uniformly in the box ``z₀ ± START_WIDTH``
  (unconstrained coordinates), seeded by the run's base seed alone: every replicate runs from the
  same starts.
* :func:`best_so_far`, :func:`time_to_target` — the first wall-clock second at which a run's
  best-so-far validation cost is within a relative ``target`` of a reference cost.
* :func:`quantiles` — median and quartiles of times where a run that never reached the target
  counts as ``+inf`` (a quantile that lands on such a run is ``None``), with ``reached: k/R``.
* :func:`spread` — mean, standard deviation, extremes and the 95 % t-interval of a cost over runs.
* :func:`on_grid` — best-so-far traces of unequal sampling on one time grid (for the figure's
  median and band).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

#: replicate r's base seed is ``seed + r * REPLICATE_STRIDE`` (:func:`replicate_seed`)
REPLICATE_STRIDE = 10_007
#: half-width of the box of the extra starts around z₀ (unconstrained units, :func:`poor_starts`)
START_WIDTH = 2.5
#: the default relative distance to the reference cost that counts as reached (2 %)
TARGET = 0.02
#: what the extra starts' generator is seeded with besides the base seed (no other stream uses it)
_START_STREAM = 0x57A275


def replicate_seed(seed: int, r: int) -> int:
    """The base seed of replicate ``r`` ≥ 0 of a run with base ``seed`` (replicate 0: ``seed``)."""
    if r < 0:
        raise ValueError(f"replicate index must be >= 0, got {r}")
    return int(seed) + int(r) * REPLICATE_STRIDE


def poor_starts(z0: Sequence[float], n: int, seed: int, width: float = START_WIDTH) -> np.ndarray:
    """``n`` starts (n, d): ``z₀ + U(−width, width)`` per coordinate, drawn from
    ``numpy.random.default_rng([seed, 0x57A275])`` (the same for every replicate)."""
    if n < 0:
        raise ValueError(f"the number of starts must be >= 0, got {n}")
    if not (math.isfinite(width) and width > 0):
        raise ValueError(f"width must be a finite number > 0, got {width!r}")
    z0 = np.asarray(z0, np.float64).reshape(-1)
    rng = np.random.default_rng([int(seed), _START_STREAM])
    return z0[None, :] + rng.uniform(-width, width, size=(n, z0.size))


def best_so_far(costs: Sequence[float]) -> np.ndarray:
    """The running minimum of ``costs``; a non-finite cost never lowers it (NaN until the first finite one)."""
    c = np.asarray(costs, np.float64).reshape(-1)
    c = np.where(np.isfinite(c), c, np.nan)
    return np.fmin.accumulate(c) if c.size else c


def threshold(reference: float, target: float = TARGET) -> float:
    """The cost that counts as reached: ``reference + target · |reference|``."""
    if not (math.isfinite(target) and target >= 0):
        raise ValueError(f"target must be a finite number >= 0, got {target!r}")
    return float(reference) + float(target) * abs(float(reference))


def time_to_target(
    wall_s: Sequence[float], costs: Sequence[float], reference: float, target: float = TARGET
) -> float | None:
    """The first time ``wall_s[i]`` [s] at which the best so far of ``costs[:i+1]`` is at most
    :func:`threshold` (``reference``, ``target``); ``None`` when it never is. The times are those
    at which the costs were sampled (increasing): the result is exact up to that sampling."""
    w = np.asarray(wall_s, np.float64).reshape(-1)
    c = np.asarray(costs, np.float64).reshape(-1)
    if w.shape != c.shape:
        raise ValueError(f"wall_s and costs differ in length: {w.size} and {c.size}")
    if w.size > 1 and np.any(np.diff(w) < 0):
        raise ValueError("wall_s must be non-decreasing")
    hit = np.nonzero(best_so_far(c) <= threshold(reference, target))[0]  # NaN compares False
    return float(w[hit[0]]) if hit.size else None


class Quantiles(NamedTuple):
    """Median and quartiles of a time over runs (``None``: the quantile falls on a run that never
    reached the target, counted as ``+inf``); ``reached`` of ``runs`` reached it."""

    median: float | None
    q25: float | None
    q75: float | None
    reached: int
    runs: int

    def as_json(self) -> dict:
        return {"median": self.median, "q25": self.q25, "q75": self.q75, "reached": self.reached, "runs": self.runs,
                "reached_text": f"{self.reached}/{self.runs}"}


def _quantile(sorted_x: np.ndarray, q: float) -> float:
    """Linear interpolation between order statistics (NumPy's default, type 7) that keeps ``+inf``:
    a quantile with weight on an infinite order statistic is infinite."""
    pos = q * (sorted_x.size - 1)
    lo, hi = int(math.floor(pos)), int(math.ceil(pos))
    f = pos - lo
    if f == 0.0 or sorted_x[lo] == sorted_x[hi]:
        return float(sorted_x[lo])
    if math.isinf(sorted_x[hi]):
        return math.inf
    return float(sorted_x[lo] + f * (sorted_x[hi] - sorted_x[lo]))


def quantiles(times: Sequence[float | None]) -> Quantiles:
    """:class:`Quantiles` of ``times`` (``None``: never reached, counted as ``+inf``)."""
    x = np.sort(np.asarray([math.inf if t is None else float(t) for t in times], np.float64))
    if x.size == 0:
        return Quantiles(None, None, None, 0, 0)
    if np.any(np.isnan(x)):
        raise ValueError("times must be numbers or None (never reached), got NaN")

    def f(q: float) -> float | None:
        v = _quantile(x, q)
        return v if math.isfinite(v) else None

    return Quantiles(f(0.5), f(0.25), f(0.75), int(np.sum(np.isfinite(x))), int(x.size))


class Spread(NamedTuple):
    """A cost over runs: mean, sample standard deviation (``None`` below 2 runs), extremes and the
    95 % Student-t interval of the mean (collapsed on the value for one run)."""

    mean: float
    std: float | None
    min: float
    max: float
    ci95: tuple[float, float]
    n: int

    def as_json(self) -> dict:
        return {
            "mean": self.mean,
            "std": self.std,
            "min": self.min,
            "max": self.max,
            "ci95": list(self.ci95),
            "n": self.n,
        }


def spread(values: Sequence[float]) -> Spread:
    """:class:`Spread` of ``values`` (finite numbers, at least one): over tuning runs, whose count
    ``n`` is small by design and stated (no few-seeds warning)."""
    from mfacjax.stats import t_interval

    x = np.asarray(values, np.float64).reshape(-1)
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"spread needs at least one value, all finite; got {x.tolist()}")
    m, lo, hi = t_interval(x, warn_few=False)
    ci = (m, m) if x.size < 2 else (lo, hi)
    return Spread(float(m), float(np.std(x, ddof=1)) if x.size > 1 else None, float(np.min(x)), float(np.max(x)),
                  (float(ci[0]), float(ci[1])), int(x.size))


def on_grid(traces: Sequence[tuple[Sequence[float], Sequence[float]]], grid: Sequence[float]) -> np.ndarray:
    """(runs, G): each run's best-so-far cost at the times ``grid`` [s] — that of its last sample
    at or before the time (NaN before its first sample; after its last, held at its final value:
    the run is over and returned that)."""
    g = np.asarray(grid, np.float64).reshape(-1)
    out = np.full((len(traces), g.size), np.nan)
    for i, (w, c) in enumerate(traces):
        w = np.asarray(w, np.float64).reshape(-1)
        b = best_so_far(c)
        if w.size == 0:
            continue
        idx = np.searchsorted(w, g, side="right") - 1
        out[i] = np.where(idx >= 0, b[np.maximum(idx, 0)], np.nan)
    return out


def band(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(median, q25, q75)`` over the runs (axis 0) of :func:`on_grid`'s array, per grid time
    (NaN where no run has a sample yet)."""
    v = np.asarray(values, np.float64)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns before the first samples
            return (np.nanmedian(v, axis=0), np.nanquantile(v, 0.25, axis=0), np.nanquantile(v, 0.75, axis=0))
