"""Figures of the AUV scenario Lv.2: figure 6 (3-D trajectories, attitude, rates, body
velocities), the top view with the depth profile, and the per-trial learning curve.

Input: ``runs``, per controller name its :class:`mfacjax.studies.lv2.Lv2Run` (what the Lv.2
study keeps; a saved one: ``StudyResult.load(dir).data.runs``):

    ``trajectory``  :class:`~mfacjax.studies.lv2.Trajectory` of the last trial, each (B, K):
                    ``t`` [s], ``north``, ``east``, ``down`` [m], ``roll``, ``pitch``, ``yaw``
                    [rad], ``p``, ``q``, ``r`` [rad/s], ``u``, ``v``, ``w`` [m/s],
                    ``theta_ref``, ``psi_ref`` [rad], ``depth_error`` [m] (used: the path depth
                    is ``down − depth_error``);
    ``status``, ``k_fail``  (B, J) per seed and trial;
    ``metrics``     {name: (B, J)}; the learning curve reads ``metric`` (default
                    ``cross_track_rmse`` [m]).

Every band follows :data:`mfacjax.figures.common.BAND_RULE`; the samples of a seed from its
``k_fail`` (last trial) on are masked everywhere, the 3-D and top-view tracks included.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from mfacjax.figures.common import (
    BAND_RULE,
    draw_path,
    Progress,
    Styles,
    draw_band,
    legend_right,
    limit_to_bands,
    mask_after,
    new_figure,
    notify,
    save,
    seed_band,
    style,
)

__all__ = ["FILES", "LAUNCH_S", "figure6", "learning", "title_note", "topview_depth", "write"]

#: The launch (from rest, at the surface, in the waves) is left out of the time panels' y-range.
LAUNCH_S = 15.0
#: Figure key → file name written by :func:`write`.
FILES = {"figure6": "lv2_figure6.png", "topview": "lv2_topview_depth.png", "learning": "lv2_learning.png"}
_DEG = 180.0 / math.pi


def title_note(seeds: int, trials: int) -> str:
    """What the figures show, in words (seeds, trial, band rule)."""
    tr = (
        "trial 1"
        if trials == 1
        else f"trial {trials} of {trials} (after {trials - 1} learning trial{'s' if trials > 2 else ''})"
    )
    return f"{seeds} seeds, {tr}; {BAND_RULE}"


def _masked(r: Any, key: str) -> np.ndarray:
    """``(B, K)`` signal ``key`` (a :class:`~mfacjax.studies.lv2.Trajectory` field) of the last
    trial of run ``r``, NaN from each seed's failure on."""
    return mask_after(getattr(r.trajectory, key), np.asarray(r.k_fail).reshape(np.shape(r.k_fail)[0], -1)[:, -1])


class _Look(NamedTuple):
    """How one controller is drawn: ``label``, ``color``, line style ``ls`` (:func:`style`)."""

    label: str
    color: Any
    ls: Any


def _styles(runs: Mapping[str, Any], styles: Styles | None) -> dict[str, _Look]:
    return {name: _Look(**style(name, styles, i)) for i, name in enumerate(runs)}


def _unwrapped(x: np.ndarray) -> np.ndarray:
    """Unwrap an angle over time; masked samples (NaN, at the end of a run) stay NaN."""
    return np.where(np.isnan(x), np.nan, np.unwrap(np.nan_to_num(x), axis=1))


def _tracks(ax, runs, st, keys, *, lw: float) -> None:
    """One thin line per seed (the first drawn darker), masked after the seed's failure."""
    for name, r in runs.items():
        xs = [_masked(r, k) for k in keys]
        for i in range(xs[0].shape[0]):
            ax.plot(*(x[i] for x in xs), color=st[name].color, lw=lw, ls=st[name].ls, alpha=0.9 if i == 0 else 0.35,
                    label=st[name].label if i == 0 else None)


def figure6(runs: Mapping[str, Any], *, waypoints: Any, styles: Styles | None = None, note: str = "") -> Figure:
    """Figure 6: (a) 3-D tracks of every seed and the waypoint path; (b) roll φ, pitch θ, yaw ψ
    [deg] with the references θ_R, ψ_R; (c) rates p, q, r [deg/s]; (d) body velocities u, v, w
    [m/s], each against time [s] as the seed band per controller. The time panels' y-range
    leaves out the launch (t < :data:`LAUNCH_S`) when it would flatten the rest (said on the
    panel). One legend for the whole figure, below the panels."""
    st = _styles(runs, styles)
    fig = new_figure((17, 10.5))
    gs = fig.add_gridspec(3, 4, width_ratios=(2.0, 1, 1, 1), wspace=0.08)
    ax3 = fig.add_subplot(gs[:, 0], projection="3d")
    draw_path(ax3, waypoints, dims=(1, 0, 2))
    _tracks(ax3, runs, st, ("east", "north", "down"), lw=0.6)
    ax3.set_xlabel("east [m]")
    ax3.set_ylabel("north [m]")
    ax3.set_zlabel("depth [m]", labelpad=2)
    ax3.set_box_aspect((1.0, 1.0, 0.6), zoom=1.05)
    ax3.invert_zaxis()
    ax3.set_title("(a) 3-D tracks of every seed and the reference")
    groups = (("(b) attitude", (("roll", "φ [deg]", _DEG), ("pitch", "θ [deg]", _DEG), ("yaw", "ψ [deg]", _DEG))),
              ("(c) angular rates", (("p", "p [deg/s]", _DEG), ("q", "q [deg/s]", _DEG), ("r", "r [deg/s]", _DEG))),
              ("(d) body velocities", (("u", "u [m/s]", 1.0), ("v", "v [m/s]", 1.0), ("w", "w [m/s]", 1.0))))
    first = next(iter(runs))
    ref_line = None
    for col, (title, sigs) in enumerate(groups, start=1):
        for row, (key, ylabel, scale) in enumerate(sigs):
            ax = fig.add_subplot(gs[row, col])
            bands, t = [], None
            for name, r in runs.items():
                t = np.asarray(r.trajectory.t[0], float)
                x = _masked(r, key)
                band = seed_band((_unwrapped(x) if key == "yaw" else x) * scale)
                draw_band(ax, t, band, color=st[name].color, ls=st[name].ls, label=st[name].label)
                bands.append(band)
            extra = []
            if key in ("pitch", "yaw"):
                ref = _masked(runs[first], "theta_ref" if key == "pitch" else "psi_ref")
                ref = (_unwrapped(ref) if key == "yaw" else ref)[0] * _DEG
                (ref_line,) = ax.plot(t, ref, color="k", lw=0.8, ls="--", zorder=4)
                extra.append(ref)
            limit_to_bands(ax, t, bands, after=LAUNCH_S, extra=extra, note=f"launch (t < {LAUNCH_S:.0f} s) clipped")
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(title)
            if row == 2:
                ax.set_xlabel("time [s]")
    # proxies: the legend shows each controller's line as drawn in the time panels, not the
    # faint per-seed tracks
    handles = [Line2D([], [], color="k", ls="--", lw=1.5), Line2D([], [], color="k", ls="none", marker="o", ms=4)]
    labels = ["reference path", "waypoints"]
    for name in runs:
        handles.append(Line2D([], [], color=st[name].color, ls=st[name].ls, lw=2.0))
        labels.append(st[name].label)
    if ref_line is not None:
        handles.append(ref_line)
        labels.append(f"references θ_R, ψ_R (seed 0, {st[first].label})")
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(handles), 6), fontsize=9, frameon=False)
    fig.suptitle("Figure 6 — Lv.2" + (f": {note}" if note else ""))
    return fig


def topview_depth(runs: Mapping[str, Any], *, waypoints: Any, styles: Styles | None = None, note: str = "") -> Figure:
    """Top view (north over east [m], every seed, equal axes) and the depth [m] against time [s]
    as the seed band per controller with the path depth of seed 0 (depth axis pointing down)."""
    st = _styles(runs, styles)
    fig = new_figure((15, 5.5))
    a, b = fig.subplots(1, 2, width_ratios=(1, 1.3))
    draw_path(a, waypoints)
    _tracks(a, runs, st, ("east", "north"), lw=0.7)
    a.set_aspect("equal")
    a.set_xlabel("east [m]")
    a.set_ylabel("north [m]")
    a.set_title("top view, every seed")
    a.grid(alpha=0.3)
    for name, r in runs.items():
        draw_band(b, r.trajectory.t[0], seed_band(_masked(r, "down")), color=st[name].color, ls=st[name].ls,
                  label=st[name].label)
    r0 = runs[next(iter(runs))]
    ref = _masked(r0, "down") - _masked(r0, "depth_error")
    b.plot(r0.trajectory.t[0], ref[0], "k--", lw=1.0, label="path depth (seed 0)")
    b.invert_yaxis()
    b.set_xlabel("time [s]")
    b.set_ylabel("depth [m]")
    b.set_title("depth profile")
    b.grid(alpha=0.3)
    legend_right(b)
    fig.suptitle("Lv.2 top view and depth" + (f": {note}" if note else ""))
    return fig


def learning(runs: Mapping[str, Any], *, styles: Styles | None = None, metric: str = "cross_track_rmse") -> Figure:
    """Cross-track RMSE [m] (the runs' metric ``metric``) per trial j = 1…J over the seeds valid in
    *every* trial (the same set in each, so the curve shows learning, not a changing set): mean
    with markers and p05–p95."""
    st = _styles(runs, styles)
    fig = new_figure((8.5, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    J = 1
    for i, (name, r) in enumerate(runs.items()):
        x = np.array(r.metrics[metric], dtype=float)
        J = x.shape[1]
        every = np.all(np.asarray(r.status) == 0, axis=1)
        x[~every] = np.nan
        dodge = 0.05 * (i - (len(runs) - 1) / 2)  # side by side, so that the bars do not hide each other
        draw_band(ax, np.arange(1, J + 1) + dodge, seed_band(x), color=st[name].color, ls=st[name].ls, marker="o",
                  bars=True, label=f"{st[name].label} ({int(every.sum())} seeds)")
    ax.set_xlabel("trial j (same path, same current; new waves and noise)")
    ax.set_ylabel("cross-track RMSE [m]")
    ax.set_xticks(np.arange(1, J + 1))
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        legend_right(ax)
    else:
        ax.text(0.5, 0.5, "no seed valid in every trial", transform=ax.transAxes, ha="center", va="center")
    ax.set_title("Per-trial cross-track RMSE over the seeds valid in every trial: mean, p05–p95 bars", fontsize=10)
    return fig


def write(runs: Mapping[str, Any], out: str | Path, *, waypoints: np.ndarray, seeds: int, trials: int,
          styles: Styles | None = None, progress: Progress = None, dpi: int = 120) -> dict[str, Path]:
    """Draw and save the three Lv.2 figures into ``out`` (:data:`FILES`); ``progress(key)`` is
    called before each. Returns ``{key: path}``."""
    out = Path(out)
    note = title_note(seeds, trials)
    draw = {"figure6": lambda: figure6(runs, waypoints=waypoints, styles=styles, note=note),
            "topview": lambda: topview_depth(runs, waypoints=waypoints, styles=styles, note=note),
            "learning": lambda: learning(runs, styles=styles)}
    paths = {}
    for key, make in draw.items():
        notify(progress, key)
        paths[key] = save(make(), out / FILES[key], dpi=dpi)
    return paths
