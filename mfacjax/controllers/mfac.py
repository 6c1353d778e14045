"""Model-free adaptive control on the full-form dynamic-linearization data model.

One implementation for the three linearizations of SPEC §1: CFDL is ``(Ly, Lu) = (0, 1)``,
PFDL(L) is ``(0, L)``, FFDL is ``(Ly ≥ 1, Lu ≥ 1)``; :func:`cfdl`, :func:`pfdl` and :func:`ffdl`
are only constructors of :class:`MFAC`. The windows are static (they fix shapes); every gain is a
traced array leaf of :class:`MFACParams`, so new gain values never recompile and ``jax.grad``
reaches them.

Causal order in one step ``k`` (SPEC §4 and §6): the controller receives ``y(k)``, ``y*(k+1)``
and the disturbance estimate ``d̂(k)`` (zero without observer), updates ``φ̂(k)`` from ``ΔH(k−1)``
(§2), computes ``u(k)`` by the control law (§3), applies saturation and rate limits, and stores
the *applied* ``Δu(k)`` in ``ΔH(k)`` so the estimator learns from what the plant received.

Shapes below are for one loop; a leading batch or loop axis is added with ``jax.vmap``
(several loops of the same windows stack their params and states along that axis).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax._validate import check_int, check_interval, check_order, float_dtype
from mfacjax.angles import wrap_pi
from mfacjax.estimators import PGParams, _projection_update, fold_sum, pg_params, unstack


class MFACParams(NamedTuple):
    """Traced gains of one MFAC loop.

    pg:     PG estimator gains (η, μ, ε, φ̂(1)), see :class:`mfacjax.estimators.PGParams`.
    lam:    λ > 0, weight on ``|Δu(k)|²`` in the control criterion (paper 3.3), shape ().
    rho:    step factors ``ρ_i ∈ (0, 1]``, shape (L,) — one per element of ``ΔH``.
    u_min, u_max: saturation of the applied input [units of u], shape (); ±inf for none.
    du_max: rate limit ``|u(k) − u(k−1)| ≤ du_max`` per sample, shape (); inf for none.
    """

    pg: PGParams
    lam: Array
    rho: Array
    u_min: Array
    u_max: Array
    du_max: Array


class MFACState(NamedTuple):
    """Controller memory at the start of step ``k`` (three array leaves, see jax#40150).

    phi:  ``φ̂(k−1)``, shape (L,).
    dH:   ``ΔH(k−1) = [Δy(k−1) … Δy(k−Ly), Δu(k−1) … Δu(k−Lu)]``, shape (L,).
    last: ``[y(k−1), u(k−1), d̂(k−1)]``, shape (3,).
    """

    phi: Array
    dH: Array
    last: Array

    @property
    def y_prev(self) -> Array:
        return self.last[..., 0]

    @property
    def u_prev(self) -> Array:
        return self.last[..., 1]

    @property
    def dhat_prev(self) -> Array:
        return self.last[..., 2]


class MFACInputs(NamedTuple):
    """What the controller receives at step ``k``: ``y(k)``, ``y*(k+1)``, ``d̂(k)``; each shape ()."""

    y: Array
    y_ref_next: Array
    dhat: Array


class MFACOutputs(NamedTuple):
    """``u(k)`` (applied), ``u_raw(k)`` (before limits), ``φ̂(k)`` (L,), ``ΔH(k)`` (L,)."""

    u: Array
    u_raw: Array
    phi: Array
    dH: Array


@dataclasses.dataclass(frozen=True)
class MFAC:
    """MFAC loop with windows ``(Ly, Lu)`` (static, hashable configuration).

    Attributes:
      Ly: output window length, ``Ly ≥ 0``.
      Lu: input window length, ``Lu ≥ 1``.
      wrap_angle: treat ``y`` as an angle [rad]: ``Δy`` and the tracking error are wrapped to
        (−π, π] (SPEC §5, heading loop).
    """

    Ly: int = 0
    Lu: int = 1
    wrap_angle: bool = False

    def __post_init__(self) -> None:
        check_int("Ly", self.Ly, 0)
        check_int("Lu", self.Lu, 1)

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
        u_min: float = -math.inf,
        u_max: float = math.inf,
        du_max: float = math.inf,
        dtype=None,
    ) -> MFACParams:
        """Validated gains. ``rho`` may be a scalar (shared by all ``L`` elements) or shape (L,).

        ``phi1`` defaults to ``phi_p1`` at the pivot and 0 elsewhere.
        Raises ``ValueError`` naming the parameter and its allowed range.
        """
        check_interval("lambda", lam, 0.0)
        rho_arr = jnp.asarray(rho, dtype=float_dtype(dtype))
        if rho_arr.ndim == 0:
            rho_arr = jnp.full((self.L,), rho_arr)
        if rho_arr.shape != (self.L,):
            raise ValueError(f"rho must be a scalar or have length L = Ly + Lu = {self.L}, got shape {rho_arr.shape}")
        check_interval("rho", rho_arr, 0.0, 1.0, hi_open=False)
        if phi1 is None:
            phi1 = jnp.zeros((self.L,), dtype=rho_arr.dtype).at[self.pivot].set(phi_p1)
        phi1 = jnp.asarray(phi1, dtype=rho_arr.dtype)
        if phi1.shape != (self.L,):
            raise ValueError(f"phi1 must have length L = Ly + Lu = {self.L}, got shape {phi1.shape}")
        check_interval("du_max", du_max, 0.0, math.inf, hi_open=False)
        check_order("u_min", u_min, "u_max", u_max)
        dt = rho_arr.dtype
        return MFACParams(
            pg=pg_params(eta, mu, eps, phi1, pivot=self.pivot, dtype=dt),
            lam=jnp.asarray(lam, dtype=dt),
            rho=rho_arr,
            u_min=jnp.asarray(u_min, dtype=dt),
            u_max=jnp.asarray(u_max, dtype=dt),
            du_max=jnp.asarray(du_max, dtype=dt),
        )

    def init(self, params: MFACParams, y_prev: float | Array = 0.0, u_prev: float | Array = 0.0) -> MFACState:
        """State before step 0: ``y(−1)``, ``u(−1)`` (zero by default, SPEC §6), ``ΔH(−1) = 0``.

        ``φ̂(−1) = φ̂(1)``; with ``ΔH(−1) = 0`` the reset rule gives ``φ̂(0) = φ̂(1)``.
        """
        dt = params.rho.dtype
        zero = jnp.zeros((), dt)
        last = jnp.stack([zero + y_prev, zero + u_prev, zero])
        return MFACState(phi=params.pg.phi1, dH=jnp.zeros((self.L,), dt), last=last)

    # ------------------------------------------------------------------ dynamics
    def step(self, params: MFACParams, state: MFACState, inputs: MFACInputs) -> tuple[MFACState, MFACOutputs]:
        """One sample of the MFAC loop (SPEC §2 then §3, paper 3.2 and 3.4).

            u(k) = u(k−1) + φ̂_p [ρ_p (y*(k+1) − y(k) − d̂(k)) − Σ_{i≤Ly} ρ_i φ̂_i Δy(k−i+1)
                                  − Σ_{i≥Ly+2} ρ_i φ̂_i Δu(k+Ly−i+1)] / (λ + φ̂_p²)

        then ``u(k)`` is rate-limited by ``du_max`` and saturated to ``[u_min, u_max]``.
        """
        new, u, u_raw = self._step_elems(
            params, MFACState(phi=unstack(state.phi), dH=unstack(state.dH), last=unstack(state.last)), inputs
        )
        phi = jnp.stack(new.phi, axis=-1)
        dH = jnp.stack(new.dH, axis=-1)
        new_state = MFACState(phi=phi, dH=dH, last=jnp.stack(new.last))
        return new_state, MFACOutputs(u=u, u_raw=u_raw, phi=phi, dH=dH)

    def _step_elems(self, params: MFACParams, state: MFACState, inputs: MFACInputs) -> tuple[MFACState, Array, Array]:
        """:meth:`step` on a state whose fields are *lists* of the vector elements.

        Returns ``(new state as lists, u(k), u_raw(k))``. Element by element (see
        :mod:`mfacjax.estimators`): the same arithmetic as the vector form, but nothing of shape
        (…, L) is formed, so a caller that keeps the state split (``mfacjax.sim``) never stacks and
        re-splits it in a step (which under ``vmap`` and reverse mode costs vector-sized kernels).
        """
        Ly, p = self.Ly, self.pivot
        y, y_ref_next, dhat = inputs
        y_prev, u_prev, dhat_prev = state.last
        dy = y - y_prev
        err = y_ref_next - y
        if self.wrap_angle:
            dy, err = wrap_pi(dy), wrap_pi(err)

        dH_prev = list(state.dH)
        phi = _projection_update(params.pg, list(state.phi), dH_prev, dy, dhat_prev, p)

        # Δy(k), …, Δy(k−Ly+1) and Δu(k−1), …, Δu(k−Lu+1): ΔH(k) without its Δu(k) element.
        dy_win = [dy] + dH_prev[: Ly - 1] if Ly > 0 else []
        du_past = dH_prev[Ly : self.L - 1]
        rho = unstack(params.rho)
        correction = fold_sum((r * f * h for r, f, h in zip(rho[:Ly], phi[:Ly], dy_win)), like=dy) + fold_sum(
            (r * f * h for r, f, h in zip(rho[p + 1 :], phi[p + 1 :], du_past)), like=dy
        )
        phi_p = phi[p]
        u_raw = u_prev + phi_p * (rho[p] * (err - dhat) - correction) / (params.lam + phi_p * phi_p)

        u = jnp.clip(u_raw, u_prev - params.du_max, u_prev + params.du_max)
        u = jnp.clip(u, params.u_min, params.u_max)
        du = u - u_prev

        return MFACState(phi=phi, dH=dy_win + [du] + du_past, last=[y, u, dhat]), u, u_raw


def cfdl(*, wrap_angle: bool = False) -> MFAC:
    """Compact-form MFAC: ``(Ly, Lu) = (0, 1)`` (Hou's classic scheme)."""
    return MFAC(0, 1, wrap_angle)


def pfdl(L: int, *, wrap_angle: bool = False) -> MFAC:
    """Partial-form MFAC with an input window of length ``L``: ``(Ly, Lu) = (0, L)``."""
    check_int("L", L, 1)
    return MFAC(0, L, wrap_angle)


def ffdl(Ly: int, Lu: int, *, wrap_angle: bool = False) -> MFAC:
    """Full-form MFAC with output window ``Ly`` and input window ``Lu``."""
    return MFAC(Ly, Lu, wrap_angle)
