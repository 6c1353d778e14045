"""Figures of the claims study (``mfacjax claims``), one per claim, from plain arrays.

Every figure ends in the same panel (:func:`paired_panel`): the per-key paired differences
``a_i − b_i`` on the held-out keys valid in both arms (one dot per key, sorted), their mean and
its 95 % t-interval (:mod:`mfacjax.stats`), and the zero line the verdict is read against.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from mfacjax import stats
from mfacjax.figures.common import mask_after, new_figure

_COLORS = ("#d62728", "#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")


def paired_panel(ax: Axes, a: np.ndarray, b: np.ndarray, valid: np.ndarray | None, *, label: str, unit: str = "") -> None:
    """Per-key paired differences ``a − b`` (sorted dots), their mean and 95 % t-interval, 0."""
    d, _ = stats.paired_differences(a, b, valid, valid)
    m, lo, hi = stats.t_interval(d)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.plot(np.arange(d.size), np.sort(d), "o", ms=3, color="#555555", label="per seed (sorted)")
    if np.isfinite(lo):
        ax.axhspan(lo, hi, color="#d62728", alpha=0.2, label=f"95 % CI [{lo:.3g}, {hi:.3g}]")
    ax.axhline(m, color="#d62728", lw=1.5, label=f"mean {m:.3g}")
    ax.set_xlabel(f"held-out seed (sorted by difference), n = {d.size}")
    ax.set_ylabel(f"paired difference{f' [{unit}]' if unit else ''}")
    ax.set_title(label, fontsize=9)
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)


def _valid_pair(arrays: Mapping[str, np.ndarray], x: str, y: str) -> np.ndarray:
    return np.asarray(arrays[f"valid_{x}"], bool) & np.asarray(arrays[f"valid_{y}"], bool)


def schemes(arrays: Mapping[str, np.ndarray], names: Sequence[str], labels: Mapping[str, str], *, other: str,
            metric: str) -> Figure:
    """C1: mean |e(k)| over the held-out seeds per scheme, the per-seed metric of each scheme, and
    the paired differences ``names[0] − other``."""
    fig = new_figure((13.0, 4.0))
    ax1, ax2, ax3 = fig.subplots(1, 3)
    for i, n in enumerate(names):
        e = np.asarray(arrays[f"abs_e_{n}"])
        ok = np.asarray(arrays[f"valid_{n}"], bool)
        if ok.any():
            ax1.semilogy(np.nanmean(e[ok], axis=0), color=_COLORS[i], lw=1, label=labels[n])
        v = np.asarray(arrays[f"rmse_{n}"])
        ax2.plot(np.full(int(ok.sum()), i) + np.linspace(-0.2, 0.2, int(ok.sum())), v[ok], "o", ms=3, color=_COLORS[i])
    ax1.set_xlabel("k")
    ax1.set_ylabel("mean |e(k)| over held-out seeds")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    ax2.set_xticks(range(len(names)), [labels[n] for n in names])
    ax2.set_ylabel(metric)
    ax2.grid(alpha=0.3)
    first = names[0]
    paired_panel(ax3, arrays[f"rmse_{first}"], arrays[f"rmse_{other}"], _valid_pair(arrays, first, other),
                 label=f"{metric}: {labels[first]} − {labels[other]}")
    fig.suptitle(f"C1: {labels[first]} against {labels[other]} (each tuned by the same budget); paired per held-out seed")
    fig.tight_layout()
    return fig


def _first_corner(wp: np.ndarray) -> np.ndarray:
    """The first waypoint where the horizontal course turns by more than 45° (else the last)."""
    d = np.diff(wp[:, :2], axis=0)
    ang = np.arctan2(d[:, 1], d[:, 0])
    keep = np.linalg.norm(d, axis=1) > 1e-9
    turn = np.abs(np.angle(np.exp(1j * np.diff(ang))))
    for i, t in enumerate(turn):
        if keep[i] and keep[i + 1] and t > np.pi / 4:
            return wp[i + 1]
    return wp[-1]


def corners(arrays: Mapping[str, np.ndarray], labels: Mapping[str, str]) -> Figure:
    """C6: the paths near the first corner (every held-out seed, thin), the per-seed corner
    deviation of each arm and the paired differences (first arm − second)."""
    names = list(labels)
    fig = new_figure((13.0, 4.2))
    ax1, ax2, ax3 = fig.subplots(1, 3)
    wp = np.asarray(arrays["waypoints"])
    ax1.plot(wp[:, 1], wp[:, 0], "k--", lw=1, label="waypoints")
    for i, n in enumerate(names):
        north = mask_after(np.asarray(arrays[f"north_{n}"], float), arrays.get(f"k_fail_{n}"))
        east = mask_after(np.asarray(arrays[f"east_{n}"], float), arrays.get(f"k_fail_{n}"))
        for j in range(north.shape[0]):
            ax1.plot(east[j], north[j], color=_COLORS[i], lw=0.5, alpha=0.5, label=labels[n] if j == 0 else None)
        v, ok = np.asarray(arrays[f"corner_{n}"]), np.asarray(arrays[f"valid_{n}"], bool)
        ax2.plot(np.full(int(ok.sum()), i) + np.linspace(-0.2, 0.2, int(ok.sum())), v[ok], "o", ms=3, color=_COLORS[i])
    c = _first_corner(wp)
    ax1.set_xlim(c[1] - 60, c[1] + 60)
    ax1.set_ylim(c[0] - 60, c[0] + 60)
    ax1.set_aspect("equal")
    ax1.set_xlabel("east [m]")
    ax1.set_ylabel("north [m]")
    ax1.set_title("near the first corner, every held-out seed", fontsize=9)
    ax1.legend(fontsize=7)
    ax2.set_xticks(range(len(names)), [labels[n] for n in names])
    ax2.set_ylabel("corner deviation [m]")
    ax2.grid(alpha=0.3)
    paired_panel(ax3, arrays[f"corner_{names[0]}"], arrays[f"corner_{names[1]}"], _valid_pair(arrays, *names[:2]),
                 label=f"corner deviation: {labels[names[0]]} − {labels[names[1]]}", unit="m")
    fig.suptitle("C6: sharp 90° corners; paired per held-out seed")
    fig.tight_layout()
    return fig


def learning(arrays: Mapping[str, np.ndarray], labels: Mapping[str, str], *, metric: str, unit: str = "") -> Figure:
    """C3: per-trial curves (mean and 95 % t-interval over the keys valid in every trial) of every
    arm, and the paired differences last trial − first trial of the first arm."""
    names = list(labels)
    fig = new_figure((11.0, 4.2))
    ax1, ax2 = fig.subplots(1, 2)
    for i, n in enumerate(names):
        per, ok = np.asarray(arrays[f"per_trial_{n}"]), np.asarray(arrays[f"valid_{n}"], bool)
        ci = np.array([stats.t_interval(per[ok, j]) for j in range(per.shape[1])])
        j = np.arange(1, per.shape[1] + 1)
        ax1.plot(j, ci[:, 0], "o-", color=_COLORS[i], label=f"{labels[n]} (n = {int(ok.sum())})")
        ax1.fill_between(j, ci[:, 1], ci[:, 2], color=_COLORS[i], alpha=0.2)
    ax1.set_xlabel("trial j")
    ax1.set_xticks(np.arange(1, per.shape[1] + 1))
    ax1.set_ylabel(metric)
    ax1.set_title("mean and 95 % t-interval over the seeds valid in every trial", fontsize=9)
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3)
    per, ok = np.asarray(arrays[f"per_trial_{names[0]}"]), np.asarray(arrays[f"valid_{names[0]}"], bool)
    paired_panel(ax2, per[:, -1], per[:, 0], ok, label=f"{labels[names[0]]}: {metric}, trial {per.shape[1]} − trial 1", unit=unit)
    fig.suptitle("C3: learning over repeated trials; paired per held-out seed")
    fig.tight_layout()
    return fig


def observer(arrays: Mapping[str, np.ndarray]) -> Figure:
    """C2 (E-B). Top: the heading observer's estimate against the true data-model residual (one
    held-out seed, κ = 1), the per-seed correlation of the two (C2a), and the paired heading-RMSE
    differences κ = 1 − κ = 0 (C2b). Bottom, when the arrays hold the grid (:func:`observer_grid`):
    heading RMSE and ``corr(f̂, r)`` per observer × ω0 × κ (mean and 95 % t-interval over the valid
    keys; the no-observer arm a band), the paired κ = 1 − κ = 0 heading-RMSE effect per (observer,
    ω0), and the observer's noise budget."""
    grid = _grid_tags(arrays)
    fig = new_figure((16.0, 8.4) if grid else (14.0, 4.2))
    gs = fig.add_gridspec(2 if grid else 1, 4, width_ratios=[1.0, 1.0, 1.0, 1.0])
    ax1 = fig.add_subplot(gs[0, :2])
    ax2, ax3 = fig.add_subplot(gs[0, 2]), fig.add_subplot(gs[0, 3])
    t = np.asarray(arrays["t_kappa1"])
    T = float(t[1] - t[0]) if t.size > 1 else 1.0
    r = np.asarray(arrays["residual_kappa1"])[0]
    ax1.plot(t, np.degrees(r), color="#7f7f7f", lw=0.5, label="true residual r(k)")
    ax1.plot(t, np.degrees(T * np.asarray(arrays["f_hat_kappa1"])[0]), color="#d62728", lw=1.0, label="estimate T f̂(k)")
    lim = np.nanquantile(np.abs(np.degrees(r)), 0.995) * 1.5
    if np.isfinite(lim) and lim > 0:
        ax1.set_ylim(-lim, lim)
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("heading, per step [deg]")
    ax1.set_title("IESO, held-out seed 0, estimate applied (κ = 1)", fontsize=9)
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3)
    c, ok = np.asarray(arrays["corr_kappa1"]), np.asarray(arrays["valid_kappa1"], bool)
    m, lo, hi = stats.t_interval(c[ok & np.isfinite(c)])
    ax2.plot(np.zeros(int(ok.sum())) + np.linspace(-0.2, 0.2, int(ok.sum())), c[ok], "o", ms=3, color="#d62728")
    ax2.axhline(0.0, color="k", lw=0.8)
    if np.isfinite(lo):
        ax2.axhspan(lo, hi, color="#d62728", alpha=0.2, label=f"mean {m:.3g}, 95 % CI [{lo:.3g}, {hi:.3g}]")
        ax2.legend(fontsize=7)
    ax2.set_xticks([])
    ax2.set_ylabel("corr(f̂, r) per seed")
    ax2.set_title("C2a: estimation (IESO, κ = 1)", fontsize=9)
    ax2.grid(alpha=0.3)
    both = np.asarray(arrays["valid_kappa1"], bool) & np.asarray(arrays["valid_kappa0"], bool)
    paired_panel(ax3, arrays["heading_rmse_kappa1"], arrays["heading_rmse_kappa0"], both,
                 label="C2b: heading RMSE, κ = 1 − κ = 0 (IESO)", unit="deg")
    if grid:
        observer_grid(arrays, [fig.add_subplot(gs[1, i]) for i in range(4)], grid)
    fig.suptitle("C2 (E-B): observers on the single loop S with a 3° rudder bias and a yaw moment N_d(s); "
                 "every arm on the same held-out seeds")
    fig.tight_layout()
    return fig


_OBS_STYLE = {"ieso": ("IESO", "#d62728"), "gao": ("Gao ESO", "#8c564b")}
_BUDGET = ("all_on", "sensor_noise_off", "waves_off", "current_off", "all_off")


def _grid_tags(arrays: Mapping[str, np.ndarray]) -> list[tuple[str, float, float]]:
    """The grid arms ``(observer, κ, ω0)`` whose arrays are present (``valid_<obs>_k<κ>_w<ω0>``)."""
    import re

    out = []
    for key in arrays:
        if (mt := re.fullmatch(r"valid_(ieso|gao)_k([0-9.]+)_w([0-9.]+)", key)) is not None:
            out.append((mt.group(1), float(mt.group(2)), float(mt.group(3))))
    return sorted(out)


def _ci_of(x: np.ndarray, ok: np.ndarray) -> tuple[float, float, float]:
    x = np.asarray(x, float)[np.asarray(ok, bool)]
    return stats.t_interval(x[np.isfinite(x)])


def observer_grid(arrays: Mapping[str, np.ndarray], axes: Sequence[Axes], grid: Sequence[tuple[str, float, float]]) -> None:
    """E-B's grid on four axes: heading RMSE and heading ``corr(f̂, r)`` per ω0 for each observer and
    κ (κ = 0 open, κ = 1 filled markers; the no-observer arm a grey band), the paired
    κ = 1 − κ = 0 heading-RMSE effect per (observer, ω0), and the noise budget (std of ``T f̂`` and
    of ``r`` with each source off)."""
    ax_h, ax_c, ax_k, ax_n = axes
    omegas = sorted({w for _, _, w in grid})
    x_of = {w: i for i, w in enumerate(omegas)}
    tag = lambda o, k, w: f"{o}_k{k:g}_w{w:g}"  # noqa: E731
    if "valid_none" in arrays:
        m, lo, hi = _ci_of(arrays["heading_none"], arrays["valid_none"])
        ax_h.axhspan(lo, hi, color="#7f7f7f", alpha=0.25)
        ax_h.axhline(m, color="#7f7f7f", lw=1.0, label=f"no observer (FFDL): {m:.3g}")
    for j, (obs, (name, color)) in enumerate(_OBS_STYLE.items()):
        for kappa, fill in ((0.0, "none"), (1.0, color)):
            ws = [w for o, k, w in grid if o == obs and k == kappa]
            if not ws:
                continue
            dx = (j - 0.5) * 0.24 + (kappa - 0.5) * 0.1
            for ax, key in ((ax_h, "heading"), (ax_c, "corr")):
                ci = np.array([_ci_of(arrays[f"{key}_{tag(obs, kappa, w)}"], arrays[f"valid_{tag(obs, kappa, w)}"]) for w in ws])
                xs = np.array([x_of[w] for w in ws]) + dx
                ax.errorbar(xs, ci[:, 0], yerr=[ci[:, 0] - ci[:, 1], ci[:, 2] - ci[:, 0]], fmt="o", mfc=fill, mec=color,
                            color=color, ms=5, capsize=2, label=f"{name}, κ = {kappa:g}")
            if obs == "gao" and all(f"corr_own_{tag(obs, kappa, w)}" in arrays for w in ws):  # against its own model
                ci = np.array([_ci_of(arrays[f"corr_own_{tag(obs, kappa, w)}"], arrays[f"valid_{tag(obs, kappa, w)}"]) for w in ws])
                ax_c.errorbar(xs + 0.05, ci[:, 0], yerr=[ci[:, 0] - ci[:, 1], ci[:, 2] - ci[:, 0]], fmt="D", mfc=fill, mec=color,
                              color=color, ms=4, capsize=2, alpha=0.7, label=f"{name}, κ = {kappa:g}, vs its own model")
        ws = [w for o, k, w in grid if o == obs and k == 1.0 and (obs, 0.0, w) in grid]
        eff = []
        for w in ws:
            a, b = tag(obs, 1.0, w), tag(obs, 0.0, w)
            ok = np.asarray(arrays[f"valid_{a}"], bool) & np.asarray(arrays[f"valid_{b}"], bool)
            d, _ = stats.paired_differences(arrays[f"heading_{a}"], arrays[f"heading_{b}"], ok, ok)
            eff.append(stats.t_interval(d))
        if eff:
            e = np.array(eff)
            xs = np.array([x_of[w] for w in ws]) + (j - 0.5) * 0.2
            ax_k.errorbar(xs, e[:, 0], yerr=[e[:, 0] - e[:, 1], e[:, 2] - e[:, 0]], fmt="s", color=color, ms=5, capsize=2,
                          label=name)
    for ax, ylab, title in ((ax_h, "heading RMSE [deg]", "tracking: mean and 95 % CI"),
                            (ax_c, "corr(f̂, r), heading", "estimation: mean and 95 % CI"),
                            (ax_k, "heading RMSE, κ = 1 − κ = 0 [deg]", "compensation: paired effect and 95 % CI")):
        ax.set_xticks(range(len(omegas)), [f"{w:g}" for w in omegas])
        ax.set_xlim(-0.5, len(omegas) - 0.5)
        ax.set_xlabel("observer bandwidth ω0 [rad/s]")
        ax.set_ylabel(ylab)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=2 if ax is not ax_k else 1, loc="upper center")
    for ax in (ax_h, ax_c):  # head room for the legends above the markers
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + 0.45 * (hi - lo))
    ax_c.axhline(0.0, color="k", lw=0.8)
    ax_k.axhline(0.0, color="k", lw=0.8)
    present = [b for b in _BUDGET if f"budget_f_std_{b}" in arrays]
    if present:
        t = np.asarray(arrays["t_kappa1"])
        T = float(t[1] - t[0]) if t.size > 1 else 1.0
        fs = [np.degrees(T * _ci_of(arrays[f"budget_f_std_{b}"], arrays[f"budget_valid_{b}"])[0]) for b in present]
        rs = [np.degrees(_ci_of(arrays[f"budget_r_std_{b}"], arrays[f"budget_valid_{b}"])[0]) for b in present]
        x = np.arange(len(present))
        ax_n.bar(x - 0.2, fs, 0.4, color="#d62728", label="std of T f̂ (IESO, κ = 1)")
        ax_n.bar(x + 0.2, rs, 0.4, color="#7f7f7f", label="std of the residual r")
        for i, b in enumerate(present):
            if f"budget_corr_{b}" in arrays:
                c = _ci_of(arrays[f"budget_corr_{b}"], arrays[f"budget_valid_{b}"])[0]
                ax_n.annotate(f"corr {c:.2f}", (i, max(fs[i], rs[i])), textcoords="offset points", xytext=(0, 3),
                              ha="center", fontsize=7)
        ax_n.set_xticks(x, [b.replace("_", " ").replace("sensor noise", "noise") for b in present], rotation=20, fontsize=7)
        ax_n.set_ylabel("per step [deg] (mean over seeds)")
        ax_n.set_title("noise budget: each source switched off", fontsize=9)
        ax_n.set_ylim(0.0, 1.5 * max(max(fs), max(rs)))
        ax_n.legend(fontsize=7, loc="upper center", ncol=2)
        ax_n.grid(alpha=0.3, axis="y")
    else:
        ax_n.set_axis_off()


def _mean_of(ax: Axes, t: np.ndarray, x: np.ndarray, k_fail: np.ndarray | None, color: str, label: str, ls: str = "-") -> None:
    """The mean over the seeds valid (finite, before their failure) at each sample."""
    x = mask_after(np.asarray(x, float), k_fail)
    n = np.sum(np.isfinite(x), axis=0)
    mean = np.where(n > 0, np.sum(np.where(np.isfinite(x), x, 0.0), axis=0) / np.maximum(n, 1), np.nan)
    ax.plot(t, mean, color=color, ls=ls, lw=1.0, label=label)


def architecture(arrays: Mapping[str, np.ndarray], labels: Mapping[str, str]) -> Figure:
    """C4: the mean |heading error| of M and S over the mission (nominal), the 5° band, and the
    paired differences of the time spent outside it."""
    fig = new_figure((12.0, 4.2))
    ax1, ax2 = fig.subplots(1, 2, gridspec_kw={"width_ratios": [2.0, 1.0]})
    for i, a in enumerate(("M", "S")):
        _mean_of(ax1, arrays[f"t_{a}_nominal"], np.degrees(np.abs(arrays[f"heading_error_{a}_nominal"])),
                 arrays.get(f"k_fail_{a}_nominal"), _COLORS[i], f"{a}: {labels[a]}")
    ax1.axhline(5.0, color="k", lw=0.8, ls="--", label="5° band")
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("mean |heading error| over held-out seeds [deg]")
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3)
    both = np.asarray(arrays["valid_M"], bool) & np.asarray(arrays["valid_S"], bool)
    paired_panel(ax2, arrays["band_M"], arrays["band_S"], both, label="time outside ±5°, M − S", unit="s")
    fig.suptitle("C4: multi closed loop M against single loop S (nominal mission); paired per held-out seed")
    fig.tight_layout()
    return fig


def jumps(arrays: Mapping[str, np.ndarray], labels: Mapping[str, str]) -> Figure:
    """C5: the mean cross-track error of M and S with and without the jump (the jump time
    marked), and the paired differences of the jump effects Δm_M − Δm_S."""
    fig = new_figure((12.0, 4.2))
    ax1, ax2 = fig.subplots(1, 2, gridspec_kw={"width_ratios": [2.0, 1.0]})
    for i, a in enumerate(("M", "S")):
        for tag, ls in (("nominal", ":"), ("jump", "-")):
            _mean_of(ax1, arrays[f"t_{a}_{tag}"], np.abs(arrays[f"cross_track_{a}_{tag}"]), arrays.get(f"k_fail_{a}_{tag}"),
                     _COLORS[i], f"{a} {tag}", ls)
    ax1.axvline(float(arrays["t_jump"]), color="k", lw=0.8, ls="--", label="jump")
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("mean cross-track error over held-out seeds [m]")
    ax1.legend(fontsize=7, ncol=2)
    ax1.grid(alpha=0.3)
    both = np.asarray(arrays["valid_dm_M"], bool) & np.asarray(arrays["valid_dm_S"], bool)
    paired_panel(ax2, arrays["dm_M"], arrays["dm_S"], both, label="Δm = RMSE(jump) − RMSE(none): M − S", unit="m")
    fig.suptitle(f"C5: rudder lift slope × 0.7 from t = {float(arrays['t_jump']):g} s; {labels['M']} in M and S")
    fig.tight_layout()
    return fig
