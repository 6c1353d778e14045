"""Figures of a tuning run: the loss against the optimizer step and against the budget spent
(gradient against random search), the gain trajectories, and the closed loop on a held-out
seed with the initial and the tuned gains.

Inputs are plain data: ``summary`` (the dict written to ``tune.json``: ``history.loss``,
``history.gains`` {dotted path: per-step values}, ``initial``/``tuned``/``random_search``
``.heldout_cost``, ``config.objective.risk``, ``config.train.fresh_seeds``,
``budget.update_over_forward``), ``best_so_far`` (the random search's best cost after each
candidate) and ``traj`` ({"initial": [...], "tuned": [...]}, the recorded signals of the
held-out seed: ``[y(1…K), u(0…K−1)]`` of a SISO loop, or ``[north, east, down, cross_track]``
of a path-following loop).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from mfacjax.figures.common import Progress, draw_path, legend_below, legend_right, new_figure, notify, save

__all__ = ["FILES", "WALLCLOCK_FILE", "best_so_far", "closed_loop", "gains", "loss", "wallclock", "write"]

#: Figure key → file name written by :func:`write`.
FILES = {"loss": "tune_loss.png", "gains": "tune_gains.png", "closed_loop": "tune_closed_loop.png"}
#: the equal-budget comparison of the methods (:func:`wallclock`)
WALLCLOCK_FILE = "tune_wallclock.png"
_RUNS = (("initial", "C0"), ("tuned", "C3"))


def _log_panel(ax: Axes, xlabel: str, ylabel: str, title: str) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    legend_below(ax, ncol=2, offset=0.16)
    ax.set_title(title, fontsize=10)


def loss(summary: Mapping[str, Any], best_so_far: np.ndarray, *, name: str = "") -> Figure:
    """(a) training loss per optimizer step with the held-out costs of the initial, tuned and
    random-search gains; (b) gradient descent against random search at equal budget, in forward
    rollouts of the training batch (one update costs ``budget.update_over_forward``)."""
    h = summary["history"]
    cost = np.asarray(h["loss"], float)
    fig = new_figure((12, 4.8))
    a, b = fig.subplots(1, 2)
    fresh = summary["config"]["train"]["fresh_seeds"]
    a.plot(np.arange(cost.size), cost, "o-", ms=3, label="training loss" + (" (fresh seeds per step)" if fresh else ""))
    for key, c in (("initial", "k"), ("tuned", "C3"), ("random_search", "C2")):
        a.axhline(summary[key]["heldout_cost"], color=c, ls="--", lw=1, label=f"held-out cost, {key.replace('_', ' ')}")
    head = f"{name}: " if name else ""
    _log_panel(
        a,
        "optimizer step",
        "cost J (objective units)",
        f"{head}loss ({summary['config']['objective']['risk']} over seeds)",
    )
    bud = summary["budget"]["update_over_forward"]
    best = np.asarray(best_so_far, float)
    b.plot(np.arange(1, best.size + 1), best, color="C2", label="random search: best so far (train seeds)")
    b.plot(
        np.arange(1, cost.size + 1) * (bud if math.isfinite(bud) else 1.0),
        cost,
        color="C0",
        label="gradient: training loss",
    )
    _log_panel(b, "budget [forward rollouts of the training batch]", "cost J (objective units)",
               f"equal budget (1 update = {bud:.1f} forward rollouts)")
    return fig


def best_so_far(costs: Sequence[float]) -> np.ndarray:
    """The running minimum of ``costs`` (a NaN never lowers it; a leading NaN stays until the first number)."""
    c = np.asarray(costs, float)
    return np.fmin.accumulate(c) if c.size else c


def wallclock(
    summary: Mapping[str, Any], *, name: str = "", budget: str = "", colors: Mapping[str, str] | None = None
) -> Figure:
    """Each method's validation cost against its wall-clock [s] (``methods.<m>.trace``: the
    method's current point at up to 8 times of the run, evaluated afterwards on the validation
    seeds; the last point is the chosen candidate): the best so far (the running minimum of those
    costs, solid; it may lie below the chosen candidate, which is the best of the method's
    shortlist, not of every point it passed) and the current point (faint: it rises at a restart
    or a curriculum switch);
    at the end of the run, its held-out cost with the 95 % confidence interval of the mean; the
    initial gains' held-out cost as a band. ``budget``: the budget per method in words, for the
    title (the caller formats it: this module does not import the tuner); ``colors``: method →
    colour of its curves (the caller passes the method table's, ``mfacjax.tuning.search.COLORS``;
    a method it lacks takes matplotlib's cycle).

    With several runs per method (``methods.<m>.replicates``, ``mfacjax tune --replicates/--starts``):
    the median over the runs of the best-so-far validation cost with its q25–q75 band, the
    target threshold and the time to target (:func:`_replicated`)."""
    fig = new_figure((8.5, 5))
    ax = fig.subplots()
    ini = summary["initial"]
    lo, hi = ini["heldout_ci95"]
    ax.axhspan(lo, hi, color="0.85", label="held-out cost, initial gains (95 % CI)")
    ax.axhline(ini["heldout_cost"], color="k", lw=1)
    head = f"{name}: " if name else ""
    if any(len(e.get("replicates", ())) > 1 for e in summary["methods"].values()):
        _replicated(ax, summary, colors or {})
        ttt = summary["time_to_target"]
        _log_panel(ax, "wall-clock of the method [s] (compilation excluded)", "validation cost J (objective units)",
                   f"{head}{ttt['runs_per_method']} runs per method ({ttt['replicates']} replicates × {ttt['starts']} "
                   "start" + ("s" if ttt["starts"] > 1 else "") + ")" + (f", {budget} each" if budget else ""))
        return fig
    for m, e in summary["methods"].items():
        c = (colors or {}).get(m)
        tr = e["trace"]
        ax.plot(tr["wall_s"], tr["validation_cost"], color=c, lw=0.8, alpha=0.35, marker="o", ms=2.5,
                label=f"{m}: validation cost of its current point")
        ax.step(tr["wall_s"], best_so_far(tr["validation_cost"]), where="post", color=c, lw=1.8,
                label=f"{m}: best so far (validation cost of the sampled points)")
        l2, h2 = e["heldout_ci95"]
        err = [[max(0.0, e["heldout_cost"] - l2)], [max(0.0, h2 - e["heldout_cost"])]]  # float32 cost, float64 CI
        ax.errorbar([e["wall_s"]], [e["heldout_cost"]], yerr=err, color=c,
                    marker="s", ms=7, capsize=4, ls="none", label=f"{m}: held-out cost (95 % CI), {e['wall_s']:.0f} s")
    _log_panel(ax, "wall-clock of the method [s] (compilation excluded)", "cost J (objective units)",
               f"{head}equal budget" + (f", {budget} per method" if budget else ""))
    return fig


def _replicated(ax: Axes, summary: Mapping[str, Any], colors: Mapping[str, str]) -> None:
    """The replicated runs of each method (``methods.<m>.replicates``): the median over the runs
    of the best-so-far validation cost on one time grid, with the band between the quartiles
    (q25–q75), the target threshold, each method's median time to target with its quartiles,
    and the held-out cost over the runs (mean, bar from the lowest to the highest run) at the
    median run's wall-clock."""
    from mfacjax.tuning import replicates as RP

    ttt = summary["time_to_target"]
    end = max(q["trace"][-1][0] for e in summary["methods"].values() for q in e["replicates"] if q["trace"])
    grid = np.linspace(0.0, end, 200)
    ax.axhline(ttt["threshold"], color="0.4", ls="--", lw=1,
               label=f"target: within {100 * ttt['target']:g} % of the lowest final validation cost")
    for m, e in summary["methods"].items():
        c = (colors or {}).get(m)
        runs = e["replicates"]
        vals = RP.on_grid([tuple(zip(*q["trace"])) if q["trace"] else ((), ()) for q in runs], grid)
        med, q25, q75 = RP.band(vals)
        ax.fill_between(grid, q25, q75, color=c, alpha=0.2, step="post", lw=0)
        ax.step(grid, med, where="post", color=c, lw=1.8,
                label=f"{m}: best-so-far validation cost, median of {len(runs)} runs (band: q25–q75)")
        t = e["time_to_target_s"]
        if t["median"] is not None:
            x25, x75 = t["q25"], t["q75"] if t["q75"] is not None else end
            ax.errorbar(
                [t["median"]],
                [ttt["threshold"]],
                xerr=[[t["median"] - x25], [x75 - t["median"]]],
                color=c,
                marker="v",
                ms=7,
                capsize=3,
                ls="none",
                label=f"{m}: time to target, median {t['median']:.1f} s [q25, q75], reached {t['reached']}/{t['runs']}",
            )
        else:
            ax.plot(
                [],
                [],
                " ",
                label=f"{m}: time to target not reached by the median run ({t['reached']}/{t['runs']} reached)",
            )
        h = e["heldout_over_replicates"]
        wall = float(np.median([q["wall_s"] for q in runs]))
        ax.errorbar(
            [wall],
            [h["mean"]],
            yerr=[[max(0.0, h["mean"] - h["min"])], [max(0.0, h["max"] - h["mean"])]],
            color=c,
            marker="s",
            ms=7,
            capsize=4,
            ls="none",
            label=f"{m}: held-out cost, mean of the runs (bar: min–max)",
        )


def _unit(path: str, units: Mapping[str, str] | None) -> str:
    if units and path in units:
        return units[path]
    return "ω0 [rad/s]" if path.endswith("omega0") else "value [-] (dimensionless gain)"


def gains(history: Mapping[str, Sequence], *, name: str = "", units: Mapping[str, str] | None = None) -> Figure:
    """One panel per tuned gain (dotted path): its value against the optimizer step, one line
    per component of a vector gain. ``units``: {path: axis label with unit} (default: ω0 in
    rad/s, any other gain dimensionless)."""
    names = list(history)
    fig = new_figure((max(4.0, 3.4 * len(names)), 3.8))
    axes = fig.subplots(1, max(1, len(names)), squeeze=False)[0]
    for ax, n in zip(axes, names):
        v = np.asarray(history[n], float)
        v = v.reshape(v.shape[0], -1)
        for j in range(v.shape[1]):
            ax.plot(v[:, j], label=f"component {j}" if v.shape[1] > 1 else None)
        ax.set_title(n, fontsize=9)
        ax.set_xlabel("optimizer step")
        ax.set_ylabel(_unit(n, units))
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.grid(alpha=0.3)
        if v.shape[1] > 1:
            legend_below(ax, ncol=2, offset=0.2)
    fig.suptitle(f"{name}: gain trajectories" if name else "gain trajectories")
    return fig


def closed_loop(traj: Mapping[str, Sequence[np.ndarray]], *, reference: np.ndarray | None = None,
                waypoints: np.ndarray | None = None, sample_time: float = 1.0) -> Figure:
    """The held-out seed with the initial and the tuned gains. With ``waypoints`` ((W, 3) north,
    east, down [m]): top view and cross-track error [m] against time [s] (``sample_time`` [s]
    per step); a fifth signal ``active`` (bool per step) ends each trace where the mission ends.
    Otherwise: y(k) against ``reference`` (y*(1…K)), |e(k)| on a log axis, u(k)."""
    if waypoints is not None:
        fig = new_figure((14, 5))
        a, b = fig.subplots(1, 2)
        draw_path(a, waypoints, lw=1, label="path")
        t = np.arange(1, np.asarray(traj["initial"][0]).size + 1) * sample_time
        for key, c in _RUNS:
            n, e, _, xt, *act = (np.asarray(x, float) for x in traj[key])
            keep = act[0].astype(bool) if act else np.ones(t.size, bool)
            a.plot(np.where(keep, e, np.nan), np.where(keep, n, np.nan), color=c, lw=1.2, label=key)
            b.plot(t[keep], xt[keep], color=c, lw=1.2, label=f"cross-track, {key}")
        a.set_xlabel("east [m]")
        a.set_ylabel("north [m]")
        a.set_aspect("equal", adjustable="datalim")
        a.grid(alpha=0.3)
        a.set_title("top view, held-out seed")
        b.set_xlabel("time [s]")
        b.set_ylabel("horizontal distance to the path [m]")
        b.grid(alpha=0.3)
        b.set_title("cross-track error, held-out seed")
        for ax in (a, b):
            legend_right(ax)
        return fig
    if reference is None:
        raise ValueError("closed_loop needs the reference y*(1…K) of a SISO loop, or the waypoints of a path")
    fig = new_figure((12, 8.5))
    a, e_ax, b = fig.subplots(3, 1, sharex=True)
    yref = np.asarray(reference, float).reshape(-1)
    k = np.arange(1, yref.size + 1)
    a.plot(k, yref, "k--", lw=1, label="y*(k)")
    for key, c in _RUNS:
        y, u = np.asarray(traj[key][0], float), np.asarray(traj[key][1], float)
        a.plot(k, y, color=c, lw=1, label=f"y(k), {key}")
        e_ax.semilogy(k, np.abs(yref - y) + 1e-12, color=c, lw=0.8, label=f"|e(k)|, {key}")
        b.plot(k - 1, u, color=c, lw=1, label=f"u(k), {key}")
    a.set_ylabel("output y [-]")
    e_ax.set_ylabel("|y*(k) − y(k)| [-]")
    b.set_ylabel("input u [-]")
    b.set_xlabel(f"step k (T = {sample_time:g})")
    for ax in (a, e_ax, b):
        ax.grid(alpha=0.3)
        legend_right(ax)
    a.set_title("closed loop on a held-out seed (disturbance, noise, perturbed plant): initial vs tuned gains")
    return fig


def write(
    summary: Mapping[str, Any],
    best_so_far: np.ndarray,
    traj: Mapping[str, Sequence[np.ndarray]],
    out: str | Path,
    *,
    name: str = "",
    reference: np.ndarray | None = None,
    waypoints: np.ndarray | None = None,
    sample_time: float = 1.0,
    units: Mapping[str, str] | None = None,
    progress: Progress = None,
    dpi: int = 120,
) -> list[Path]:
    """Draw and save the three tuning figures into ``out`` (:data:`FILES`); ``progress(key)``
    is called before each. Returns the paths in that order."""
    out = Path(out)
    draw = {"loss": lambda: loss(summary, best_so_far, name=name),
            "gains": lambda: gains(summary["history"]["gains"], name=name, units=units),
            "closed_loop": lambda: closed_loop(traj, reference=reference, waypoints=waypoints, sample_time=sample_time)}
    paths = []
    for key, make in draw.items():
        notify(progress, key)
        paths.append(save(make(), out / FILES[key], dpi=dpi))
    return paths
