"""Cross-cutting features of a loop as wrappers with nested state (after optax's
``apply_if_finite`` and gymnax's wrappers): the parameters pass through unchanged, the wrapper's
own configuration is static, and its state holds the inner loop's state as ``.loop``.

* :class:`Guard` — flags a run with a status code and freezes its state at the last valid value
  (non-finite signals, a bound, lost tracking, a loop's own ``monitor`` code, completion);
* :class:`Metrics` — streaming metrics over chosen error signals (nothing of size K kept), with
  an ``active`` mask and extra accumulators (:class:`Total`, :class:`Peak`, :class:`First`,
  :class:`PGPeak`: the PG diagnostics ``pg_motion`` and ``pg_drift`` of :func:`pg_metrics`);
* :class:`TruncateGradient` — truncated-horizon derivatives (values unchanged).

Stacking order: ``Guard(Metrics(loop))`` (with truncation ``Guard(Metrics(TruncateGradient(loop)))``). The guard's
freeze then covers the accumulator too, so the metrics of a failed run cover exactly its valid samples.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from mfacjax import metrics as M
from mfacjax._validate import check_int, check_interval
from mfacjax.base import GUARD_STATUSES, Status, dtype_of, merge_statuses
from mfacjax.sim.result import NEVER

Selector = str | Callable[[Any], Any]


def select(outputs: Any, sel: Selector) -> Any:
    """``sel`` applied to a step's outputs: an attribute name or a function."""
    return getattr(outputs, sel) if isinstance(sel, str) else sel(outputs)


class _Wrapper:
    """Pass-through of a wrapper: the params are the wrapped loop's, and loop helpers
    (``inputs``, ``learner``, ``y_record``, ...) are looked up on the wrapped loop."""

    loop: Any

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name == "loop":  # not yet set (copy, unpickling)
            raise AttributeError(name)
        return getattr(self.loop, name)

    def params(self, *args: Any, **kwargs: Any) -> Any:
        return self.loop.params(*args, **kwargs)


# ----------------------------------------------------------------------------- guard
@dataclasses.dataclass(frozen=True)
class LostTracking:
    """Lost-tracking criterion: the windowed RMS of the tracking error,

        m(k) = (1 − 1/window) m(k−1) + e(k)² / window,     rms(k) = sqrt(m(k)),

    (an exponentially weighted window of ``window`` samples) above ``threshold`` [units of e]
    for ``patience`` consecutive samples, counted once ``window`` samples have passed.
    """

    error: Selector = "e"
    threshold: float = 0.5
    window: int = 50
    patience: int = 50

    def __post_init__(self) -> None:
        check_interval("threshold", self.threshold, 0.0)
        check_int("window", self.window, 1)
        check_int("patience", self.patience, 1)


class GuardState(NamedTuple):
    loop: Any
    status: Array   # int32 Status code (0 while valid)
    k_fail: Array   # int32 index of the first invalid sample; NEVER if none
    k: Array        # int32 steps taken
    ms: Array       # lost tracking: windowed mean square error
    above: Array    # lost tracking: consecutive samples above the threshold (int32)
    done: Any = None  # completion latch (bool) when the guard has a ``complete`` selector, else None


@dataclasses.dataclass(frozen=True)
class Guard(_Wrapper):
    """Flag each run with a :class:`~mfacjax.base.Status` and freeze it at its last valid state.

    After step ``k``, in this order: ``input`` (e.g. the applied ``u(k)``) non-finite →
    ``NONFINITE_INPUT``; ``output`` (e.g. ``y(k+1)``) non-finite → ``NONFINITE_OUTPUT``;
    ``|output| > bound`` → ``BOUND_EXCEEDED``; the :class:`LostTracking` criterion →
    ``LOST_TRACKING``; the ``monitor`` code of the step (the loop's own checks, e.g. the AUV left
    its corridor) — the first listed wins. The first failure sets ``status`` and ``k_fail = k + 1``; from then on the
    inner state stays at its value before the failing step: the state stays finite and the
    status, not a NaN, carries the information. The step outputs after the failure are those of
    the failing step recomputed from the frozen state (they may be out of bound or non-finite):
    mask them with ``k_fail``, as every summary and figure does.

    Attributes (static):
      loop: the inner loop.
      output, input: selectors of the step outputs (attribute name or function; pytrees allowed).
      bound: bound on ``|output|`` (every leaf); ``inf`` for none. A static configuration value:
        changing it recompiles.
      tracking: optional :class:`LostTracking` criterion.
      monitor: optional selector of an ``int32`` :class:`~mfacjax.base.Status` code per step
        (0: fine), computed by the loop from its outputs.
      complete: optional selector of a ``bool`` per step (the task is done, e.g. the final
        waypoint reached): a run valid to the end for which it was never true is reported
        ``NOT_COMPLETED`` with ``k_fail = K`` (its state is not frozen: it ran to the end).
    """

    loop: Any
    output: Selector = "y_next"
    input: Selector = "u"
    bound: float = 1e3
    tracking: LostTracking | None = None
    monitor: Selector | None = None
    complete: Selector | None = None

    def __post_init__(self) -> None:
        check_interval("bound", self.bound, 0.0, math.inf, hi_open=False)

    def init(self, params: Any, key: Array) -> GuardState:
        z = jnp.zeros((), dtype_of(params))
        return GuardState(
            loop=self.loop.init(params, key), status=jnp.int32(Status.OK), k_fail=jnp.int32(NEVER),
            k=jnp.int32(0), ms=z, above=jnp.int32(0), done=None if self.complete is None else jnp.zeros((), bool),
        )

    def step(self, params: Any, state: GuardState, inputs: Any) -> tuple[GuardState, Any]:
        inner, out = self.loop.step(params, state.loop, inputs)
        code = jnp.int32(Status.OK) if self.monitor is None else select(out, self.monitor).astype(jnp.int32)
        ms, above = state.ms, state.above
        if self.tracking is not None:
            tr = self.tracking
            e = select(out, tr.error)
            a = 1.0 / tr.window
            ms = (1.0 - a) * ms + a * jnp.where(jnp.isfinite(e), e * e, 0.0)
            high = (ms > tr.threshold**2) & (state.k + 1 >= tr.window)
            above = jnp.where(high, above + 1, 0).astype(jnp.int32)
            code = jnp.where(above >= tr.patience, jnp.int32(Status.LOST_TRACKING), code)
        y = jax.tree.leaves(select(out, self.output))
        u = jax.tree.leaves(select(out, self.input))
        finite_y = _all(jnp.isfinite(v) for v in y)
        if not math.isinf(self.bound):
            code = jnp.where(_all(jnp.abs(v) <= self.bound for v in y), code, jnp.int32(Status.BOUND_EXCEEDED))
        code = jnp.where(finite_y, code, jnp.int32(Status.NONFINITE_OUTPUT))
        code = jnp.where(_all(jnp.isfinite(v) for v in u), code, jnp.int32(Status.NONFINITE_INPUT))
        was_ok = state.status == Status.OK
        status = jnp.where(was_ok, code, state.status).astype(jnp.int32)
        failed = status != Status.OK
        k_fail = jnp.where(was_ok & failed, state.k + 1, state.k_fail).astype(jnp.int32)
        frozen = jax.tree.map(lambda old, new: jnp.where(failed, old, new), state.loop, inner)
        done = None if self.complete is None else state.done | select(out, self.complete)
        return GuardState(loop=frozen, status=status, k_fail=k_fail, k=state.k + 1, ms=ms, above=above, done=done), out

    @property
    def statuses(self) -> tuple[Status, ...]:
        """The codes this guard can set: its own checks, the inner loop's declared ``statuses``
        (e.g. its ``monitor`` codes) and ``NOT_COMPLETED`` with a ``complete`` selector."""
        own = GUARD_STATUSES + ((Status.NOT_COMPLETED,) if self.complete is not None else ())
        return merge_statuses(own, getattr(self.loop, "statuses", ()))

    def status(self, state: GuardState) -> tuple[Array, Array]:
        if self.complete is None:
            return state.status, state.k_fail
        incomplete = (state.status == Status.OK) & ~state.done
        status = jnp.where(incomplete, jnp.int32(Status.NOT_COMPLETED), state.status).astype(jnp.int32)
        return status, jnp.where(incomplete, state.k, state.k_fail).astype(jnp.int32)

    def metrics(self, params: Any, state: GuardState) -> dict[str, Array]:
        fn = getattr(self.loop, "metrics", None)
        return fn(params, state.loop) if callable(fn) else {}


def _all(bools) -> Array:
    out = jnp.ones((), bool)
    for b in bools:
        out = out & jnp.all(b)
    return out


# ----------------------------------------------------------------------------- metrics
@dataclasses.dataclass(frozen=True)
class Total:
    """Extra accumulator: ``Σ value(k)`` over the active samples, reported as ``name``
    (e.g. fin activity ``Σ|Δδ|``, energy ``Σ P T``)."""

    name: str
    value: Selector

    def init(self, dtype: Any) -> Array:
        return jnp.zeros((), dtype)

    def update(self, acc: Array, out: Any, active: Array) -> Array:
        return acc + jnp.where(active, select(out, self.value), jnp.zeros((), acc.dtype))

    def result(self, acc: Array) -> Array:
        return acc


@dataclasses.dataclass(frozen=True)
class Peak:
    """Extra accumulator: ``max(floor, max value(k))`` over the active samples where ``where(k)``
    holds (all active samples when ``where`` is ``None``), reported as ``name``."""

    name: str
    value: Selector
    where: Selector | None = None
    floor: float = 0.0

    def init(self, dtype: Any) -> Array:
        return jnp.asarray(self.floor, dtype)

    def update(self, acc: Array, out: Any, active: Array) -> Array:
        take = active if self.where is None else active & select(out, self.where)
        return jnp.where(take, jnp.maximum(acc, select(out, self.value)), acc)

    def result(self, acc: Array) -> Array:
        return acc


@dataclasses.dataclass(frozen=True)
class First:
    """Extra accumulator: ``value(k)`` at the first sample where ``when(k)`` holds (the active mask
    is not applied: the event ends the active part), NaN if it never did; e.g. the completion time
    ``t`` at the first step with the final waypoint reached."""

    name: str
    value: Selector
    when: Selector

    def init(self, dtype: Any) -> tuple[Array, Array]:
        return jnp.zeros((), bool), jnp.zeros((), dtype)

    def update(self, acc: tuple[Array, Array], out: Any, active: Array) -> tuple[Array, Array]:
        seen, v = acc
        new = ~seen & select(out, self.when)
        return seen | new, jnp.where(new, select(out, self.value), v)

    def result(self, acc: tuple[Array, Array]) -> Array:
        seen, v = acc
        return jnp.where(seen, v, jnp.nan)


@dataclasses.dataclass(frozen=True)
class PGPeak:
    """Extra accumulator of a PG diagnostic: ``max(floor, max_k max_j measure(φ̂_j(k), φ̂_j(1)))``
    over the active samples and the loop's PG estimators ``j``, reported as ``name``.

    ``measure``: a per-sample function of ``(φ̂(k) (L,), φ̂(1) (L,))`` returning a scalar
    (:func:`mfacjax.metrics.pg_deviation`, :func:`mfacjax.metrics.pg_growth`); ``pg``: a function
    of ``(params, outputs)`` returning the pairs ``(φ̂_j(k), φ̂_j(1))`` of the step (``()`` for a
    loop without PG: the metric stays at ``floor``). It reads the params (φ̂(1) is a gain), so
    :class:`Metrics` hands them to it (``uses_params``). :func:`pg_metrics` builds the pair the
    loops stream."""

    name: str
    measure: Callable[[Any, Any], Any]
    pg: Callable[[Any, Any], Any]
    floor: float = 0.0
    uses_params = True  # not a field: Metrics passes the params to update

    def init(self, dtype: Any) -> Array:
        return jnp.asarray(self.floor, dtype)

    def update(self, acc: Array, out: Any, active: Array, params: Any = None) -> Array:
        pairs = tuple(self.pg(params, out))
        if not pairs:
            return acc
        v = self.measure(*pairs[0])
        for phi, phi1 in pairs[1:]:
            v = jnp.maximum(v, self.measure(phi, phi1))
        return jnp.where(active, jnp.maximum(acc, v.astype(acc.dtype)), acc)

    def result(self, acc: Array) -> Array:
        return acc


def pg_metrics(pg: Callable[[Any, Any], Any]) -> tuple[PGPeak, PGPeak]:
    """The streamed PG diagnostics of a loop whose PG estimators ``pg(params, outputs)`` lists
    (pairs ``(φ̂(k), φ̂(1))``, :class:`PGPeak`), dimensionless, one value per run:

        pg_motion = max_k max_j max_i |φ̂_ji(k) − φ̂_ji(1)| / |φ̂_ji(1)|               (0 without PG)
        pg_drift  = max_k max_j max(‖φ̂_j(k)‖_∞/‖φ̂_j(1)‖_∞, ‖φ̂_j(1)‖_∞/‖φ̂_j(k)‖_∞)   (1 without PG)

(the per-sample :func:`mfacjax.metrics.pg_deviation` and :func:`mfacjax.metrics.pg_growth`;
``‖x‖_∞ = max_i |x_i|``, the max over the elements with ``φ̂_ji(1) ≠ 0``).

    ``pg_motion < 0.02``: fixed-gain (:func:`mfacjax.metrics.fixed_gain`); ``pg_drift > 1000``:
    drifted (:func:`mfacjax.metrics.drifted`)."""
    return (PGPeak("pg_motion", M.pg_deviation, pg, 0.0), PGPeak("pg_drift", M.pg_growth, pg, 1.0))


class MetricsState(NamedTuple):
    loop: Any
    acc: Any  # an Accumulator, or a dict of them (one per named error signal)
    extra: Any = None  # {name: state} of the extra accumulators (None without)


@dataclasses.dataclass(frozen=True)
class Metrics(_Wrapper):
    """Streaming metrics (``mfacjax.metrics``) of an error signal and an effort signal.

    Attributes (static):
      loop: the inner loop.
      error: selector of the tracking error ``e``: a scalar, or with ``names`` a dict of named
        scalars (one set of metrics per name, reported as ``<name>_<metric>``).
      effort: selector of the applied input increment ``Δu`` (same structure as ``error``).
      T: sample period [s] scaling IAE and ISE: a number, or a function of the params returning
        it (a loop whose params carry their one sample period).
      names: the keys of the error dict (``()``: one scalar error signal).
      active: optional selector of a ``bool`` per step: samples where it is false are not counted
        (e.g. after the AUV completed its path; ``None``: every sample counts).
      extra: further accumulators (:class:`Total`, :class:`Peak`, :class:`First`, :class:`PGPeak`,
        or any object with ``name``, ``init(dtype)``, ``update(acc, outputs, active)`` —
        ``update(acc, outputs, active, params)`` when it has ``uses_params = True`` —
        ``result(acc)``), reported under their names after the tracking metrics.
    """

    loop: Any
    error: Selector = "e"
    effort: Selector = "du"
    T: float | Callable[[Any], Any] = 1.0
    names: tuple[str, ...] = ()
    active: Selector | None = None
    extra: tuple[Any, ...] = ()

    def __post_init__(self) -> None:
        # IAE/ISE are scaled by T: T <= 0 would give a negative (or zero) cost that a tuner
        # minimises, so a number is checked here; a function of the params is the loop's own.
        if not callable(self.T):
            if isinstance(self.T, (bool, str, bytes)) or self.T is None or np.ndim(self.T) != 0:
                raise TypeError(
                    f"Metrics T (sample period [s]) must be a number in (0, inf) or a function of the params, "
                    f"got {type(self.T).__name__} {self.T!r}"
                )
            check_interval("Metrics T (sample period [s])", self.T, 0.0, math.inf)

    def init(self, params: Any, key: Array) -> MetricsState:
        dt = dtype_of(params)
        acc = {n: M.init(dt) for n in self.names} if self.names else M.init(dt)
        extra = {x.name: x.init(dt) for x in self.extra} if self.extra else None
        return MetricsState(loop=self.loop.init(params, key), acc=acc, extra=extra)

    def step(self, params: Any, state: MetricsState, inputs: Any) -> tuple[MetricsState, Any]:
        inner, out = self.loop.step(params, state.loop, inputs)
        e, du = select(out, self.error), select(out, self.effort)
        active = True if self.active is None else select(out, self.active)
        acc = state.acc
        if self.names:
            acc = {n: M.accumulate(acc[n], e[n], du[n], active) for n in self.names}
        else:
            acc = M.accumulate(acc, e, du, active)
        extra = state.extra
        if self.extra:
            extra = {
                x.name: (x.update(state.extra[x.name], out, active, params) if getattr(x, "uses_params", False)
                         else x.update(state.extra[x.name], out, active))
                for x in self.extra
            }
        return MetricsState(loop=inner, acc=acc, extra=extra), out

    def metrics(self, params: Any, state: MetricsState) -> dict[str, Array]:
        T = self.T(params) if callable(self.T) else self.T
        if isinstance(state.acc, dict):
            out = {f"{n}_{k}": v for n, a in state.acc.items() for k, v in M.summarize(a, T).items()}
        else:
            out = M.summarize(state.acc, T)
        for x in self.extra:
            out[x.name] = x.result(state.extra[x.name])
        return out

    def status(self, state: MetricsState) -> tuple[Array, Array]:
        fn = getattr(self.loop, "status", None)
        if callable(fn):
            return fn(state.loop)
        return jnp.int32(Status.OK), jnp.int32(NEVER)


# ----------------------------------------------------------------------------- truncated gradients
class TruncateState(NamedTuple):
    loop: Any
    k: Array  # steps taken (int32)


@dataclasses.dataclass(frozen=True)
class TruncateGradient(_Wrapper):
    """Truncated-horizon gradients: every ``every`` steps (at ``k = every, 2·every, …``) the inner
    loop's state passes through ``lax.stop_gradient``, so a derivative of step ``k``'s outputs
    reaches the parameters directly and through the state only back to the last cut,

        ∂c_k/∂θ  ≈  ∂c_k/∂θ |_{x(⌊k/every⌋·every) fixed},

    the truncated backpropagation (and, in forward mode, the tangent reset) that bounds the
    products of step Jacobians when long-horizon gradients explode. Values are unchanged; only
    derivatives are. Place it *inside* the metric accumulators — ``Guard(Metrics(TruncateGradient(
    loop)))``, :func:`truncate_gradients` does — so that the accumulated cost keeps the gradient
    of every step. ``every ≥ K``: the full gradient.
    """

    loop: Any
    every: int = 100

    def __post_init__(self) -> None:
        check_int("every", self.every, 1)

    def init(self, params: Any, key: Array) -> TruncateState:
        return TruncateState(loop=self.loop.init(params, key), k=jnp.zeros((), jnp.int32))

    def step(self, params: Any, state: TruncateState, inputs: Any) -> tuple[TruncateState, Any]:
        cut = (state.k > 0) & (state.k % self.every == 0)
        inner = jax.tree.map(lambda x: jnp.where(cut, jax.lax.stop_gradient(x), x) if _is_float(x) else x, state.loop)
        inner, out = self.loop.step(params, inner, inputs)
        return TruncateState(loop=inner, k=state.k + 1), out

    def status(self, state: TruncateState) -> tuple[Array, Array]:
        fn = getattr(self.loop, "status", None)
        if callable(fn):
            return fn(state.loop)
        return jnp.int32(Status.OK), jnp.int32(NEVER)


def _is_float(x: Any) -> bool:
    return hasattr(x, "dtype") and jnp.issubdtype(x.dtype, jnp.floating)


def truncate_gradients(loop: Any, every: int) -> Any:
    """``loop`` with :class:`TruncateGradient` inserted directly below its (outermost)
    :class:`Metrics` wrapper, the other wrappers kept (``Guard(Metrics(L))`` →
    ``Guard(Metrics(TruncateGradient(L, every)))``). A loop without a ``Metrics`` wrapper keeps
    its cost in its own state, which a cut would detach: refused."""
    if isinstance(loop, Metrics):
        return dataclasses.replace(loop, loop=TruncateGradient(loop.loop, every))
    if isinstance(loop, _Wrapper) and "loop" in getattr(loop, "__dataclass_fields__", {}):
        return dataclasses.replace(loop, loop=truncate_gradients(loop.loop, every))
    raise ValueError(
        f"truncate_gradients needs a loop whose metrics come from a Metrics wrapper (e.g. siso(...)); "
        f"{type(loop).__name__} accumulates its cost in its own state, which a cut would detach from the gradient"
    )
