"""Figures of the claims study (``mfacjax claims``), one per claim, from the typed records of its
experiments (the per-key arrays of each arm, by field).

Every figure ends in the same panel (:func:`paired_panel`): the per-key paired differences
``a_i − b_i`` on the held-out keys valid in both arms (one dot per key, sorted), their mean and
its 95 % t-interval (:mod:`mfacjax.stats`), and the zero line the verdict is read against.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from mfacjax import stats
from mfacjax.figures.common import mask_after, new_figure

_COLORS = ("#d62728", "#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")


def paired_panel(
    ax: Axes, a: np.ndarray, b: np.ndarray, valid: np.ndarray | None, *, label: str, unit: str = ""
) -> None:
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


def schemes(
    runs: Mapping[str, Any], names: Sequence[str], labels: Mapping[str, str], *, other: str, metric: str
) -> Figure:
    """C1: mean |e(k)| over the held-out seeds per scheme, the per-seed metric of each scheme, and
    the paired differences ``names[0] − other`` (``runs``: scheme →
    :class:`~mfacjax.studies.claims.benchmark.SchemeRun`)."""
    fig = new_figure((13.0, 4.0))
    ax1, ax2, ax3 = fig.subplots(1, 3)
    for i, n in enumerate(names):
        r = runs[n]
        e = np.asarray(r.abs_e)
        ok = np.asarray(r.valid, bool)
        if ok.any():
            ax1.semilogy(np.nanmean(e[ok], axis=0), color=_COLORS[i], lw=1, label=labels[n])
        v = np.asarray(r.rmse)
        ax2.plot(np.full(int(ok.sum()), i) + np.linspace(-0.2, 0.2, int(ok.sum())), v[ok], "o", ms=3, color=_COLORS[i])
    ax1.set_xlabel("k")
    ax1.set_ylabel("mean |e(k)| over held-out seeds")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    ax2.set_xticks(range(len(names)), [labels[n] for n in names])
    ax2.set_ylabel(metric)
    ax2.grid(alpha=0.3)
    a, b = runs[names[0]], runs[other]
    paired_panel(ax3, a.rmse, b.rmse, np.asarray(a.valid, bool) & np.asarray(b.valid, bool),
                 label=f"{metric}: {labels[names[0]]} − {labels[other]}")
    fig.suptitle(
        f"C1: {labels[names[0]]} against {labels[other]} (each tuned by the same budget); paired per held-out seed"
    )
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


def corners(arrays: Any, labels: Mapping[str, str]) -> Figure:
    """C6: the paths near the first corner (every held-out seed, thin), the per-seed corner
    deviation of each arm and the paired differences (first arm − second) (``arrays``:
    :class:`~mfacjax.studies.claims.corners.CornerArrays`; ``labels``: controller → label, in order)."""
    names = list(labels)
    fig = new_figure((13.0, 4.2))
    ax1, ax2, ax3 = fig.subplots(1, 3)
    wp = np.asarray(arrays.waypoints)
    ax1.plot(wp[:, 1], wp[:, 0], "k--", lw=1, label="waypoints")
    for i, n in enumerate(names):
        r = arrays.runs[n]
        north = mask_after(np.asarray(r.north, float), r.k_fail)
        east = mask_after(np.asarray(r.east, float), r.k_fail)
        for j in range(north.shape[0]):
            ax1.plot(east[j], north[j], color=_COLORS[i], lw=0.5, alpha=0.5, label=labels[n] if j == 0 else None)
        v, ok = np.asarray(r.corner), np.asarray(r.valid, bool)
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
    a, b = arrays.runs[names[0]], arrays.runs[names[1]]
    paired_panel(ax3, a.corner, b.corner, np.asarray(a.valid, bool) & np.asarray(b.valid, bool),
                 label=f"corner deviation: {labels[names[0]]} − {labels[names[1]]}", unit="m")
    fig.suptitle("C6: sharp 90° corners; paired per held-out seed")
    fig.tight_layout()
    return fig


#: colour of each learning in the C3 figure (the same in every controller's panel)
_LEARNING_COLORS = {"none": "#7f7f7f", "ieso": "#d62728", "ieso_iter": "#ff7f0e", "ilc": "#1f77b4", "mfailc": "#2ca02c"}


def learning(runs: Mapping[str, Any], labels: Mapping[str, str], *, metric: str, unit: str = "",
             groups: Mapping[str, Sequence[str]] | None = None, versus: Mapping[str, str] | None = None,
             learnings: Mapping[str, Any] | None = None) -> Figure:
    """C3: per-trial curves (mean and 95 % t-interval over the keys valid in every trial) of every
    arm (``runs``: arm name → :class:`~mfacjax.studies.claims.learning.TrialRun`), one panel per
    group (``groups``: panel title → its arms, e.g. a controller's arms with the current kept, and
    those with the current redrawn; one panel when ``None``), each learning arm's trial-``J`` error
    against its controller's ``none`` arm (``versus``: arm → baseline arm; paired mean and 95 %
    interval), and the paired differences last trial − first trial of the first arm (the claim's).
    ``learnings``: arm name → :class:`~mfacjax.studies.claims.arms.LearningArm` (its colour by
    learning, dashed when the current is redrawn; parsed from the name when not given)."""
    from mfacjax.studies.claims.arms import LearningArm

    names = list(labels)
    arms = {n: (learnings or {}).get(n) or LearningArm.parse(n) for n in names}
    groups = {"": names} if groups is None else dict(groups)
    versus = dict(versus or {})
    n_panels = len(groups) + (1 if versus else 0) + 1
    ncols = min(3, n_panels)
    nrows = -(-n_panels // ncols)
    fig = new_figure((4.6 * ncols, 3.7 * nrows))
    axes = np.atleast_1d(fig.subplots(nrows, ncols)).reshape(-1)
    J = np.asarray(runs[names[0]].per_trial).shape[1]
    for ax, (group, members) in zip(axes, groups.items()):
        for i, n in enumerate(members):
            _trial_curve(ax, runs[n], arms[n], J, i)
        ax.set_xlabel("trial j")
        ax.set_xticks(np.arange(1, J + 1))
        ax.set_ylabel(metric)
        ax.set_title(f"{group}: mean and 95 % CI" if group else "mean and 95 % CI", fontsize=9)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    k = len(groups)
    if versus:
        _versus_panel(axes[k], runs, arms, versus, J, unit)
        k += 1
    first = runs[names[0]]
    per, ok = np.asarray(first.per_trial), np.asarray(first.valid, bool)
    paired_panel(axes[k], per[:, -1], per[:, 0], ok, label=f"C3, {labels[names[0]]}: trial {J} − trial 1", unit=unit)
    for ax in axes[k + 1:]:
        ax.set_visible(False)
    fig.suptitle("C3: learning over repeated trials (cross-track RMSE per trial); paired per held-out seed")
    return fig


def _how(arm: Any) -> str:
    """An arm's learning as the legends write it (``ilc``, ``ilc+redrawn``)."""
    return arm.learning + ("+redrawn" if arm.redrawn else "")


def _trial_curve(ax: Axes, run: Any, arm: Any, J: int, i: int) -> None:
    """One arm's per-trial mean and 95 % t-interval (colour by learning, dashed: current redrawn)."""
    per, ok = np.asarray(run.per_trial), np.asarray(run.valid, bool)
    ci = np.array([stats.t_interval(per[ok, j]) for j in range(J)])
    color = _LEARNING_COLORS.get(arm.learning, _COLORS[i % len(_COLORS)])
    j = np.arange(1, J + 1)
    ax.plot(j, ci[:, 0], "s--" if arm.redrawn else "o-", ms=3, color=color, label=f"{_how(arm)} (n = {int(ok.sum())})")
    ax.fill_between(j, ci[:, 1], ci[:, 2], color=color, alpha=0.2)


def _versus_panel(ax: Axes, runs: Mapping[str, Any], arms: Mapping[str, Any], versus: Mapping[str, str], J: int,
                  unit: str) -> None:
    """Each learning arm's trial-``J`` error minus its ``none`` arm's, paired: mean and 95 % CI."""
    rows = list(versus.items())
    for y, (arm, base) in enumerate(rows):
        a, b = runs[arm], runs[base]
        ok = np.asarray(a.valid, bool) & np.asarray(b.valid, bool)
        d, _ = stats.paired_differences(np.asarray(a.per_trial)[:, -1], np.asarray(b.per_trial)[:, -1], ok, ok)
        m, lo, hi = stats.t_interval(d)
        color = _LEARNING_COLORS.get(arms[arm].learning, "k")
        ax.errorbar([m], [y], xerr=[[m - lo], [hi - m]] if np.isfinite(lo) else None, fmt="o", color=color, capsize=3)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_yticks(range(len(rows)), [a for a, _ in rows], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel(f"trial {J}: arm − its controller's none arm{f' [{unit}]' if unit else ''}")
    ax.set_title("effect of learning beyond trial-to-trial noise (mean, 95 % CI)", fontsize=9)
    ax.grid(alpha=0.3)


def observer(arrays: Any, arms: Sequence[Any]) -> Figure:
    """C2 (E-B) from :class:`~mfacjax.studies.claims.observer.ObserverArrays` and the grid's arms
    (:class:`~mfacjax.studies.claims.observer.Arm`). Top: the heading observer's estimate against
    the true data-model residual (one held-out seed, κ = 1), C2a's per-seed statistic
    ``corr(T Δf̂, Δr)`` with the disturbance and its control at each κ, and the paired heading-RMSE
    differences κ = 1 − κ = 0 on the single loop (C2b-S-k1). Bottom, when the grid has
    observer arms (:func:`observer_grid`): heading RMSE and ``corr(f̂, r)`` per observer × ω0 × κ
    (mean and 95 % t-interval over the valid keys; the no-observer arm a band), the paired
    κ = 1 − κ = 0 heading-RMSE effect per (observer, ω0), and the observer's noise budget."""
    grid = sorted((a.observer, a.kappa, a.omega0) for a in arms if a.observer in _OBS_STYLE and a.tag in arrays.grid)
    # the arms name themselves (Arm.tag): the figure looks their results up by that name
    tags = {(a.observer, a.kappa, a.omega0): a.tag for a in arms}
    tags["none"] = next((a.tag for a in arms if a.observer == "none"), "none")
    fig = new_figure((16.0, 8.4) if grid else (14.0, 4.2))
    gs = fig.add_gridspec(2 if grid else 1, 4, width_ratios=[1.0, 1.0, 1.0, 1.0])
    ax1 = fig.add_subplot(gs[0, :2])
    ax2, ax3 = fig.add_subplot(gs[0, 2]), fig.add_subplot(gs[0, 3])
    on, off = arrays.grid[arrays.on], arrays.grid[arrays.off]
    t = np.asarray(on.t)
    T = float(t[1] - t[0]) if t.size > 1 else 1.0
    r = np.asarray(on.residual)[0]
    ax1.plot(t, np.degrees(r), color="#7f7f7f", lw=0.5, label="true residual r(k)")
    ax1.plot(t, np.degrees(T * np.asarray(on.f_hat)[0]), color="#d62728", lw=1.0, label="estimate T f̂(k)")
    lim = np.nanquantile(np.abs(np.degrees(r)), 0.995) * 1.5
    if np.isfinite(lim) and lim > 0:
        ax1.set_ylim(-lim, lim)
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("heading, per step [deg]")
    ax1.set_title("IESO, held-out seed 0, estimate applied (κ = 1)", fontsize=9)
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3)
    for i, (kname, x) in enumerate(sorted(arrays.attribution.items())):
        for j, (c, ok, lab) in enumerate(((x.corr, x.valid, "with the disturbance"),
                                          (x.control, x.valid_control, "control (disturbance off, two draws)"))):
            c, ok = np.asarray(c, float), np.asarray(ok, bool) & np.isfinite(np.asarray(c, float))
            pos = 2 * i + j
            ax2.plot(np.full(int(ok.sum()), pos) + np.linspace(-0.2, 0.2, int(ok.sum())), c[ok], "o", ms=3,
                     color="#d62728" if j == 0 else "#7f7f7f", label=lab if i == 0 else None)
            m, lo, hi = stats.t_interval(c[ok], warn_few=False)
            if np.isfinite(lo):
                ax2.plot([pos - 0.3, pos + 0.3], [m, m], color="k", lw=1.5)
                ax2.fill_between([pos - 0.3, pos + 0.3], lo, hi, color="k", alpha=0.15)
    names = sorted(arrays.attribution)
    ax2.set_xticks([2 * i + 0.5 for i in range(len(names))], names, fontsize=8)
    ax2.axhline(0.0, color="k", lw=0.8)
    for y in (-0.1, 0.1):
        ax2.axhline(y, color="k", lw=0.5, ls=":")
    ax2.legend(fontsize=7)
    ax2.set_ylabel("corr(T Δf̂, Δr) per seed")
    ax2.set_title("C2a: disturbance-attributable f̂\n(mean, 95 % CI; δ ±0.1 dotted)", fontsize=9)
    ax2.grid(alpha=0.3)
    both = np.asarray(on.ok, bool) & np.asarray(off.ok, bool)
    paired_panel(ax3, on.heading, off.heading, both,
                 label="C2b-S-k1 (secondary): heading RMSE,\nκ = 1 − κ = 0 (IESO, S)", unit="deg")
    if grid:
        observer_grid(arrays, [fig.add_subplot(gs[1, i]) for i in range(4)], grid, tags)
    fig.suptitle("C2 (E-B): observers on the single loop S with a 3° rudder bias and a yaw moment N_d(s); "
                 "every arm on the same held-out seeds")
    fig.tight_layout()
    return fig


_OBS_STYLE = {"ieso": ("IESO", "#d62728"), "gao": ("Gao ESO", "#8c564b")}
#: the architectures of an E-C pair, multi loop first (the fields of its arrays and labels)
_ARCHS = ("M", "S")


def _ci_of(x: np.ndarray, ok: np.ndarray) -> tuple[float, float, float]:
    """(mean, lo, hi) over the finite values where ``ok`` (NaN where a value cannot be formed)."""
    from mfacjax.studies.claims.records import interval

    r = interval(x, ok)
    return tuple(np.nan if v is None else v for v in (r.mean, r.lo, r.hi))


def observer_grid(arrays: Any, axes: Sequence[Axes], grid: Sequence[tuple[str, float, float]],
                  tags: Mapping[Any, str]) -> None:
    """E-B's grid on four axes: heading RMSE and heading ``corr(f̂, r)`` per ω0 for each observer and
    κ (κ = 0 open, κ = 1 filled markers; the no-observer arm a grey band), the paired
    κ = 1 − κ = 0 heading-RMSE effect per (observer, ω0), and the noise budget (std of ``T f̂`` and
    of ``r`` with each source off); ``grid``: the observer arms ``(observer, κ, ω0)``; ``tags``: each
    arm's name in ``arrays.grid`` by ``(observer, κ, ω0)``, the no-observer arm's under ``"none"``."""
    ax_h, ax_c, ax_k, ax_n = axes
    omegas = sorted({w for _, _, w in grid})
    x_of = {w: i for i, w in enumerate(omegas)}
    res = arrays.grid
    none = res.get(tags["none"])
    if none is not None:
        m, lo, hi = _ci_of(none.heading, none.ok)
        ax_h.axhspan(lo, hi, color="#7f7f7f", alpha=0.25)
        ax_h.axhline(m, color="#7f7f7f", lw=1.0, label=f"no observer (FFDL): {m:.3g}")
    for j, (obs, (name, color)) in enumerate(_OBS_STYLE.items()):
        for kappa, fill in ((0.0, "none"), (1.0, color)):
            ws = [w for o, k, w in grid if o == obs and k == kappa]
            if not ws:
                continue
            dx = (j - 0.5) * 0.24 + (kappa - 0.5) * 0.1
            runs = [res[tags[(obs, kappa, w)]] for w in ws]
            xs = np.array([x_of[w] for w in ws]) + dx
            for ax, field in ((ax_h, "heading"), (ax_c, "corr")):
                ci = np.array([_ci_of(getattr(r, field), r.ok) for r in runs])
                ax.errorbar(xs, ci[:, 0], yerr=[ci[:, 0] - ci[:, 1], ci[:, 2] - ci[:, 0]], fmt="o", mfc=fill, mec=color,
                            color=color, ms=5, capsize=2, label=f"{name}, κ = {kappa:g}")
            if obs == "gao":  # against its own model
                ci = np.array([_ci_of(r.corr_own, r.ok) for r in runs])
                ax_c.errorbar(
                    xs + 0.05,
                    ci[:, 0],
                    yerr=[ci[:, 0] - ci[:, 1], ci[:, 2] - ci[:, 0]],
                    fmt="D",
                    mfc=fill,
                    mec=color,
                    color=color,
                    ms=4,
                    capsize=2,
                    alpha=0.7,
                    label=f"{name}, κ = {kappa:g}, vs its own model",
                )
        ws = [w for o, k, w in grid if o == obs and k == 1.0 and (obs, 0.0, w) in grid]
        eff = []
        for w in ws:
            a, b = res[tags[(obs, 1.0, w)]], res[tags[(obs, 0.0, w)]]
            ok = np.asarray(a.ok, bool) & np.asarray(b.ok, bool)
            d, _ = stats.paired_differences(a.heading, b.heading, ok, ok)
            eff.append(stats.t_interval(d))
        if eff:
            e = np.array(eff)
            xs = np.array([x_of[w] for w in ws]) + (j - 0.5) * 0.2
            ax_k.errorbar(
                xs,
                e[:, 0],
                yerr=[e[:, 0] - e[:, 1], e[:, 2] - e[:, 0]],
                fmt="s",
                color=color,
                ms=5,
                capsize=2,
                label=name,
            )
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
    budget = arrays.budget
    if budget:
        t = np.asarray(res[arrays.on].t)
        T = float(t[1] - t[0]) if t.size > 1 else 1.0
        names = list(budget)
        fs = [np.degrees(T * _ci_of(r.f_std, r.ok)[0]) for r in budget.values()]
        rs = [np.degrees(_ci_of(r.r_std, r.ok)[0]) for r in budget.values()]
        x = np.arange(len(names))
        ax_n.bar(x - 0.2, fs, 0.4, color="#d62728", label="std of T f̂ (IESO, κ = 1)")
        ax_n.bar(x + 0.2, rs, 0.4, color="#7f7f7f", label="std of the residual r")
        for i, r in enumerate(budget.values()):
            c = _ci_of(r.corr, r.ok)[0]
            ax_n.annotate(f"corr {c:.2f}", (i, max(fs[i], rs[i])), textcoords="offset points", xytext=(0, 3),
                          ha="center", fontsize=7)
        ax_n.set_xticks(x, [b.replace("sensor noise", "noise") for b in names], rotation=20, fontsize=7)
        ax_n.set_ylabel("per step [deg] (mean over seeds)")
        ax_n.set_title("noise budget: each source switched off", fontsize=9)
        ax_n.set_ylim(0.0, 1.5 * max(max(fs), max(rs)))
        ax_n.legend(fontsize=7, loc="upper center", ncol=2)
        ax_n.grid(alpha=0.3, axis="y")
    else:
        ax_n.set_axis_off()


def _mean_of(
    ax: Axes, t: np.ndarray, x: np.ndarray, k_fail: np.ndarray | None, color: str, label: str, ls: str = "-"
) -> None:
    """The mean over the seeds valid (finite, before their failure) at each sample."""
    x = mask_after(np.asarray(x, float), k_fail)
    n = np.sum(np.isfinite(x), axis=0)
    mean = np.where(n > 0, np.sum(np.where(np.isfinite(x), x, 0.0), axis=0) / np.maximum(n, 1), np.nan)
    ax.plot(t, mean, color=color, ls=ls, lw=1.0, label=label)


def architecture(arrays: Any, *, events: Sequence[str] | None = None, pairs: Mapping[str, Any]) -> Figure:
    """C4 from :class:`~mfacjax.studies.claims.architecture.ECArrays` (``pairs``: pair name → its
    labels, a :class:`~mfacjax.studies.claims.architecture.Pair` of the M and S labels, the claims'
    pair first): the mean |heading error| of M and S over the mission (nominal,
    the claims' pair) with the 5° band; the settling time after each event (mean and 95 % CI over
    the valid keys) of M and S of every pair; the paired differences of the mean settling time
    M − S of each pair."""
    first = next(iter(pairs))
    labels = pairs[first]
    claims = arrays.pairs[first]
    fig = new_figure((13.0, 8.0))
    (ax1, ax2), bottom = fig.subplots(2, 2, gridspec_kw={"width_ratios": [1.6, 1.0]})
    for i, a in enumerate(_ARCHS):
        tr = getattr(claims, a).nominal
        _mean_of(ax1, tr.t, np.degrees(np.abs(tr.heading_error)), tr.k_fail, _COLORS[i], f"{a}: {getattr(labels, a)}")
    ax1.axhline(5.0, color="k", lw=0.8, ls="--", label="5° band")
    # the events' mean times (M), where each settling interval starts
    for e, te in enumerate(np.nanmean(np.asarray(claims.M.events, float), axis=0)):
        ax1.axvline(te, color="#555555", lw=0.8, ls=":", label="events (mean time, M)" if e == 0 else None)
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("mean |heading error| over held-out seeds [deg]")
    ax1.set_title("nominal mission, the claims' pair", fontsize=9)
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3)
    _settling_panel(ax2, arrays, events, pairs)
    for ax, (p, lab) in zip(bottom, pairs.items()):
        m, s = arrays.pairs[p]
        both = np.asarray(m.valid, bool) & np.asarray(s.valid, bool)
        paired_panel(
            ax, m.settling, s.settling, both, label=f"mean settling time over the events, M − S: {lab.M}", unit="s"
        )
    fig.suptitle(
        "C4: settling of the heading error into ±5° after the start and each turn; multi closed loop M against "
        "single loop S, paired per held-out seed"
    )
    return fig


def _settling_panel(ax: Axes, arrays: Any, events: Sequence[str] | None, pairs: Mapping[str, Any]) -> None:
    """Settling time per event, mean and 95 % CI, of M and S of every pair (side by side)."""
    series = [(p, a) for p in pairs for a in _ARCHS]
    n_ev = np.asarray(arrays.pairs[series[0][0]].M.settle).shape[1]
    x = np.arange(n_ev)
    width = 0.8 / len(series)
    for i, (p, a) in enumerate(series):
        r = getattr(arrays.pairs[p], a)
        v, ok = np.asarray(r.settle, float), np.asarray(r.valid, bool)
        ci = np.array([stats.t_interval(v[ok, e][np.isfinite(v[ok, e])]) for e in range(n_ev)])
        err = np.abs(ci[:, 1:] - ci[:, :1]).T if np.all(np.isfinite(ci[:, 1:])) else None
        color = _COLORS[list(pairs).index(p) % len(_COLORS)]  # one colour per pair; S hatched and lighter
        ax.bar(x + (i - (len(series) - 1) / 2) * width, ci[:, 0], width, yerr=err, capsize=2, color=color,
               alpha=0.9 if a == _ARCHS[0] else 0.4, hatch=None if a == _ARCHS[0] else "//", edgecolor=color,
               label=f"{a}: {getattr(pairs[p], a)}")
    ax.set_xticks(x, list(events) if events is not None else [f"event {e}" for e in x], fontsize=8)
    ax.set_ylabel("settling time into ±5° [s]")
    ax.set_title("after each event (nominal): mean and 95 % CI", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, axis="y")


def jumps(arrays: Any, *, jumps: Sequence[str] | None = None, pairs: Mapping[str, Any]) -> Figure:
    """C5 from :class:`~mfacjax.studies.claims.architecture.ECArrays`: the mean cross-track error of
    M and S with and without the jump (the jump time marked), the paired differences of the jump
    effects Δm_M − Δm_S of the claim's jump, and Δm_M − Δm_S of every jump (``jumps``, the columns
    of ``dm_all``) for every pair."""
    first = next(iter(pairs))
    claims = arrays.pairs[first]
    t_jump = float(arrays.t_jump)
    fig = new_figure((16.0, 4.4))
    ax1, ax2, ax3 = fig.subplots(1, 3, gridspec_kw={"width_ratios": [2.0, 1.0, 1.2]})
    for i, a in enumerate(_ARCHS):
        for tag, ls in (("nominal", ":"), ("jump", "-")):
            tr = getattr(getattr(claims, a), tag)
            _mean_of(ax1, tr.t, np.abs(tr.cross_track), tr.k_fail, _COLORS[i], f"{a} {tag}", ls)
    ax1.axvline(t_jump, color="k", lw=0.8, ls="--", label="jump")
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("mean cross-track error over held-out seeds [m]")
    ax1.legend(fontsize=7, ncol=2)
    ax1.grid(alpha=0.3)
    m, s = claims
    both = np.asarray(m.valid_dm, bool) & np.asarray(s.valid_dm, bool)
    paired_panel(ax2, m.dm, s.dm, both, label="Δm = RMSE(jump) − RMSE(none): M − S", unit="m")
    _jumps_panel(ax3, arrays, list(jumps) if jumps is not None else None, pairs)
    fig.suptitle(f"C5: rudder lift slope × 0.7 from t = {t_jump:g} s; {pairs[first].M} in M and S")
    return fig


def _jumps_panel(ax: Axes, arrays: Any, names: list[str] | None, pairs: Mapping[str, Any]) -> None:
    """Δm_M − Δm_S per jump and pair: paired mean and 95 % CI (left of 0: M less sensitive)."""
    n_j = np.asarray(arrays.pairs[next(iter(pairs))].M.dm_all).shape[1]
    names = names or [f"jump {j}" for j in range(n_j)]
    for i, p in enumerate(pairs):
        m, s = arrays.pairs[p]
        for j in range(n_j):
            am, vm = np.asarray(m.dm_all)[:, j], np.asarray(m.valid_dm_all, bool)[:, j]
            as_, vs = np.asarray(s.dm_all)[:, j], np.asarray(s.valid_dm_all, bool)[:, j]
            mu, lo, hi = stats.t_interval(stats.paired_differences(am, as_, vm, vs)[0])
            y = j + (i - (len(pairs) - 1) / 2) * 0.25
            ax.errorbar([mu], [y], xerr=[[mu - lo], [hi - mu]] if np.isfinite(lo) else None, fmt="o", capsize=3,
                        color=_COLORS[i % len(_COLORS)], label=pairs[p].M if j == 0 else None)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_yticks(range(n_j), names, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("Δm_M − Δm_S [m] (mean, 95 % CI)")
    ax.set_title("every jump, every pair", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
