"""Monte Carlo at scale (``mfacjax montecarlo``): every chosen controller of a scenario over
streamed seeds, optionally at every point of a sweep (:mod:`mfacjax.studies.sweeps`), with the
worst case (``--worst-case``) and the replay of one seed (``mfacjax replay``).

Every point is a Monte Carlo batch of the same ``N`` seeds (common random numbers), all points
streamed together as one vmapped batch per chunk (:func:`mfacjax.sim.streaming.stream`).

Results: ``DIR/montecarlo.json`` (configuration, command, versions; per controller and point the
summary of :func:`summarize`; throughput; peak RSS), ``DIR/montecarlo.npz`` (per-seed metrics,
status, ``k_fail`` per controller, shape (P, N); the sweep values), and figures
``DIR/montecarlo_hist.png`` (per-seed distribution, tail marked) and ``DIR/montecarlo_map.png``
(robustness maps of a sweep).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import sys
import time
from pathlib import Path
from collections.abc import Mapping
from typing import Any, NamedTuple

import jax
import numpy as np

from mfacjax import scenarios
from mfacjax._io import command, versions
from mfacjax.scenarios import Scenario
from mfacjax.sim.summary import TAIL_QUANTILES, failure_probability, summarize_metrics
from mfacjax.studies.result import Definition, StudyResult, as_json, definitions, register, unflatten
from mfacjax.studies.settings import Overrides, Setting, params_record
from mfacjax.studies.sweeps import Sweep, apply_sweep, parse_sweep, sweep_points  # noqa: F401 (parse_sweep: public here too)

N_WORST = 10

def summarize(
    metrics: dict[str, np.ndarray], status: np.ndarray, k_fail: np.ndarray, main: str, *, n_worst: int = N_WORST
) -> dict[str, Any]:
    """Summary of one Monte Carlo batch (per-seed arrays of shape (N,)): per metric
    ``{n, mean, std, p05, p50, p95, p99, cvar95, max}`` over valid seeds; failures by status
    and the failure probability with its Wilson interval (95 %); and the worst seeds — the
    ``n_worst`` largest values of ``main`` among valid seeds and the first failed seeds, each
    with its index (replay it with ``mfacjax replay``)."""
    out = summarize_metrics(metrics, status, quantiles=TAIL_QUANTILES)
    out["failure_probability"] = failure_probability(status)
    v = np.where(status == 0, np.nan_to_num(np.asarray(metrics[main], float), nan=-np.inf), -np.inf)
    n_ok = int(np.sum(status == 0))
    idx = np.argsort(-v, kind="stable")[: min(n_worst, n_ok)]
    out["worst"] = as_json(WorstSeeds(
        main,
        [{"seed_index": int(i), main: float(metrics[main][i])} for i in idx],  # keyed by the metric's name
        [FailedSeed(int(i), int(status[i]), int(k_fail[i])) for i in np.flatnonzero(status != 0)[:n_worst]],
    ))
    return out


class FailedSeed(NamedTuple):
    """One failed seed of a batch: ``seed_index`` (in ``seed_keys(seed, seeds)``), ``status`` (the
    failure code) and ``k_fail`` (the step it failed at)."""

    seed_index: int
    status: int
    k_fail: int


class WorstSeeds(NamedTuple):
    """The worst seeds of a batch (``summary["worst"]``): ``metric`` (the main metric),
    ``valid`` — the largest values of it among the valid seeds, each ``{seed_index, <metric>:
    value}`` — and ``failed`` (:class:`FailedSeed`, the first failed seeds)."""

    metric: str
    valid: list[dict[str, Any]]
    failed: list[FailedSeed]


def peak_rss_mib() -> float:
    """Peak resident set size of this process (``VmHWM``) [MiB]; NaN where /proc is missing."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return math.nan


# --------------------------------------------------------------------------- the study
@dataclasses.dataclass(frozen=True)
class MonteCarloStudy:
    """A streamed Monte Carlo run: the scenario (by name or ``module:factory``, with factory
    options), controllers, seeds, chunk, sweep and the user's overrides (``--set``, ``--gains``).
    Everything needed to rebuild it (:meth:`to_json` / :meth:`from_json`: replay)."""

    scenario: str = "benchmark"
    controllers: tuple[str, ...] | None = None
    seeds: int = 1000
    seed: int = 0
    chunk: int | None = None
    sweeps: tuple[Sweep, ...] = ()
    lhs: int | None = None
    steps: int | None = None
    dtype: str = "float32"
    options: tuple[tuple[str, Any], ...] = ()  # scenario factory options (e.g. snr_db)
    overrides: Overrides = Overrides()

    def __post_init__(self) -> None:
        for name, v, lo in (("seeds", self.seeds, 1), ("seed", self.seed, 0)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
        if self.chunk is not None and (
            isinstance(self.chunk, bool) or not isinstance(self.chunk, (int, np.integer)) or self.chunk < 1
        ):
            raise ValueError(f"chunk must be an integer >= 1, got {self.chunk!r}")
        if self.steps is not None and (
            isinstance(self.steps, bool) or not isinstance(self.steps, (int, np.integer)) or self.steps < 1
        ):
            raise ValueError(f"steps must be an integer >= 1, got {self.steps!r}")
        for c in self.ctrl:
            self.sc.controller(c)  # refuses by name
        sweep_points(self.sweeps, self.lhs, self.seed)  # refuses now, by name

    @property
    def sc(self) -> Scenario:
        try:
            return scenarios.get(self.scenario, **dict(self.options))
        except TypeError as exc:  # an option the scenario's factory does not take
            raise ValueError(f"scenario {self.scenario!r}: {exc}") from None

    @property
    def K(self) -> int:
        return self.sc.steps if self.steps is None else self.steps

    @property
    def ctrl(self) -> tuple[str, ...]:
        return self.sc.defaults if self.controllers is None else tuple(self.controllers)

    @property
    def chunk_size(self) -> int:
        from mfacjax.sim.streaming import balanced_chunk

        if self.chunk is not None:
            return self.chunk
        return balanced_chunk(self.seeds * self.points().shape[0], self.sc.chunk)

    def points(self) -> np.ndarray:
        return sweep_points(self.sweeps, self.lhs, self.seed)

    def nominal(self) -> np.ndarray:
        """Nominal value of each swept parameter (D,): the first controller's, first leaf; 1 for factors."""
        from mfacjax import tree

        if not self.sweeps:
            return np.zeros(0)
        params = self.setup(self.ctrl[0])[1]
        return np.asarray(
            [1.0 if s.relative else float(jax.tree.leaves(tree.get(params, s.path))[0]) for s in self.sweeps]
        )

    def setup(self, controller: str) -> tuple[Any, Any, Any]:
        """``(loop, params, xs)`` of ``controller`` with the overrides applied (no sweep)."""
        loop, params, xs = self.overrides.build(self.sc, controller, steps=self.K, dtype=self.dtype)
        return loop, params, xs

    def prepare(self) -> dict[str, tuple[Any, Any, Any, Any]]:
        """Per controller ``(loop, params, params_axis, xs)`` with the overrides and the sweep
        applied (validates every override and sweep path before anything runs)."""
        sc = self.sc
        self.overrides.check(sc, self.ctrl, steps=self.K, dtype=self.dtype)
        sc.check_steps(self.K, allow_short=True)  # a horizon shorter than the path's is warned of before the run
        pts = self.points()
        out = {}
        for c in self.ctrl:
            loop, params, xs = self.setup(c)
            params, axis = apply_sweep(sc, params, self.sweeps, pts)
            out[c] = (loop, params, axis, xs)
        return out

    def config(self) -> dict[str, Any]:
        """``montecarlo.json``'s ``config``: the scenario's description
        (:meth:`~mfacjax.scenarios.Scenario.describe`) and the :class:`MonteCarloConfig` of the run, in one object."""
        run = MonteCarloConfig(
            steps=self.K, dtype=self.dtype, controllers=list(self.ctrl), seeds=self.seeds, seed=self.seed,
            chunk=self.chunk_size,
            keys="run (point p, seed i) uses seed_keys(seed, seeds)[i] at every point (common random numbers)",
            sweep=[SweptPath(s.name.rstrip("*"), s.relative, list(s.values), s.bounds) for s in self.sweeps],
            lhs=self.lhs, points=self.points().tolist(), settings=[str(s) for s in self.overrides.all],
            gains_file=None if self.overrides.gains is None else self.overrides.gains.source,
            params={c: params_record(self.setup(c)[1]) for c in self.ctrl},
            statistics="over the seeds valid at that point (status ok); quantiles np.quantile (linear); cvar95 = "
                       "mean of the worst ceil(5 %) values",
            command=command(), versions=versions())
        return {**self.sc.describe(), **as_json(run)}

    def spec(self) -> "ReplaySpec":
        """What :meth:`from_json` needs to rebuild this study (replay), typed."""
        return ReplaySpec(
            self.scenario,
            [list(o) for o in self.options],
            self.K,
            self.dtype,
            list(self.ctrl),
            self.seeds,
            self.seed,
            self.chunk_size,
            self.lhs,
            [SweepSpec(list(s.path), list(s.values), s.relative, s.bounds) for s in self.sweeps],
            [[x.controller, x.path, x.value] for x in self.overrides.all],
            None if self.overrides.gains is None else self.overrides.gains.source,
        )

    def to_json(self) -> dict[str, Any]:
        """:meth:`spec` as JSON (``montecarlo.json``'s ``replay``; the chunk store's configuration)."""
        return as_json(self.spec())

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "MonteCarloStudy":
        """The study a ``replay`` record (:class:`ReplaySpec` as JSON, or the layout of earlier versions) rebuilds."""
        if isinstance(d["scenario"], dict):  # results of earlier versions: {"name", "steps", "snr_db", "dtype"}
            old = d["scenario"]
            takes = inspect.signature(scenarios.resolve(old["name"])).parameters
            options = [["snr_db", old["snr_db"]]] if "snr_db" in old and "snr_db" in takes else []
            d = {
                **d,
                "scenario": old["name"],
                "options": options,
                "steps": old.get("steps"),
                "dtype": old.get("dtype", "float32"),
            }
        r = ReplaySpec(**{**{f: ReplaySpec._field_defaults[f] for f in ReplaySpec._field_defaults}, **d})
        sweeps = tuple(
            Sweep(
                tuple(w["path"]), tuple(w["values"]), w["relative"], None if w["bounds"] is None else tuple(w["bounds"])
            )
            for w in r.sweeps
        )
        settings = tuple(Setting(p, v, c) for c, p, v in r.settings)
        return cls(r.scenario, tuple(r.controllers), r.seeds, r.seed, r.chunk, sweeps, r.lhs, r.steps, r.dtype,
                   tuple(tuple(o) for o in r.options), Overrides(settings))


class SweptPath(NamedTuple):
    """One swept parameter as ``config.sweep`` records it: ``path`` (dotted, without a trailing
    ``*``), ``relative`` (factors on the nominal), ``values`` (the grid's), ``bounds`` ([lo, hi] of a
    Latin hypercube; ``None``: a grid)."""

    path: str
    relative: bool
    values: list[float]
    bounds: Any


class MonteCarloConfig(NamedTuple):
    """What the Monte Carlo study records of its run (``config`` of ``montecarlo.json``, beside the
    scenario's description): ``steps`` K, ``dtype``, ``controllers``, ``seeds`` N, ``seed`` (the base
    seed), ``chunk`` (seeds per chunk), ``keys`` (how the runs draw their keys), ``sweep``
    (:class:`SweptPath` per swept parameter), ``lhs`` (Latin-hypercube points; ``None``: a grid),
    ``points`` (P, S) the swept values, ``settings`` (the ``--set`` lines), ``gains_file``
    (``--gains``; ``None``: none), ``params`` (every leaf by path, per controller), ``statistics``
    (how the summaries are computed), ``command``, ``versions``."""

    steps: int
    dtype: str
    controllers: list[str]
    seeds: int
    seed: int
    chunk: int | None
    keys: str
    sweep: list[SweptPath]
    lhs: int | None
    points: list[list[float]]
    settings: list[str]
    gains_file: str | None
    params: dict[str, Any]
    statistics: str
    command: str
    versions: dict[str, Any]


class SweepSpec(NamedTuple):
    """One swept parameter: ``path`` (keys), ``values`` (or the LO:HI:N grid's), ``relative``
    (factors on the nominal), ``bounds`` ([lo, hi] of a Latin hypercube, ``None``: a grid)."""

    path: list
    values: list
    relative: bool
    bounds: list | None


class ReplaySpec(NamedTuple):
    """What rebuilds a :class:`MonteCarloStudy` (``montecarlo.json``'s ``replay``): ``scenario``
    (a name or ``module:factory``) with its factory ``options`` ([[name, value], …], e.g.
    ``snr_db``, ``path``), horizon ``steps``, ``dtype``, ``controllers``, ``seeds``, ``seed``,
    ``chunk``, ``lhs``, ``sweeps`` (:class:`SweepSpec`), ``settings`` ([[controller, path, value],
    …]: the ``--gains`` file's, then each ``--set``) and ``gains_file`` (the ``--gains`` file read, or ``None``)."""

    scenario: str
    options: list = []
    steps: int | None = None
    dtype: str = "float32"
    controllers: list = []
    seeds: int = 1
    seed: int = 0
    chunk: int | None = None
    lhs: int | None = None
    sweeps: list = []
    settings: list = []
    gains_file: str | None = None


# --------------------------------------------------------------------------- records
class Batch(NamedTuple):
    """Per-seed results of one controller at every sweep point (P points, N seeds; common
    random numbers: seed i uses the same key at every point).

    ``metrics``: reported metric name → value per point and seed, (P, N) float (units: the
    scenario's :class:`~mfacjax.scenarios.MetricSpec`); ``status``: (P, N) int, 0 = valid run, else
    the failure code (:data:`mfacjax.sim.summary.STATUS_NAMES`); ``k_fail``: (P, N) int, the step
    at which a failed run failed (a large sentinel for a valid one)."""

    metrics: dict[str, np.ndarray]
    status: np.ndarray
    k_fail: np.ndarray


class SweepArrays(NamedTuple):
    """The sweep of a run: ``values`` (P, D) the swept parameters at each point (a factor on the
    nominal for ``PATH*``), ``paths`` (D,) str their names (``PATH*``: relative), ``nominal``
    (D,) the nominal value of each (1 for a factor). No sweep: P = 1, D = 0."""

    values: np.ndarray
    paths: np.ndarray
    nominal: np.ndarray


class MonteCarloArrays(NamedTuple):
    """``montecarlo.npz``: ``sweep/{values,paths,nominal}`` and, per controller ``c``,
    ``c/metrics/<metric>``, ``c/status``, ``c/k_fail`` (:class:`Batch`)."""

    sweep: SweepArrays
    runs: dict[str, Batch]

    def tree(self) -> dict[str, Any]:
        """The NPZ tree: the controllers (arms) at the top level, beside ``sweep``."""
        return {**self.runs, _SWEEP: self.sweep}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> "MonteCarloArrays":
        """The typed arrays of a saved ``montecarlo.npz`` (its tree paths)."""
        t = unflatten(arrays)
        sweep = SweepArrays(**t.pop(_SWEEP))
        return cls(sweep, {c: Batch(**b) for c, b in t.items()})


_SWEEP = "sweep"  # the NPZ subtree of the sweep (a controller cannot be named so: checked in run)


class PointSummary(NamedTuple):
    """One sweep point of one controller: ``values`` (swept path → value at the point) and
    ``summary`` (:func:`summarize`: per metric its statistics over the valid seeds, the failure
    probability with its Wilson interval, the worst seeds)."""

    values: dict[str, float]
    summary: dict[str, Any]


class ControllerRun(NamedTuple):
    """One controller's streamed run: ``points`` (:class:`PointSummary` per sweep point);
    ``throughput_seed_steps_per_s`` [seed-steps/s] over the chunks after the first; ``wall_s``
    [s] the whole stream; ``first_chunk_s`` [s] (it compiles; ``None``: every chunk resumed);
    ``chunk`` runs per chunk; ``chunks_run`` / ``chunks_resumed`` counts."""

    points: list[PointSummary]
    throughput_seed_steps_per_s: float | None
    wall_s: float
    first_chunk_s: float | None
    chunk: int
    chunks_run: int
    chunks_resumed: int


class MonteCarloRecord(NamedTuple):
    """``montecarlo.json``: ``study`` (``"montecarlo"``), ``config`` (:meth:`MonteCarloStudy.config`),
    ``replay`` (:meth:`MonteCarloStudy.to_json`: what rebuilds the study), ``controllers`` (name →
    :class:`ControllerRun`), ``throughput_seed_steps_per_s`` [seed-steps/s] over every
    controller, ``wall_s`` [s], ``peak_rss_mib`` [MiB] and, after ``--worst-case``, ``worst_case``
    (:func:`worst_case`)."""

    study: str
    config: dict[str, Any]
    replay: dict[str, Any]
    controllers: dict[str, ControllerRun]
    throughput_seed_steps_per_s: float | None
    wall_s: float
    peak_rss_mib: float
    worst_case: dict[str, Any] | None = None

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "MonteCarloRecord":
        """The typed record of a saved ``montecarlo.json`` (its ``definitions`` are the table's)."""
        runs = {
            c: ControllerRun(**{**r, "points": [PointSummary(**p) for p in r["points"]]})
            for c, r in d["controllers"].items()
        }
        fields = {k: d[k] for k in cls._fields if k in d}
        return cls(**{**fields, "controllers": runs})


#: field → meaning and units of ``montecarlo.json`` (written beside the record)
DEFINITIONS: dict[str, Definition] = definitions(
    MonteCarloRecord,
    study=Definition("the study kind, 'montecarlo'"),
    config=Definition(
        "the configuration: scenario record, horizon, seeds, chunk, sweep, settings, params, command, versions"
    ),
    replay=Definition("what rebuilds the study (mfacjax replay): scenario and its factory options, sweeps, settings"),
    controllers=Definition("per controller: per sweep point the summary over the seeds; throughput and timing"),
    throughput_seed_steps_per_s=Definition(
        "seed-steps per second over the chunks after the first (which compiles)", "1/s"
    ),
    wall_s=Definition("wall-clock of the whole run", "s"),
    peak_rss_mib=Definition("peak resident set size of the process (VmHWM)", "MiB"),
    worst_case=Definition(
        "--worst-case: the search space and per controller the worst-case report (null: not searched)"
    ),
)


def run(study: MonteCarloStudy, store: str | Path | None = None, *, resume: bool = False, progress: Any = True,
        plot: bool = True) -> StudyResult:
    """Stream ``study``: a :class:`StudyResult` (``montecarlo``: :class:`MonteCarloRecord`,
    :class:`MonteCarloArrays`, figures ``montecarlo_hist.png`` and, with a sweep,
    ``montecarlo_map.png``); ``.save(dir)`` writes them. Finished chunks live in
    ``store/.montecarlo_<controller>/`` (``store``: the output folder; ``None``: no store, nothing
    written) until the result is saved (its ``scratch``); ``resume=True`` continues an
    interrupted run from them. ``plot=False``: no figures."""
    from mfacjax.sim.streaming import stream

    root = None if store is None else Path(store)
    if root is not None and root.exists() and not root.is_dir():
        raise ValueError(f"out_dir must be a directory, but {str(root)!r} is a file")
    if _SWEEP in study.ctrl:
        raise ValueError(f"controllers: a controller must not be named {_SWEEP!r} (the NPZ subtree of the sweep)")
    prepared = study.prepare()  # every sweep path checked before anything is written
    pts = study.points()
    sc = study.sc
    t_all = time.perf_counter()
    sweep = SweepArrays(pts, np.asarray([s.name for s in study.sweeps], dtype=str), study.nominal())
    batches: dict[str, Batch] = {}
    controllers: dict[str, ControllerRun] = {}
    stores = []
    total_steps, total_wall = 0, 0.0
    for c, (loop, params, axis, xs) in prepared.items():
        where = None if root is None else root / f".montecarlo_{c}"
        r = stream(
            loop,
            params,
            xs,
            study.seeds,
            seed=study.seed,
            chunk=study.chunk_size,
            params_axis=axis,
            store=where,
            resume=resume,
            config={"study": study.to_json(), "controller": c},
            progress=progress,
            desc=f"montecarlo {sc.name} {c}",
        )
        if where is not None:
            stores.append(where)
        m = {k: np.asarray(v) for k, v in sc.report(r.metrics).items()}
        batches[c] = Batch(m, r.status, r.k_fail)
        points = [PointSummary({s.name: float(pts[p, d]) for d, s in enumerate(study.sweeps)},
                               summarize({k: v[p] for k, v in m.items()}, r.status[p], r.k_fail[p], sc.main_metric))
                  for p in range(pts.shape[0])]
        steady = r.chunk_s[1:] or r.chunk_s  # the first chunk compiles
        if steady:
            total_steps += len(steady) * r.chunk * r.steps
            total_wall += sum(steady)
        controllers[c] = ControllerRun(
            points,
            r.seed_steps_per_s,
            r.wall_s,
            r.chunk_s[0] if r.chunk_s else None,
            r.chunk,
            r.chunks_run,
            r.chunks_resumed,
        )
    record = MonteCarloRecord(
        "montecarlo",
        study.config(),
        study.to_json(),
        controllers,
        total_steps / total_wall if total_wall > 0 else None,
        time.perf_counter() - t_all,
        peak_rss_mib(),
    )
    return _result(study, record, MonteCarloArrays(sweep, batches), plot=plot, scratch=tuple(stores))


def _result(study: MonteCarloStudy, record: MonteCarloRecord, data: MonteCarloArrays, *, plot: bool = True,
            scratch: tuple[Path, ...] = (), extra: dict[str, Any] | None = None) -> StudyResult:
    figs: dict[str, Any] = {}
    if plot:
        figs["montecarlo_hist.png"] = lambda: histogram_figure(study, data)
        if study.sweeps:
            figs["montecarlo_map.png"] = lambda: map_figure(study, data)
        figs.update(extra or {})
    return StudyResult.of(
        "montecarlo",
        record,
        data,
        definitions=DEFINITIONS,
        figures=figs,
        table_fn=table,
        json_indent=1,
        scratch=scratch,
    )


@register("montecarlo")
def _load(summary: dict[str, Any], arrays: dict[str, np.ndarray]) -> StudyResult:
    record = MonteCarloRecord.from_json(summary)
    try:
        data = MonteCarloArrays.from_arrays(arrays) if arrays else None
    except (KeyError, TypeError):  # an NPZ of the layout before tree paths (rmse_ffdl, sweep_values): arrays only
        data = None
    return StudyResult("montecarlo", summary, arrays, table_fn=table, json_indent=1, record=record, data=data)


# --------------------------------------------------------------------------- replay
def _replay_spec(run: Any) -> dict[str, Any]:
    """The study's rebuild record (``replay``) of a :class:`StudyResult`, a :class:`MonteCarloRecord`
    or the ``montecarlo.json`` mapping."""
    if isinstance(run, StudyResult):
        run = run.record if run.record is not None else MonteCarloRecord.from_json(run.summary)
    if isinstance(run, MonteCarloRecord):
        return run.replay
    return MonteCarloRecord.from_json(run).replay


def replay(run: Any, controller: str, seed_index: int, point: int = 0):
    """One seed of a finished run (``run``: its :class:`StudyResult`, e.g.
    ``StudyResult.load(dir)``, its :class:`MonteCarloRecord` or the ``montecarlo.json`` mapping)
    again, with every per-step output (the loop's outputs as a pytree, time axis K): returns
    ``(Result, the rebuilt MonteCarloStudy)``. The run uses key ``seed_keys(seed, N)[seed_index]``
    and the parameters of sweep point ``point``."""
    from mfacjax.sim import SaveAt, seed_keys, simulate
    from mfacjax.sim.streaming import _leaf_axes

    study = MonteCarloStudy.from_json(_replay_spec(run))
    if controller not in study.ctrl:
        raise ValueError(f"--controller must be one of the run's controllers {study.ctrl}, got {controller!r}")
    if not 0 <= seed_index < study.seeds:
        raise ValueError(f"--seed-index must be in [0, {study.seeds - 1}], got {seed_index}")
    P = study.points().shape[0]
    if not 0 <= point < P:
        raise ValueError(f"--point must be in [0, {P - 1}], got {point}")
    loop, params, axis, xs = study.prepare()[controller]
    if axis is not None:
        leaves, treedef = jax.tree.flatten(params)
        params = jax.tree.unflatten(
            treedef, [x if ax is None else x[point] for ax, x in zip(_leaf_axes(params, axis), leaves)]
        )
    keys = seed_keys(study.seed, study.seeds)[seed_index : seed_index + 1]
    return jax.device_get(simulate(loop, params, keys, xs, save=SaveAt())), study


def worst_case(study: MonteCarloStudy, result: StudyResult, *, energy: float | None = None, steps: int | None = None,
               plot: bool = True, bounds: dict[str, tuple[float, float]] | None = None) -> StudyResult:
    """``--worst-case``: per controller, at the nominal configuration (no sweep) and the key of
    seed 0, search the scenario's worst-case space (:class:`mfacjax.scenarios.WorstCaseSpace`):
    ``input`` — :func:`mfacjax.robustness.worst_case.search` (input disturbance of energy
    ``≤ energy``); ``parameters`` — :func:`~mfacjax.robustness.worst_case.search_parameters` over
    the box ``bounds`` (default the scenario's). Returns ``result`` with the reports in its
    record's ``worst_case`` and one figure per controller (``montecarlo_worst_case_<c>.png``);
    nothing is written (``.save(dir)`` does)."""
    from mfacjax.robustness import worst_case as W
    from mfacjax.sim import seed_keys

    sc = study.sc
    space = sc.worst_case
    if space is None:
        raise ValueError(f"--worst-case: scenario {sc.name!r} declares no worst-case search space")
    steps = space.steps if steps is None else steps
    energy = space.energy if energy is None else energy
    box = {p: (lo, hi) for p, lo, hi in space.bounds} if bounds is None else dict(bounds)
    nominal = dataclasses.replace(study, sweeps=(), lhs=None)
    key = seed_keys(study.seed, 1)[0]
    reports, figs = {}, {}
    raw = space.metric
    boxed = space.kind == "parameters"
    for c, (loop, params, _, xs) in nominal.prepare().items():
        if boxed:
            res = W.search_parameters(loop, params, xs, bounds=box, key=key, metric=raw, steps=steps, seed=study.seed)
            where = " at " + ", ".join(f"{p} = {v:.3g}" for p, v in zip(box, np.atleast_1d(res.disturbance)))
        else:
            res = W.search(loop, params, xs, energy=energy, key=key, metric=raw, steps=steps)
            where = ""
        reports[c] = W.report(res)
        print(f"  worst case {c:9s}: {raw} {res.cost:.5g}{where} (nominal {res.nominal_cost:.5g}); "
              f"worst of {res.random_costs.size} random draws {res.random_worst:.5g}", file=sys.stderr)
        if plot:
            draw = (
                (lambda r=res: W.plot_parameters(r, labels=dict(space.labels))) if boxed else (lambda r=res: W.plot(r))
            )
            figs[f"montecarlo_worst_case_{c}.png"] = draw
    what = {"searched": {k: list(v) for k, v in box.items()}, "metric": raw} if boxed else {"energy_bound": energy}
    record = result.record._replace(worst_case={**what, "steps": steps, "key": "seed_keys(seed, 1)[0]",
                                                "configuration": "nominal (no sweep)", "controllers": reports})
    return _result(study, record, result.data, plot=plot, scratch=result.scratch, extra=figs)


# --------------------------------------------------------------------------- figures
def _axis_label(s: Sweep) -> str:
    base = s.name.rstrip("*")
    return f"{base} [× nominal]" if s.relative else base


def _fig_data(study: MonteCarloStudy, metric: str | None = None) -> dict[str, Any]:
    sc = study.sc
    m = sc.metric(metric or sc.main_metric)
    name = m.key
    if m.unit and name.lower().endswith("_" + m.unit.lower()):  # cross_track_rmse_m → cross track rmse [m]
        name = name[: -len(m.unit) - 1]
    return {"controllers": study.ctrl, "styles": sc.styles, "metric": m.key,
            "metric_label": f"{name.replace('_', ' ')} [{m.unit}]" if m.unit else name, "name": sc.name}


def _data(data: Any) -> MonteCarloArrays:
    """The typed arrays of ``data``: a :class:`StudyResult`, :class:`MonteCarloArrays` or the NPZ mapping."""
    if isinstance(data, StudyResult):
        data = data.data if data.data is not None else data.arrays
    return data if isinstance(data, MonteCarloArrays) else MonteCarloArrays.from_arrays(data)


def histogram_figure(study: MonteCarloStudy, data: Any, point: int | None = None):
    """The per-seed distribution figure (:func:`mfacjax.figures.montecarlo.histogram`) of ``data``
    (the run's :class:`StudyResult` or :class:`MonteCarloArrays`) at sweep point ``point``."""
    from mfacjax.figures import montecarlo as F

    d = _data(data)
    return F.histogram(d.runs, d.sweep, point, sweep_names=[s.name for s in study.sweeps], **_fig_data(study))


def map_figure(study: MonteCarloStudy, data: Any, metric: str | None = None, stat: str = "mean"):
    """The robustness maps (:func:`mfacjax.figures.montecarlo.robustness_map`) of ``data``."""
    from mfacjax.figures import montecarlo as F

    d = _data(data)
    grid = [s.values for s in study.sweeps] if len(study.sweeps) == 2 and study.lhs is None else None
    return F.robustness_map(d.runs, d.sweep, stat=stat, grid=grid, axis_labels=[_axis_label(s) for s in study.sweeps],
                            **_fig_data(study, metric))


def replay_figure(study: MonteCarloStudy, r, controller: str, seed_index: int, point: int):
    from mfacjax.figures import montecarlo as F

    sc = study.sc
    return F.replay(r, title=f"replay: {sc.name}, {sc.labels[controller]}, seed index {seed_index}, point {point}",
                    reference=None if sc.reference is None else np.asarray(sc.reference(study.K)),
                    waypoints=sc.waypoints)


def table(run: Any, *, max_points: int = 8) -> str:
    """The printed summary of a Monte Carlo result (``run``: its :class:`MonteCarloRecord` or the
    ``montecarlo.json`` mapping): per controller and sweep point the main metric (mean, p99,
    CVaR₉₅), the failure probability with its 95 % Wilson interval; the throughput."""
    rec = run if isinstance(run, MonteCarloRecord) else MonteCarloRecord.from_json(run)
    main = rec.config["main_metric"]
    lines = []
    for c, res in rec.controllers.items():
        for pt in res.points[:max_points]:
            m, f = pt.summary[main], pt.summary["failure_probability"]["any"]
            where = ", ".join(f"{k}={v:.3g}" for k, v in pt.values.items())
            stat = "None (every seed failed)" if m["mean"] is None or m["mean"] != m["mean"] else \
                f"mean {m['mean']:.5g}, p99 {m['p99']:.5g}, CVaR95 {m['cvar95']:.5g}"
            lines.append(f"  {c:9s} {where} {main}: {stat}; P(fail) {f['p']:.3g} [{f['lo']:.3g}, {f['hi']:.3g}]")
        if len(res.points) > max_points:
            lines.append(f"  … {len(res.points) - max_points} more points in montecarlo.json")
    tp = rec.throughput_seed_steps_per_s
    lines.append(
        f"  throughput {tp:.3g} seed-steps/s (chunks after the first, which compiles), peak RSS {rec.peak_rss_mib:.0f} "
        "MiB"
        if tp
        else f"  every chunk resumed from disk; peak RSS {rec.peak_rss_mib:.0f} MiB"
    )
    return "\n".join(lines)
