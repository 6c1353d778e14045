"""The paper's AUV scenario Lv.2 (§4.2; docs/equations.md §7, docs/autopilot.md): four attitude
controllers in the same multi closed-loop autopilot, Monte Carlo over seeds, trials on the repeated
path; ``DIR/lv2.json``, ``DIR/lv2.npz`` and the figures.

``mfacjax demo`` runs :func:`demo` (embedded defaults: :class:`LV2Study`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax.base import STATUS_NAMES
from mfacjax.guidance import LV2_WAYPOINTS, path_length, waypoints
from mfacjax.loops.autopilot import CONTROLLERS, LABELS, AutopilotOutputs, autopilot, default_gains
from mfacjax.sim import SaveAt, run_trials, save_npz, seed_keys, summarize_seeds, write_text_atomic
from mfacjax.sim.summary import failure_counts

#: metric key in the JSON → (loop metric, scale, definition)
METRICS = {
    "cross_track_rmse_m": ("cross_track_rmse", 1.0, "RMS horizontal distance to the path until completion [m]"),
    "cross_track_max_m": ("cross_track_max_abs_e", 1.0, "max horizontal distance to the path until completion [m]"),
    "corner_deviation_m": ("corner_deviation", 1.0, "max horizontal distance to the path within 30 m of a corner [m]"),
    "depth_rmse_m": ("depth_rmse", 1.0, "RMS depth error w.r.t. the path depth at the nearest path point [m]"),
    "heading_rmse_deg": ("heading_rmse", 180.0 / math.pi, "RMS of wrap(psi_R - psi) [deg]"),
    "pitch_rmse_deg": ("pitch_rmse", 180.0 / math.pi, "RMS of theta_R - theta [deg]"),
    "fin_activity_rad": ("fin_activity", 1.0, "total variation of rudder + stern-plane angles [rad]"),
    "energy_kj": ("energy", 1e-3, "shaft power integral 2*pi*rho*D^5*K_Q0*|n|^3 dt until completion [kJ]"),
    "completion_time_s": ("completion_time", 1.0, "time at which the final waypoint was reached [s]"),
}
STATS = ("mean", "std", "p05", "p50", "p95")
#: what is recorded per step (every step of the last trial)
RECORD = ("t", "north", "east", "down", "roll", "pitch", "yaw", "u", "v", "w", "p", "q", "r", "rudder", "stern",
          "psi_ref", "theta_ref", "cross_track", "depth_error")


def lv2_loop(controller: str, dtype=jnp.float32, *, path: tuple = LV2_WAYPOINTS, sample_time: float = 0.1):
    """``(loop, params)`` of one controller in scenario Lv.2: ``autopilot(controller)`` with the
    path ``path`` and the sample period ``sample_time`` [s] (the study's defaults). The one place
    the Monte Carlo and tuning studies take the scenario from."""
    loop = autopilot(controller)
    return loop, loop.params(waypoints(path), sample_time=sample_time, dtype=dtype)


def record(out: AutopilotOutputs) -> dict:
    """The per-step signals the study keeps (module-level: a stable, hashable selector)."""
    return {k: getattr(out, k) for k in RECORD}


@dataclasses.dataclass(frozen=True)
class LV2Study:
    """Scenario Lv.2: T-SEA I from the origin at rest, current 0.2 m/s (direction per seed), waves
    H_s 0.5 m (T_p 3.5 s), sensor noise, the path :data:`mfacjax.guidance.LV2_WAYPOINTS`."""

    seeds: int = 32
    trials: int = 3
    seed: int = 0
    steps: int = 4200
    sample_time: float = 0.1
    controllers: tuple[str, ...] = CONTROLLERS
    dtype: str = "float32"
    path: tuple = LV2_WAYPOINTS
    gains_file: str | None = None  # a tune.json (mfacjax tune --scenario lv2): its tuned gains replace its controller's

    def config(self) -> dict:
        return {
            "scenario": "lv2", "vehicle": "tsea1", "seeds": self.seeds, "trials": self.trials, "seed": self.seed,
            "steps": self.steps, "sample_time_s": self.sample_time, "horizon_s": self.steps * self.sample_time,
            "dtype": self.dtype, "controllers": list(self.controllers), "gains_file": self.gains_file, "waypoints_ned_m": [list(p) for p in self.path],
            "path_length_m": path_length(np.asarray(self.path)),
            "ocean": {"current_speed_mps": 0.2, "current_direction": "uniform per seed, kept over trials",
                      "waves": "modified PM, Hs 0.5 m, Tp 3.5 s, 64 components, new phases per trial",
                      "sensor_noise": "position 0.5 m, depth 0.05 m, attitude 0.2 deg, rates 0.1 deg/s, DVL 0.01 m/s"},
            "shaft_speed_rpm": 1500.0,
            "metrics": {k: v[2] for k, v in METRICS.items()},
            "statistics": "metrics: over the seeds valid in that trial (status ok); per_trial: over the seeds valid in every "
                          "trial (the same set in each, so the curve shows learning, not a changing set); failures counted by status",
        }

    def run(self, progress=None) -> dict:
        """Run every controller; returns per-controller host arrays and timing."""
        dt = jnp.float64 if self.dtype == "float64" else jnp.float32
        keys = seed_keys(self.seed, self.seeds)
        out = {}
        for name in self.controllers:
            t0 = time.perf_counter()
            loop, params = lv2_loop(name, dt, path=self.path, sample_time=self.sample_time)
            tuned = None
            if self.gains_file is not None:
                from mfacjax.tune_study import apply_gains, load_gains

                params = apply_gains(params, name, self.gains_file)
                g = load_gains(self.gains_file)
                tuned = g["gains"] if g["controller"] == name else None
            xs = loop.inputs(self.steps, dtype=dt)
            tr = run_trials(loop, params, keys, xs, self.trials, learner=loop.learner(), save=_SAVE)
            tr = jax.device_get(tr)
            out[name] = {
                "metrics": {k: np.asarray(v) for k, v in tr.metrics.items()},  # (B, J)
                "status": np.asarray(tr.status), "k_fail": np.asarray(tr.k_fail),
                "trajectory": {k: np.asarray(v) for k, v in tr.last.trajectory.items()},  # (B, K)
                "wall_s": time.perf_counter() - t0,
                "tuned_gains": tuned,
            }
            if progress is not None:
                progress(name, out[name]["wall_s"])
        return out

    def summarize(self, runs: dict) -> dict:
        res = {}
        for name, r in runs.items():
            st = r["status"]
            trial_summ = []
            for j in range(st.shape[1]):
                ok = st[:, j] == 0
                trial_summ.append({key: _stats(r["metrics"][src][:, j] * scale, ok) for key, (src, scale, _) in METRICS.items()})
            every = np.all(st == 0, axis=1)  # the same seeds in every trial
            xt = r["metrics"][METRICS["cross_track_rmse_m"][0]]
            per_trial_xt = [_stats(xt[:, j], every)["mean"] for j in range(st.shape[1])]
            last = st[:, -1]
            res[name] = {
                "label": LABELS[name],
                "gains": _gains_json(default_gains(name)),
                # the tuned values (path → value) that replaced some of those defaults (--gains)
                "tuned_gains": r.get("tuned_gains"),
                "metrics": trial_summ[0],
                "metrics_last_trial": trial_summ[-1],
                "failures": int(np.sum(st[:, 0] != 0)),
                "failures_by_status": {k: v for k, v in failure_counts(st[:, 0]).items()},
                "failures_last_trial": int(np.sum(last != 0)),
                "per_trial": {"cross_track_rmse_m": per_trial_xt, "seeds_valid_in_every_trial": int(np.sum(every)),
                              "failures": [int(np.sum(st[:, j] != 0)) for j in range(st.shape[1])]},
                "per_seed_status": [STATUS_NAMES[int(s)] for s in st[:, 0]],
                "wall_s": r["wall_s"],
            }
        return res

    def figure(self, runs: dict, out_dir: Path) -> dict[str, Path]:
        return write_figures(self, runs, Path(out_dir))

    def write(self, out: str | Path, *, progress=None, plot: bool = True) -> tuple[dict[str, Path], dict]:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        runs = self.run(progress=progress)
        summary = {"config": self.config(), "controllers": self.summarize(runs), "versions": _versions()}
        summary["wall_s"] = time.perf_counter() - t0
        paths = {"json": out / "lv2.json", "npz": out / "lv2.npz"}
        arrays = {}
        for name, r in runs.items():
            for k, v in r["metrics"].items():
                arrays[f"{name}/metric_{k}"] = v
            arrays[f"{name}/status"] = r["status"]
            arrays[f"{name}/k_fail"] = r["k_fail"]
            for k, v in r["trajectory"].items():
                arrays[f"{name}/{k}"] = v
        arrays["waypoints"] = np.asarray(self.path)
        save_npz(paths["npz"], arrays)
        if plot:
            paths.update(self.figure(runs, out))
        write_text_atomic(paths["json"], json.dumps(summary, indent=2, allow_nan=False, default=_json_default))
        return paths, summary


_SAVE = SaveAt(fn=record)


def _stats(values: np.ndarray, valid: np.ndarray) -> dict:
    s = summarize_seeds(values, valid)
    return {k: s[k] for k in STATS} | {"n": s["n"]}


def _gains_json(g: Any) -> Any:
    if isinstance(g, dict):
        return {k: _gains_json(v) for k, v in g.items()}
    if isinstance(g, (tuple, list)):
        return [_gains_json(v) for v in g]
    if isinstance(g, float) and not math.isfinite(g):
        return str(g)
    return g


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(type(x).__name__)


def _versions() -> dict:
    import platform

    from mfacjax import __version__

    return {"mfacjax": __version__, "jax": jax.__version__, "numpy": np.__version__, "python": platform.python_version()}


# ----------------------------------------------------------------------------- CLI
def add_parser(sub) -> Any:
    p = sub.add_parser("demo", help="the paper's AUV scenario Lv.2: four controllers, figure 6, DIR/lv2.{json,npz,png}")
    from mfacjax.cli import _int_at_least

    p.add_argument("--seeds", type=_int_at_least(1, "--seeds"), default=LV2Study.seeds, help=f"Monte Carlo seeds (default {LV2Study.seeds})")
    p.add_argument("--trials", type=_int_at_least(1, "--trials"), default=LV2Study.trials, help=f"trials J on the repeated path (default {LV2Study.trials})")
    p.add_argument("--seed", type=_int_at_least(0, "--seed"), default=0, help="base seed (default 0)")
    p.add_argument("--steps", type=_int_at_least(100, "--steps"), default=LV2Study.steps, help=f"horizon K at T = 0.1 s (default {LV2Study.steps})")
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument("--no-plot", action="store_true", help="write no figure")
    p.add_argument("--gains", metavar="FILE", default=None, help="tune.json of 'mfacjax tune --scenario lv2': its tuned gains replace its controller's defaults")
    return p


def demo(parser, args) -> int:
    from mfacjax.cli import check_out_dir

    out = check_out_dir(parser, args.out)
    if args.gains is not None:
        from mfacjax.tune_study import load_gains

        try:
            load_gains(args.gains)
        except (OSError, ValueError) as exc:
            parser.error(f"--gains {args.gains!r}: {exc}")
    study = LV2Study(seeds=args.seeds, trials=args.trials, seed=args.seed, steps=args.steps, gains_file=args.gains)
    n = len(study.controllers)
    count = [0]

    def tick(name, wall):
        count[0] += 1
        print(f"lv2: {count[0]}/{n} {LABELS[name]} done ({study.seeds} seeds x {study.trials} trials, {wall:.1f} s)",
              file=sys.stderr, flush=True)

    print(f"lv2: {n} controllers, {study.seeds} seeds, {study.trials} trials, K = {study.steps} "
          f"({study.steps * study.sample_time:.0f} s) ...", file=sys.stderr, flush=True)
    paths, summary = study.write(out, progress=tick, plot=not args.no_plot)
    print(f"lv2: wrote {', '.join(str(p) for p in paths.values())}")
    print(table(summary))
    return 0


def table(summary: dict) -> str:
    """The comparison table (Markdown) of a lv2 summary."""
    cfg = summary["config"]
    cols = ("cross_track_rmse_m", "cross_track_max_m", "corner_deviation_m", "depth_rmse_m", "heading_rmse_deg",
            "pitch_rmse_deg", "fin_activity_rad", "energy_kj", "completion_time_s")
    head = "| controller | " + " | ".join(cols) + " | failed (trial 1) | xtrack RMSE per trial (seeds valid in all) |"
    lines = [f"Lv.2, {cfg['seeds']} seeds, {cfg['trials']} trials; trial 1, mean ± std over valid seeds", head,
             "|" + "---|" * (len(cols) + 3)]
    for name, c in summary["controllers"].items():
        cells = []
        for k in cols:
            m = c["metrics"][k]
            cells.append("—" if m["mean"] is None else f"{m['mean']:.2f} ± {m['std']:.2f}")
        why = ", ".join(f"{k} {v}" for k, v in c["failures_by_status"].items() if v)
        per = ", ".join("—" if v is None else f"{v:.2f}" for v in c["per_trial"]["cross_track_rmse_m"])
        lines.append(f"| {c['label']} | " + " | ".join(cells) + f" | {c['failures']}/{cfg['seeds']}" + (f" ({why})" if why else "") + f" | {per} |")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- figures
_COLORS = {"ieso_ffdl": "#d62728", "cfdl": "#1f77b4", "eso_ffdl": "#2ca02c", "pid": "#9467bd"}
_LS = {"ieso_ffdl": "-", "cfdl": "-", "eso_ffdl": "--", "pid": ":"}


def _masked(r: dict, key: str, trial: int = -1) -> np.ndarray:
    """``(B, K)`` signal of the last trial with the samples from a run's failure on set to NaN."""
    x = np.array(r["trajectory"][key], dtype=float)
    kf = r["k_fail"][:, trial]
    k = np.arange(x.shape[1])[None, :]
    x[k >= np.minimum(kf, x.shape[1])[:, None]] = np.nan
    return x


def _band(ax, t, x, color, label, ls="-"):
    """Seed mean and the p05–p95 band (over the seeds still valid at each sample); returns the
    (lo, hi) band arrays."""
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(x, axis=0)
            lo, hi = np.nanpercentile(x, 5, axis=0), np.nanpercentile(x, 95, axis=0)
    ax.plot(t, mean, color=color, lw=1.4, ls=ls, label=label)
    if x.shape[0] > 1:
        ax.fill_between(t, lo, hi, color=color, alpha=0.18, lw=0)
    return lo, hi


#: the launch (from rest, at the surface, in the waves) is left out of the time panels' y-range
LAUNCH_S = 15.0


def _ylim_after_launch(ax, t, bands) -> None:
    """y-range of a time panel from the bands after :data:`LAUNCH_S`, so that the launch transient
    (clipped, and said so on the panel) does not flatten the rest of the run."""
    after = t >= LAUNCH_S
    lo = [np.nanmin(b[0][after]) for b in bands if np.any(np.isfinite(b[0][after]))]
    hi = [np.nanmax(b[1][after]) for b in bands if np.any(np.isfinite(b[1][after]))]
    if not lo:
        return
    a, b = min(lo), max(hi)
    full_lo = min(np.nanmin(x[0]) for x in bands if np.any(np.isfinite(x[0])))
    full_hi = max(np.nanmax(x[1]) for x in bands if np.any(np.isfinite(x[1])))
    pad = 0.08 * max(b - a, 1e-9)
    if full_lo < a - pad or full_hi > b + pad:
        ax.set_ylim(a - pad, b + pad)
        ax.text(0.01, 0.02, f"launch (t < {LAUNCH_S:.0f} s) clipped", transform=ax.transAxes, fontsize=6, color="0.4")


def _title_note(study: LV2Study) -> str:
    j = study.trials
    tr = "trial 1" if j == 1 else f"trial {j} of {j} (after {j - 1} learning trial{'s' if j > 2 else ''})"
    return f"{study.seeds} seeds, {tr}; mean and p05–p95 band over valid seeds"


def write_figures(study: LV2Study, runs: dict, out: Path) -> dict[str, Path]:
    # No matplotlib.use(): switching the backend here would turn off inline figures in a
    # notebook; without a display matplotlib falls back to Agg by itself.
    import matplotlib.pyplot as plt

    from mfacjax.plotting import save

    wp = np.asarray(study.path)
    paths = {}
    deg = 180.0 / math.pi
    # --- figure 6
    fig = plt.figure(figsize=(17, 10), layout="constrained")
    gs = fig.add_gridspec(3, 4, width_ratios=(2.0, 1, 1, 1), wspace=0.08)
    ax3 = fig.add_subplot(gs[:, 0], projection="3d")
    ax3.plot(wp[:, 1], wp[:, 0], wp[:, 2], "k--o", lw=1.5, ms=4, label="reference path")
    for name, r in runs.items():
        n, e, d = (_masked(r, k) for k in ("north", "east", "down"))
        for i in range(n.shape[0]):
            ax3.plot(e[i], n[i], d[i], color=_COLORS[name], lw=0.6, ls=_LS[name], alpha=0.35 if i else 0.9,
                     label=LABELS[name] if i == 0 else None)
    ax3.set_xlabel("east [m]")
    ax3.set_ylabel("north [m]")
    ax3.set_zlabel("depth [m]", labelpad=2)
    ax3.set_box_aspect((1.0, 1.0, 0.6), zoom=1.05)
    ax3.invert_zaxis()
    ax3.set_title("(a) 3-D trajectories and the reference")
    ax3.legend(loc="upper left", fontsize=8)
    groups = (("(b) attitude", (("roll", "φ [deg]", deg), ("pitch", "θ [deg]", deg), ("yaw", "ψ [deg]", deg))),
              ("(c) angular rates", (("p", "p [deg/s]", deg), ("q", "q [deg/s]", deg), ("r", "r [deg/s]", deg))),
              ("(d) body velocities", (("u", "u [m/s]", 1.0), ("v", "v [m/s]", 1.0), ("w", "w [m/s]", 1.0))))
    for col, (title, sigs) in enumerate(groups, start=1):
        for row, (key, ylabel, scale) in enumerate(sigs):
            ax = fig.add_subplot(gs[row, col])
            bands = []
            for name, r in runs.items():
                t = r["trajectory"]["t"][0]
                x = _masked(r, key)
                if key == "yaw":
                    x = np.unwrap(np.nan_to_num(x), axis=1) + 0 * x
                bands.append(_band(ax, t, x * scale, _COLORS[name], LABELS[name], _LS[name]))
            if key in ("pitch", "yaw"):
                r0 = next(iter(runs.values()))
                ref = _masked(r0, "theta_ref" if key == "pitch" else "psi_ref")
                if key == "yaw":
                    ref = np.unwrap(np.nan_to_num(ref), axis=1)
                line, = ax.plot(r0["trajectory"]["t"][0], ref[0] * deg, color="k", lw=0.8, ls="--")
                ax.legend([line], [f"{'θ_R' if key == 'pitch' else 'ψ_R'} (seed 0)"], fontsize=7, loc="best")
            else:
                _ylim_after_launch(ax, t, bands)
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(title)
            if row == 2:
                ax.set_xlabel("time [s]")
            if row == 0 and col == 1:
                ax.legend(fontsize=7, loc="best")
    fig.suptitle(f"Figure 6 — Lv.2 (waves Hs 0.5 m, current 0.2 m/s): {_title_note(study)}")
    paths["figure6"] = save(fig, out / "lv2_figure6.png")
    plt.close(fig)
    # --- top view and depth profile
    fig, (a, b) = plt.subplots(1, 2, figsize=(14, 5.5), layout="constrained", width_ratios=(1, 1.3))
    a.plot(wp[:, 1], wp[:, 0], "k--o", lw=1.5, ms=4, label="reference path", zorder=5)
    for name, r in runs.items():
        n, e = _masked(r, "north"), _masked(r, "east")
        for i in range(n.shape[0]):
            a.plot(e[i], n[i], color=_COLORS[name], lw=0.7, alpha=0.4 if i else 0.9, label=LABELS[name] if i == 0 else None)
    a.set_aspect("equal")
    a.set_xlabel("east [m]")
    a.set_ylabel("north [m]")
    a.set_title("top view")
    a.grid(alpha=0.3)
    a.legend(fontsize=8)
    for name, r in runs.items():
        _band(b, r["trajectory"]["t"][0], _masked(r, "down"), _COLORS[name], LABELS[name], _LS[name])
    r0 = next(iter(runs.values()))
    ref = _masked(r0, "down") - _masked(r0, "depth_error")
    b.plot(r0["trajectory"]["t"][0], ref[0], "k--", lw=1.0, label="path depth (seed 0)")
    b.invert_yaxis()
    b.set_xlabel("time [s]")
    b.set_ylabel("depth [m]")
    b.set_title("depth profile")
    b.grid(alpha=0.3)
    b.legend(fontsize=8)
    fig.suptitle(f"Lv.2 top view and depth: {_title_note(study)}")
    paths["topview"] = save(fig, out / "lv2_topview_depth.png")
    plt.close(fig)
    # --- learning curve
    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    J = study.trials
    for name, r in runs.items():
        x = np.array(r["metrics"]["cross_track_rmse"], dtype=float)
        x[~np.all(r["status"] == 0, axis=1)] = np.nan  # the seeds valid in every trial, as in the JSON
        if not np.isfinite(x).any():
            continue  # no seed valid in every trial: nothing to draw (the JSON says so: None)
        _band(ax, np.arange(1, J + 1), x, _COLORS[name], LABELS[name], _LS[name])
        ax.plot(np.arange(1, J + 1), np.nanmean(x, axis=0), "o", color=_COLORS[name], ms=4)
    ax.set_xlabel("trial j (same path, same current; new waves and noise)")
    ax.set_ylabel("cross-track RMSE [m]")
    ax.set_xticks(np.arange(1, J + 1))
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no seed valid in every trial", transform=ax.transAxes, ha="center", va="center")
    ax.set_title("Per-trial cross-track RMSE (seeds valid in every trial, mean and p05–p95)")
    paths["learning"] = save(fig, out / "lv2_learning.png")
    plt.close(fig)
    return paths
