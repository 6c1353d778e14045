"""The AUV mission study (``mfacjax demo``; docs/autopilot.md): every controller of a guidance
scenario (``lv2`` by default) in the same multi closed-loop autopilot, Monte Carlo over seeds,
trials on the repeated path; ``DIR/lv2.json``, ``DIR/lv2.npz`` and the figures.

Statistics: per trial over the seeds valid in that trial (status ok); the per-trial learning
curve over the seeds valid in every trial (the same set in each, so the curve shows learning, not
a changing set); failures counted by status.
"""

from __future__ import annotations

import time
from typing import Any

import jax
import numpy as np

from mfacjax._io import command, versions
from mfacjax._validate import check_int
from mfacjax.base import STATUS_NAMES
from mfacjax.scenarios import MissionOptions, Scenario, options_of
from mfacjax.sim import SaveAt, run_trials, seed_keys, summarize_seeds
from mfacjax.sim.summary import failure_counts
from mfacjax.studies.paper import check_sizes
from mfacjax.studies.result import StudyResult
from mfacjax.studies.settings import Overrides, params_record

STATS = ("mean", "std", "p05", "p50", "p95")
#: what is recorded per step (every step of the last trial)
RECORD = ("t", "north", "east", "down", "roll", "pitch", "yaw", "u", "v", "w", "p", "q", "r", "rudder", "stern",
          "psi_ref", "theta_ref", "cross_track", "depth_error")
#: the table's columns
COLUMNS = ("cross_track_rmse_m", "cross_track_max_m", "corner_deviation_m", "depth_rmse_m", "heading_rmse_deg",
           "pitch_rmse_deg", "fin_activity_rad", "energy_kj", "completion_time_s")


def record(out: Any) -> dict:
    """The per-step signals the study keeps (module-level: a stable, hashable selector)."""
    return {k: getattr(out, k) for k in RECORD}


_SAVE = SaveAt(fn=record)


def _stats(values: np.ndarray, valid: np.ndarray) -> dict:
    s = summarize_seeds(values, valid)
    return {k: s[k] for k in STATS} | {"n": s["n"]}


def run_lv2(sc: Scenario, *, seeds: int | None = None, trials: int | None = None, seed: int = 0, steps: int | None = None,
            dtype: str = "float32", controllers: tuple[str, ...] | None = None, overrides: Overrides = Overrides(),
            progress=None, learning: str = "ieso") -> StudyResult:
    """Run every controller of ``sc`` (default: all) for ``trials`` trials on ``seeds`` seeds,
    learning between trials by ``learning`` (one of :data:`mfacjax.learning.LEARNINGS`; ``ieso``:
    the IESO's own learning, as before). ``progress(name, wall_s)`` is called after each controller."""
    from mfacjax.learning import LEARNINGS
    from mfacjax.learning import learner as make_learner

    if learning not in LEARNINGS:
        raise ValueError(f"learning must be one of {LEARNINGS}, got {learning!r}")
    opt = options_of(sc, MissionOptions)
    B = opt.seeds if seeds is None else seeds
    J = opt.trials if trials is None else trials
    K = sc.steps if steps is None else steps
    check_sizes(B, K, seed)
    check_int("trials", J, 1)
    ctrl = sc.controller_names if controllers is None else tuple(controllers)
    keys = seed_keys(seed, B)
    t_start = time.perf_counter()
    runs: dict[str, Any] = {}
    recorded: dict[str, Any] = {}
    for name in ctrl:
        t0 = time.perf_counter()
        loop, params, xs = overrides.build(sc, name, steps=K, dtype=dtype)
        recorded[name] = params_record(params)
        tr = jax.device_get(run_trials(loop, params, keys, xs, J, learner=make_learner(learning, loop, controller=name), save=_SAVE))
        runs[name] = {
            "metrics": {k: np.asarray(v) for k, v in tr.metrics.items()},  # (B, J)
            "status": np.asarray(tr.status), "k_fail": np.asarray(tr.k_fail),
            "trajectory": {k: np.asarray(v) for k, v in tr.last.trajectory.items()},  # (B, K)
            "wall_s": time.perf_counter() - t0, "settings": overrides.applied(name, params) or None,
        }
        if progress is not None:
            progress(name, runs[name]["wall_s"])
    config = {
        **sc.describe(), "seeds": B, "trials": J, "learning": learning, "seed": seed, "steps": K, "horizon_s": K * sc.sample_time,
        "dtype": dtype, "controllers": list(ctrl), "gains_file": None if overrides.gains is None else overrides.gains.source,
        "settings": [str(s) for s in overrides.all], "params": recorded,
        "statistics": "metrics: over the seeds valid in that trial (status ok); per_trial: over the seeds valid in every "
                      "trial (the same set in each, so the curve shows learning, not a changing set); failures counted by status",
        "command": command(),
    }
    summary = {"config": config, "controllers": summarize(sc, runs), "versions": versions(),
               "wall_s": time.perf_counter() - t_start}
    arrays: dict[str, np.ndarray] = {}
    for name, r in runs.items():
        for k, v in r["metrics"].items():
            arrays[f"{name}/metric_{k}"] = v
        arrays[f"{name}/status"] = r["status"]
        arrays[f"{name}/k_fail"] = r["k_fail"]
        for k, v in r["trajectory"].items():
            arrays[f"{name}/{k}"] = v
    arrays["waypoints"] = np.asarray(sc.waypoints)
    return StudyResult("lv2", summary, arrays, _figures(sc, runs, B, J), table_fn=table)


def summarize(sc: Scenario, runs: dict[str, Any]) -> dict[str, Any]:
    res = {}
    main = sc.metric(sc.main_metric)
    for name, r in runs.items():
        st = r["status"]
        trial_summ = []
        for j in range(st.shape[1]):
            ok = st[:, j] == 0
            trial_summ.append({m.key: _stats(r["metrics"][m.source][:, j] * m.scale, ok) for m in sc.metrics})
        every = np.all(st == 0, axis=1)  # the same seeds in every trial
        xt = r["metrics"][main.source] * main.scale
        last = st[:, -1]
        spec = sc.controller(name)
        pg = _pg_motion(r["metrics"], st)
        res[name] = {
            "label": spec.label,
            "data_model": spec.data_model,
            "gains": spec.gains,
            # the values (path → value) that replaced the controller's defaults (--gains, --set)
            "tuned_gains": r.get("settings"),
            "metrics": trial_summ[0],
            "metrics_last_trial": trial_summ[-1],
            "failures": int(np.sum(st[:, 0] != 0)),
            "failures_by_status": dict(failure_counts(st[:, 0])),
            "failures_last_trial": int(np.sum(last != 0)),
            "per_trial": {main.key: [_stats(xt[:, j], every)["mean"] for j in range(st.shape[1])],
                          "seeds_valid_in_every_trial": int(np.sum(every)),
                          "failures": [int(np.sum(st[:, j] != 0)) for j in range(st.shape[1])]},
            "per_seed_status": [STATUS_NAMES[int(s)] for s in st[:, 0]],
            # the PG-motion diagnostic: max over the seeds (trial 1) of max_k |phi_i(k) - phi_i(1)| / |phi_i(1)|; fixed-gain below 2 %
            "pg_motion": pg, "fixed_gain": (not spec.data_model) or _fixed(pg),
            "wall_s": r["wall_s"],
        }
    return res


def _pg_motion(metrics: dict[str, np.ndarray], status: np.ndarray) -> float | None:
    """The PG-motion diagnostic (docs/equations.md §2.1) of a controller: max over the seeds of trial 1 of the run's ``pg_motion``
    (``None`` when the loop does not report it)."""
    if "pg_motion" not in metrics:
        return None
    v = np.asarray(metrics["pg_motion"], float)[:, 0]
    v = v[np.isfinite(v)]
    return float(np.max(v)) if v.size else None


def _fixed(pg: float | None) -> bool:
    if pg is None:
        return False
    from mfacjax.metrics import fixed_gain

    return fixed_gain(pg)


def _figures(sc: Scenario, runs: dict[str, Any], seeds: int, trials: int) -> dict[str, Any]:
    from mfacjax.figures import lv2 as F

    note = F.title_note(seeds, trials)
    styles = sc.styles
    wp = sc.waypoints  # the Path (its arcs are drawn)
    return {
        "lv2_figure6.png": lambda: F.figure6(runs, waypoints=wp, styles=styles, note=note),
        "lv2_topview_depth.png": lambda: F.topview_depth(runs, waypoints=wp, styles=styles, note=note),
        "lv2_learning.png": lambda: F.learning(runs, styles=styles),
    }


def _cell(m: dict[str, Any]) -> str:
    v = m["mean"]
    return "—" if v is None or v != v else f"{v:.2f} ± {m['std']:.2f}"


def table(summary: dict) -> str:
    """The comparison table (Markdown) of a lv2 summary; controllers without a data model (no
    PG estimate: nothing adapts) are marked *fixed-gain*."""
    cfg = summary["config"]
    first = next(iter(summary["controllers"].values()))
    cols = tuple(k for k in COLUMNS if k in first["metrics"]) or tuple(first["metrics"])
    main = cfg.get("main_metric", "cross_track_rmse_m")
    head = "| controller | " + " | ".join(cols) + f" | failed (trial 1) | {main} per trial (seeds valid in all) |"
    lines = [f"{cfg.get('scenario', 'lv2')}, {cfg['seeds']} seeds, {cfg['trials']} trials; trial 1, mean ± std over valid seeds",
             head, "|" + "---|" * (len(cols) + 3)]
    for name, c in summary["controllers"].items():
        cells = [_cell(c["metrics"][k]) for k in cols]
        why = ", ".join(f"{k} {v}" for k, v in c["failures_by_status"].items() if v)
        per = ", ".join("—" if v is None or v != v else f"{v:.2f}" for v in c["per_trial"][main])
        label = c["label"] + (" (fixed-gain)" if c.get("fixed_gain", not c.get("data_model", True)) else "")
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {c['failures']}/{cfg['seeds']}" + (f" ({why})" if why else "") + f" | {per} |")
    return "\n".join(lines)
