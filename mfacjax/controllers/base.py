"""The controller contract: what every SISO controller of mfacjax (MFAC, PID, a user's own)
takes and gives, so that any of them fits a :class:`~mfacjax.loops.SISOLoop`, a
:class:`~mfacjax.loops.Channel` (and so a :class:`~mfacjax.loops.DecentralizedLoop` and the AUV
autopilot's attitude and rate loops) with no edit of the loop.

A controller is a block (:mod:`mfacjax.base`): a frozen, hashable dataclass (the static
configuration: windows, ``wrap_angle``) with

* ``params(..., u_min=-inf, u_max=inf, du_max=inf, dtype=None) -> P`` — validated gains, a
  ``NamedTuple`` of traced leaves that declares their ranges in ``constraints()`` (an out-of-range
  value is refused with a ``ValueError`` naming it) and holds the actuator limits
  (:class:`~mfacjax.controllers.limits.Limits`). A law that needs the sample period takes it as
  ``T`` [s] (a field ``T`` of ``P``, not a gain: a loop with one sample period fills it);
* ``init(params) -> S`` — the state before step 0 (``u(−1) = 0``);
* ``step(params, state, ControllerInputs(y, y_ref_next, dhat)) -> (state, outputs)``.

**Inputs** of step ``k`` (:class:`ControllerInputs`, shape () each): the measurement ``y(k)``, the
reference ``y*(k+1)``, the disturbance estimate ``d̂(k)`` of an observer (0 without; a controller
may ignore it). The previous applied input ``u(k−1)`` is the controller's own state.

**Outputs** (any ``NamedTuple`` with at least these fields, shape ()): ``u`` — the applied
``u(k)``, within ``[u_min, u_max]`` and ``|u(k) − u(k−1)| ≤ du_max``
(:func:`~mfacjax.controllers.limits.apply_limits`); ``du`` — the applied ``Δu(k)``. Optional:
``u_raw`` (before the limits); and, for a controller that carries a **data model**, ``phi`` —
its PG estimate ``φ̂(k)`` (L,) — and ``increment`` — the model's predicted
``Δy(k+1) = φ̂(k)ᵀΔH(k)``, which the IESO (``observer=ieso()``, model ``"pg"``) needs.

**Flags** (class attributes): ``data_model`` — ``True`` when the outputs carry ``phi`` and
``increment`` (MFAC); a :class:`~mfacjax.loops.Channel` refuses an IESO on a controller without
one. ``wrap_angle`` — the measurement is an angle [rad]; errors and increments are wrapped to
(−π, π] (a heading loop needs it).

Not under this contract: :class:`~mfacjax.controllers.MIMOMFAC`, whose ``y``, ``u`` are vectors
(m,) and which runs in :class:`~mfacjax.loops.MIMOLoop`.
"""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C


class ControllerInputs(NamedTuple):
    """What a controller receives at step ``k``: ``y(k)``, ``y*(k+1)``, ``d̂(k)``; each shape ()."""

    y: Array
    y_ref_next: Array
    dhat: Array


@runtime_checkable
class Controller(Protocol):
    """The contract of the module docstring (structural: nothing needs to subclass it)."""

    data_model: bool

    def params(self, *args: Any, **kwargs: Any) -> Any: ...

    def init(self, params: Any) -> Any: ...

    def step(self, params: Any, state: Any, inputs: ControllerInputs) -> tuple[Any, Any]: ...


def has_data_model(controller: Any) -> bool:
    """Whether ``controller`` declares a data model (``data_model = True``)."""
    return bool(getattr(controller, "data_model", False))


# ----------------------------------------------------------------------------- a measurement low-pass
class LowPassParams(NamedTuple):
    """The wrapped controller's params (``inner``), the filter time constant ``tau`` [s] ≥ 0
    (0: no filter) and the sample period ``T`` [s] (``None`` inside a loop that holds one)."""

    inner: Any
    tau: Array
    T: Any

    @property
    def limits(self) -> Any:
        return self.inner.limits

    def constraints(self) -> dict[str, C.Interval]:
        return {"tau": C.nonnegative()}


class LowPassState(NamedTuple):
    inner: Any
    y_f: Array
    first: Array


@dataclasses.dataclass(frozen=True)
class LowPass:
    """A controller of this contract fed a low-passed measurement (a block of the same contract):

        y_f(k) = a y_f(k−1) + (1 − a) y(k),   a = τ / (τ + T)      (backward Euler; y_f(0) = y(0))

    and ``controller`` sees ``y_f(k)`` instead of ``y(k)`` (e.g. the AUV's rate loops on the
    measured rate, docs/autopilot.md "Inner loops by a rule"). Not for angles: ``y`` is not wrapped."""

    controller: Any
    data_model: ClassVar[bool] = False

    @property
    def wrap_angle(self) -> bool:
        return False

    @property
    def name(self) -> str:
        return f"{getattr(self.controller, 'name', type(self.controller).__name__)} (low-passed y)"

    def params(self, *args: Any, tau: float = 0.1, T: float = 1.0, dtype=None, **kwargs: Any) -> LowPassParams:
        """``tau`` [s] ≥ 0, ``T`` [s] > 0 (also handed to the wrapped controller when it takes a
        ``T``); the other arguments are the wrapped controller's (``ValueError`` on a bad range)."""
        if "T" in inspect.signature(self.controller.params).parameters:
            kwargs["T"] = T
        inner = self.controller.params(*args, dtype=dtype, **kwargs)
        C.nonnegative().check("tau", tau)
        C.positive().check("T", T)
        dt = jnp.asarray(inner.limits.u_min).dtype
        return C.validate(LowPassParams(inner=inner, tau=jnp.asarray(tau, dt), T=jnp.asarray(T, dt)))

    def init(self, params: LowPassParams) -> LowPassState:
        z = jnp.zeros((), params.tau.dtype)
        return LowPassState(inner=self.controller.init(params.inner), y_f=z, first=jnp.ones((), bool))

    def step(self, params: LowPassParams, state: LowPassState, inputs: ControllerInputs) -> tuple[LowPassState, Any]:
        a = params.tau / (params.tau + params.T)
        y_f = jnp.where(state.first, inputs.y, a * state.y_f + (1.0 - a) * inputs.y)
        inner, out = self.controller.step(params.inner, state.inner, inputs._replace(y=y_f))
        return LowPassState(inner=inner, y_f=y_f, first=jnp.zeros((), bool)), out

