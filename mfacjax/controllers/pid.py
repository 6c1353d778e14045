"""Discrete PID in incremental (velocity) form, with a filtered derivative and the shared limits.

    e(k)  = y*(k+1) − y(k)                      (wrapped to (−π, π] for angles)
    D(k)  = a D(k−1) − K_d (1 − a)/T · (y(k) − y(k−1))          a = T_f / (T_f + T)
    u(k)  = u(k−1) + K_p (b Δy*(k+1) − Δy(k)) + K_i T e(k) + (D(k) − D(k−1))
    Δy*(k+1) = y*(k+1) − y*(k),   Δy(k) = y(k) − y(k−1)

i.e. ``u = K_p (b y* − y) + K_i Σ(y* − y) T + D`` with the **setpoint weight** ``b ∈ [0, 1]``
(``PIDParams.b``; ``None``, the default, is ``b = 1``: ``K_p (e(k) − e(k−1))``, the PI with the
zero on the error). ``b = 0`` puts the proportional action on the measurement only (an I-P law):
with ``K_p = φ_2 ρ_1 φ_1 / (λ + φ_2²)`` and ``K_i T = φ_2 ρ_2 / (λ + φ_2²)`` it is FFDL(1, 1)-MFAC
with its PG frozen at ``φ = (φ_1, φ_2)``. An optional low-pass on the measurement (``tm`` [s],
``None`` by default: none) feeds ``y_f(k) = a y_f(k−1) + (1 − a) y(k)``, ``a = tm/(tm + T)``,
``y_f(0) = y(0)``, to the law in place of ``y(k)`` (the AUV's rate loops on the measured rate;
not meant for angles). Then the rate limit and saturation of :mod:`mfacjax.controllers.limits`. The derivative acts on
the measurement (no derivative kick at reference steps) through a first-order filter of time
constant ``T_f`` (backward Euler). The first step uses ``e(−1) = e(0)`` and ``y(−1) = y(0)``
(no proportional or derivative kick at start-up); ``u(−1) = 0``.

Two forms under the limits (``PID(form=…)``; ``ΔP(k) = K_p (b Δy*(k+1) − Δy(k))``, the increment
of the proportional term, ``ΔI(k) = K_i T e(k)``, ``ΔD(k) = D(k) − D(k−1)``):

* ``"velocity"`` (the default): ``u_raw(k) = u(k−1) + ΔP(k) + ΔI(k) + ΔD(k)`` on the *applied*
  ``u(k−1)``, then the rate limit and the saturation. The integral action is the output itself
  and cannot wind up beyond the limits (the velocity form's natural anti-windup), but whatever
  the **rate limit** cuts from an increment is lost: a reference step of ``S`` with
  ``K_p S > Δu_max`` moves ``u`` by ``Δu_max`` once, the rest of the proportional kick ``K_p S``
  never comes, and the proportional term stays offset until the integral makes it up.
* ``"positional"``: the controller keeps its own output ``u_c``, the law before the rate limit,
  saturated only (the anti-windup against the saturation):
  ``u_raw(k) = u_c(k−1) + ΔP(k) + ΔI(k) + ΔD(k)``, ``u_c(k) = sat(u_raw(k))``, and the actuator
  follows it: ``u(k) = sat(rate_limit(u_c(k), u(k−1)))``. Without saturation ``u_c`` is the
  positional PID ``K_p (b y* − y) + Σ K_i T e + D`` exactly, whatever the rate limit did: the
  proportional term is not distorted by it, and the applied input ramps to it at ``Δu_max`` per
  sample. ``u_c(−1) = u(−1)``.

The inputs of every controller (:class:`~mfacjax.controllers.base.ControllerInputs`) (``d̂`` is ignored), so a PID
plugs into any loop wired for MFAC.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax._validate import check_bool, float_dtype, number, numbers
from mfacjax.angles import wrap_pi
from mfacjax.controllers.limits import Limits, apply_limits, limits, saturate
from mfacjax.controllers.base import ControllerInputs


class PIDParams(NamedTuple):
    """kp, ki [1/s], kd [s] ≥ 0; T sample period [s] > 0; tf derivative filter time constant [s]
    ≥ 0 (0: unfiltered); limits of the applied input; b setpoint weight ∈ [0, 1] of the
    proportional action (``None``: b = 1, no leaf); tm time constant [s] ≥ 0 of a first-order
    low-pass on the measurement (``None``: none, no leaf). Shapes ()."""

    kp: Array
    ki: Array
    kd: Array
    T: Array
    tf: Array
    limits: Limits
    b: Array | None = None
    tm: Array | None = None

    def constraints(self) -> dict[str, C.Interval]:
        nn = C.nonnegative()
        # T is None inside a loop that holds one sample period for all its blocks (not a gain)
        out = {"kp": nn, "ki": nn, "kd": nn, "tf": nn, **({} if self.T is None else {"T": C.positive()})}
        if self.b is not None:
            out["b"] = C.unit(lo_open=False, hi_open=False)
        if self.tm is not None:
            out["tm"] = nn
        return out


class PIDState(NamedTuple):
    """``e(k−1)``, ``y(k−1)``, ``D(k−1)``, ``u(k−1)`` (applied; shape () each), whether step 0 is
    next, the low-passed measurement ``y_f(k−1)`` (``None`` without the filter) and, in the
    positional form, the controller's output before the rate limit ``u_c(k−1)`` (``None``:
    the velocity form)."""

    e_prev: Array
    y_prev: Array
    d_prev: Array
    u_prev: Array
    first: Array
    y_f: Array | None = None
    u_c: Array | None = None


class PIDOutputs(NamedTuple):
    u: Array
    u_raw: Array
    du: Array


#: the forms of the law under the limits (module docstring)
FORMS = ("velocity", "positional")


@dataclasses.dataclass(frozen=True)
class PID:
    """Incremental PID (static configuration: ``wrap_angle`` for heading loops; ``form`` one of
    :data:`FORMS`, how the law meets the rate limit, module docstring)."""

    wrap_angle: bool = False
    form: str = "velocity"
    data_model: ClassVar[bool] = False  # no PG estimate: an IESO cannot serve it (mfacjax.controllers.base)

    def __post_init__(self) -> None:
        check_bool("wrap_angle", self.wrap_angle)
        if self.form not in FORMS:
            raise ValueError(f"form must be one of {FORMS}, got {self.form!r}")

    @property
    def name(self) -> str:
        return "PID"

    def params(
        self,
        kp: float = 0.5,
        ki: float = 0.1,
        kd: float = 0.0,
        *,
        T: float = 1.0,
        tf: float = 0.0,
        b: float | None = None,
        tm: float | None = None,
        u_min: float = -math.inf,
        u_max: float = math.inf,
        du_max: float = math.inf,
        dtype=None,
    ) -> PIDParams:
        """Validated gains (``b``: setpoint weight, ``None`` = 1 without a leaf); ``ValueError``
        naming the parameter and its range."""
        dt = float_dtype(dtype)
        p = PIDParams(
            *numbers(dt, kp=kp, ki=ki, kd=kd, T=T, tf=tf),
            limits=limits(u_min, u_max, du_max, dtype=dt),
            b=None if b is None else number("b", b, dt),
            tm=None if tm is None else number("tm", tm, dt),
        )
        return C.validate(p)

    def init(self, params: PIDParams, y_prev: float | Array = 0.0, u_prev: float | Array = 0.0) -> PIDState:
        zero = jnp.zeros((), params.kp.dtype)
        u_c = zero + u_prev if self.form == "positional" else None
        return PIDState(e_prev=zero, y_prev=zero + y_prev, d_prev=zero, u_prev=zero + u_prev, first=jnp.ones((), bool),
                        y_f=None if params.tm is None else zero, u_c=u_c)

    def step(self, params: PIDParams, state: PIDState, inputs: ControllerInputs) -> tuple[PIDState, PIDOutputs]:
        y, y_ref_next, _ = inputs
        y_f = None
        if params.tm is not None:  # backward Euler: y_f(k) = a y_f(k−1) + (1 − a) y(k), y_f(0) = y(0)
            a_m = params.tm / (params.tm + params.T)
            y = y_f = jnp.where(state.first, y, a_m * state.y_f + (1.0 - a_m) * y)
        e = y_ref_next - y
        if self.wrap_angle:
            e = wrap_pi(e)
        e_prev = jnp.where(state.first, e, state.e_prev)
        y_prev = jnp.where(state.first, y, state.y_prev)
        dy = y - y_prev
        if self.wrap_angle:
            dy = wrap_pi(dy)
        a = params.tf / (params.tf + params.T)
        d = a * state.d_prev - params.kd * (1.0 - a) / params.T * dy
        de = e - e_prev
        if params.b is not None:
            # b Δy* − Δy = Δe + (b − 1) Δy*, with Δy* = Δe + Δy
            dref = de + dy
            if self.wrap_angle:
                dref = wrap_pi(dref)
            de = de + (params.b - 1.0) * dref
        u_c = None
        base = state.u_prev if self.form == "velocity" else state.u_c  # the applied u(k−1), or the controller's own
        u_raw = base + params.kp * de + params.ki * params.T * e + (d - state.d_prev)  # (one association: bit for bit)
        if self.form == "positional":  # its own output, saturated only
            u_c = saturate(params.limits, u_raw)
        u = apply_limits(params.limits, u_raw if u_c is None else u_c, state.u_prev)
        du = u - state.u_prev
        new = PIDState(e_prev=e, y_prev=y, d_prev=d, u_prev=u, first=jnp.zeros((), bool), y_f=y_f, u_c=u_c)
        return new, PIDOutputs(u=u, u_raw=u_raw, du=du)
