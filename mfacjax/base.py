"""The block protocol every part of mfacjax follows, and the loop protocol the drivers run.

A **block** (plant, estimator, controller, observer, environment, guidance, …) is a static,
hashable configuration — a frozen dataclass holding what fixes shapes and code paths (windows,
variants, presets) — with three pure functions:

* ``params(...) -> P``: validated numeric parameters, a pytree of array leaves (gains, bounds,
  coefficients). Values are traced: a new value never recompiles and ``jax.grad`` reaches it.
  A params type may declare ``constraints()`` (see :mod:`mfacjax.constraints`): the one place
  that says which range each of its fields has, used for validation and by the tuner.
* ``init(params, ...) -> S``: the state before the first step (a pytree of arrays).
* ``step(params, state, inputs) -> (state, outputs)``: one sample, pure and jittable.

A **Moore block** (its output depends on its state only: plants, observers) also has
``output(params, state) -> y``, so a loop can read ``y(k)`` before it computes ``u(k)``; the
causal order of a loop step is then ordinary code.

A **loop** is a block whose ``init`` takes ``(params, key)`` — the run's typed PRNG key, from
which every random draw of the run is made — and whose ``step`` takes the per-step slice of an
exogenous input pytree ``xs`` (leading time axis; a loop that needs none takes the step index).
The drivers in :mod:`mfacjax.sim` (time: ``rollout``; seeds: ``simulate``; trials:
``run_trials``) know only this protocol. A loop may also report, from its final state,

* ``status(state) -> (status, k_fail)`` — an ``int32`` :class:`Status` code per run and the index
  of its first invalid sample (wrapper: :class:`mfacjax.loops.Guard`);
* ``metrics(params, state) -> dict[str, Array]`` — streaming metrics (:class:`mfacjax.loops.Metrics`);
* ``statuses`` — the failure :class:`Status` codes its ``status`` can report (a sequence of
  codes; a wrapper adds its own to its inner loop's), so that summaries list those and no
  other (:func:`statuses_of`; a loop that declares none gets :data:`GUARD_STATUSES`).

The dtype of a run is that of its parameters (:func:`dtype_of`): the widest floating dtype among
the leaves of the params tree, so a float64 parameter set runs in float64 and nothing reads the
dtype from one particular gain.
"""

from __future__ import annotations

import enum
from typing import Any, Protocol, TypeVar, runtime_checkable

import jax
import jax.numpy as jnp
from jax import Array

P = TypeVar("P")
S = TypeVar("S")
PyTree = Any


@runtime_checkable
class Block(Protocol):
    """Static configuration with pure ``params`` / ``init`` / ``step`` (see module docstring)."""

    def params(self, *args: Any, **kwargs: Any) -> PyTree: ...

    def init(self, params: PyTree, *args: Any) -> PyTree: ...

    def step(self, params: PyTree, state: PyTree, inputs: PyTree) -> tuple[PyTree, PyTree]: ...


@runtime_checkable
class MooreBlock(Block, Protocol):
    """A block whose output ``y(k)`` is a function of its state alone."""

    def output(self, params: PyTree, state: PyTree) -> PyTree: ...


@runtime_checkable
class Loop(Protocol):
    """What the drivers run: ``init(params, key)`` and ``step(params, state, x_k)``."""

    def init(self, params: PyTree, key: Array) -> PyTree: ...

    def step(self, params: PyTree, state: PyTree, inputs: PyTree) -> tuple[PyTree, PyTree]: ...


@runtime_checkable
class Learner(Protocol):
    """The iteration axis of :func:`mfacjax.sim.run_trials` (trial-to-trial learning).

    ``init(params, xs) -> L`` the learning state before trial 1; ``apply(state, params, xs) ->
    (params, xs)`` what trial ``j`` runs with; ``update(state, params, recorded) -> L`` after trial
    ``j``, from what ``save`` recorded of it (``save``: a function of the step outputs, recorded
    every step).
    """

    def init(self, params: PyTree, xs: PyTree) -> PyTree: ...

    def apply(self, state: PyTree, params: PyTree, xs: PyTree) -> tuple[PyTree, PyTree]: ...

    def update(self, state: PyTree, params: PyTree, recorded: PyTree) -> PyTree: ...

    def save(self, outputs: PyTree) -> PyTree: ...


class Status(enum.IntEnum):
    """Why a run stopped being valid (``int32`` per run; 0 = valid to the end).

    Codes are ordered by the check that fires first within a step: a non-finite input is reported
    before the non-finite output it causes.
    """

    OK = 0
    NONFINITE_INPUT = 1   # the control input (any actuator command) is NaN or ±inf
    NONFINITE_OUTPUT = 2  # the plant output (any measured signal) is NaN or ±inf
    BOUND_EXCEEDED = 3    # a finite output left its stated bound (|y| > bound)
    LOST_TRACKING = 4     # windowed tracking-error RMS above a threshold for too long
    SURFACED = 5          # AUV: the vehicle broke the surface (depth above a stated level)
    LEFT_DEPTH = 6        # AUV: deeper than the working depth
    LEFT_CORRIDOR = 7     # AUV: farther from the reference path than a stated corridor
    NOT_COMPLETED = 8     # AUV: valid to the end of the horizon but never reached the final waypoint


STATUS_NAMES = {s.value: s.name.lower() for s in Status}

#: The codes a :class:`mfacjax.loops.Guard` can set: what a loop that declares no ``statuses``
#: is taken to raise (a summary still lists any other code that did occur).
GUARD_STATUSES = (Status.NONFINITE_INPUT, Status.NONFINITE_OUTPUT, Status.BOUND_EXCEEDED, Status.LOST_TRACKING)


def merge_statuses(*groups: Any) -> tuple[Status, ...]:
    """The union of groups of status codes, sorted, without ``OK``: how a wrapper declares its own
    codes on top of its inner loop's (``merge_statuses(own, getattr(self.loop, "statuses", ()))``)."""
    codes = {int(c) for g in groups for c in (g or ())}
    return tuple(Status(c) for c in sorted(codes - {int(Status.OK)}))


def statuses_of(loop: Any, default: Any = GUARD_STATUSES) -> tuple[Status, ...]:
    """The failure statuses ``loop`` can raise: its ``statuses`` attribute (read with ``getattr``,
    so a loop that declares nothing keeps working), else ``default``. ``ValueError`` naming the
    loop if a declared code is not a :class:`Status`."""
    declared = getattr(loop, "statuses", None)
    if declared is None:
        return merge_statuses(default)
    try:
        return merge_statuses(declared)
    except (TypeError, ValueError):
        raise ValueError(
            f"{type(loop).__name__}.statuses must be a sequence of mfacjax.base.Status codes "
            f"{[int(s) for s in Status]}, got {declared!r}"
        ) from None


def dtype_of(tree: PyTree, default: Any = None) -> jnp.dtype:
    """The widest floating dtype among the leaves of ``tree`` (``default``, else JAX's default
    float, when it has none). The stated rule by which drivers and loops pick a run's dtype."""
    floats = [x.dtype for x in jax.tree.leaves(tree) if hasattr(x, "dtype") and jnp.issubdtype(x.dtype, jnp.floating)]
    if not floats:
        return jnp.dtype(jnp.result_type(float) if default is None else default)
    return jnp.dtype(max(floats, key=lambda d: jnp.dtype(d).itemsize))

