"""Figures of a streamed Monte Carlo run: the per-seed distribution of a metric, robustness
maps over a sweep, and one replayed seed.

Inputs are the run's typed arrays (:class:`mfacjax.studies.montecarlo.MonteCarloArrays`, e.g.
``StudyResult.load(dir).data``): ``runs`` — per controller a batch with ``metrics`` (metric →
(P, N) per sweep point and seed), ``status`` (P, N; 0 = valid) and ``k_fail``; ``sweep`` — with
``values`` (P, D), ``paths`` (D,) the names of the swept parameters and ``nominal`` (D,). A
renamed field fails where the record is built, not here at draw time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from mfacjax.figures.common import Styles, draw_path, legend_right, new_figure, style
from mfacjax.sim.summary import cvar, wilson_interval

__all__ = ["histogram", "nominal_point", "replay", "robustness_map"]


def nominal_point(sweep: Any) -> int:
    """The sweep point nearest the nominal parameters (``sweep.nominal``), each axis scaled by
    its range; 0 without a sweep."""
    pts, nom = np.asarray(sweep.values, float), sweep.nominal
    if pts.ndim < 2 or pts.shape[1] == 0 or nom is None:
        return 0
    span = np.ptp(pts, axis=0)
    return int(np.argmin(np.sum(((pts - np.asarray(nom, float)) / np.where(span > 0, span, 1.0)) ** 2, axis=1)))


def _sweep_names(sweep: Any, names: Sequence[str] | None) -> list[str]:
    if names is not None:
        return list(names)
    return [str(x) for x in np.asarray(sweep.paths).reshape(-1)]


def _digits(rel: float) -> int:
    """Enough digits that p50 and max read differently when the seeds barely differ."""
    return int(min(9, max(4, 2 + math.ceil(-math.log10(rel))))) if rel >= 1e-6 else 4


def histogram(
    runs: Mapping[str, Any],
    sweep: Any,
    point: int | None = None,
    *,
    controllers: Sequence[str],
    metric: str,
    metric_label: str | None = None,
    styles: Styles | None = None,
    sweep_names: Sequence[str] | None = None,
    name: str = "",
) -> Figure:
    """Per controller: histogram of ``metric`` over the valid seeds of sweep point ``point``
    (log counts when a bin holds more than 100), with p50, p95, p99, CVaR₀.₉₅ and the max marked
    and the tail p95…max shaded; seeds and failures in the panel title. ``point=None``: the
    point nearest the nominal parameters (:func:`nominal_point`).

    Args:
        runs: controller → its batch (``metrics``, ``status``: (P, N)); ``sweep``: ``values``, ``paths``, ``nominal``.
        controllers: controller names, one panel each.
        metric: the metric's key; ``metric_label``: the x-axis label with its unit.
        styles: ``{c: {"label": …}}`` for the panel titles.
        sweep_names: names of the swept parameters (default ``sweep.paths``).
        name: the scenario's name, in the title.
    """
    if point is None:
        point = nominal_point(sweep)
    n = len(controllers)
    fig = new_figure((max(8.0, 6.8 * n), 4.4))
    axes = fig.subplots(1, n, squeeze=False)[0]
    for i, (ax, c) in enumerate(zip(axes, controllers)):
        st = np.asarray(runs[c].status)[point]
        v = np.asarray(runs[c].metrics[metric][point], float)[st == 0]
        v = v[np.isfinite(v)]
        if v.size:
            lo, hi = float(v.min()), float(v.max())
            q = np.quantile(v, (0.5, 0.95, 0.99))
            rel = (hi - lo) / max(abs(float(q[0])), 1e-300)
            if rel < 1e-6:  # (numerically) identical runs, e.g. noise-free: one bar on a readable axis
                c0, w = float(q[0]), max(abs(float(q[0])) * 1e-3, 1e-12)
                ax.bar([c0], [v.size], width=0.2 * w, color="0.6")
                ax.set_xlim(c0 - w, c0 + w)
                ax.set_title(f"all {v.size} valid seeds within {hi - lo:.2g} of {c0:.6g}", loc="left", fontsize=8)
            else:
                counts, _, _ = ax.hist(v, bins=min(100, max(10, int(np.sqrt(v.size)))), range=(lo, hi), color="0.6")
                if counts.max() > 100:  # a log axis shows the tail bins of a large batch
                    ax.set_yscale("log")
            digits = _digits(rel)
            for x, lab, col in ((q[0], "p50", "k"), (q[1], "p95", "tab:orange"), (q[2], "p99", "tab:red"),
                                (cvar(v, 0.95), "CVaR$_{0.95}$", "tab:purple"), (v.max(), "max", "tab:blue")):
                ax.axvline(x, color=col, lw=1.2, ls="--" if lab != "p50" else "-", label=f"{lab} = {x:.{digits}g}")
            ax.axvspan(q[1], v.max(), color="tab:red", alpha=0.08, lw=0, label="tail p95…max")
            ax.ticklabel_format(axis="x", useOffset=False)  # an offset label would overprint the axis label
            from matplotlib.ticker import MaxNLocator

            ax.xaxis.set_major_locator(MaxNLocator(5))
            legend_right(ax)
        else:
            ax.text(0.5, 0.5, "no valid seed", transform=ax.transAxes, ha="center", va="center")
        ax.set_xlabel(metric_label or metric)
        ax.set_ylabel("seeds per bin")
        ax.set_title(f"{style(c, styles, i)['label']}: {st.size} seeds, {int(np.sum(st != 0))} failed", fontsize=10)
    pt = np.asarray(sweep.values)[point]
    where = ", ".join(f"{s} = {x:.3g}" for s, x in zip(_sweep_names(sweep, sweep_names), pt))
    head = f"{name}: " if name else ""
    fig.suptitle(
        f"{head}per-seed {metric} over the valid seeds" + (f"\npoint {point}: {where}" if where else ""), fontsize=10
    )
    return fig


def _norm(z: np.ndarray, probability: bool):
    """Colour scale: [0, max(P)] for a probability; logarithmic for a metric spanning > 10×
    (a few surviving seeds near the failure boundary would wash out the rest of a linear map)."""
    from matplotlib.colors import LogNorm, Normalize

    if probability:
        return Normalize(0.0, max(1e-3, float(np.nanmax(z))))
    f = z[np.isfinite(z)]
    if f.size and f.min() > 0 and f.max() > 10 * f.min():
        return LogNorm(f.min(), f.max())
    return Normalize(float(f.min()) if f.size else 0.0, float(f.max()) if f.size else 1.0)


def _edges(v) -> np.ndarray:
    v = np.asarray(v, float)
    if v.size == 1:
        return np.asarray([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def _point_stat(v: np.ndarray, ok: np.ndarray, stat: str) -> np.ndarray:
    vals = np.full(v.shape[0], np.nan)
    for p in range(v.shape[0]):
        if ok[p].any():
            vals[p] = v[p][ok[p]].mean() if stat == "mean" else np.quantile(v[p][ok[p]], 0.95)
    return vals


def robustness_map(
    runs: Mapping[str, Any],
    sweep: Any,
    *,
    controllers: Sequence[str],
    metric: str,
    stat: str = "mean",
    grid: Sequence[Sequence[float]] | None = None,
    axis_labels: Sequence[str] | None = None,
    metric_label: str | None = None,
    styles: Styles | None = None,
    name: str = "",
) -> Figure:
    """Robustness maps, one row per controller: ``stat`` (``mean`` or ``p95``) of ``metric``
    over the valid seeds, and the failure probability, per sweep point. ``grid`` (the values of
    the two swept axes when the points are their full grid, first axis slowest): heat maps
    with the value written in each cell; one swept axis: curves, the failure probability with
    its 95 % Wilson band; otherwise a scatter over the first two axes.

    Args:
        runs, sweep: as :func:`histogram`.
        axis_labels: per swept axis, its label with unit (default ``sweep.paths``).
        metric_label: the metric's colour-bar / axis label with its unit.
    """
    if stat not in ("mean", "p95"):
        raise ValueError(f"stat must be 'mean' or 'p95', got {stat!r}")
    pts = np.asarray(sweep.values, float)
    labels = _sweep_names(sweep, axis_labels)
    d = pts.shape[1]
    labels += [f"axis {i}" for i in range(len(labels), d)]
    mlabel = metric_label or metric
    n = len(controllers)
    fig = new_figure((12, 4.2 * n))
    axes = fig.subplots(n, 2, squeeze=False)
    seeds = 0
    for i, (row, c) in enumerate(zip(axes, controllers)):
        st = np.asarray(runs[c].status)
        seeds = st.shape[1]
        v = np.asarray(runs[c].metrics[metric], float)
        vals = _point_stat(v, (st == 0) & np.isfinite(v), stat)
        pf = np.mean(st != 0, axis=1)
        lab = style(c, styles, i)["label"]
        for ax, z, title, cmap in ((row[0], vals, f"{lab}: {stat} {metric} (valid seeds)", "viridis"),
                                   (row[1], pf, f"{lab}: failure probability", "magma_r")):
            is_p = z is pf
            if grid is not None and d == 2:
                xs_, ys_ = (np.asarray(g, float) for g in grid)
                Z = z.reshape(len(xs_), len(ys_)).T
                norm = _norm(z, is_p)
                im = ax.pcolormesh(_edges(xs_), _edges(ys_), Z, cmap=cmap, shading="flat", norm=norm)
                for a, x in enumerate(xs_):
                    for b, y in enumerate(ys_):
                        zz = Z[b, a]
                        dark = np.isfinite(zz) and (norm(zz) > 0.5 if is_p else norm(zz) < 0.6)
                        ax.text(x, y, "all\nfailed" if not np.isfinite(zz) else f"{zz:.3g}", ha="center", va="center",
                                fontsize=7, color="w" if dark else "k")
                fig.colorbar(im, ax=ax, label="P(failure)" if is_p else mlabel)
                ax.set_xlabel(labels[0])
                ax.set_ylabel(labels[1])
            elif d == 1:
                x = pts[:, 0]
                if not is_p:
                    ax.plot(x, z, "o-")
                    for xf in x[~np.isfinite(z)]:  # no valid seed: no value, but say so
                        ax.axvline(xf, color="0.7", lw=6, alpha=0.5)
                        ax.text(xf, 0.5, "all failed", rotation=90, ha="center", va="center", fontsize=8,
                                transform=ax.get_xaxis_transform())
                    ax.set_ylabel(mlabel)
                    if np.isfinite(z).any() and type(_norm(z, False)).__name__ == "LogNorm":
                        ax.set_yscale("log")
                else:
                    ci = np.asarray([wilson_interval(int(k), seeds) for k in np.sum(st != 0, axis=1)])
                    ax.plot(x, z, "o-", color="tab:red", label="P(failure)")
                    ax.fill_between(x, ci[:, 0], ci[:, 1], color="tab:red", alpha=0.2, label="95 % Wilson interval")
                    ax.set_ylabel("P(failure)")
                    legend_right(ax)
                ax.set_xlabel(labels[0])
                span = np.ptp(x) if x.size > 1 else 1.0
                ax.set_xlim(x.min() - 0.05 * span, x.max() + 0.05 * span)
            else:
                sc = ax.scatter(pts[:, 0], pts[:, 1] if d > 1 else np.zeros(len(pts)), c=z, cmap=cmap, s=40,
                                norm=_norm(z, is_p), plotnonfinite=True)
                fig.colorbar(sc, ax=ax, label="P(failure)" if is_p else mlabel)
                ax.set_xlabel(labels[0])
                ax.set_ylabel(labels[1] if d > 1 else "")
            ax.set_title(title, fontsize=10)
    head = f"{name}: " if name else ""
    fig.suptitle(f"{head}robustness map, {seeds} seeds per point", fontsize=11)
    return fig


def replay(
    result: Any,
    *,
    title: str,
    reference: np.ndarray | None = None,
    waypoints: np.ndarray | None = None,
    status_names: Mapping[int, str] | None = None,
) -> Figure:
    """One replayed seed (``result``: a :class:`mfacjax.sim.Result` of one run with its
    trajectory). With ``waypoints`` ((W, 3) north, east, down [m]): the top view against the
    waypoint path and the depth [m] against time [s] (trajectory fields ``north``, ``east``,
    ``down``, ``t``). Otherwise: y(k) against the reference y*(k) and u(k) (fields ``y_next``,
    ``u``); ``reference`` is y*(0…K) (its first sample, y*(0), is not drawn) or y*(1…K).
    The run's status is added to ``title``."""
    from mfacjax.base import STATUS_NAMES

    o = result.trajectory
    code = int(np.asarray(result.status).reshape(-1)[0])
    title = f"{title}, status {(status_names or STATUS_NAMES).get(code, code)}"
    fig = new_figure((12, 4.8) if waypoints is not None else (10, 6.2))
    if waypoints is not None:
        a, b = fig.subplots(1, 2)
        draw_path(a, waypoints, lw=1)
        a.plot(np.asarray(o.east)[0], np.asarray(o.north)[0], lw=1, label="vehicle")
        a.set_xlabel("east [m]")
        a.set_ylabel("north [m]")
        a.set_aspect("equal", adjustable="datalim")
        a.grid(alpha=0.3)
        legend_right(a)
        b.plot(np.asarray(o.t)[0], np.asarray(o.down)[0], lw=1)
        b.invert_yaxis()
        b.set_xlabel("time [s]")
        b.set_ylabel("depth [m]")
        b.grid(alpha=0.3)
    else:
        y = np.asarray(o.y_next)[0]
        k = np.arange(1, y.size + 1)
        a, b = fig.subplots(2, 1, sharex=True)
        if reference is not None:
            ref = np.asarray(reference, float).reshape(-1)
            ref = ref[1:] if ref.size == y.size + 1 else ref
            a.plot(k, ref, "k--", lw=1, label="y*(k)")
        a.plot(k, y, lw=1, label="y(k)")
        a.set_ylabel("output y")
        a.grid(alpha=0.3)
        legend_right(a)
        b.plot(k - 1, np.asarray(o.u)[0], lw=1)
        b.set_ylabel("input u(k)")
        b.set_xlabel("step k")
        b.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    return fig
