"""Model-free adaptive control on the full-form dynamic-linearization data model.

One implementation for the three linearizations of docs/equations.md §1: CFDL is
``(Ly, Lu) = (0, 1)``, PFDL(L) is ``(0, L)``, FFDL is ``(Ly ≥ 1, Lu ≥ 1)``; :func:`cfdl`,
:func:`pfdl` and :func:`ffdl` are only constructors of :class:`MFAC`. The windows are static (they
fix shapes); every gain is a traced array leaf of :class:`MFACParams`, so new gain values never
recompile and ``jax.grad`` reaches them.

Causal order in one step ``k`` (§4, §6): the controller receives ``y(k)``, ``y*(k+1)`` and the
disturbance estimate ``d̂(k)`` (zero without observer), updates ``φ̂(k)`` from ``ΔH(k−1)`` (§2),
computes ``u(k)`` by the control law (§3), applies the rate limit and saturation, and stores the
*applied* ``Δu(k)`` in ``ΔH(k)`` so the estimator learns from what the plant received.

Vectors of length ``L`` are tuples of scalars (the native layout, see
:mod:`mfacjax.estimators`); ``*_vec`` properties give (L,) views. Shapes below are for one loop;
batch axes are added in front with ``jax.vmap``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax._validate import check_bool, check_int, float_dtype, number
from mfacjax.angles import wrap_pi
from mfacjax.controllers.base import ControllerInputs
from mfacjax.controllers.limits import Limits, apply_limits, limits
from mfacjax.estimators import PGParams, Vec, fold_sum, pg_params, projection_update, stack, unstack


class MFACParams(NamedTuple):
    """Traced gains of one MFAC loop.

    pg:     PG estimator gains (η, μ, ε, φ̂(1)), see :class:`mfacjax.estimators.PGParams`.
    lam:    λ > 0, weight on ``|Δu(k)|²`` in the control criterion (paper 3.3), shape ().
    rho:    step factors ``ρ_i ∈ (0, 1]``, L scalars (``rho_vec``: (L,)), one per element of ``ΔH``.
    limits: saturation and rate limit of the applied input (:class:`~mfacjax.controllers.limits.Limits`).
    """

    pg: PGParams
    lam: Array
    rho: Vec
    limits: Limits

    @property
    def rho_vec(self) -> Array:
        return stack(self.rho)

    def constraints(self) -> dict[str, C.Interval]:
        return {"lam": C.positive(), "rho": C.unit()}


class MFACState(NamedTuple):
    """Controller memory at the start of step ``k``.

    phi:  ``φ̂(k−1)``, L scalars.
    dH:   ``ΔH(k−1) = [Δy(k−1) … Δy(k−Ly), Δu(k−1) … Δu(k−Lu)]``, L scalars.
    y_prev, u_prev, dhat_prev: ``y(k−1)``, ``u(k−1)``, ``d̂(k−1)``, shape () each.
    """

    phi: Vec
    dH: Vec
    y_prev: Array
    u_prev: Array
    dhat_prev: Array

    @property
    def phi_vec(self) -> Array:
        return stack(self.phi)

    @property
    def dH_vec(self) -> Array:
        return stack(self.dH)


#: The inputs of every controller (:class:`mfacjax.controllers.base.ControllerInputs`).
MFACInputs = ControllerInputs


class MFACOutputs(NamedTuple):
    """Step ``k``: ``u(k)`` (applied), ``u_raw(k)`` (before limits), ``Δu(k)`` (applied),
    ``φ̂(k)ᵀΔH(k)`` (the data model's predicted ``Δy(k+1)``, used by the IESO), and the vector
    views ``φ̂(k)`` (L,) and ``ΔH(k)`` (L,)."""

    u: Array
    u_raw: Array
    du: Array
    increment: Array
    phi: Array
    dH: Array


@dataclasses.dataclass(frozen=True)
class MFAC:
    """MFAC loop with windows ``(Ly, Lu)`` (static, hashable configuration).

    Attributes:
      Ly: output window length, ``Ly ≥ 0``.
      Lu: input window length, ``Lu ≥ 1``.
      wrap_angle: treat ``y`` as an angle [rad]: ``Δy`` and the tracking error are wrapped to
        (−π, π] (§5, heading loop).
      excitation_reset: the PG reset rule's test ``‖ΔH(k−1)‖ ≤ ε`` (``True``, default: the
        paper's rule); ``False`` drops it and φ̂ holds without excitation
        (:func:`mfacjax.estimators.projection_update`; the Lv.2 autopilot rows use ``False``).
    """

    Ly: int = 0
    Lu: int = 1
    wrap_angle: bool = False
    excitation_reset: bool = True
    data_model: ClassVar[bool] = True  # outputs carry φ̂(k) and φ̂ᵀΔH(k) (mfacjax.controllers.base)

    def __post_init__(self) -> None:
        check_int("Ly", self.Ly, 0)
        check_int("Lu", self.Lu, 1)
        check_bool("wrap_angle", self.wrap_angle)
        check_bool("excitation_reset", self.excitation_reset)

    @property
    def L(self) -> int:
        """Length of ``ΔH`` and ``φ``: ``Ly + Lu``."""
        return self.Ly + self.Lu

    @property
    def pivot(self) -> int:
        """0-based index of the pivot ``φ_p = φ_{Ly+1}`` (coefficient of ``Δu(k)``)."""
        return self.Ly

    @property
    def name(self) -> str:
        if (self.Ly, self.Lu) == (0, 1):
            return "CFDL"
        if self.Ly == 0:
            return f"PFDL(Lu={self.Lu})"
        return f"FFDL(Ly={self.Ly}, Lu={self.Lu})"

    # ------------------------------------------------------------------ construction
    def params(
        self,
        lam: float = 1.0,
        rho: float | Array = 0.6,
        mu: float = 1.0,
        eta: float = 1.0,
        eps: float = 1e-5,
        phi1: Array | None = None,
        *,
        phi_p1: float = 1.0,
        pg_scale: float | Array | None = None,
        u_min: float = -math.inf,
        u_max: float = math.inf,
        du_max: float = math.inf,
        dtype=None,
    ) -> MFACParams:
        """Validated gains. ``rho`` may be a scalar (shared by all ``L`` elements) or shape (L,).

        ``phi1`` defaults to ``phi_p1`` at the pivot and 0 elsewhere. ``pg_scale``: nominal scales
        of ``ΔH`` for the PG estimator (a scalar or shape (L,); ``None``: no normalisation, the
        paper's estimator; :class:`mfacjax.estimators.PGParams`).
        Raises ``ValueError`` naming the parameter and its allowed range.
        """
        dt = float_dtype(dtype)
        rho_arr = number("rho", rho, dt)
        if rho_arr.ndim == 0:
            rho_arr = jnp.full((self.L,), rho_arr)
        if rho_arr.shape != (self.L,):
            raise ValueError(f"rho must be a scalar or have length L = Ly + Lu = {self.L}, got shape {rho_arr.shape}")
        if jnp.ndim(number("phi_p1", phi_p1, dt)) != 0:
            raise ValueError(f"phi_p1 must be a scalar (the pivot element of phi1), got shape {jnp.shape(phi_p1)}")
        C.Interval().check("phi_p1", phi_p1)
        if phi1 is None:
            phi1 = jnp.zeros((self.L,), dtype=dt).at[self.pivot].set(phi_p1)
        phi1 = number("phi1", phi1, dt)
        if phi1.shape != (self.L,):
            raise ValueError(f"phi1 must have length L = Ly + Lu = {self.L}, got shape {phi1.shape}")
        p = MFACParams(
            pg=pg_params(eta, mu, eps, phi1, pivot=self.pivot, scale=pg_scale, dtype=dt),
            lam=number("lam", lam, dt),
            rho=unstack(rho_arr),
            limits=limits(u_min, u_max, du_max, dtype=dt),
        )
        C.constraints_of(p)["lam"].check("lambda", lam)
        return C.validate(p)

    def init(self, params: MFACParams, y_prev: float | Array = 0.0, u_prev: float | Array = 0.0) -> MFACState:
        """State before step 0: ``y(−1)``, ``u(−1)`` (zero by default, §6), ``ΔH(−1) = 0``.

        ``φ̂(−1) = φ̂(1)``; with ``ΔH(−1) = 0`` the reset rule gives ``φ̂(0) = φ̂(1)`` (without
        ``excitation_reset`` the update's step is zero: the same ``φ̂(0)``).
        """
        zero = jnp.zeros((), params.lam.dtype)
        return MFACState(
            phi=tuple(params.pg.phi1),
            dH=(zero,) * self.L,
            y_prev=zero + y_prev,
            u_prev=zero + u_prev,
            dhat_prev=zero,
        )

    # ------------------------------------------------------------------ dynamics
    def step(self, params: MFACParams, state: MFACState, inputs: MFACInputs) -> tuple[MFACState, MFACOutputs]:
        """One sample of the MFAC loop (§2 then §3, paper 3.2 and 3.4).

            u(k) = u(k−1) + φ̂_p [ρ_p (y*(k+1) − y(k) − d̂(k)) − Σ_{i≤Ly} ρ_i φ̂_i Δy(k−i+1)
                                  − Σ_{i≥Ly+2} ρ_i φ̂_i Δu(k+Ly−i+1)] / (λ + φ̂_p²)

        then ``u(k)`` is rate-limited by ``du_max`` and saturated to ``[u_min, u_max]``.
        """
        Ly, p = self.Ly, self.pivot
        y, y_ref_next, dhat = inputs
        dy = y - state.y_prev
        err = y_ref_next - y
        if self.wrap_angle:
            dy, err = wrap_pi(dy), wrap_pi(err)

        dH_prev = list(state.dH)
        phi = projection_update(params.pg, state.phi, state.dH, dy, state.dhat_prev, p, self.excitation_reset)

        # Δy(k), …, Δy(k−Ly+1) and Δu(k−1), …, Δu(k−Lu+1): ΔH(k) without its Δu(k) element.
        dy_win = [dy] + dH_prev[: Ly - 1] if Ly > 0 else []
        du_past = dH_prev[Ly : self.L - 1]
        rho = params.rho
        correction = fold_sum((r * f * h for r, f, h in zip(rho[:Ly], phi[:Ly], dy_win)), like=dy) + fold_sum(
            (r * f * h for r, f, h in zip(rho[p + 1 :], phi[p + 1 :], du_past)), like=dy
        )
        phi_p = phi[p]
        u_raw = state.u_prev + phi_p * (rho[p] * (err - dhat) - correction) / (params.lam + phi_p * phi_p)
        u = apply_limits(params.limits, u_raw, state.u_prev)
        du = u - state.u_prev

        dH = tuple(dy_win) + (du,) + tuple(du_past)
        new = MFACState(phi=phi, dH=dH, y_prev=y, u_prev=u, dhat_prev=dhat)
        increment = fold_sum(f * h for f, h in zip(phi, dH))
        return new, MFACOutputs(u=u, u_raw=u_raw, du=du, increment=increment, phi=stack(phi), dH=stack(dH))


def cfdl(*, wrap_angle: bool = False, excitation_reset: bool = True) -> MFAC:
    """Compact-form MFAC: ``(Ly, Lu) = (0, 1)`` (Hou's classic scheme)."""
    return MFAC(0, 1, wrap_angle, excitation_reset)


def pfdl(L: int, *, wrap_angle: bool = False, excitation_reset: bool = True) -> MFAC:
    """Partial-form MFAC with an input window of length ``L``: ``(Ly, Lu) = (0, L)``."""
    check_int("L", L, 1)
    return MFAC(0, L, wrap_angle, excitation_reset)


def ffdl(Ly: int, Lu: int, *, wrap_angle: bool = False, excitation_reset: bool = True) -> MFAC:
    """Full-form MFAC with output window ``Ly`` and input window ``Lu``."""
    return MFAC(Ly, Lu, wrap_angle, excitation_reset)
