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

from typing import Any, NamedTuple, Protocol, runtime_checkable

from jax import Array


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

