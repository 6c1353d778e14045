"""Gain schedules: any tuned gain of any loop as a piecewise-linear function of a declared
scheduling variable, with ``N`` knots — the problem whose dimension grows with ``N`` (gains × N),
where a black-box search slows and a gradient does not.

:class:`Scheduled` wraps a loop (outermost, ``Scheduled(Guard(Metrics(loop)))``): its static
configuration is the scheduled gain paths (dotted, a leaf or a subtree whose every leaf is
scheduled), the :class:`Variable` and the number of knots ``N`` (uniform over the variable's
declared range ``[lo, hi]``). The params tree keeps its layout: the leaf at each scheduled path
holds its ``N`` knot values, shape ``(N,) + leaf shape``, under the *same path* and the same
declared :class:`~mfacjax.constraints.Interval` as the constant gain (the interval applies
elementwise, so the tuner's unconstrained maps, ``--set`` checks and ``tuning.gain_paths`` work
unchanged: ``heading.controller.lam`` shows its ``N`` knots). Each step:

1. the variable's value ``v(k)``: the step index ``k`` (``Variable.of is None``: time), else a
   selector of the *previous* step's outputs (the arc length, the speed …; ``Variable.initial``
   before the first step) — causal: the gain of step ``k`` depends on what was known at ``k``;
2. every scheduled leaf interpolated at ``v(k)`` (:func:`interpolate`: piecewise-linear between
   the knots, clamped to the end values outside ``[lo, hi]``);
3. the inner loop's step with those params.

With ``N = 1`` the interpolation returns the one knot itself (no arithmetic): the run is bit for
bit the unscheduled loop's. Derivatives reach every knot (and, through ``v``, the trajectory).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from mfacjax._validate import check_int
from mfacjax.base import Status, dtype_of
from mfacjax.loops.wrappers import Selector, _Wrapper, select
from mfacjax.sim.result import NEVER
from mfacjax import tree as P


@dataclasses.dataclass(frozen=True)
class Variable:
    """A scheduling variable: ``name``, its declared range ``[lo, hi]`` (the knots lie uniformly
    on it), ``of`` — a selector of a step's outputs giving the value for the next step (``None``:
    the step index ``k``, "time") —, ``initial`` (the value before the first step; ``None``:
    ``lo``), ``unit`` and ``description`` (recorded with the schedule)."""

    name: str
    lo: float
    hi: float
    of: Selector | None = None
    initial: float | None = None
    unit: str = ""
    description: str = ""

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name):
            raise ValueError(f"Variable.name must be a non-empty string, got {self.name!r}")
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.hi > self.lo):
            raise ValueError(f"Variable {self.name!r}: the range must be finite with hi > lo, got [{self.lo!r}, {self.hi!r}]")

    @property
    def start(self) -> float:
        return self.lo if self.initial is None else float(self.initial)

    def record(self) -> dict:
        """JSON-ready description (what a gains file and tune.json record)."""
        return {"name": self.name, "range": [float(self.lo), float(self.hi)], "unit": self.unit,
                "description": self.description, "initial": self.start}


def time_variable(steps: int, sample_time: float = 1.0) -> Variable:
    """``"time"``: the step index ``k`` over the horizon ``[0, steps − 1]`` (knots uniform in ``k``,
    i.e. in ``k / (steps − 1) ∈ [0, 1]``); a shorter horizon (a curriculum stage) runs the early part."""
    check_int("steps", steps, 2)
    return Variable("time", 0.0, float(steps - 1), None, 0.0, "step",
                    f"step index k over [0, {steps - 1}] (t = k * {sample_time:g} s)")


def knot_grid(variable: Variable, knots: int) -> np.ndarray:
    """The ``knots`` knot locations, uniform over ``[lo, hi]`` (one knot: ``[lo]``)."""
    check_int("knots", knots, 1)
    return np.linspace(variable.lo, variable.hi, knots) if knots > 1 else np.asarray([variable.lo])


def interpolate(values: Array, lo: float, hi: float, v: Array) -> Array:
    """Piecewise-linear interpolation of ``values`` (``(N,) + shape``, knots uniform on
    ``[lo, hi]``) at ``v`` (a scalar), clamped to the end values outside the range. ``N = 1``:
    ``values[0]`` itself (the constant gain, bit for bit)."""
    n = values.shape[0]
    if n == 1:
        return values[0]
    dt = values.dtype
    u = (v.astype(dt) - jnp.asarray(lo, dt)) * jnp.asarray((n - 1) / (hi - lo), dt)
    u = jnp.clip(u, jnp.zeros((), dt), jnp.asarray(n - 1, dt))
    i = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, n - 2)
    w = u - i.astype(dt)
    a, b = values[i], values[i + 1]
    return a * (jnp.ones((), dt) - w) + b * w


class ScheduledState(NamedTuple):
    loop: Any
    k: Array  # int32 steps taken
    v: Array  # the variable's value for the next step


@dataclasses.dataclass(frozen=True)
class Scheduled(_Wrapper):
    """``loop`` with the gains at ``paths`` scheduled on ``variable`` with ``knots`` knots
    (see the module docstring). The params are the inner loop's with those leaves holding their
    knots (:meth:`expand` makes them from constant gains; :meth:`at` the inner params at a value
    of the variable)."""

    loop: Any
    paths: tuple[str, ...]
    variable: Variable
    knots: int = 1

    def __post_init__(self) -> None:
        check_int("knots", self.knots, 1)
        if isinstance(self.paths, str) or not self.paths:
            raise ValueError("Scheduled.paths must be a non-empty tuple of dotted gain paths")
        for p in self.paths:
            if p.endswith(".*"):
                raise ValueError(f"Scheduled.paths: name the subtree {p[:-2]!r}, not {p!r} (every leaf below a path is scheduled)")

    @property
    def grid(self) -> np.ndarray:
        return knot_grid(self.variable, self.knots)

    # ------------------------------------------------------------------ params
    def expand(self, params: Any) -> Any:
        """``params`` with each scheduled leaf (constant) made ``knots`` equal knots, shape ``(N,) + shape``."""
        for p in self.paths:
            node = P.get(params, p)
            params = P.set(params, p, jax.tree.map(lambda x: jnp.repeat(jnp.asarray(x)[None], self.knots, axis=0), node))
        return params

    def params(self, *args: Any, **kwargs: Any) -> Any:
        return self.expand(self.loop.params(*args, **kwargs))

    def check_knots(self, params: Any) -> None:
        """``ValueError`` naming the path unless every scheduled leaf has ``knots`` knots."""
        for p in self.paths:
            for x in jax.tree.leaves(P.get(params, p)):
                if np.ndim(x) < 1 or np.shape(x)[0] != self.knots:
                    raise ValueError(f"scheduled gain {p!r}: expected {self.knots} knots (shape ({self.knots}, ...)), "
                                     f"got shape {np.shape(x)} (Scheduled.expand makes knots from a constant gain)")

    def at(self, params: Any, v: Array) -> Any:
        """The inner loop's params: every scheduled leaf interpolated at ``v``."""
        lo, hi = self.variable.lo, self.variable.hi
        for p in self.paths:
            params = P.set(params, p, jax.tree.map(lambda x: interpolate(x, lo, hi, v), P.get(params, p)))
        return params

    def values(self, params: Any, v: Any) -> dict[str, Any]:
        """``{path: value}`` of each scheduled gain at the variable values ``v`` (host arrays)."""
        v = jnp.asarray(v, dtype_of(params))
        out = {}
        for p in self.paths:
            node = P.get(params, p)
            out[p] = jax.tree.map(lambda x: np.asarray(jax.vmap(lambda s: interpolate(x, self.variable.lo, self.variable.hi, s))(
                jnp.atleast_1d(v))), node)
        return out

    # ------------------------------------------------------------------ protocol
    def init(self, params: Any, key: Array) -> ScheduledState:
        dt = dtype_of(params)
        v0 = jnp.asarray(self.variable.start, dt)
        return ScheduledState(loop=self.loop.init(self.at(params, v0), key), k=jnp.zeros((), jnp.int32), v=v0)

    def step(self, params: Any, state: ScheduledState, inputs: Any) -> tuple[ScheduledState, Any]:
        var = self.variable
        v = state.k.astype(state.v.dtype) if var.of is None else state.v
        inner, out = self.loop.step(self.at(params, v), state.loop, inputs)
        v_next = (state.k + 1).astype(state.v.dtype) if var.of is None else jnp.asarray(select(out, var.of)).astype(state.v.dtype)
        return ScheduledState(loop=inner, k=state.k + 1, v=v_next), out

    def status(self, state: ScheduledState) -> tuple[Array, Array]:
        fn = getattr(self.loop, "status", None)
        if callable(fn):
            return fn(state.loop)
        return jnp.int32(Status.OK), jnp.int32(NEVER)

    def metrics(self, params: Any, state: ScheduledState) -> dict[str, Array]:
        fn = getattr(self.loop, "metrics", None)
        return fn(self.at(params, state.v), state.loop) if callable(fn) else {}

    def check(self, params: Any) -> None:
        """The knots' shapes, then the inner loop's own check (if any) on the knots (every
        declared range applies elementwise)."""
        self.check_knots(params)
        inner = self.loop
        while inner is not None and not callable(getattr(type(inner), "check", None)):
            inner = getattr(inner, "loop", None)
        if inner is not None:
            inner.check(params)

    def record(self) -> dict:
        """JSON-ready description of the schedule (tune.json, gains.json)."""
        return {"variable": self.variable.name, "knots": self.knots, "paths": list(self.paths),
                "grid": [float(x) for x in self.grid], "interpolation": "piecewise-linear, clamped at the ends",
                "variable_spec": self.variable.record()}


def unwrap(loop: Any) -> Any:
    """The loop below any :class:`Scheduled` wrapper (``loop`` itself when it has none)."""
    return loop.loop if isinstance(loop, Scheduled) else loop


def schedule(loop: Any, params: Any, paths: Any, variable: Variable, knots: int) -> tuple[Scheduled, Any]:
    """``(Scheduled(loop, …), params with knots)``: every gain at ``paths`` (dotted; a shared
    ``….*`` path schedules the subtree below it) made a schedule of ``knots`` knots, each
    initialised at its constant value (so the run starts where the constant gain was)."""
    check_int("knots", knots, 1)
    if isinstance(loop, Scheduled):
        raise ValueError("the loop is already scheduled (Scheduled wrappers do not nest)")
    base = tuple(dict.fromkeys(p[:-2] if p.endswith(".*") else p for p in paths))
    for p in base:
        P.get(params, p)  # exists (ValueError naming the path)
    s = Scheduled(loop, base, variable, knots)
    return s, s.expand(params)



def variables(scenario: Any, steps: int) -> dict[str, Variable]:
    """The scheduling variables ``scenario`` provides over a horizon of ``steps``: ``"time"``
    (every scenario) and its ``schedule_variables`` (e.g. the AUV's ``arc_length``, ``curvature``,
    ``speed``), by name."""
    out = {"time": time_variable(max(int(steps), 2), float(getattr(scenario, "sample_time", 1.0)))}
    for v in getattr(scenario, "schedule_variables", ()) or ():
        out[v.name] = v
    return out


def variable_of(scenario: Any, name: str, steps: int, what: str = "--schedule-var") -> Variable:
    """The variable ``name`` of ``scenario`` (:func:`variables`); ``ValueError`` naming ``what``
    and the allowed values for one it does not provide."""
    table = variables(scenario, steps)
    if name not in table:
        raise ValueError(f"{what} must be one of {sorted(table)} for scenario {getattr(scenario, 'name', '?')!r}, got {name!r}")
    return table[name]
