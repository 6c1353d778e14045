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
    """C2: the heading observer's estimate against the true data-model residual (one held-out
    seed, κ = 1), the per-seed correlation of the two, and the paired heading-RMSE differences
    κ = 1 − κ = 0."""
    fig = new_figure((14.0, 4.2))
    ax1, ax2, ax3 = fig.subplots(1, 3, gridspec_kw={"width_ratios": [2.0, 1.0, 1.2]})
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
    ax1.set_title("held-out seed 0, estimate applied (κ = 1)", fontsize=9)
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
    ax2.set_title("C2a: estimation", fontsize=9)
    ax2.grid(alpha=0.3)
    both = np.asarray(arrays["valid_kappa1"], bool) & np.asarray(arrays["valid_kappa0"], bool)
    paired_panel(ax3, arrays["heading_rmse_kappa1"], arrays["heading_rmse_kappa0"], both,
                 label="C2b: heading RMSE, κ = 1 − κ = 0", unit="deg")
    fig.suptitle("C2: IESO on the single loop S with a 3° rudder bias and a yaw moment N_d(s)")
    fig.tight_layout()
    return fig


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
