"""Figures of the standard manoeuvring trials (speed, turning circle, pitch, zig-zag).

Input: the trial's results ``res`` (the numbers written to ``maneuver_<kind>.json``) and its
trajectory ``tr`` (per-step host arrays: ``t`` [s], ``north``, ``east``, ``down`` [m],
``pitch``, ``rudder``, ``stern`` [rad], ``r`` [rad/s], ``ur``, ``vr``,
``speed_through_water`` [m/s], ``rpm``; the turn, pitch and zig-zag trials add
``k_execute`` (the step of the first execute), the zig-zag ``dpsi_deg`` and ``check_deg``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from mfacjax.figures.common import legend_below, legend_right, new_figure, save

__all__ = ["KINDS", "maneuver", "write"]

KINDS = ("speed", "turn", "pitch", "zigzag")


def maneuver(kind: str, res: Mapping[str, Any], tr: Mapping[str, Any], *, title: str = "") -> Figure:
    """The figure of one trial: ``speed`` (speed through water [m/s] and shaft speed [rpm] over
    time, steady speed and the 90 % rise time marked), ``turn`` (track [m] with advance,
    transfer and tactical diameter; yaw rate, rudder, speed and drift angle over time),
    ``pitch`` (pitch and stern plane [deg], depth [m] over time), ``zigzag`` (heading change and
    rudder [deg] from the first execute, the check angles, reversals and both overshoots)."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    t = tr["t"]
    if kind == "speed":
        fig = new_figure((8.5, 4))
        ax = fig.subplots()
        ax.plot(t, tr["speed_through_water"], label="speed through water")
        ax.axhline(res["steady_speed_mps"], ls="--", c="k", lw=0.8, label=f"steady {res['steady_speed_mps']:.3f} m/s")
        ax.axvline(res["time_to_90pct_s"], ls=":", c="r", lw=0.8, label=f"90 % at {res['time_to_90pct_s']:.1f} s")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("speed through water U [m/s]")
        ax.grid(alpha=0.3)
        ax2 = ax.twinx()
        ax2.plot(t, tr["rpm"], c="tab:gray", lw=0.8, label="shaft speed (right axis)")
        ax2.set_ylabel("shaft speed [rpm]", color="tab:gray")
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, fontsize=8, frameon=False)
    elif kind == "turn":
        K0 = tr["k_execute"]
        fig = new_figure((13, 5.5))
        ax, bx = fig.subplots(1, 2)
        E = tr["east"] - tr["east"][K0]
        N = tr["north"] - tr["north"][K0]
        Dt = res["tactical_diameter_m"] if np.isfinite(res["tactical_diameter_m"]) else 50.0
        keep = np.arange(K0 + 1)[np.hypot(E[:K0 + 1], N[:K0 + 1]) <= 0.6 * Dt]
        ax.plot(E[keep], N[keep], c="tab:gray", lw=1, label="approach (last part)")
        ax.plot(E[K0:], N[K0:], c="tab:blue", label="turn")
        ax.plot(0, 0, "ko", ms=4)
        adv, tra, tac = res["advance_m"], res["transfer_m"], res["tactical_diameter_m"]
        sgn = 1.0 if res["steady_yaw_rate_degps"] >= 0 else -1.0
        if np.isfinite(adv) and np.isfinite(tra):
            ax.annotate("", xy=(sgn * tra, adv), xytext=(sgn * tra, 0), arrowprops=dict(arrowstyle="<->", color="r"))
            ax.text(sgn * tra, adv / 2, f" advance\n {adv:.1f} m", color="r", va="center",
                    ha="left" if sgn > 0 else "right")
            ax.annotate("", xy=(sgn * tra, adv), xytext=(0, adv), arrowprops=dict(arrowstyle="<->", color="g"))
            ax.text(sgn * tra / 2, adv * 1.04, f"transfer {tra:.1f} m", color="g", ha="center", va="bottom")
        if np.isfinite(tac):
            ax.axvline(sgn * tac, ls="--", c="m", lw=0.8)
            ax.text(sgn * tac, -0.45 * Dt, f" tactical diameter\n {tac:.1f} m", color="m", va="top",
                    ha="left" if sgn > 0 else "right")
        ax.margins(0.1)  # room for the labels above the advance/transfer arrows
        ax.set_aspect("equal", "datalim")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.set_title(f"track; steady D = 2U/r = {res['turning_diameter_m']:.1f} m")
        legend_below(ax, ncol=2, offset=0.12)
        ax.grid(alpha=0.3)
        bx.plot(t, np.degrees(tr["r"]), label="yaw rate r [deg/s]")
        bx.plot(t, np.degrees(tr["rudder"]), label="rudder [deg]")
        bx.plot(t, tr["speed_through_water"] * 10, label="speed ×10 [m/s]")
        bx.plot(t, np.degrees(np.arctan2(tr["vr"], tr["ur"])), label="drift angle [deg]")
        bx.set_xlabel("time [s]")
        bx.set_ylabel("deg, deg/s, m/s (see legend)")
        legend_below(bx, ncol=2, offset=0.12)
        bx.grid(alpha=0.3)
    elif kind == "pitch":
        fig = new_figure((10, 6.5))
        ax, bx = fig.subplots(2, 1, sharex=True)
        ax.plot(t, np.degrees(tr["pitch"]), label="pitch θ")
        ax.plot(t, np.degrees(tr["stern"]), label="stern plane")
        last = t >= t[-1] - 10.0
        th_last = np.degrees(tr["pitch"][last])
        ax.axhline(res["steady_pitch_deg"], ls="--", c="k", lw=0.8,
                   label=f"mean θ of last 10 s {res['steady_pitch_deg']:.1f}°")
        ax.axhspan(th_last.min(), th_last.max(), color="k", alpha=0.08,
                   label=f"θ range of last 10 s ({th_last.min():.1f}° … {th_last.max():.1f}°)")
        K0 = tr["k_execute"]
        ax.axvline(t[K0], c="gray", lw=0.6, ls="--")
        ax.set_ylabel("angle [deg]")
        ax.set_title("pitch (positive nose up) and stern plane (positive: nose-down moment)")
        legend_right(ax)
        ax.grid(alpha=0.3)
        bx.plot(t, tr["down"], label="depth")
        bx.invert_yaxis()
        bx.set_xlabel("time [s]")
        bx.set_ylabel("depth [m] (down)")
        bx.set_title(f"steady depth rate {res['steady_depth_rate_mps']:.3f} m/s")
        bx.grid(alpha=0.3)
    else:
        # the standard zig-zag plot: the first reversals only (the overshoots are read off the
        # first two), heading change and rudder on one axis in degrees, the check angles, the
        # reversal instants and the two overshoots marked
        K0 = tr["k_execute"]
        fig = new_figure((9, 5))
        ax = fig.subplots()
        tt = t[K0:] - t[K0]
        dpsi = tr["dpsi_deg"]
        psi_c = tr["check_deg"]
        rev_t = [x - t[K0] for x in res["reversal_times_s"]]
        t_end = rev_t[3] + 0.5 * (rev_t[3] - rev_t[2]) if len(rev_t) >= 4 else tt[-1]
        keep = tt <= t_end
        ax.plot(tt[keep], dpsi[keep], c="tab:blue", label="heading change ψ − ψ₀")
        ax.plot(tt[keep], np.degrees(tr["rudder"][K0:])[keep], c="tab:orange", label="rudder δ (actual)")
        ax.axhline(0, c="k", lw=0.5)
        for lvl in (psi_c, -psi_c):
            ax.axhline(lvl, ls=":", c="gray", lw=0.8)
        ax.text(t_end, psi_c, f" +{psi_c:g}°", va="center", ha="left", color="gray")
        ax.text(t_end, -psi_c, f" −{psi_c:g}°", va="center", ha="left", color="gray")
        for i, tr_ in enumerate(rev_t[:4]):
            ax.axvline(tr_, c="gray", lw=0.6, ls="--")
        for j, (key, sgn) in enumerate((("first_overshoot_deg", 1.0), ("second_overshoot_deg", -1.0))):
            ov = res[key]
            if len(rev_t) >= j + 2 and np.isfinite(ov):
                seg = (tt >= rev_t[j]) & (tt <= rev_t[j + 1])
                i_pk = np.nonzero(seg)[0][np.argmax(sgn * dpsi[seg])]
                ax.annotate("", xy=(tt[i_pk], dpsi[i_pk]), xytext=(tt[i_pk], sgn * psi_c),
                            arrowprops=dict(arrowstyle="<->", color="r", lw=1))
                ax.text(tt[i_pk], sgn * (psi_c + ov) + sgn * 0.6, f"{'1st' if j == 0 else '2nd'} overshoot {ov:.2f}°",
                        color="r", ha="center", va="bottom" if sgn > 0 else "top")
        lim = max(np.max(np.abs(dpsi[keep])), np.max(np.abs(np.degrees(tr["rudder"][K0:])[keep]))) * 1.35
        ax.set_ylim(-lim, lim)
        ax.set_xlim(0, t_end * 1.08)
        ax.set_title(f"zig-zag {res['rudder_deg']:g}°/{psi_c:g}° (reversals dashed)")
        ax.set_xlabel("time from first rudder execute [s]")
        ax.set_ylabel("angle [deg]")
        legend_below(ax, ncol=2)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    return fig


def write(
    kind: str, res: Mapping[str, Any], tr: Mapping[str, Any], path: str | Path, *, title: str = "", dpi: int = 110
) -> Path:
    """Draw the trial's figure and save it atomically to ``path``."""
    return save(maneuver(kind, res, tr, title=title), path, dpi=dpi)
