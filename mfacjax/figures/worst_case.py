"""Figures of the worst-case searches (:mod:`mfacjax.robustness.worst_case`).

Input: a ``WorstCase`` result, read through its fields only: ``disturbance`` (the worst found:
(K,) input disturbance, or the parameter point), ``random_worst_disturbance``,
``random_costs`` (cost of each random draw, ``+inf`` for a failed run), ``random_draws`` and
``iterates`` (parameter searches), ``history`` (cost along the ascent), ``cost``, ``status``,
``energy``, ``nominal_cost``, ``budget`` (``grad_over_forward``, optional ``starts``) and
``config`` (``metric``; ``parameters``: {name: (lo, hi)}).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from mfacjax.base import STATUS_NAMES
from mfacjax.figures.common import legend_below, new_figure, save

__all__ = ["disturbance", "parameters"]


def _budget_panel(b: Axes, result: Any, what: str) -> None:
    """Cost reached against budget spent (forward-rollout equivalents): ascent against random. A
    failed run (cost ``+inf``) is drawn on a line above the finite costs, labelled."""
    ratio = result.budget["grad_over_forward"]
    starts = result.budget.get("starts", 0)
    finite = np.concatenate(
        [result.history[np.isfinite(result.history)], result.random_costs[np.isfinite(result.random_costs)]]
    )
    top = (1.08 * finite.max() if finite.size and finite.max() > 0 else 1.0)

    def shown(v):
        return np.where(np.isposinf(v), top, np.where(np.isfinite(v), v, -np.inf))

    hist = np.maximum.accumulate(shown(result.history))
    if starts:
        hist = np.maximum(hist, np.max(shown(result.random_costs[:starts])))
    b.step(starts + ratio * np.arange(1, hist.size + 1), hist, where="post", color="C3",
           label="ascent: worst so far" + (f" (after {starts} random starts)" if starts else ""))
    rnd = np.maximum.accumulate(shown(result.random_costs))
    b.step(np.arange(1, rnd.size + 1), rnd, where="post", color="0.4", label="random: worst draw so far")
    if np.isposinf(result.history).any() or np.isposinf(result.random_costs).any():
        b.axhline(top, color="C3", ls="--", lw=0.8, label="a run that fails (cost = ∞)")
    if np.isfinite(result.nominal_cost):
        b.axhline(result.nominal_cost, color="k", ls=":", lw=0.8, label="nominal")
    metric = result.config["metric"]
    b.set_xlabel(f"budget [forward-rollout equivalents; 1 gradient = {ratio:.1f}]")
    b.set_ylabel(f"{what} {metric}")
    b.set_title(f"(b) {metric} reached at equal budget")
    legend_below(b, ncol=2)


def _finish(fig: Figure, a: Axes, b: Axes, result: Any, what: str, path: Any, dpi: int) -> Figure:
    """Panel (b), grids, and the atomic PNG write (the figure stays open: it is returned)."""
    _budget_panel(b, result, what)
    for ax in (a, b):
        ax.grid(alpha=0.3)
    if path is not None:
        save(fig, Path(path), close=False, dpi=dpi)
    return fig


def disturbance(result: Any, *, T: float = 1.0, u_label: str = "u", window: tuple[int, int] | None = None,
                path: Any = None, dpi: int = 120) -> Figure:
    """(a) the worst input disturbance found and the worst random one against time, over the
    steps ``window`` (default: the 80 steps in the middle of the horizon, so that
    sample-to-sample changes stay visible); (b) the cost reached against the budget spent, in
    forward-rollout equivalents (ascent: best iterate so far, each gradient counted at its
    measured cost; random: worst draw so far). Written atomically to ``path`` (PNG) when given."""
    K = result.disturbance.shape[0]
    k0, k1 = window if window is not None else (max(0, K // 2 - 40), min(K, K // 2 + 40))
    t = np.arange(k0, k1) * T
    fig = new_figure((12, 4.8))
    a, b = fig.subplots(1, 2)
    a.plot(
        t,
        result.random_worst_disturbance[k0:k1],
        ".-",
        color="0.6",
        lw=0.8,
        ms=3,
        label=f"worst of {result.random_costs.size} random",
    )
    a.plot(t, result.disturbance[k0:k1], ".-", color="C3", lw=1.0, ms=3, label="gradient ascent")
    a.set_xlabel("step k" if T == 1.0 else "time [s]")
    a.set_ylabel(f"input disturbance d_u(k) [units of {u_label}]")
    a.set_title(f"(a) worst input disturbance (Σ d_u² ≤ {result.energy:g}), steps {k0}–{k1 - 1}")
    legend_below(a, ncol=2)
    return _finish(fig, a, b, result, "tracking", path, dpi)


def parameters(result: Any, *, labels: Mapping[str, str] | None = None, path: Any = None, dpi: int = 120) -> Figure:
    """(a) the random draws in the plane of the first two parameters coloured by cost (× failed
    runs), the ascent's iterates and the worst point found (one parameter: cost against it);
    (b) the cost reached against the budget spent. Written atomically to ``path`` (PNG)."""
    names = list(result.config["parameters"])
    labels = labels or {}
    fig = new_figure((12, 5.2))
    a, b = fig.subplots(1, 2)
    X = result.random_draws
    ok = np.isfinite(result.random_costs)
    x = X[:, 0]
    y = X[:, 1] if X.shape[1] > 1 else result.random_costs
    sc = a.scatter(x[ok], y[ok], c=result.random_costs[ok], s=18, cmap="viridis", label=f"{X.shape[0]} random draws")
    if (~ok).any():
        a.scatter(x[~ok], y[~ok], marker="x", color="C3", s=24, label=f"failed ({int((~ok).sum())})")
    if X.shape[1] > 1:
        fig.colorbar(sc, ax=a, label=result.config["metric"])
        it = result.iterates
        a.plot(it[:, 0], it[:, 1], ".-", color="C1", lw=1, ms=4, label="ascent iterates")
        found = (f"worst found: {result.cost:.4g}" if np.isfinite(result.cost)
                 else f"worst found: the run fails ({STATUS_NAMES.get(result.status, result.status)})")
        a.plot(*result.disturbance[:2], "*", color="C3", ms=14, mec="k", label=found)
    a.set_xlabel(labels.get(names[0], names[0]))
    a.set_ylabel(labels.get(names[1], names[1]) if X.shape[1] > 1 else result.config["metric"])
    lo_hi = result.config["parameters"]
    a.set_xlim(*lo_hi[names[0]])
    if X.shape[1] > 1:
        a.set_ylim(*lo_hi[names[1]])
    a.set_title("(a) cost over the parameter box")
    legend_below(a, ncol=2)
    return _finish(fig, a, b, result, "cost", path, dpi)
