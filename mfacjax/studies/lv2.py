"""The AUV mission study (``mfacjax demo``; docs/autopilot.md): every controller of a guidance
scenario (``lv2`` by default) in the same multi closed-loop autopilot, Monte Carlo over seeds,
trials on the repeated path; ``DIR/lv2.json`` (:class:`Lv2Record` plus its ``definitions``),
``DIR/lv2.npz`` (:class:`Lv2Arrays` by tree path: ``<controller>/<signal>``,
``<controller>/metrics/<metric>``, ``<controller>/status``, ``<controller>/k_fail``, ``waypoints``)
and the figures; ``StudyResult.load(dir)`` reads them back typed.

Statistics: per trial over the seeds valid in that trial (status ok); the per-trial learning
curve over the seeds valid in every trial (the same set in each, so the curve shows learning, not
a changing set); failures counted by status.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any, NamedTuple

import jax
import numpy as np

from mfacjax._io import command, versions
from mfacjax._validate import check_int
from mfacjax.base import STATUS_NAMES
from mfacjax.scenarios import MissionOptions, Scenario, options_of
from mfacjax.sim import SaveAt, run_trials, seed_keys, summarize_seeds
from mfacjax.sim.summary import failure_counts
from mfacjax.studies.paper import check_sizes
from mfacjax.studies.result import Definition, StudyResult, definitions, register, unflatten
from mfacjax.studies.settings import Overrides, params_record

#: the table's columns
COLUMNS = ("cross_track_rmse_m", "cross_track_max_m", "corner_deviation_m", "depth_rmse_m", "heading_rmse_deg",
           "pitch_rmse_deg", "fin_activity_rad", "energy_kj", "completion_time_s")


# --------------------------------------------------------------------------- arrays (lv2.npz)
class Trajectory(NamedTuple):
    """What the study keeps of every step of the last trial, each (B, K) (seed, step): ``t`` [s];
    ``north``, ``east``, ``down`` [m] (NED position); ``roll``, ``pitch``, ``yaw`` [rad]; ``u``,
    ``v``, ``w`` [m/s] (body velocities); ``p``, ``q``, ``r`` [rad/s] (body rates); ``rudder``,
    ``stern`` [rad] (fin angles); ``psi_ref``, ``theta_ref`` [rad] (the guidance's references);
    ``cross_track`` [m]; ``depth_error`` [m] (``down`` minus the path depth)."""

    t: Any
    north: Any
    east: Any
    down: Any
    roll: Any
    pitch: Any
    yaw: Any
    u: Any
    v: Any
    w: Any
    p: Any
    q: Any
    r: Any
    rudder: Any
    stern: Any
    psi_ref: Any
    theta_ref: Any
    cross_track: Any
    depth_error: Any


#: what is recorded per step (every step of the last trial): the fields of :class:`Trajectory`
RECORD: tuple[str, ...] = Trajectory._fields


def record(out: Any) -> Trajectory:
    """The per-step signals the study keeps (module-level: a stable, hashable selector)."""
    return Trajectory(*(getattr(out, k) for k in RECORD))


_SAVE = SaveAt(fn=record)


class Lv2Run(NamedTuple):
    """One controller's run, host arrays (B seeds, J trials, K steps): ``metrics`` — the loop's
    metric name (``cross_track_rmse`` [m], ``pg_motion``, …; raw units, the scenario's
    :class:`~mfacjax.scenarios.MetricSpec` scales them for the record) → (B, J); ``status`` (B, J)
    int, 0 = valid, else the failure code; ``k_fail`` (B, J) int, the step a run failed at (a large
    sentinel for a valid one); ``trajectory`` (:class:`Trajectory`) of the last trial."""

    metrics: dict[str, np.ndarray]
    status: np.ndarray
    k_fail: np.ndarray
    trajectory: Trajectory

    def tree(self) -> dict[str, Any]:
        """The NPZ tree of one controller: its signals at its top level (``<controller>/north``),
        beside ``metrics``, ``status`` and ``k_fail`` (no signal is named so)."""
        return {**self.trajectory._asdict(), _METRICS: self.metrics, _STATUS: self.status, _K_FAIL: self.k_fail}

    @classmethod
    def from_tree(cls, t: Mapping[str, Any]) -> "Lv2Run":
        """The run of one controller's subtree of ``lv2.npz`` (:meth:`tree`)."""
        return cls(dict(t[_METRICS]), t[_STATUS], t[_K_FAIL], Trajectory(**{k: t[k] for k in RECORD}))


_METRICS, _STATUS, _K_FAIL = Lv2Run._fields[:3]
_WAYPOINTS = "waypoints"  # the NPZ key of the path (a controller cannot be named so: checked in run_lv2)


class Lv2Arrays(NamedTuple):
    """``lv2.npz``: per controller its :class:`Lv2Run` (``runs``, in the order they ran) and
    ``waypoints`` (W, 3) the path's corners, NED [m]."""

    runs: dict[str, Lv2Run]
    waypoints: np.ndarray

    def tree(self) -> dict[str, Any]:
        """The NPZ tree: the controllers (arms) at the top level, beside ``waypoints``."""
        return {**self.runs, _WAYPOINTS: self.waypoints}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> "Lv2Arrays":
        """The typed arrays of a saved ``lv2.npz`` (its tree paths)."""
        t = unflatten(arrays)
        wp = t.pop(_WAYPOINTS)
        return cls({c: Lv2Run.from_tree(r) for c, r in t.items()}, wp)


# --------------------------------------------------------------------------- record (lv2.json)
class Stats(NamedTuple):
    """One metric over the valid seeds: ``mean``, ``std``, ``p05``, ``p50``, ``p95`` (``np.quantile``,
    linear) in the metric's units (its key's suffix: ``_m``, ``_deg``, ``_kj``, …; ``None``: no seed
    valid) and ``n`` the number of valid seeds."""

    mean: float | None
    std: float | None
    p05: float | None
    p50: float | None
    p95: float | None
    n: int


STATS = Stats._fields[:-1]


class ControllerSummary(NamedTuple):
    """One controller of ``lv2.json`` (units: see :data:`CONTROLLER_DEFINITIONS`)."""

    label: str
    data_model: str | None
    gains: dict[str, Any]
    tuned_gains: dict[str, Any] | None
    metrics: dict[str, Stats]
    metrics_last_trial: dict[str, Stats]
    failures: int
    failures_by_status: dict[str, int]
    failures_last_trial: int
    per_trial: dict[str, Any]
    per_seed_status: list[str]
    pg_motion: float | None
    fixed_gain: bool
    wall_s: float

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "ControllerSummary":
        stats = lambda m: {k: Stats(**s) for k, s in m.items()}  # noqa: E731
        return cls(**{**d, _M: stats(d[_M]), _ML: stats(d[_ML])})


_M, _ML = ControllerSummary._fields[4:6]

#: field → meaning and units of one controller's entry of ``lv2.json``
CONTROLLER_DEFINITIONS: dict[str, Definition] = definitions(
    ControllerSummary,
    label=Definition("the controller's label in tables and figures"),
    data_model=Definition("the MFAC data model (CFDL, FFDL, ...); null: none (nothing adapts)"),
    gains=Definition("the scenario's gains of the controller, per loop"),
    tuned_gains=Definition("dotted path -> value that replaced the defaults (--gains, --set); null: none"),
    metrics=Definition(
        "trial 1: per metric mean, std, p05, p50, p95 over the valid seeds and n", "the metric key's suffix"
    ),
    metrics_last_trial=Definition("the last trial: as metrics", "the metric key's suffix"),
    failures=Definition("seeds failed in trial 1"),
    failures_by_status=Definition("trial 1: failed seeds per failure status"),
    failures_last_trial=Definition("seeds failed in the last trial"),
    per_trial=Definition(
        "per trial: the main metric's mean over the seeds valid in every trial, their number, the failures",
        "the main metric's",
    ),
    per_seed_status=Definition("trial 1: the status of each seed"),
    pg_motion=Definition(
        "max over the seeds (trial 1) of max_k |phi_i(k) - phi_i(1)| / |phi_i(1)|; null: not reported"
    ),
    fixed_gain=Definition("no data model, or the PG moved less than 2 % (pg_motion < 0.02)"),
    wall_s=Definition("wall-clock of the controller's run, compilation included", "s"),
)


class Lv2Record(NamedTuple):
    """``lv2.json``: ``config`` (scenario record, seeds, trials, learning, horizon, settings,
    params, statistics, command), ``controllers`` (name → :class:`ControllerSummary`),
    ``versions``, ``wall_s`` [s]."""

    config: dict[str, Any]
    controllers: dict[str, ControllerSummary]
    versions: dict[str, Any]
    wall_s: float

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "Lv2Record":
        """The typed record of a saved ``lv2.json`` (its ``definitions`` are the table's)."""
        rows = {c: ControllerSummary.from_json(r) for c, r in d[_CONTROLLERS].items()}
        return cls(**{**{k: d[k] for k in cls._fields}, _CONTROLLERS: rows})


_CONTROLLERS = Lv2Record._fields[1]

#: field → meaning and units of ``lv2.json`` (written beside the record)
DEFINITIONS: dict[str, Definition] = definitions(
    Lv2Record,
    config=Definition(
        "the configuration: scenario record, seeds, trials, learning, horizon, settings, params, command"
    ),
    controllers=Definition("per controller its summary (definitions: mfacjax.studies.lv2.CONTROLLER_DEFINITIONS)"),
    versions=Definition("package versions, XLA flags, git commit"),
    wall_s=Definition("wall-clock of the whole study", "s"),
)


# --------------------------------------------------------------------------- the study
def _stats(values: np.ndarray, valid: np.ndarray) -> Stats:
    s = summarize_seeds(values, valid)
    return Stats(*(s[k] for k in Stats._fields))


def run_lv2(
    sc: Scenario,
    *,
    seeds: int | None = None,
    trials: int | None = None,
    seed: int = 0,
    steps: int | None = None,
    dtype: str = "float32",
    controllers: tuple[str, ...] | None = None,
    overrides: Overrides = Overrides(),
    progress=None,
    learning: str = "ieso",
) -> StudyResult:
    """Run every controller of ``sc`` (default: all) for ``trials`` trials on ``seeds`` seeds,
    learning between trials by ``learning`` (one of :data:`mfacjax.learning.LEARNINGS`; ``ieso``:
    the IESO's own learning, as before). ``progress(name, wall_s)`` is called after each controller.
    Returns the :class:`StudyResult` ``lv2`` (record :class:`Lv2Record`, data :class:`Lv2Arrays`,
    three figures)."""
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
    sc.check_steps(K, allow_short=True)  # before the run: a horizon shorter than the path's is warned of
    ctrl = sc.controller_names if controllers is None else tuple(controllers)
    if _WAYPOINTS in ctrl:
        raise ValueError(f"controllers: a controller must not be named {_WAYPOINTS!r} (the NPZ key of the path)")
    keys = seed_keys(seed, B)
    t_start = time.perf_counter()
    runs: dict[str, Lv2Run] = {}
    walls: dict[str, float] = {}
    tuned: dict[str, Any] = {}
    recorded: dict[str, Any] = {}
    for name in ctrl:
        t0 = time.perf_counter()
        loop, params, xs = overrides.build(sc, name, steps=K, dtype=dtype)
        recorded[name] = params_record(params)
        tr = jax.device_get(
            run_trials(loop, params, keys, xs, J, learner=make_learner(learning, loop, controller=name), save=_SAVE)
        )
        runs[name] = Lv2Run(
            {k: np.asarray(v) for k, v in tr.metrics.items()},
            np.asarray(tr.status),
            np.asarray(tr.k_fail),
            Trajectory(*(np.asarray(v) for v in tr.last.trajectory)),
        )
        walls[name] = time.perf_counter() - t0
        tuned[name] = overrides.applied(name, params) or None
        if progress is not None:
            progress(name, walls[name])
    config = {
        **sc.describe(),
        "seeds": B,
        "trials": J,
        "learning": learning,
        "seed": seed,
        "steps": K,
        "horizon_s": K * sc.sample_time,
        "dtype": dtype,
        "controllers": list(ctrl),
        "gains_file": None if overrides.gains is None else overrides.gains.source,
        "settings": [str(s) for s in overrides.all],
        "params": recorded,
        "statistics": "metrics: over the seeds valid in that trial (status ok); per_trial: over the seeds valid in "
        "every "
        "trial (the same set in each, so the curve shows learning, not a changing set); failures counted by status",
        "command": command(),
    }
    rows = {name: summarize(sc, name, r, walls[name], tuned[name]) for name, r in runs.items()}
    rec = Lv2Record(config, rows, versions(), time.perf_counter() - t_start)
    data = Lv2Arrays(runs, np.asarray(sc.waypoints))
    return StudyResult.of("lv2", rec, data, definitions=DEFINITIONS, figures=_figures(sc, runs, B, J), table_fn=table)


def summarize(
    sc: Scenario, name: str, r: Lv2Run, wall_s: float, tuned_gains: dict[str, Any] | None
) -> ControllerSummary:
    """The record of controller ``name``'s run ``r``: per trial the scenario's metrics (scaled to
    their units) over the seeds valid in that trial, the learning curve of the main metric over the
    seeds valid in every trial, the failures, the PG-motion diagnostic."""
    main = sc.metric(sc.main_metric)
    st = r.status
    trial_summ = [{m.key: _stats(r.metrics[m.source][:, j] * m.scale, st[:, j] == 0) for m in sc.metrics}
                  for j in range(st.shape[1])]
    every = np.all(st == 0, axis=1)  # the same seeds in every trial
    xt = r.metrics[main.source] * main.scale
    spec = sc.controller(name)
    pg = _pg_motion(r.metrics, st)
    per_trial = {main.key: [_stats(xt[:, j], every).mean for j in range(st.shape[1])],
                 "seeds_valid_in_every_trial": int(np.sum(every)),
                 "failures": [int(np.sum(st[:, j] != 0)) for j in range(st.shape[1])]}
    return ControllerSummary(
        label=spec.label,
        data_model=spec.data_model,
        gains=spec.gains,
        # the values (path → value) that replaced the controller's defaults (--gains, --set)
        tuned_gains=tuned_gains,
        metrics=trial_summ[0],
        metrics_last_trial=trial_summ[-1],
        failures=int(np.sum(st[:, 0] != 0)),
        failures_by_status=dict(failure_counts(st[:, 0])),
        failures_last_trial=int(np.sum(st[:, -1] != 0)),
        per_trial=per_trial,
        per_seed_status=[STATUS_NAMES[int(s)] for s in st[:, 0]],
        # the PG-motion diagnostic: max over the seeds (trial 1) of max_k |phi_i(k) - phi_i(1)| / |phi_i(1)|;
        # fixed-gain below 2 %
        pg_motion=pg,
        fixed_gain=(not spec.data_model) or _fixed(pg),
        wall_s=wall_s,
    )


_PG = "pg_motion"  # the loop's metric of the PG-motion diagnostic (absent: the loop does not report it)


def _pg_motion(metrics: dict[str, np.ndarray], status: np.ndarray) -> float | None:
    """The PG-motion diagnostic (docs/equations.md §2.1) of a controller: max over the seeds of trial 1 of the run's
    ``pg_motion``
    (``None`` when the loop does not report it)."""
    if _PG not in metrics:
        return None
    v = np.asarray(metrics[_PG], float)[:, 0]
    v = v[np.isfinite(v)]
    return float(np.max(v)) if v.size else None


def _fixed(pg: float | None) -> bool:
    if pg is None:
        return False
    from mfacjax.metrics import fixed_gain

    return fixed_gain(pg)


def _figures(sc: Scenario, runs: dict[str, Lv2Run], seeds: int, trials: int) -> dict[str, Any]:
    from mfacjax.figures import lv2 as F

    note = F.title_note(seeds, trials)
    styles = sc.styles
    wp = sc.waypoints  # the Path (its arcs are drawn)
    xt = sc.metric(sc.main_metric).source  # the learning curve's metric (raw units: the loop's)
    return {
        "lv2_figure6.png": lambda: F.figure6(runs, waypoints=wp, styles=styles, note=note),
        "lv2_topview_depth.png": lambda: F.topview_depth(runs, waypoints=wp, styles=styles, note=note),
        "lv2_learning.png": lambda: F.learning(runs, styles=styles, metric=xt),
    }


@register("lv2")
def _load(summary: dict[str, Any], arrays: dict[str, np.ndarray]) -> StudyResult:
    try:
        data = Lv2Arrays.from_arrays(arrays) if arrays else None  # --no-npz: the record only
    except (
        KeyError,
        TypeError,
        AttributeError,
    ):  # an NPZ of the layout before tree paths (<c>/metric_<m>): arrays only
        data = None
    return StudyResult("lv2", summary, arrays, table_fn=table, record=Lv2Record.from_json(summary), data=data)


def _cell(m: Stats) -> str:
    v = m.mean
    return "—" if v is None or v != v else f"{v:.2f} ± {m.std:.2f}"


def table(run: Any) -> str:
    """The comparison table (Markdown) of a lv2 result (``run``: its :class:`Lv2Record` or the
    ``lv2.json`` mapping); controllers without a data model (no PG estimate: nothing adapts) or
    whose PG barely moved are marked *fixed-gain*."""
    rec = run if isinstance(run, Lv2Record) else Lv2Record.from_json(run)
    cfg = rec.config
    first = next(iter(rec.controllers.values()))
    cols = tuple(k for k in COLUMNS if k in first.metrics) or tuple(first.metrics)
    main = cfg.get("main_metric", "cross_track_rmse_m")
    head = "| controller | " + " | ".join(cols) + f" | failed (trial 1) | {main} per trial (seeds valid in all) |"
    lines = [
        f"{cfg.get('scenario', 'lv2')}, {cfg['seeds']} seeds, {cfg['trials']} trials; trial 1, mean ± std over "
        "valid seeds",
        head,
        "|" + "---|" * (len(cols) + 3),
    ]
    for c in rec.controllers.values():
        cells = [_cell(c.metrics[k]) for k in cols]
        why = ", ".join(f"{k} {v}" for k, v in c.failures_by_status.items() if v)
        per = ", ".join("—" if v is None or v != v else f"{v:.2f}" for v in c.per_trial[main])
        label = c.label + (" (fixed-gain)" if c.fixed_gain else "")
        lines.append(
            f"| {label} | "
            + " | ".join(cells)
            + f" | {c.failures}/{cfg['seeds']}"
            + (f" ({why})" if why else "")
            + f" | {per} |"
        )
    return "\n".join(lines)
