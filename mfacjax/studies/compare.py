"""Paired comparison maps (``mfacjax compare``): two arms of one scenario — two controller rows,
or one row under two settings — run on the **same seeds** at every cell of a sweep grid (or of a
Latin hypercube), and per cell the paired difference of one metric, arm B minus arm A:

    d_i(p) = m_B,i(p) − m_A,i(p)        over the seeds i valid in both arms at cell p,

its mean and Student 95 % t-interval from :func:`mfacjax.sim.result.paired_table` (the one
implementation of the paired statistic, also behind :func:`mfacjax.sim.result.compare`), and a
verdict by the refereed rule (:func:`mfacjax.stats.refereed`) with the smallest effect of interest
δ and the claimed sign, Holm-adjusted across the cells (:func:`mfacjax.stats.referee_rows`). A
seed that failed (status ≠ ok) in either arm at a cell is left out of that cell's pairs; ``n`` and
the failures of each arm are reported.

Each arm is a :class:`~mfacjax.studies.montecarlo.MonteCarloStudy` of one controller over the same
seeds, seed keys and sweep points (common random numbers: seed ``i`` draws the same current, waves
and noise in both arms at every cell); the arm's own settings (``--arm-set B:PATH=V``) come after
the shared ``--gains`` and ``--set``.

Results: ``DIR/compare.json`` (:class:`CompareRecord`: configuration, command, versions, machine,
the arms, one :class:`Cell` per point), ``DIR/compare.npz`` (:class:`CompareArrays`: per arm the
per-seed metrics, status and ``k_fail``, shape (P, N); the sweep) and ``DIR/compare.png`` (a 2-D
grid: the map of the mean difference with its verdict marked in each cell; 1-D: the mean
difference against the swept value with its 95 % band; otherwise one row per cell).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from mfacjax import scenarios
from mfacjax._host import machine
from mfacjax._io import command, versions
from mfacjax.scenarios import Scenario
from mfacjax.sim.result import paired_table
from mfacjax.stats import DIRECTIONS, REFEREED_RULE, REFEREED_VERDICTS, paired_differences, referee_rows, refereed
from mfacjax.studies.montecarlo import Batch, MonteCarloStudy, SweepArrays, SweptPath, peak_rss_mib
from mfacjax.studies.montecarlo import run as run_montecarlo
from mfacjax.studies.result import Definition, StudyResult, definitions, register, unflatten
from mfacjax.studies.settings import Overrides, Setting, params_record
from mfacjax.studies.sweeps import Sweep, sweep_points
from mfacjax.tree import as_path

#: the two arms' names: the effect is B − A
ARM_NAMES = ("A", "B")
#: δ used for ``delta = 0`` (the tests against 0: no cell can be "equivalent")
TINY_DELTA = float(np.finfo(np.float64).tiny)


@dataclasses.dataclass(frozen=True)
class Arm:
    """One arm: ``name`` (``"A"`` or ``"B"``), the ``controller`` row and the arm's own
    ``settings`` (applied after the shared overrides)."""

    name: str
    controller: str
    settings: tuple[Setting, ...] = ()

    def label(self, sc: Scenario) -> str:
        extra = ", ".join(f"{s.path}={s.value:g}" for s in self.settings)
        return sc.labels[self.controller] + (f" [{extra}]" if extra else "")


@dataclasses.dataclass(frozen=True)
class CompareStudy:
    """Two arms of ``scenario`` (a name or ``module:factory``, with factory ``options``) over
    ``seeds`` seeds from base ``seed``, at every point of ``sweeps`` (a grid, or ``lhs`` points of a
    Latin hypercube), horizon ``steps`` (``None``: the scenario's), ``dtype``; the shared
    ``overrides`` (``--gains``, ``--set``); the compared ``metric`` (``None``: the scenario's main
    metric), the smallest effect of interest ``delta`` ≥ 0 [metric units] (0: tests against 0) and
    the claimed sign ``direction`` of B − A (``"negative"``: B lower)."""

    scenario: str
    arms: tuple[Arm, Arm]
    seeds: int = 64
    seed: int = 0
    sweeps: tuple[Sweep, ...] = ()
    lhs: int | None = None
    steps: int | None = None
    dtype: str = "float32"
    options: tuple[tuple[str, Any], ...] = ()
    overrides: Overrides = Overrides()
    metric: str | None = None
    delta: float = 0.0
    direction: str = "negative"
    chunk: int | None = None

    def __post_init__(self) -> None:
        if len(self.arms) != 2 or tuple(a.name for a in self.arms) != ARM_NAMES:
            raise ValueError(f"arms must be two arms named {ARM_NAMES}, got {[a.name for a in self.arms]}")
        a, b = self.arms
        if a.controller == b.controller and a.settings == b.settings:
            raise ValueError(f"arms: A and B are the same ({a.controller!r} with the same settings); name two "
                             "controllers or give an arm its own settings (--arm-set B:PATH=VALUE)")
        for name, v, lo in (("seeds", self.seeds, 2), ("seed", self.seed, 0)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
        if not (isinstance(self.delta, (int, float)) and math.isfinite(self.delta) and self.delta >= 0):
            raise ValueError(f"delta (the smallest effect of interest) must be a finite number >= 0, got "
                             f"{self.delta!r}")
        if self.direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {DIRECTIONS}, got {self.direction!r}")
        sc = self.sc
        for arm in self.arms:
            sc.controller(arm.controller)  # refuses by name
        sweep_points(self.sweeps, self.lhs, self.seed)  # refuses now, by name

    @property
    def sc(self) -> Scenario:
        try:
            return scenarios.get(self.scenario, **dict(self.options))
        except TypeError as exc:
            raise ValueError(f"scenario {self.scenario!r}: {exc}") from None

    @property
    def metric_key(self) -> str:
        return self.metric or self.sc.main_metric

    @property
    def K(self) -> int:
        return self.sc.steps if self.steps is None else self.steps

    def metric_names(self) -> tuple[str, ...]:
        """The metrics a run reports: the scenario's declared ones, else the loop's own (read from
        the shapes of a 2-step run of arm A, nothing computed)."""
        sc = self.sc
        if sc.metrics:
            return tuple(m.key for m in sc.metrics)
        import jax

        from mfacjax.sim import METRICS_ONLY, seed_keys, simulate

        loop, params, xs = sc.build(self.arms[0].controller, steps=2, dtype=self.dtype)
        r = jax.eval_shape(lambda p: simulate(loop, p, seed_keys(0, 1), xs, save=METRICS_ONLY), params)
        return tuple(sc.report(r.metrics))

    def arm_study(self, arm: Arm) -> MonteCarloStudy:
        """The Monte Carlo study of one arm: its controller over the shared seeds and sweep, with
        the shared overrides and then the arm's own settings."""
        ov = Overrides(self.overrides.settings + arm.settings, self.overrides.gains)
        return MonteCarloStudy(self.scenario, (arm.controller,), self.seeds, self.seed, self.chunk, self.sweeps,
                               self.lhs, self.steps, self.dtype, self.options, ov)

    def points(self) -> np.ndarray:
        return sweep_points(self.sweeps, self.lhs, self.seed)

    def prepare(self) -> None:
        """Every override, arm setting and sweep path checked (params only, nothing runs), and the
        horizon against the path (:meth:`~mfacjax.scenarios.Scenario.check_steps`)."""
        names = self.metric_names()
        if self.metric_key not in names:
            raise ValueError(f"metric must be one of {', '.join(names)} (scenario {self.sc.name!r}), got "
                             f"{self.metric_key!r}")
        for arm in self.arms:
            self.arm_study(arm).prepare()

    def config(self) -> "CompareConfig":
        """``compare.json``'s ``config``: the scenario's description and the run (:class:`CompareConfig`)."""
        sc = self.sc
        return CompareConfig(
            sc.name, sc.describe(), self.K, self.dtype, self.seeds, self.seed,
            "seed i uses seed_keys(seed, seeds)[i] in both arms and at every cell (common random numbers)",
            [SweptPath(s.name.rstrip("*"), s.relative, list(s.values), s.bounds) for s in self.sweeps], self.lhs,
            self.points().tolist(), [str(s) for s in self.overrides.all],
            None if self.overrides.gains is None else self.overrides.gains.source,
            {a.name: params_record(self.arm_study(a).setup(a.controller)[1]) for a in self.arms},
            command(), versions(), machine())


# --------------------------------------------------------------------------- records
class CompareConfig(NamedTuple):
    """What the comparison records of its run: ``scenario`` (its name), ``description`` (the
    scenario's own record, :meth:`~mfacjax.scenarios.Scenario.describe`), ``steps`` K, ``dtype``,
    ``seeds`` N per cell, ``seed`` (the base seed), ``keys`` (how both arms draw their keys),
    ``sweep`` (:class:`~mfacjax.studies.montecarlo.SweptPath` per swept parameter), ``lhs``
    (Latin-hypercube points; ``None``: a grid), ``points`` (P, S) the swept values, ``settings``
    (the shared ``--gains`` and ``--set`` lines), ``gains_file``, ``params`` (every leaf by path, per
    arm ``A`` / ``B``), ``command``, ``versions`` and ``machine`` (CPU, cores, load average)."""

    scenario: str
    description: dict[str, Any]
    steps: int
    dtype: str
    seeds: int
    seed: int
    keys: str
    sweep: list[SweptPath]
    lhs: int | None
    points: list[list[float]]
    settings: list[str]
    gains_file: str | None
    params: dict[str, Any]
    command: str
    versions: dict[str, Any]
    machine: dict[str, Any]

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "CompareConfig":
        return cls(**{**d, "sweep": [SweptPath(**w) for w in d["sweep"]]})


class ArmRecord(NamedTuple):
    """One arm as recorded: its ``name`` (``A`` or ``B``), ``controller`` row, ``label``, its own
    ``settings`` (``PATH=VALUE``), the run's ``wall_s`` [s] and ``throughput_seed_steps_per_s``
    (chunks after the first)."""

    name: str
    controller: str
    label: str
    settings: list[str]
    wall_s: float
    throughput_seed_steps_per_s: float | None


class Cell(NamedTuple):
    """One cell of the map: ``point`` (swept path → value), the ``metric``, the means of each arm
    over the pairs ``mean_a``, ``mean_b``, the mean paired difference ``mean_diff`` = mean(B − A)
    and its Student 95 % interval ``ci95`` [lo, hi] over ``n`` pairs (seeds valid in both arms;
    ``dropped`` = seeds − n), the failures of each arm ``failed_a``, ``failed_b``, the one-sided
    p-values of the refereed rule (raw) and the ``verdict`` after Holm across the cells."""

    point: dict[str, float]
    metric: str
    mean_a: float
    mean_b: float
    mean_diff: float
    ci95: list[float]
    n: int
    dropped: int
    failed_a: int
    failed_b: int
    p_claimed: float
    p_opposite: float
    p_equivalent: float
    verdict: str


class CompareRecord(NamedTuple):
    """``compare.json``: ``study`` (``"compare"``), ``config`` (:class:`CompareConfig`), ``arm_a``
    and ``arm_b`` (:class:`ArmRecord`; the effect is B − A), ``metric`` and its ``unit``, ``effect`` (the
    difference's definition), ``delta`` [metric units] and ``direction`` of the ``claim``, the
    ``rule`` (:data:`mfacjax.stats.REFEREED_RULE`, Holm over the cells), ``cells`` (:class:`Cell`
    per point), ``verdicts`` (verdict → count of cells), ``wall_s`` [s], ``peak_rss_mib``."""

    study: str
    config: CompareConfig
    arm_a: ArmRecord
    arm_b: ArmRecord
    metric: str
    unit: str
    effect: str
    delta: float
    direction: str
    claim: str
    rule: str
    cells: list[Cell]
    verdicts: dict[str, int]
    wall_s: float
    peak_rss_mib: float

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "CompareRecord":
        return cls(**{**{f: d[f] for f in cls._fields}, "config": CompareConfig.from_json(d["config"]),
                      "arm_a": ArmRecord(**d["arm_a"]), "arm_b": ArmRecord(**d["arm_b"]),
                      "cells": [Cell(**c) for c in d["cells"]]})


class CompareArrays(NamedTuple):
    """``compare.npz``: ``sweep/{values,paths,nominal}`` and per arm ``A``/``B`` its
    ``metrics/<metric>``, ``status``, ``k_fail`` of shape (P, N) (P cells, N seeds;
    :class:`~mfacjax.studies.montecarlo.Batch`)."""

    sweep: SweepArrays
    A: Batch
    B: Batch

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> "CompareArrays":
        t = unflatten(arrays)
        return cls(SweepArrays(**t["sweep"]), Batch(**t["A"]), Batch(**t["B"]))


DEFINITIONS: dict[str, Definition] = definitions(
    CompareRecord,
    study=Definition("the study kind, 'compare'"),
    config=Definition("the configuration: scenario record, horizon, seeds, sweep, settings, params of each arm, "
                      "command, versions, machine"),
    arm_a=Definition("arm A: name, controller row, label, own settings, wall-clock and throughput"),
    arm_b=Definition("arm B (the effect is B - A): as arm A"),
    metric=Definition("the compared metric (per seed)"),
    unit=Definition("the metric's unit"),
    effect=Definition("the paired difference per seed, arm B minus arm A"),
    delta=Definition("the smallest effect of interest (0: the tests against 0, no equivalence)", "metric unit"),
    direction=Definition("the claimed sign of B - A ('negative': B lower)"),
    claim=Definition("the claim every cell is refereed on, in words"),
    rule=Definition("the verdict rule (refereed, Holm-adjusted across the cells)"),
    cells=Definition("per cell: point, means, mean difference, 95 % t-interval, pairs, failures, p-values, verdict"),
    verdicts=Definition("verdict -> number of cells"),
    wall_s=Definition("wall-clock of both arms", "s"),
    peak_rss_mib=Definition("peak resident set size of the process (VmHWM)", "MiB"),
)


def cells_of(batch_a: Batch, batch_b: Batch, points: list[dict[str, float]], metric: str, delta: float,
             direction: str) -> list[Cell]:
    """The cells from the per-seed arrays of both arms (``metrics[metric]``, ``status``: (P, N)):
    per cell :func:`~mfacjax.sim.result.paired_table` of B against A over the seeds valid in both
    (status 0 and finite), the refereed tests of the same differences, Holm across the cells."""
    rows, tests = [], []
    for p, point in enumerate(points):
        mb, ma = batch_b.metrics[metric][p], batch_a.metrics[metric][p]
        vb, va = batch_b.status[p] == 0, batch_a.status[p] == 0
        (row,) = paired_table({metric: mb}, vb, {metric: ma}, va, [metric])  # B − A
        d, _ = paired_differences(mb, ma, vb, va)
        rows.append((point, row, int(np.sum(~va)), int(np.sum(~vb))))
        tests.append(refereed(d, delta if delta > 0 else TINY_DELTA, direction, warn_few=False))
    out = []
    for (point, row, fa, fb), t in zip(rows, referee_rows(tests)):
        out.append(Cell(point, metric, row.mean_b, row.mean_a, row.effect, [row.lo, row.hi], row.n, row.dropped,
                        fa, fb, t.p_claimed, t.p_opposite, t.p_equivalent, t.verdict))
    return out


def run(study: CompareStudy, *, progress: Any = True, plot: bool = True) -> StudyResult:
    """Run both arms of ``study`` and referee every cell: the :class:`StudyResult` ``compare``
    (:class:`CompareRecord`, :class:`CompareArrays`, figure ``compare.png``); ``.save(dir)`` writes it."""
    study.prepare()
    sc = study.sc
    metric = study.metric_key
    t0 = time.perf_counter()
    batches: list[Batch] = []
    arms: list[ArmRecord] = []
    sweep = None
    for arm in study.arms:
        res = run_montecarlo(study.arm_study(arm), None, progress=progress, plot=False)
        batches.append(res.data.runs[arm.controller])
        sweep = res.data.sweep
        r = res.record.controllers[arm.controller]
        arms.append(ArmRecord(arm.name, arm.controller, arm.label(sc), [f"{s.path}={s.value:g}" for s in arm.settings],
                              r.wall_s, r.throughput_seed_steps_per_s))
    arm_a, arm_b = arms
    pts = study.points()
    points = [{s.name: float(pts[p, d]) for d, s in enumerate(study.sweeps)} for p in range(pts.shape[0])]
    cells = cells_of(*batches, points, metric, study.delta, study.direction)
    unit = sc.metric(metric).unit
    side = "below" if study.direction == "negative" else "above"
    by = f" by more than delta = {study.delta:g} {unit}" if study.delta > 0 else ""
    claim = f"{metric} of B ({arm_b.label}) lies {side} that of A ({arm_a.label}){by} on the same seeds"
    counts = {v: sum(c.verdict == v for c in cells) for v in REFEREED_VERDICTS}
    record = CompareRecord("compare", study.config(), arm_a, arm_b, metric, unit, f"{metric}(B) - {metric}(A) per seed",
                           float(study.delta), study.direction, claim, REFEREED_RULE + " (Holm across the cells)",
                           cells, counts, time.perf_counter() - t0, peak_rss_mib())
    data = CompareArrays(sweep, *batches)
    figs = {"compare.png": lambda: compare_figure(record)} if plot else {}
    return StudyResult.of("compare", record, data, definitions=DEFINITIONS, figures=figs, table_fn=table,
                          json_indent=1)


@register("compare")
def _load(summary: dict[str, Any], arrays: dict[str, np.ndarray]) -> StudyResult:
    record = CompareRecord.from_json(summary)
    data = CompareArrays.from_arrays(arrays) if arrays else None
    return StudyResult("compare", summary, arrays, table_fn=table, json_indent=1, record=record, data=data)


# --------------------------------------------------------------------------- table and figure
_MARK = {"supported": "SUPPORTED", "contradicted": "CONTRADICTED", "equivalent": "EQUIVALENT", "inconclusive": "n.s."}


def table(rec: Any, *, max_cells: int = 30) -> str:
    """The printed map: one line per cell (point, mean B − A with its 95 % interval, pairs, verdict)."""
    rec = rec if isinstance(rec, CompareRecord) else CompareRecord.from_json(rec)
    lines = [f"compare {rec.config.scenario}: B − A of {rec.metric} [{rec.unit}], B = {rec.arm_b.label}, "
             f"A = {rec.arm_a.label}; claim: {rec.claim}"]
    for c in rec.cells[:max_cells]:
        where = ", ".join(f"{k}={v:.3g}" for k, v in c.point.items()) or "nominal"
        lines.append(f"  {where}: {c.mean_diff:+.4g} [{c.ci95[0]:+.4g}, {c.ci95[1]:+.4g}] n={c.n} "
                     f"(failed A {c.failed_a}, B {c.failed_b}) {c.verdict}")
    if len(rec.cells) > max_cells:
        lines.append(f"  … {len(rec.cells) - max_cells} more cells in compare.json")
    lines.append("  verdicts: " + ", ".join(f"{k} {v}" for k, v in rec.verdicts.items()))
    return "\n".join(lines)


def _axis(s: Sweep) -> str:
    return f"{s.name.rstrip('*')} [× nominal]" if s.relative else s.name


def compare_figure(rec: CompareRecord):
    """The map of B − A from the record alone (``StudyResult.load(DIR).record`` redraws it): 2-D
    grid — the mean difference in each cell (diverging colours centred on 0) with its verdict
    written in (SUPPORTED: B − A beyond δ on the claimed side, CONTRADICTED: beyond δ on the other,
    EQUIVALENT: inside ±δ, n.s.: inconclusive), the 95 % interval and n; 1-D grid — the mean
    difference against the swept value with its 95 % band and the verdicts; otherwise (LHS, more
    axes) the cells in a row with their intervals."""
    sweeps = [Sweep(as_path(w.path), tuple(w.values), w.relative) for w in rec.config.sweep]
    lhs = rec.config.lhs
    from matplotlib.colors import TwoSlopeNorm

    from mfacjax.figures.common import new_figure

    cells = rec.cells
    shared = rec.config.settings
    title = (f"{rec.config.scenario}, {rec.metric}: B − A [{rec.unit}]\nB = {rec.arm_b.label}, "
             f"A = {rec.arm_a.label}" + (f"; both: {', '.join(shared)}" if shared else ""))
    lower = rec.direction == "negative"
    bound = f"{'-' if lower and rec.delta > 0 else ''}{rec.delta:g}"
    foot = (f"{rec.config.seeds} seeds per cell, the same seeds in both arms; per cell: verdict, mean B − A, 95 % "
            f"t-interval, pairs n. Claim B − A {'<' if lower else '>'} {bound} {rec.unit}: SUPPORTED = B "
            f"{'lower' if lower else 'higher'} by more than δ = {rec.delta:g}, CONTRADICTED = B "
            f"{'higher' if lower else 'lower'} by more than δ, EQUIVALENT = within ±δ, n.s. = inconclusive; "
            f"one-sided paired t-tests, Holm over {len(cells)} cells, α = 0.05")
    diff = np.array([c.mean_diff for c in cells], float)
    lo = np.array([c.ci95[0] for c in cells], float)
    hi = np.array([c.ci95[1] for c in cells], float)
    if len(sweeps) == 2 and lhs is None:
        xs, ys = sweeps[0].values, sweeps[1].values
        grid = diff.reshape(len(xs), len(ys)).T  # rows: the second axis
        fig = new_figure((1.7 * len(xs) + 3.0, 1.1 * len(ys) + 2.6))
        ax = fig.add_subplot()
        span = np.nanmax(np.abs(grid)) if np.isfinite(grid).any() else 1.0
        span = span if span > 0 else 1.0
        im = ax.imshow(grid, origin="lower", cmap="RdBu_r", norm=TwoSlopeNorm(0.0, -span, span), aspect="auto")
        for i in range(len(xs)):
            for j in range(len(ys)):
                c = cells[i * len(ys) + j]
                dark = np.isfinite(c.mean_diff) and abs(c.mean_diff) > 0.55 * span
                fails = f" (failed A {c.failed_a}, B {c.failed_b})" if c.failed_a or c.failed_b else ""
                ax.text(i, j, f"{_MARK[c.verdict]}\n{c.mean_diff:+.3g}\n[{c.ci95[0]:+.2g}, {c.ci95[1]:+.2g}]\n"
                              f"n={c.n}{fails}",
                        ha="center", va="center", fontsize=7, color="white" if dark else "black",
                        fontweight="bold" if c.verdict != "inconclusive" else "normal")
        ax.set_xticks(range(len(xs)), [f"{v:.3g}" for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:.3g}" for v in ys])
        ax.set_xlabel(_axis(sweeps[0]))
        ax.set_ylabel(_axis(sweeps[1]))
        fig.colorbar(im, ax=ax, label=f"mean B − A [{rec.unit}]")
    elif len(sweeps) == 1 and lhs is None:
        x = np.asarray(sweeps[0].values, float)
        fig = new_figure((7.0, 4.2))
        ax = fig.add_subplot()
        ax.fill_between(x, lo, hi, alpha=0.3, label="95 % t-interval")
        ax.plot(x, diff, "o-", label="mean B − A")
        for xi, c in zip(x, cells):
            ax.annotate(_MARK[c.verdict], (xi, c.mean_diff), textcoords="offset points", xytext=(0, 7), ha="center",
                        fontsize=7)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel(_axis(sweeps[0]))
        ax.set_ylabel(f"B − A [{rec.unit}]")
        ax.legend(fontsize=8)
    elif len(sweeps) == 2:  # a Latin hypercube over two axes: the points, coloured by the mean difference
        fig = new_figure((7.5, 5.2))
        ax = fig.add_subplot()
        xy = np.array([[c.point[w.name] for w in sweeps] for c in cells], float)
        span = float(np.nanmax(np.abs(diff))) if np.isfinite(diff).any() and np.nanmax(np.abs(diff)) > 0 else 1.0
        im = None
        for v, marker in (("supported", "v"), ("contradicted", "^"), ("equivalent", "s"), ("inconclusive", "o")):
            k = np.array([c.verdict == v for c in cells])
            if k.any():
                im = ax.scatter(xy[k, 0], xy[k, 1], c=diff[k], cmap="RdBu_r", norm=TwoSlopeNorm(0.0, -span, span),
                                marker=marker, s=90, edgecolors="k", label=_MARK[v])
        ax.set_xlabel(_axis(sweeps[0]))
        ax.set_ylabel(_axis(sweeps[1]))
        ax.legend(fontsize=7, title="verdict", title_fontsize=7)
        fig.colorbar(im, ax=ax, label=f"mean B − A [{rec.unit}]")
    elif len(sweeps) == 1:  # a Latin hypercube over one axis: the points in order with their intervals
        fig = new_figure((7.0, 4.2))
        ax = fig.add_subplot()
        x = np.array([c.point[sweeps[0].name] for c in cells], float)
        ax.errorbar(x, diff, yerr=[diff - lo, hi - diff], fmt="o", capsize=2, label="mean B − A, 95 % t-interval")
        for xi, c in zip(x, cells):
            ax.annotate(_MARK[c.verdict], (xi, c.mean_diff), textcoords="offset points", xytext=(0, 7), ha="center",
                        fontsize=7)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel(_axis(sweeps[0]))
        ax.set_ylabel(f"B − A [{rec.unit}]")
    else:
        fig = new_figure((max(7.0, 0.35 * len(cells) + 2), 4.2))
        ax = fig.add_subplot()
        i = np.arange(len(cells))
        ax.errorbar(i, diff, yerr=[diff - lo, hi - diff], fmt="o", capsize=2)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel("cell (compare.json cells[i])")
        ax.set_ylabel(f"B − A [{rec.unit}]")
    ax.set_title(title, fontsize=9)
    import textwrap

    fig.supxlabel(textwrap.fill(foot, int(14 * fig.get_size_inches()[0])), fontsize=6.5)
    return fig
