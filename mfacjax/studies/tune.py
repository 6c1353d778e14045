"""The tuning study (``mfacjax tune``): a scenario's gains (its
:class:`~mfacjax.scenarios.TuningDefaults`, the controller's declared gain paths) tuned by each
listed method — gradient, random search, CMA-ES (:mod:`mfacjax.tuning.search`) — at an equal
budget (wall-clock seconds and/or iterations per method), then evaluated on the same held-out
seeds and on the scenario's harsher environment with 95 % confidence intervals;
``DIR/tune.json``, ``DIR/tune.npz``, ``DIR/gains.json`` (the best method's gains by dotted path,
read back by ``--gains`` of every command) and figures.

Built-in defaults (docs/tuning.md): ``benchmark`` — FFDL(3,3) on the paper benchmark with white
measurement noise at 90 dB and a sine output disturbance (0.05, period 60 steps), plants perturbed
per seed; gains λ, one shared ρ, μ, η; cost ISE + 0.01 · effort; harsher: disturbance 0.1, 80 dB,
plant perturbation 0.15; ``--robust`` trains over a wider distribution. ``lv2`` — the AUV
autopilot (IESO-FFDL by default) on the whole mission, the gradient on the curriculum of its
tuning defaults; gains λ, ρ and ω0 of the heading and pitch loops (a PID: kp, ki, kd);
cost 1e-3 · cross-track ISE [m²s] + 1e-2 · depth ISE [m²s] + 1e-2 · fin activity [rad]; harsher:
current 0.4 m/s, H_s 1.0 m.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax._validate import check_ci_seeds
from mfacjax import scenarios, tuning
from mfacjax._io import command, versions
from mfacjax.scenarios import Scenario
from mfacjax.sim import SaveAt, simulate
from mfacjax.studies.result import Definition, StudyResult, definitions, register, unflatten
from mfacjax.studies.settings import Overrides, scalar_gains, write_gains
from mfacjax.tuning import adaptation
from mfacjax.tuning import replicates as RP
from mfacjax.tuning import search as S
from mfacjax.tuning.objectives import MonteCarloLoss, Objective, Perturbation

#: sampled points of a run's validation trace (evenly spaced in wall-clock, the chosen candidate added; 48:
#: the time to target resolved to 1/47 of the budget, 16 before)
TRACE_POINTS = 48


class ProblemSpec(NamedTuple):
    """What rebuilds a tuning problem (``tune.json``'s ``config.problem``; :func:`rebuild`):
    ``scenario`` (a registered name or ``package.module:factory``) with its factory ``options``
    (e.g. ``path``: a ``--path`` file), ``controller``, ``horizon`` K [steps], ``risk``, ``dtype``,
    ``robust``, ``truncate`` [steps] (``None``: full-horizon gradients), ``settings`` (the
    ``--set`` values, ``[controller or null, dotted path, value]``), ``gains_file`` (the
    ``--gains`` file read, ``None``: none) and, for ``--schedule``, ``schedule_paths`` (the
    scheduled gain paths), ``schedule_knots`` and ``schedule_variable``."""

    scenario: str
    options: dict[str, Any]
    controller: str
    horizon: int
    risk: str = "mean"
    dtype: str = "float32"
    robust: bool = False
    truncate: int | None = None
    settings: tuple[tuple[str | None, str, Any], ...] = ()
    gains_file: str | None = None
    schedule_paths: tuple[str, ...] = ()
    schedule_knots: int | None = None
    schedule_variable: str | None = None

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "ProblemSpec":
        return cls(
            **{**d, "settings": tuple(tuple(x) for x in d["settings"]), "schedule_paths": tuple(d["schedule_paths"])}
        )


@dataclasses.dataclass(frozen=True)
class Problem:
    """What a tuning study runs: the training loss with its loop, params and inputs, and the
    harsher environment for the second held-out test."""

    name: str
    loss: MonteCarloLoss
    params: Any
    xs: Any
    harsh_loss: MonteCarloLoss
    harsh_params: Any
    description: dict
    record: Any  # SaveAt for the before/after figure
    train_loss: MonteCarloLoss | None = None  # what training and random search minimise (None: ``loss``)
    scenario: Any = None  # the mfacjax.scenarios.Scenario
    controller: str = ""
    gains: tuple[str, ...] = ()  # the default gain paths of this controller (its own, else the scenario's)
    steps: int = 0  # the full horizon K
    dtype: Any = jnp.float32
    variant: str | None = None
    schedule: dict | None = (
        None  # the gain schedule's record (mfacjax.loops.schedule.Scheduled.record), None: constant gains
    )
    spec: ProblemSpec | None = None  # what rebuilds it (replot); None: built from a Scenario object of unknown source

    @property
    def training(self) -> MonteCarloLoss:
        return self.loss if self.train_loss is None else self.train_loss

    def xs_at(self, K: int) -> Any:
        """The loop inputs over ``K`` steps (the curriculum's shorter horizons)."""
        return self.xs if K == self.steps else self.scenario.inputs(self.loss.loop, K, self.dtype, self.variant)


def _siso_record(o):
    return (o.y_next, o.u)


def _path_record(o):
    # `active`: the closed-loop figure stops where the mission ends (past the last waypoint the
    # distance to the path grows without meaning and would set the figure's scale)
    return (o.north, o.east, o.down, o.cross_track, o.active)


def problem(
    scenario: str | Scenario = "benchmark",
    *,
    horizon: int | None = None,
    risk: str = "mean",
    dtype: str = "float32",
    robust: bool = False,
    truncate: int | None = None,
    controller: str | None = None,
    overrides: Overrides = Overrides(),
    options: Mapping[str, Any] | None = None,
) -> Problem:
    """The tuning problem of ``scenario`` (a name, ``module:factory`` or a :class:`Scenario`)
    from its :class:`~mfacjax.scenarios.TuningDefaults`: the training / held-out loss (objective
    terms, failed-seed penalty, per-seed parameter spread), the harsher test and the variant to
    tune on. ``robust``: train over the scenario's ``robust_perturbation`` instead of the
    held-out distribution. ``truncate``: truncated-horizon gradients, cut every that many steps
    (:class:`mfacjax.loops.TruncateGradient`). ``overrides`` (``--set``, ``--gains``) set the
    starting point. ``options``: the scenario factory's options (a name or ``module:factory``
    only); with a name the problem records what rebuilds it (:class:`ProblemSpec`)."""
    opts = dict(options or {})
    if opts and not isinstance(scenario, str):
        raise ValueError("options apply to a scenario given by name (or module:factory), not to a Scenario object")
    sc = scenarios.get(scenario, **opts)
    d = sc.tuning
    if d is None:
        raise ValueError(f"scenario {sc.name!r} declares no tuning defaults (Scenario.tuning)")
    if robust and d.robust_perturbation is None:
        raise ValueError(f"robust training: scenario {sc.name!r} declares no robust_perturbation")
    ctrl = controller or d.controller or sc.defaults[0]
    K = (d.horizon or sc.steps) if horizon is None else int(horizon)
    loop, params, xs = overrides.build(sc, ctrl, steps=K, dtype=dtype, variant=d.variant)
    dt = jnp.dtype(dtype)
    if sc.harsh is None:
        raise ValueError(f"scenario {sc.name!r} declares no harsher environment (Scenario.harsh)")
    harsh = sc.harsh(params, dt)
    obj = Objective(d.terms, risk=risk, fail_cost=d.fail_cost, ok_status=d.ok_status)
    loss = MonteCarloLoss(loop, obj, Perturbation(d.perturbation) if d.perturbation else None, truncate=truncate)
    harsh_loss = MonteCarloLoss(loop, obj, Perturbation(d.harsh_perturbation) if d.harsh_perturbation else None)
    desc = {**sc.describe(), "controller": ctrl, "steps": K, "variant": d.variant,
            "objective_terms": dict(d.terms), "plant_perturbation": dict(d.perturbation),
            "law": "x * exp(sigma * N(0,1)) per seed", "harsh": {"perturbation": dict(d.harsh_perturbation),
                                                                 "environment": (sc.harsh.__doc__ or "").strip()},
            "valid_statuses": [int(s) for s in d.ok_status], "settings": [str(s) for s in overrides.all]}
    if truncate is not None:
        desc["gradient_truncation"] = {
            "every_steps": truncate,
            "how": "stop_gradient on the loop state every N steps, inside Metrics",
        }
    train = None
    if robust:
        train = MonteCarloLoss(loop, obj, Perturbation(d.robust_perturbation), truncate=truncate)
        desc["training_distribution"] = {
            "perturbation": dict(d.robust_perturbation),
            "law": "x * exp(sigma * N(0,1)) per seed",
            "held_out": "the nominal distribution above (not the training one)",
        }
    record = SaveAt(fn=_path_record if sc.waypoints is not None else _siso_record)
    own = tuple(getattr(sc.controller(ctrl), "tune_gains", ()) or ())
    from mfacjax.loops.schedule import Scheduled

    sched = loop.record() if isinstance(loop, Scheduled) else None  # scheduled by a --gains file
    if sched is not None:
        desc["schedule"] = sched
    spec = None
    if isinstance(scenario, str):
        spec = ProblemSpec(scenario, opts, ctrl, K, risk, str(dt), robust, truncate,
                           tuple((x.controller, x.path, x.value) for x in overrides.settings),
                           None if overrides.gains is None else overrides.gains.source)
    return Problem(sc.name, loss, params, xs, harsh_loss, harsh, desc, record, train, sc, ctrl, own or d.gains, K, dt,
                   sc.variant(d.variant), sched, spec)


def schedule_problem(prob: Problem, gains, knots: int, variable: str = "time") -> Problem:
    """``prob`` with every gain at ``gains`` (the tuned paths) made a schedule of ``knots`` knots
    in ``variable`` (:mod:`mfacjax.loops.schedule`; a name the scenario provides: ``"time"``, and
    e.g. the AUV's ``"arc_length"``), each knot starting at the constant gain. ``ValueError``
    naming the argument for ``knots < 1``, an unknown variable or an already scheduled problem."""
    from mfacjax.loops import schedule as SC

    if isinstance(knots, bool) or not isinstance(knots, int) or knots < 1:
        raise ValueError(f"--schedule must be an integer >= 1 (knots per gain), got {knots!r}")
    if prob.schedule is not None:
        raise ValueError(f"--schedule: the starting gains are already scheduled ({prob.schedule['knots']} knots in "
                         f"{prob.schedule['variable']!r}, from --gains); leave --schedule out to tune those schedules")
    var = SC.variable_of(prob.scenario, variable, prob.steps, what="--schedule-var")
    loop, params = SC.schedule(prob.loss.loop, prob.params, gains, var, knots)
    harsh = loop.expand(prob.harsh_params)
    rec = loop.record()
    relo = lambda loss: None if loss is None else dataclasses.replace(loss, loop=loop)  # noqa: E731
    spec = None if prob.spec is None else prob.spec._replace(schedule_paths=tuple(gains), schedule_knots=knots,
                                                             schedule_variable=variable)
    return dataclasses.replace(
        prob,
        loss=relo(prob.loss),
        params=params,
        harsh_loss=relo(prob.harsh_loss),
        harsh_params=harsh,
        train_loss=relo(prob.train_loss),
        description={**prob.description, "schedule": rec},
        schedule=rec,
        spec=spec,
    )


def rebuild(spec: ProblemSpec) -> Problem:
    """The problem ``spec`` records (the same scenario, options, settings, gains file, risk,
    dtype, horizon and schedule); ``ValueError`` naming what no longer loads (e.g. a gains file
    that is gone)."""
    from mfacjax.studies.settings import GainsFile, Setting

    gains = None
    if spec.gains_file is not None:
        try:
            gains = GainsFile.read(spec.gains_file)
        except ValueError as exc:
            raise ValueError(f"--gains {spec.gains_file!r} of the run: {exc}") from None
    ov = Overrides(tuple(Setting(p, v, c) for c, p, v in spec.settings), gains)
    prob = problem(spec.scenario, horizon=spec.horizon, risk=spec.risk, dtype=spec.dtype, robust=spec.robust,
                   truncate=spec.truncate, controller=spec.controller, overrides=ov, options=spec.options)
    if spec.schedule_knots is not None:
        prob = schedule_problem(prob, spec.schedule_paths, spec.schedule_knots, spec.schedule_variable or "time")
    return prob


def _ci95(x: np.ndarray) -> list[float]:
    """The 95 % confidence interval of the mean of ``x`` (:func:`mfacjax.stats.t_interval`; one
    sample: the interval collapses onto it)."""
    from mfacjax.stats import t_interval

    m, lo, hi = t_interval(x)
    return [m, m] if np.size(x) < 2 else [lo, hi]


def _heldout(sc: Problem, p: Any, test) -> tuple[dict, adaptation.FixedGain]:
    """The held-out evaluation of ``p`` (:func:`mfacjax.tuning.evaluate`'s record) and its
    fixed-gain verdict (:func:`mfacjax.tuning.adaptation.check`) on the same held-out seeds:
    η on its floor, or a PG motion below 2 % (the loop's ``pg_motion`` metric of that run, else
    a run recording the PG)."""
    from mfacjax.tuning.train import summarize_run

    r = jax.device_get(sc.loss.run(p, test, sc.xs))
    fixed = adaptation.check(p, loop=sc.loss.loop, keys=test, xs=sc.xs, perturbation=sc.loss.perturbation, run=r)
    return summarize_run(sc.loss, r, sc.xs), fixed


@dataclasses.dataclass
class Evaluation:
    """One set of gains on the held-out seeds and in the harsher environment (costs in objective
    units): ``gains`` (dotted path → value), ``controller``; ``heldout_cost`` (mean over the held-out
    seeds) with ``heldout_ci95`` [lo, hi]; ``harsh_cost``, ``harsh_failed`` (failed seeds) and
    ``harsh_failures`` (by status); ``heldout`` / ``harsh`` (their records without the per-seed
    costs); the fixed-gain verdict ``fixed_gain``, ``why`` and ``pg_motion`` (relative, or ``None``)
    (:mod:`mfacjax.tuning.adaptation`; ``fixed_gain`` ``None``: not assessed, a record older than the check);
    ``validation_cost`` on the validation seeds (``None``: not evaluated there); ``study_gains``: the scenario's short
    names of the gains (``None``: it has none)."""

    gains: dict[str, Any]
    controller: str
    heldout_cost: float
    heldout_ci95: list[float]
    harsh_cost: float
    harsh_failed: int
    harsh_failures: Any
    heldout: dict[str, Any]
    harsh: dict[str, Any]
    # None / [] / None in the records made before the fixed-gain check existed (not assessed)
    fixed_gain: bool | None = None
    why: list[str] = dataclasses.field(default_factory=list)
    pg_motion: float | None = None
    validation_cost: float | None = None
    study_gains: dict[str, Any] | None = None


class Trace(NamedTuple):
    """A method's validation trace: ``wall_s`` [s] the sampled times, ``validation_cost`` the
    incumbent's cost at each (objective units), ``label`` what produced it (``"chosen"``: the end)."""

    wall_s: list[float]
    validation_cost: list[float]
    label: list[str] = []


@dataclasses.dataclass
class MethodEntry(Evaluation):
    """A method's entry (``methods.<m>``): its chosen gains evaluated (:class:`Evaluation`) and
    what it spent: ``wall_s`` [s] after ``compile_s`` [s], its ``budget_s`` [s] / ``max_iters``,
    ``iterations``, ``rollouts`` (seed-rollouts), ``stopped`` (budget or max_iters), ``planned``,
    ``chosen_by``, ``trace`` (:class:`Trace`), ``history`` (per iteration); ``on_bound`` (gains
    that ended on a bound); over its replicate × start runs: ``replicates``,
    ``time_to_target_s`` (quantiles [s]), ``heldout_over_replicates``, ``fixed_gain_runs``; the
    paired 95 % CIs of its per-seed held-out cost minus the initial's and the best method's, and
    ``initial_over_method`` (initial held-out cost / its own)."""

    wall_s: float = 0.0
    budget_s: float | None = None
    max_iters: int | None = None
    compile_s: float = 0.0
    iterations: int = 0
    rollouts: int = 0
    stopped: str = ""
    planned: dict[str, Any] = dataclasses.field(default_factory=dict)
    chosen_by: str = ""
    trace: Trace | None = None
    history: dict[str, Any] = dataclasses.field(default_factory=dict)
    on_bound: list[str] = dataclasses.field(default_factory=list)
    replicates: list["RunRecord"] = dataclasses.field(default_factory=list)
    time_to_target_s: dict[str, Any] = dataclasses.field(default_factory=dict)
    heldout_over_replicates: dict[str, Any] = dataclasses.field(default_factory=dict)
    fixed_gain_runs: int = 0
    paired_vs_initial_ci95: list[float] = dataclasses.field(default_factory=list)
    paired_vs_best_ci95: list[float] = dataclasses.field(default_factory=list)
    initial_over_method: float = math.nan


class RunRecord(NamedTuple):
    """One replicate × start run of a method (``methods.<m>.replicates[i]``): ``replicate``,
    ``start`` (0: the design-rule start), its base ``seed``, ``start_gains`` / ``start_z`` (its
    start, unconstrained ``z``), ``heldout_cost`` and ``validation_cost`` (objective units),
    ``wall_s`` [s], ``iterations``, ``stopped``, ``trace`` ([[wall_s, validation cost], …]), the
    fixed-gain verdict (``fixed_gain``, ``why``, ``pg_motion``), ``on_bound`` and its
    ``time_to_target_s`` [s] (``None``: never reached)."""

    replicate: int
    start: int
    seed: int
    start_gains: dict[str, Any]
    start_z: list[float]
    heldout_cost: float
    validation_cost: float
    wall_s: float
    iterations: int
    stopped: str
    trace: list[list[float]]
    fixed_gain: bool
    why: list[str]
    pg_motion: float | None
    on_bound: list[str]
    time_to_target_s: float | None = None


def _entry(sc: Problem, p: Any, names, test, hard) -> tuple[Evaluation, np.ndarray]:
    """Held-out and harsh evaluation of the gains of ``p``: its :class:`Evaluation` and the per-seed held-out costs."""
    h, fixed = _heldout(sc, p, test)
    hh = tuning.evaluate(sc.harsh_loss, _harsh(sc, p, names), sc.xs, hard)
    J = np.asarray(h["per_seed"], np.float64)
    without = lambda rec: {k: v for k, v in rec.items() if k != "per_seed"}  # noqa: E731 (the per-seed costs go to the NPZ)
    return Evaluation(
        tuning.gains_of(p, names),
        sc.controller,
        h["cost"],
        _ci95(J),
        hh["cost"],
        hh["failed"],
        hh["failures"],
        without(h),
        without(hh),
        fixed.fixed,
        list(fixed.why),
        fixed.pg_motion,
    ), J


def _trace_costs(eng: S.Engine, r: S.MethodResult, points: int = TRACE_POINTS) -> Trace:
    """Validation cost of the incumbent at up to ``points`` times of a method's run (evenly
    spaced in wall-clock, the last included), evaluated after the run (outside its budget)."""
    w = np.asarray(r.trace["wall_s"], float)
    if w.size == 0:
        return Trace([], [])
    targets = np.linspace(0.0, w[-1], points)
    idx = sorted({int(np.searchsorted(w, x, side="right") - 1) for x in targets} | {w.size - 1})
    idx = [max(0, i) for i in idx]
    val, _ = eng.validator()
    v = val(np.asarray([r.trace["z"][i] for i in idx]))
    return Trace([float(w[i]) for i in idx] + [r.wall_s], [float(x) for x in v] + [r.validation_cost],
                 [r.trace["label"][i] for i in idx] + ["chosen"])


def engine(sc: Problem, gains, config: S.SearchConfig, *, anneal: Any = None, params: Any = None,
           share: S.Engine | None = None) -> S.Engine:
    """The compiled evaluations of ``sc`` shared by the methods (:class:`mfacjax.tuning.search.Engine`);
    ``anneal`` (a :class:`mfacjax.tuning.surrogate.Anneal`): the gradient trains on the smooth
    surrogate at τ = ``anneal(fraction of its budget)`` with the corridor barrier, annealed to the exact loop.
    ``params``: the starting point (default ``sc.params``). ``share``: an engine of the same
    problem whose compiled functions, loop inputs and validation keys this one reuses (a replicate
    or another start: the compiled evaluations take the params, keys and inputs as arguments, so
    a run that differs only in its start and training seeds compiles nothing; every run is chosen
    and traced on the same validation seeds, so their validation costs compare)."""
    start = sc.params if params is None else params
    if anneal is None:
        eng = S.Engine(sc.training, start, sc.xs_at, sc.steps, list(gains), config, validation_loss=sc.loss)
    else:
        from mfacjax.tuning import surrogate

        def train_params(p: Any, fraction: float) -> Any:
            return surrogate.training_params(p, anneal(int(round(1000 * fraction)), 1000))

        grad_loss = dataclasses.replace(
            sc.training, objective=surrogate.training_objective(sc.training.objective, sc.params)
        )
        eng = S.Engine(sc.training, start, sc.xs_at, sc.steps, list(gains), config, validation_loss=sc.loss,
                       train_params=train_params, gradient_loss=grad_loss)
    if share is not None:
        eng._compiled, eng._xs, eng.validation_keys = share._compiled, share._xs, share.validation_keys
    return eng


def _runs(
    sc: Problem,
    gains,
    config: S.SearchConfig,
    methods,
    eng: S.Engine,
    first: dict,
    *,
    replicates: int,
    starts: int,
    anneal: Any,
    report,
) -> list[tuple[int, int, S.Engine, dict]]:
    """Every replicate × start of the study: ``(replicate, start, engine, {method: MethodResult})``;
    run ``(0, 0)`` is ``first`` (the base seed from the design-rule start ``sc.params``). Replicate
    ``r`` trains on the keys and draws its restarts and search points from the base seed
    :func:`~mfacjax.tuning.replicates.replicate_seed` ``(seed, r)``; start ``s ≥ 1`` is
    :func:`~mfacjax.tuning.replicates.poor_starts` row ``s − 1`` (the box ``z₀ ± START_WIDTH``)."""
    box = RP.poor_starts(eng.z0, starts, config.seed)
    out = [(0, 0, eng, first)]
    for r in range(replicates):
        cfg = dataclasses.replace(config, seed=RP.replicate_seed(config.seed, r))
        for s in range(1 + starts):
            if (r, s) == (0, 0):
                continue
            p0 = sc.params if s == 0 else eng.params_of(box[s - 1])
            e = engine(sc, gains, cfg, anneal=anneal, params=p0, share=eng)
            tag = f"replicate {r}, start {s}: "
            out.append(
                (r, s, e, S.run_methods(e, methods, report=(lambda line, t=tag: report(t + line)) if report else None))
            )
    return out


class ReplicateStats(NamedTuple):
    """A method over its runs: ``replicates`` (:class:`RunRecord` each), ``time_to_target_s``
    (median and quartiles [s], reached/runs, ``by_start`` with several starts),
    ``heldout_over_replicates`` (mean, std, min, max, 95 % CI of the held-out costs) and
    ``fixed_gain_runs`` (runs whose gains left the controller fixed-gain)."""

    replicates: list[RunRecord]
    time_to_target_s: dict[str, Any]
    heldout_over_replicates: dict[str, Any]
    fixed_gain_runs: int


class ReferenceRun(NamedTuple):
    """The run with the lowest final validation cost: its ``method``, ``replicate`` and ``start``."""

    method: str
    replicate: int
    start: int


class TimeToTarget(NamedTuple):
    """``tune.json``'s ``time_to_target``: ``target`` (relative), ``reference_cost`` (the lowest
    final validation cost, objective units) and ``threshold``; ``reference_run``; the counts
    ``replicates``, ``starts``, ``runs_per_method``; and how each figure is made (``definition``,
    ``nulls``, ``seeds``, ``start_box``, ``heldout_over_replicates``)."""

    target: float
    reference_cost: float
    threshold: float
    reference_run: ReferenceRun
    replicates: int
    starts: int
    runs_per_method: int
    definition: str
    nulls: str
    seeds: str
    start_box: str
    heldout_over_replicates: str


def _replicate_entries(sc: Problem, runs, methods, test, target: float,
                       best_entries: dict[str, MethodEntry]) -> tuple[dict[str, ReplicateStats], TimeToTarget]:
    """Per method its runs' records (``methods.<m>.replicates``), their time to target and
    held-out spread (:class:`ReplicateStats`), and the summary's :class:`TimeToTarget`."""
    per: dict[str, list[RunRecord]] = {m: [] for m in methods}
    for r, s, e, res in runs:
        for m in methods:
            x = res[m]
            if (r, s) == (0, 0):  # the method's own entry: evaluated and traced already
                b = best_entries[m]
                tr, cost = b.trace, b.heldout_cost
                fixed = adaptation.FixedGain(b.fixed_gain, tuple(b.why), b.pg_motion, True)
            else:
                tr = _trace_costs(e, x)
                h, fixed = _heldout(sc, x.params, test)
                cost = h["cost"]
            per[m].append(
                RunRecord(
                    r,
                    s,
                    e.config.seed,
                    tuning.gains_of(e.params, e.names),
                    e.z0.tolist(),
                    cost,
                    x.validation_cost,
                    x.wall_s,
                    x.iterations,
                    x.stopped,
                    [[w, c] for w, c in zip(tr.wall_s, tr.validation_cost)],
                    fixed.fixed,
                    list(fixed.why),
                    fixed.pg_motion,
                    tuning.warn_on_bounds(x.params, e.params, e.names),
                )
            )
    ref_m, ref = min(((m, q) for m in methods for q in per[m]), key=lambda mq: mq[1].validation_cost)
    reference = ref.validation_cost
    thr = RP.threshold(reference, target)
    stats = {}
    for m in methods:
        runs_m = [
            q._replace(time_to_target_s=RP.time_to_target(*(zip(*q.trace) if q.trace else ((), ())), reference, target))
            for q in per[m]
        ]
        ttt = RP.quantiles([q.time_to_target_s for q in runs_m]).as_json()
        starts_m = sorted({q.start for q in runs_m})
        if len(starts_m) > 1:
            ttt["by_start"] = [
                {"start": s, **RP.quantiles([q.time_to_target_s for q in runs_m if q.start == s]).as_json()}
                for s in starts_m
            ]
        stats[m] = ReplicateStats(runs_m, ttt, RP.spread([q.heldout_cost for q in runs_m]).as_json(),
                                  sum(q.fixed_gain for q in runs_m))
    first = per[methods[0]]
    record = TimeToTarget(
        target=target,
        reference_cost=reference,
        threshold=thr,
        reference_run=ReferenceRun(ref_m, ref.replicate, ref.start),
        replicates=1 + max(q.replicate for q in first),
        starts=1 + max(q.start for q in first),
        runs_per_method=len(first),
        definition="time_to_target_s of a run: the first wall-clock second (after its compilation) at which its "
                   "best-so-far "
        "validation cost (running minimum over its trace: the incumbent sampled at "
        f"{TRACE_POINTS} evenly spaced times, and the chosen candidate at the end) is at most reference_cost + "
        "target * |reference_cost|, reference_cost: the lowest final (chosen) validation cost over all methods, "
        "replicates and starts; exact up to the trace's sampling (an upper bound within one interval)",
        nulls="a run that never reaches the threshold has time_to_target_s null and counts as +inf in the median and "
        "quartiles (linear interpolation between order statistics); a quantile that lands on such a run is null; "
        "reached: how many runs reached it",
        seeds=f"replicate r: base seed seed + r * {RP.REPLICATE_STRIDE} for its training keys (set 0), restart design "
              "and "
        "search draws; one validation set (set 3 of the base seed) chooses and traces every run; one held-out test "
        "set (set 1 of the base seed) evaluates every run",
        start_box=f"start 0: the design-rule start (the scenario's gains); start s >= 1: z0 + U(-{RP.START_WIDTH:g}, "
        f"{RP.START_WIDTH:g}) per unconstrained coordinate, numpy default_rng([seed, 0x57A275]), the same in every "
        "replicate; each replicate x start is a run",
        heldout_over_replicates="mean, sample std, min, max and 95 % Student-t CI of the mean of the runs' held-out "
                                "costs",
    )
    return stats, record


# ----------------------------------------------------------------------------- records
#: the side file of a run: the best method's gains by dotted path (read back by ``--gains``)
GAINS_FILE = "gains.json"


class InitialArrays(NamedTuple):
    """The design-rule start: ``heldout_per_seed`` (S,) its cost on each held-out seed (objective units)."""

    heldout_per_seed: np.ndarray


class MethodArrays(NamedTuple):
    """One method's run (replicate 0, start 0): ``heldout_per_seed`` (S,) the chosen gains' cost
    per held-out seed (objective units); ``trace_wall_s`` (T,) [s] and ``trace_z`` (T, d) its
    current point over time (unconstrained coordinates); ``loss`` (I,) the training loss per iteration."""

    heldout_per_seed: np.ndarray
    trace_wall_s: np.ndarray
    trace_z: np.ndarray
    loss: np.ndarray


class TuneArrays(NamedTuple):
    """``tune.npz``: ``initial/heldout_per_seed``, per method ``<m>/{heldout_per_seed, trace_wall_s,
    trace_z, loss}`` and ``closed_loop/{initial,tuned}/<i>``: the i-th recorded signal (K,) of
    the first held-out seed (SISO: y(1…K), u(0…K−1); a path: north, east, down [m],
    cross-track [m], active)."""

    initial: InitialArrays
    methods: dict[str, MethodArrays]
    closed_loop: dict[str, tuple[np.ndarray, ...]]

    def tree(self) -> dict[str, Any]:
        """The NPZ tree: the arms (``initial``, each method, ``closed_loop``) at the top level."""
        return {"initial": self.initial, **self.methods,
                "closed_loop": {k: {str(i): x for i, x in enumerate(xs)} for k, xs in self.closed_loop.items()}}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> "TuneArrays":
        t = unflatten(arrays)
        initial = InitialArrays(**t.pop("initial"))
        closed = {k: tuple(v[str(i)] for i in range(len(v))) for k, v in t.pop("closed_loop", {}).items()}
        return cls(initial, {m: MethodArrays(**v) for m, v in t.items()}, closed)


class TuneRecord(NamedTuple):
    """``tune.json``: ``scenario``, ``controller``; ``config`` (gains, methods, search
    configuration, seeds, objective, budget, ``problem``: :class:`ProblemSpec`, command,
    versions); ``initial`` and ``methods`` (name → entry: gains, held-out and harsh costs with
    their 95 % CIs, validation cost, wall-clock [s], iterations, trace, replicates, fixed-gain
    verdict); ``best`` (chosen on the validation seeds); ``time_to_target``; ``ci95`` (how the
    CIs are made); ``load_average`` (1/5/15-min load at the start and end); ``gains_file`` (the
    side file, relative to the result's folder); ``wall_s`` [s]; ``figures`` (file names)."""

    scenario: str
    controller: str
    config: dict[str, Any]
    initial: Evaluation
    methods: dict[str, MethodEntry]
    best: str
    time_to_target: TimeToTarget | None
    ci95: str
    load_average: dict[str, list[float]]
    gains_file: str
    wall_s: float
    figures: tuple[str, ...] = ()

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "TuneRecord":
        """The typed record of a saved ``tune.json`` (fields it does not know are left out)."""
        def method(e: Mapping[str, Any]) -> MethodEntry:
            m = _known_fields(MethodEntry, e)
            return dataclasses.replace(m, trace=None if m.trace is None else Trace(**m.trace),
                                       replicates=[RunRecord(**q) for q in m.replicates])

        t = d.get("time_to_target")  # None in the records made before replicates existed
        ttt = None if t is None else TimeToTarget(**{**t, "reference_run": ReferenceRun(**t["reference_run"])})
        fields = {k: d[k] for k in cls._fields if k in d}
        return cls(**{**fields, "initial": _known_fields(Evaluation, d["initial"]),
                      "methods": {k: method(e) for k, e in d["methods"].items()}, "time_to_target": ttt})


def _known_fields(kind: type, d: Mapping[str, Any]) -> Any:
    """``kind(**d)`` over the fields ``kind`` declares (a record of another version may carry more)."""
    names = {f.name for f in dataclasses.fields(kind)}
    return kind(**{k: v for k, v in d.items() if k in names})


#: field → meaning and units of ``tune.json`` (written beside the record)
DEFINITIONS: dict[str, Definition] = definitions(
    TuneRecord,
    scenario=Definition("the scenario tuned"),
    controller=Definition("the controller tuned"),
    config=Definition(
        "gains, methods, search configuration, seeds, objective, budget, problem (what rebuilds it), command, versions"
    ),
    initial=Definition("the design-rule start evaluated on the held-out and harsh seeds", "objective units"),
    methods=Definition(
        "per method its chosen gains, held-out / harsh / validation costs with 95 % CIs, wall-clock, "
        "iterations, trace, replicates, fixed-gain verdict",
        "objective units, s",
    ),
    best=Definition("the method with the lowest validation cost (the held-out seeds only report it)"),
    time_to_target=Definition("time to within target of the lowest final validation cost over every run", "s"),
    ci95=Definition("how the confidence intervals are made"),
    load_average=Definition("1-, 5-, 15-minute load average at the start and the end"),
    gains_file=Definition("the best method's gains by dotted path, relative to the result's folder"),
    wall_s=Definition("wall-clock of the whole study", "s"),
    figures=Definition("the figure files, relative to the result's folder"),
)


@register("tune")
def _load(summary: dict[str, Any], arrays: dict[str, np.ndarray]) -> StudyResult:
    try:
        record = TuneRecord.from_json(summary)
    except (KeyError, TypeError):  # not a complete record (a partial or foreign file): the mapping only
        record = None
    try:
        data = TuneArrays.from_arrays(arrays) if arrays else None
    except (KeyError, TypeError):  # a layout this version does not read: the arrays only
        data = None
    return StudyResult("tune", summary, arrays, table_fn=table, record=record, data=data)


def run(sc: Problem, gains, config: S.SearchConfig, methods=S.DEFAULT_METHODS, *, test_seeds: int, plot: bool = True,
        cmd: str | None = None, anneal: Any = None, progress: bool = True, replicates: int = 1, starts: int = 0,
        target: float = RP.TARGET) -> StudyResult:
    """Each of ``methods`` with the budget of ``config`` (``budget_s`` seconds and/or ``max_iters``
    iterations per method, :mod:`mfacjax.tuning.search`), then
    the initial and every method's gains on the same ``test_seeds`` held-out seeds and on the
    harsher environment: a :class:`StudyResult` (``tune``: :class:`TuneRecord`, :class:`TuneArrays`,
    the side file ``gains.json`` with the best method's gains (chosen on the validation seeds)
    and the figures); nothing is written (``.save(dir)`` writes ``tune.json`` once). ``anneal``: the gradient's smooth
    surrogate (:func:`engine`); ``progress``: a line on stderr after each method.

    ``replicates`` × (1 + ``starts``) runs per method (:func:`_runs`; ``methods.<m>.replicates``):
    each with its own training seeds and search draws (replicate) from the design-rule start or
    one of ``starts`` starts of the box (:mod:`mfacjax.tuning.replicates`), all on the same
    validation and held-out seeds; the time to ``target`` (relative distance to the lowest final
    validation cost of all runs) per method (``methods.<m>.time_to_target_s``, the summary's
    ``time_to_target``). ``methods.<m>`` itself is run (replicate 0, start 0): with ``replicates=1,
    starts=0`` the former study. Every entry carries its fixed-gain verdict
    (:mod:`mfacjax.tuning.adaptation`: ``fixed_gain``, ``why``, ``pg_motion``) and the gains that
    ended on a bound (``on_bound``, each also a :class:`~mfacjax.tuning.BoundWarning`).
    """
    from mfacjax._validate import check_int

    check_int("replicates", replicates, 1)
    check_int("starts", starts, 0)
    t_start = time.perf_counter()
    load0 = os.getloadavg()
    eng = engine(sc, gains, config, anneal=anneal)
    names = eng.names
    report = (
        (lambda line: print(f"tune {sc.name}/{sc.controller}: {line}", file=sys.stderr, flush=True))
        if progress
        else None
    )
    results = S.run_methods(eng, methods, report=report)
    runs = _runs(
        sc, gains, config, methods, eng, results, replicates=replicates, starts=starts, anneal=anneal, report=report
    )
    check_ci_seeds("test_seeds", test_seeds)  # the held-out CIs: refused below 2, warned below 10
    test = tuning.heldout_keys(config.seed, test_seeds, 1)
    hard = tuning.heldout_keys(config.seed, test_seeds, 2)
    initial, J0 = _entry(sc, sc.params, names, test, hard)
    val0, _ = eng.validator()
    initial.validation_cost = float(val0(eng.z0[None, :])[0])
    entries: dict[str, MethodEntry] = {}
    per_seed: dict[str, np.ndarray] = {}
    for m, r in results.items():
        e, J = _entry(sc, r.params, names, test, hard)
        entries[m] = MethodEntry(
            **vars(dataclasses.replace(e, validation_cost=r.validation_cost)),
            wall_s=r.wall_s,
            budget_s=config.budget_s,
            max_iters=config.max_iters,
            compile_s=r.compile_s,
            iterations=r.iterations,
            rollouts=r.rollouts,
            stopped=r.stopped,
            planned=r.planned,
            chosen_by=r.chosen_by,
            trace=_trace_costs(eng, r),
            history=r.history,
        )
        per_seed[m] = J
    stats, ttt = _replicate_entries(sc, runs, methods, test, target, entries)
    # the validation seeds choose the winner; the held-out seeds only report it (choosing on them
    # would bias the reported cost of the winner low)
    best = min(entries, key=lambda m: entries[m].validation_cost)
    aliases = dict(sc.scenario.tuning.aliases)
    short = (lambda g: {aliases[n]: v for n, v in g.items() if n in aliases}) if aliases else (lambda g: None)  # noqa: E731
    initial.study_gains = short(initial.gains)  # the scenario's short names (the benchmark's lam, rho, mu, eta)
    for m, e in entries.items():
        entries[m] = dataclasses.replace(
            e, on_bound=stats[m].replicates[0].on_bound, **stats[m]._asdict(),
            paired_vs_initial_ci95=_ci95(per_seed[m] - J0), paired_vs_best_ci95=_ci95(per_seed[m] - per_seed[best]),
            initial_over_method=initial.heldout_cost / e.heldout_cost, study_gains=short(e.gains))
    cfg = {
        "gains": names,
        "methods": list(methods),
        "search": dataclasses.asdict(config),
        "test_seeds": test_seeds,
        "replicates": replicates,
        "starts": starts,
        "target": target,
        "objective": dataclasses.asdict(sc.loss.objective),
        "penalty": "failed seed: P*(1 + (1 - min(k_fail, K)/K) + log1p(c/P)), P = fail_cost",
        "scenario": sc.description,
        "horizons": eng.horizons(),
        "surrogate": None
        if anneal is None
        else {
            **dataclasses.asdict(anneal),
            "over": "the gradient's budget (fraction x 1000 steps)",
            "corridor": "relaxed with a smooth barrier while tau > 0",
        },
        "keys": "train iteration t: fold_in(fold_in(fold_in(key(seed),0),t),i), the same for every candidate of t "
        "and every method; held-out: fold_in(fold_in(key(seed),1),i); harsh: set 2; validation: set 3",
        "budget": f"{S.budget_text(config.budget_s, config.max_iters)} per method: budget_s of wall-clock after its "
        "ahead-of-time compilation (compile_s, not counted; it covers the search and its validation calls; "
        "null: no wall-clock limit), "
        "max_iters iterations in all (the gradient's split over its segments: methods.<m>.planned; null: no cap)",
        "problem": sc.spec,
        "command": cmd if cmd is not None else command(),
        "versions": versions(),
    }
    traj = closed_loop_runs(sc, sc.params, results[best].params, config.seed)
    data = TuneArrays(
        InitialArrays(J0),
        {
            m: MethodArrays(
                per_seed[m], np.asarray(r.trace["wall_s"]), np.asarray(r.trace["z"]), np.asarray(r.history["loss"])
            )
            for m, r in results.items()
        },
        {k: tuple(xs) for k, xs in traj.items()},
    )
    best_gains = entries[best].gains if sc.schedule is not None else scalar_gains(entries[best].gains)

    def gains_file(path: Path) -> Path:
        return write_gains(
            path,
            sc.scenario.name,
            sc.controller,
            best_gains,
            method=best,
            heldout_cost=entries[best].heldout_cost,
            command=cfg["command"],
            **({"schedule": sc.schedule} if sc.schedule is not None else {}),
        )

    names_out = _figure_files(plot)
    record = TuneRecord(
        sc.name,
        sc.controller,
        cfg,
        initial,
        entries,
        best,
        ttt,
        "95 % CI of the mean over the held-out seeds (Student t); paired_*: of the per-seed difference",
        {"start": list(load0), "end": list(os.getloadavg())},
        GAINS_FILE,
        time.perf_counter() - t_start,
        names_out,
    )
    figs = {}
    if plot:
        wall, closed = _summary_draws(sc, lambda: _as_summary(record), traj)
        figs = dict(zip(names_out, (wall, lambda: _gains_figure(sc, eng, results, record.best), closed)))
    return StudyResult.of("tune", record, data, definitions=DEFINITIONS, figures=figs, table_fn=table,
                          files={GAINS_FILE: gains_file})


def _budget(summary: Mapping[str, Any]) -> str:
    """The budget per method of a run, in words (the wall-clock figure's title)."""
    cfg = summary["config"]["search"]  # a mapping: records of earlier versions carry other fields
    return S.budget_text(cfg.get("budget_s"), cfg.get("max_iters"))


def closed_loop_runs(sc: Problem, initial: Any, tuned: Any, seed: int) -> dict[str, list[np.ndarray]]:
    """The first held-out seed run with the ``initial`` and the ``tuned`` params: per key the
    recorded signals (:func:`_path_record` or :func:`_siso_record`), each (K,)."""
    one = tuning.heldout_keys(seed, 1, 1)
    traj = {}
    for key, p in (("initial", initial), ("tuned", tuned)):
        rr = jax.device_get(simulate(sc.loss.loop, p, one, sc.xs, save=sc.record))
        traj[key] = [np.asarray(x)[0] for x in rr.trajectory]
    return traj


def replot(out: str | Path) -> list[Path]:
    """Redraw the wall-clock and closed-loop figures of a finished ``mfacjax tune`` run in
    ``out`` from its saved record (:meth:`StudyResult.load`): the problem is rebuilt from the
    record's ``config.problem`` (:class:`ProblemSpec`: scenario and its options, settings, gains
    file, risk, dtype, horizon, schedule) and the closed loop rerun on the same held-out seed with
    the initial and the chosen gains; the gain-trajectory figure needs the search and is left as
    it is. ``ValueError`` for a record without its problem (made before it was recorded)."""
    out = Path(out)
    saved = StudyResult.load(out / "tune.json")
    spec = saved.summary.get("config", {}).get("problem")
    if spec is None:
        raise ValueError(
            f"{out}/tune.json records no problem (config.problem: made by an earlier version); rerun mfacjax tune"
        )
    rec: TuneRecord | None = saved.record
    if rec is None:
        raise ValueError(f"{out}/tune.json is not a complete tuning record; rerun mfacjax tune")
    spec = ProblemSpec.from_json(spec)
    if spec.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    sc = rebuild(spec)
    tuned = tuning.with_gains(sc.params, rec.methods[rec.best].gains)
    traj = closed_loop_runs(sc, sc.params, tuned, int(rec.config["search"]["seed"]))
    from mfacjax.figures.common import save

    wall, closed = _summary_draws(sc, lambda: saved.summary, traj)
    return [save(wall(), out / _figure_files(True)[0]), save(closed(), out / _figure_files(True)[2])]


def _figure_files(plot: bool) -> tuple[str, ...]:
    """The figure files of a run: wall-clock, gain trajectories, closed loop (none without ``plot``)."""
    from mfacjax.figures import tuning as F

    return (F.WALLCLOCK_FILE, F.FILES["gains"], F.FILES["closed_loop"]) if plot else ()


def _summary_draws(sc: Problem, summary, traj: dict):
    """The two figures drawn from the summary (``summary()``: the ``tune.json`` mapping) and
    the closed-loop runs alone: ``(wall-clock draw, closed-loop draw)``."""
    from mfacjax.figures import tuning as F

    s = sc.scenario
    ref = np.asarray(sc.xs.y_ref_next) if s.waypoints is None else None

    def wall():
        d = summary()
        return F.wallclock(d, name=sc.name, budget=_budget(d), colors=S.COLORS)

    def closed():
        return F.closed_loop(traj, reference=ref, waypoints=s.waypoints, sample_time=s.sample_time)

    return wall, closed


def _as_summary(record: "TuneRecord") -> dict:
    from mfacjax._io import jsonable
    from mfacjax.studies.result import as_json

    return jsonable(as_json(record))


def _harsh(sc: Problem, p: Any, names) -> Any:
    """The harsher environment's params with the gains of ``p``."""
    return tuning.with_gains(sc.harsh_params, tuning.gains_of(p, names))


def _gains_figure(sc: Problem, eng: S.Engine, results: dict, best: str):
    """The gain trajectories of the gradient's (else the best method's) search."""
    from mfacjax.figures import tuning as F

    who = "gradient" if "gradient" in results else best
    zs = results[who].trace["z"]
    pick = np.unique(np.linspace(0, len(zs) - 1, min(len(zs), 120)).astype(int))
    per = [eng.gains_of(np.asarray(zs[i])) for i in pick]
    hist = {n: [g[n] for g in per] for n in eng.names}
    return F.gains(hist, name=f"{sc.name}, {who}")


def default_paths(prob: Problem) -> tuple[str, ...]:
    """The gain paths tuned by default: the scenario's, restricted to those the tuned controller
    has (a PID has no ``controller.lam``); else every declared gain of its attitude controllers."""
    from mfacjax import tree
    from mfacjax.tuning import paths as P

    have = []
    for g in prob.gains:
        try:
            tree.get(prob.params, tree.as_path(g[:-2] if g.endswith(".*") else g))
            have.append(g)
        except tree.UnknownPath:  # a gain this controller does not have (a PID has no controller.lam)
            pass
    if have:
        return tuple(have)

    def gain(p: tuple) -> bool:  # a controller's or observer's own gain: not a limit, not an unset value
        if p[0] not in ("controller", "heading", "pitch") or "limits" in p:
            return False
        return bool(np.all(np.isfinite(np.asarray(jax.tree.leaves(tree.get(prob.params, p)), float))))

    return tuple(tree.name(p) for p in P.tunable_paths(prob.params, gain))


def _seconds(x: float | None) -> str:
    return "never" if x is None else f"{x:.1f}"


def table(summary: Any) -> str:
    """The printed result of a tuning run; a row whose gains left the controller fixed-gain
    (``fixed_gain``: η on its floor, PG motion < 2 %, no PG estimator) is labelled
    ``(fixed-gain)`` as in the Lv.2 table, and the reasons follow; with replicates or starts, the
    time to target and the held-out spread over the runs. ``summary``: the :class:`TuneRecord`
    or the ``tune.json`` mapping."""
    rec = summary if isinstance(summary, TuneRecord) else TuneRecord.from_json(summary)
    lines = [f"tune {rec.scenario} ({rec.controller}): best {rec.best}, gains in {rec.gains_file}"]
    for key, e in [("initial", rec.initial), *rec.methods.items()]:
        lo, hi = e.heldout_ci95
        extra = (f"  wall {e.wall_s:.1f} s, {e.iterations} iterations (+{e.compile_s:.1f} s compile; planned "
                 f"{S.budget_text(e.budget_s, e.max_iters)})" if isinstance(e, MethodEntry) else "")
        label = key + (" (fixed-gain)" if e.fixed_gain else "")
        lines.append(f"  {label:9s} held-out {e.heldout_cost:.5g} [{lo:.5g}, {hi:.5g}]  harsh {e.harsh_cost:.5g} "
                     f"failed {e.harsh_failed}/{e.harsh['seeds']}{extra}")
        for why in e.why if e.fixed_gain else ():
            lines.append(f"      fixed-gain: {why}")
        for msg in getattr(e, "on_bound", ()):
            lines.append(f"      on a bound: {msg}")
    ttt = rec.time_to_target
    if ttt and ttt.runs_per_method > 1:
        lines.append(
            f"  time to within {100 * ttt.target:g} % of the lowest final validation cost {ttt.reference_cost:.5g} "
            f"({ttt.replicates} replicates x {ttt.starts} starts per method): median [q25, q75] s, reached; "
            "held-out over the runs: mean ± std [min, max]"
        )
        for m, e in rec.methods.items():
            t, h = e.time_to_target_s, e.heldout_over_replicates
            fg = f", fixed-gain in {e.fixed_gain_runs}/{t['runs']} runs" if e.fixed_gain_runs else ""
            lines.append(
                f"  {m:9s} {_seconds(t['median'])} [{_seconds(t['q25'])}, {_seconds(t['q75'])}] s, reached "
                f"{t['reached']}/{t['runs']}; held-out {h['mean']:.5g} ± {h['std'] or 0.0:.2g} [{h['min']:.5g}, "
                f"{h['max']:.5g}]{fg}"
            )
    if rec.figures:
        lines.append("  figures: " + ", ".join(rec.figures))
    return "\n".join(lines)
