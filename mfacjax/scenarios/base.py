"""The :class:`Scenario` type: everything a study, a command or a figure needs to know about one
mission, in one frozen value.

A scenario answers, for a chosen controller and horizon, *what runs* (:meth:`Scenario.build`:
the guarded loop, its nominal params and its per-step inputs) and *how to read it* (its
controller table, its reported metrics with units and scale, its main metric).
It also carries the defaults of the studies that use it — tuning
(:class:`TuningDefaults`), the harsher environment (:attr:`Scenario.harsh`), the worst-case search
space (:class:`WorstCaseSpace`) — as plain data, so that this package imports blocks, loops and
drivers only.

Nothing outside :mod:`mfacjax.scenarios` compares a scenario's *name*: a study reads the fields
below instead. A new mission is one factory returning a :class:`Scenario`, registered with
:func:`mfacjax.scenarios.register` or named on the command line as ``package.module:factory``.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp


class Setup(NamedTuple):
    """What :meth:`Scenario.build` returns: a loop (block protocol), its params and its inputs."""

    loop: Any
    params: Any
    xs: Any


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """One row of a scenario's controller table.

    ``build(scenario, dtype, variant, steps) -> (loop, params)`` constructs the guarded loop with this
    controller and its default gains (``params``). ``label``/``color``/``ls`` style it in every
    figure and table; ``data_model`` says whether the controller carries a data model (a PG
    estimate), which is what makes an adaptive controller adaptive.
    """

    name: str
    label: str
    build: Callable[..., tuple[Any, Any]]
    color: str = "C0"
    ls: str = "-"
    data_model: bool = True
    description: str = ""
    #: the default gains as JSON-able data (recorded with results)
    gains: Any = None
    #: the gain paths ``mfacjax tune --controller NAME`` tunes by default (empty: the scenario's
    #: ``TuningDefaults.gains`` this controller has)
    tune_gains: tuple[str, ...] = ()

    @property
    def style(self) -> dict[str, str]:
        return {"label": self.label, "color": self.color, "ls": self.ls}


@dataclasses.dataclass(frozen=True)
class MetricSpec:
    """A reported metric: ``key`` in tables and JSON, computed as ``scale · loop_metric[source]``,
    in ``unit``; ``definition`` is recorded with every result."""

    key: str
    source: str
    scale: float = 1.0
    unit: str = ""
    definition: str = ""


@dataclasses.dataclass(frozen=True)
class TuningDefaults:
    """Defaults of ``mfacjax tune`` for a scenario (plain data: the tuning study builds the
    objective from them).

    ``gains``: dotted gain paths; ``terms``: ``((metric, weight), …)`` of the per-seed cost;
    ``fail_cost``: penalty scale of a failed seed; ``ok_status``: statuses counted as valid;
    ``perturbation`` / ``harsh_perturbation`` / ``robust_perturbation``: ``((path, σ), …)`` of the
    per-seed lognormal parameter spread for training/held-out, the harsher test and ``--robust``
    training; ``variant``: which variant of the scenario is tuned; ``controller``: the controller
    tuned by default; ``budget_s``, ``validation_seeds``, ``restarts``, ``curriculum``: the
    defaults of the equal-budget methods (:class:`mfacjax.tuning.search.SearchConfig`).
    """

    gains: tuple[str, ...]
    terms: tuple[tuple[str, float], ...]
    steps: int = 50
    seeds: int = 32
    horizon: int | None = None
    test_seeds: int = 256
    lr: float = 0.3
    grad_mode: str = "forward"
    fail_cost: float = 1.0
    ok_status: tuple[int, ...] = (0,)
    perturbation: tuple[tuple[str, float], ...] = ()
    harsh_perturbation: tuple[tuple[str, float], ...] = ()
    robust_perturbation: tuple[tuple[str, float], ...] | None = None
    variant: str | None = None
    controller: str | None = None
    #: short names written beside the dotted paths in tune.json (e.g. the benchmark's ``lam``)
    aliases: tuple[tuple[str, str], ...] = ()
    #: wall-clock seconds per tuning method (``--budget``), validation seeds, gradient restarts and
    #: the horizon curriculum of the gradient (increasing steps; empty: the full horizon only)
    budget_s: float = 60.0
    validation_seeds: int = 64
    restarts: int = 4
    curriculum: tuple[int, ...] = ()


@dataclasses.dataclass(frozen=True)
class WorstCaseSpace:
    """Where ``montecarlo --worst-case`` searches: ``kind="input"`` — a bounded input disturbance
    of energy ``≤ energy`` on the loop's input; ``kind="parameters"`` — a box of scalar params
    ``bounds`` (``((path, lo, hi), …)``); ``labels`` name the axes of its figure."""

    kind: str
    metric: str
    steps: int = 40
    energy: float = 1.0
    bounds: tuple[tuple[str, float, float], ...] = ()
    labels: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in ("input", "parameters"):
            raise ValueError(f"WorstCaseSpace.kind must be 'input' or 'parameters', got {self.kind!r}")


class HorizonWarning(UserWarning):
    """A horizon shorter than the one planned for the path (the run may not finish it)."""


class Horizon(NamedTuple):
    """The horizon a guidance scenario plans for its path: the path's 3-D length ``path_length_m``
    L [m] at the vehicle's cruise speed ``cruise_speed_mps`` U [m/s] (through still water), with a
    ``factor`` f on that time and ``launch_s`` t₀ [s] for the start from rest, sampled at
    ``sample_time`` T [s]:

        K_min  = ⌈ L / (U T) ⌉                               (the path cannot be finished sooner)
        K_plan = ⌈ (f L / U + t₀) / 10 s ⌉ · 10 s / T        (the default horizon, whole 10 s)

    (Lv.2 feasible path: L 416.1 m, U 1.286 m/s, f 1.25, t₀ 15 s → 420 s, K 4200 at T 0.1 s.)"""

    path_length_m: float
    cruise_speed_mps: float
    sample_time: float
    factor: float = 1.25
    launch_s: float = 15.0

    @property
    def minimum_steps(self) -> int:
        return int(math.ceil(self.path_length_m / (self.cruise_speed_mps * self.sample_time) - 1e-9))

    @property
    def planned_steps(self) -> int:
        t = self.factor * self.path_length_m / self.cruise_speed_mps + self.launch_s
        return int(round(math.ceil(t / 10.0 - 1e-9) * 10.0 / self.sample_time))

    def check(self, steps: int, *, allow_short: bool = False) -> str | None:
        """``None`` when ``steps`` covers :attr:`planned_steps`; the warning text when it lies
        between :attr:`minimum_steps` and it; ``ValueError`` naming ``steps`` (``--steps``) and the
        minimum when it is below :attr:`minimum_steps` (with ``allow_short``: the warning text —
        a smoke run that ends before the path, every seed ``not_completed``)."""
        T, L, U = self.sample_time, self.path_length_m, self.cruise_speed_mps
        head = (f"steps (--steps) K = {steps} ({steps * T:g} s) for a path of {L:.0f} m at the cruise speed "
                f"{U:.3g} m/s")
        if steps < self.minimum_steps:
            if allow_short:
                return (f"{head} cannot finish it (it takes {L / U:.0f} s at cruise speed, steps >= "
                        f"{self.minimum_steps}): every seed ends not_completed")
            raise ValueError(f"{head} cannot finish it: the path takes {L / U:.0f} s at cruise speed; steps must be "
                             f">= {self.minimum_steps} (the planned default is {self.planned_steps}, "
                             f"{self.planned_steps * T:g} s; --allow-short / allow_short=True: a run that ends "
                             "before the path, every seed not_completed)")
        if steps < self.planned_steps:
            return (f"{head} is shorter than the planned {self.planned_steps} ({self.planned_steps * T:g} s = "
                    f"{self.factor:g} x {L / U:.0f} s + {self.launch_s:g} s launch): runs that are slowed by the "
                    "current or the corners end not_completed")
        return None


def _dtype(dtype: Any) -> Any:
    if dtype is None:  # jnp.dtype(None) is float64: refuse it rather than run in a precision not asked for
        raise ValueError("dtype must be float32 or float64, got None")
    try:
        dt = jnp.dtype(dtype)
    except TypeError:
        raise ValueError(f"dtype must be float32 or float64, got {dtype!r}") from None
    if dt not in (jnp.float32, jnp.float64):
        raise ValueError(f"dtype must be float32 or float64, got {dtype!r}")
    if dt == jnp.float64 and not jax.config.jax_enable_x64:
        raise ValueError(
            "dtype float64 needs jax_enable_x64 (the CLI's --dtype float64 sets it before any computation)"
        )
    return dt


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One mission: what runs, how it is read, and the defaults of the studies that use it.

    * ``inputs(loop, steps, dtype, variant)`` — the per-step inputs of a horizon of ``steps``;
    * ``controllers`` — the controller table (:class:`ControllerSpec`), ``default_controllers``
      the ones a Monte Carlo run uses unless told;
    * ``steps`` — the default horizon K; ``sample_time`` [s] (1 for discrete-time benchmarks);
    * ``variants`` — named variants of the environment (the observer study's disturbances);
      the first is the default;
    * ``metrics`` (:class:`MetricSpec`, empty: the loop's own metrics as they are) and
      ``main_metric`` (the statuses a run can end with are the loop's own, ``Guard.statuses``);
    * ``study`` — the kind of study that reproduces it: ``siso`` (every controller over seeds),
      ``trials`` (every controller and variant over repeated trials), ``multivariable`` (MIMO and
      its decentralised twin), ``mission`` (a guidance mission: figure 6, trials);
    * ``tuning``, ``harsh`` (``(params, dtype) -> params``: the harsher environment),
      ``worst_case`` — defaults of the tuning and robustness studies;
    * ``check`` — ``(params) -> None``: extra validation of a params tree (``--set``, sweeps),
      raising ``ValueError`` by name;
    * ``record`` — a JSON-able description of what the params tree does not say (reference,
      noise definition, path, …);
    * ``reference`` — ``(steps) -> array``: the reference the figures draw, or ``None``;
    * ``waypoints`` — the path of a guidance scenario (figures), or ``None``.
    """

    name: str
    description: str
    controllers: tuple[ControllerSpec, ...]
    inputs: Callable[..., Any]
    steps: int
    main_metric: str
    study: str
    default_controllers: tuple[str, ...] = ()
    sample_time: float = 1.0
    variants: tuple[str, ...] = ()
    metrics: tuple[MetricSpec, ...] = ()
    tuning: TuningDefaults | None = None
    harsh: Callable[[Any, Any], Any] | None = None
    worst_case: WorstCaseSpace | None = None
    check: Callable[[Any], None] | None = None
    record: tuple[tuple[str, Any], ...] = ()
    reference: Callable[[int], Any] | None = None
    waypoints: tuple[tuple[float, float, float], ...] | None = None
    chunk: int = 65536
    #: scenarios of one family share a params layout: a gains file of one applies to the others
    #: (default: the name)
    family: str = ""
    #: typed options of the scenario's own study, one dataclass per study kind
    #: (:mod:`mfacjax.scenarios.options`: e.g. :class:`~mfacjax.scenarios.options.TrialsOptions`;
    #: ``None``: the kind's defaults, read by :func:`~mfacjax.scenarios.options.options_of`)
    options: Any = None
    #: the variables a gain schedule may use besides ``"time"`` (every scenario has it: the step
    #: index over the horizon), :class:`mfacjax.loops.schedule.Variable` s (e.g. the AUV's arc length)
    schedule_variables: tuple[Any, ...] = ()
    #: the horizon planned for the path of a guidance scenario (:class:`Horizon`; ``None``: no path)
    horizon: Horizon | None = None

    def __post_init__(self) -> None:
        if not self.controllers:
            raise ValueError(f"scenario {self.name!r}: controllers must not be empty")
        names = self.controller_names
        if len(set(names)) != len(names):
            raise ValueError(f"scenario {self.name!r}: controller names must be unique, got {names}")
        for c in self.default_controllers:
            if c not in names:
                raise ValueError(f"scenario {self.name!r}: default controller {c!r} is not one of {names}")
        if not isinstance(self.steps, int) or isinstance(self.steps, bool) or self.steps < 1:
            raise ValueError(f"scenario {self.name!r}: steps must be an integer >= 1, got {self.steps!r}")
        if not self.sample_time > 0:
            raise ValueError(f"scenario {self.name!r}: sample_time must be > 0, got {self.sample_time!r}")

    @property
    def kin(self) -> str:
        """The family a gains file must belong to (:attr:`family`, else the name)."""
        return self.family or self.name

    # ------------------------------------------------------------------ controller table
    @property
    def controller_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.controllers)

    @property
    def defaults(self) -> tuple[str, ...]:
        """The controllers a study runs unless told: ``default_controllers``, else all."""
        return self.default_controllers or self.controller_names

    def controller(self, name: str) -> ControllerSpec:
        for c in self.controllers:
            if c.name == name:
                return c
        raise ValueError(f"controller for scenario {self.name!r} must be one of {self.controller_names}, got {name!r}")

    @property
    def labels(self) -> dict[str, str]:
        return {c.name: c.label for c in self.controllers}

    @property
    def styles(self) -> dict[str, dict[str, str]]:
        return {c.name: c.style for c in self.controllers}

    def variant(self, variant: str | None) -> str | None:
        """The variant name to build (the default when ``None``), checked."""
        if not self.variants:
            if variant is not None:
                raise ValueError(f"scenario {self.name!r} has no variants, got variant {variant!r}")
            return None
        if variant is None:
            return self.variants[0]
        if variant not in self.variants:
            raise ValueError(f"variant of scenario {self.name!r} must be one of {self.variants}, got {variant!r}")
        return variant

    # ------------------------------------------------------------------ building
    def build(self, controller: str | None = None, *, steps: int | None = None, dtype: Any = "float32",
              variant: str | None = None) -> Setup:
        """``Setup(loop, params, xs)`` of ``controller`` (default: the first of :attr:`defaults`)
        over ``steps`` samples (default :attr:`steps`) in ``dtype``."""
        spec = self.controller(self.defaults[0] if controller is None else controller)
        K = self.steps if steps is None else steps
        if not isinstance(K, int) or isinstance(K, bool) or K < 1:
            raise ValueError(f"steps must be an integer >= 1, got {K!r}")
        dt = _dtype(dtype)
        v = self.variant(variant)
        loop, params = spec.build(self, dt, v, K)
        return Setup(loop, params, self.inputs(loop, K, dt, v))

    def check_steps(self, steps: int | None = None, *, allow_short: bool = False) -> None:
        """Before a run of ``steps`` samples (default :attr:`steps`) on the scenario's path:
        ``ValueError`` naming ``steps`` and the minimum when the horizon cannot finish the path at
        cruise speed (a warning with ``allow_short``), a :class:`HorizonWarning` when it is
        shorter than the planned one (:class:`Horizon`); nothing for a scenario without a path."""
        if self.horizon is None:
            return
        msg = self.horizon.check(self.steps if steps is None else int(steps), allow_short=allow_short)
        if msg is not None:
            warnings.warn(HorizonWarning(msg), stacklevel=1)  # one location: each text once per process

    def replace(self, **changes: Any) -> "Scenario":
        """A copy with ``changes`` (``dataclasses.replace``), e.g. another horizon or name."""
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ reading
    def report(self, raw: dict[str, Any]) -> dict[str, Any]:
        """The reported metrics from the loop's raw metrics: named and scaled by :attr:`metrics`
        (the raw ones as they are when the scenario declares none), then the PG diagnostics
        ``pg_motion`` and ``pg_drift`` (dimensionless, :data:`mfacjax.metrics.PG_METRIC_NAMES`)
        wherever the loop streams them: every result says whether its estimator moved
        (fixed-gain) or drifted, whatever the scenario declared."""
        from mfacjax.metrics import PG_METRIC_NAMES

        out = dict(raw) if not self.metrics else {m.key: raw[m.source] * m.scale for m in self.metrics}
        for n in PG_METRIC_NAMES:
            if n in raw and n not in out:
                out[n] = raw[n]
        return out

    def metric(self, key: str) -> MetricSpec:
        for m in self.metrics:
            if m.key == key:
                return m
        return MetricSpec(key, key)

    @property
    def metric_definitions(self) -> dict[str, str]:
        """Each reported metric's definition (the PG diagnostics' too: reported where the loop streams them)."""
        from mfacjax.metrics import PG_METRIC_DEFINITIONS

        return {m.key: m.definition for m in self.metrics} | dict(PG_METRIC_DEFINITIONS)

    def describe(self) -> dict[str, Any]:
        """The scenario's own record (JSON-able; the studies add the params tree by path)."""
        return {
            "scenario": self.name, "description": self.description, "steps": self.steps,
            "sample_time_s": self.sample_time, "controllers": {c.name: c.label for c in self.controllers},
            "variants": list(self.variants), "main_metric": self.main_metric,
            **({"metrics": self.metric_definitions} if self.metrics else {}),
            **dict(self.record),
        }
