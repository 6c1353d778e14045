"""MIMO model-free adaptive control: CFDL, PFDL and FFDL with the pseudo-(partitioned-)Jacobian.

Equations of docs/equations.md §10 (Hou & Jin, *Model Free Adaptive Control*, CRC 2013, ch. 4–5;
Hou & Jin, IEEE TNN 22(12), 2011). ``m`` inputs and ``m`` outputs; windows ``(Ly, Lu)`` with
``L = Ly + Lu`` (CFDL = ``(0, 1)``, PFDL(L) = ``(0, L)``, FFDL = ``(Ly ≥ 1, Lu ≥ 1)``).
One implementation serves all windows; ``m``, ``Ly``, ``Lu`` are static (they fix shapes), every
gain is a traced array leaf of :class:`MIMOParams`.

Data model. ``ΔH(k) ∈ R^{mL}`` stacks the increment vectors in the SISO order (§1)::

    ΔH(k) = [Δy(k); …; Δy(k−Ly+1); Δu(k); …; Δu(k−Lu+1)]
    y(k+1) = y(k) + Φ(k) ΔH(k) + d(k),      Φ(k) = [Φ_1 … Φ_L] ∈ R^{m×mL}

The pivot block ``Φ_p = Φ_{Ly+1}`` (columns ``Ly·m … Ly·m+m−1``) multiplies ``Δu(k)``; for CFDL
``Φ = Φ_p`` is the m × m pseudo-Jacobian matrix (PJM).

Causal order in one step ``k``: the controller receives ``y(k)``, ``y*(k+1)`` and ``d̂(k)``
(per channel, zeros without observer), then

1. estimator (projection, with the disturbance estimate as in the SISO scheme)::

       Φ̂(k) = Φ̂(k−1) + η (Δy(k) − Φ̂(k−1) ΔH(k−1) − d̂(k−1)) ΔH(k−1)ᵀ / (μ + ‖ΔH(k−1)‖²)

2. element-wise reset of the pivot block against its initial value ``Φ̂(1)``:
   diagonal ``φ̂_ii ← φ̂_ii(1)`` if ``|φ̂_ii| < b2`` or ``|φ̂_ii| > α b2`` or
   ``sign φ̂_ii ≠ sign φ̂_ii(1)``; off-diagonal ``φ̂_ij ← φ̂_ij(1)`` if ``|φ̂_ij| > b1`` or
   ``sign φ̂_ij ≠ sign φ̂_ij(1)`` (``sign 0 = 0``: an off-diagonal element started at 0 stays 0).
   The other blocks are never reset.
3. law (CFDL is the case ``L = 1``, where the sum is empty)::

       u(k) = u(k−1) + Φ̂_pᵀ [ρ_p (y*(k+1) − y(k) − d̂(k))
                              − Σ_{l=1..Ly}    ρ_l Φ̂_l Δy(k−l+1)
                              − Σ_{l=Ly+2..L}  ρ_l Φ̂_l Δu(k+Ly−l+1)] / (λ + ‖Φ̂_p‖_F²)

   (1-based block index ``l``; the window alignment of the SISO law, docs/equations.md §3).
4. per channel: rate limit ``|u_j(k) − u_j(k−1)| ≤ du_max_j``, then saturation to
   ``[u_min_j, u_max_j]``; the estimator's ``ΔH(k)`` stores the *applied* ``Δu(k)``.

Start-up: ``y(−1) = 0``, ``u(−1) = 0``, ``d̂(−1) = 0``, ``ΔH(−1) = 0``, ``Φ̂(−1) = Φ̂(1)``. With
``ΔH(−1) = 0`` the estimator's correction at ``k = 0`` is zero, so ``Φ̂(0) = Φ̂(1)`` before the
reset; the element-wise reset compares ``Φ̂(1)`` with itself and is a no-op (it does not test
``‖ΔH(k−1)‖``, unlike the SISO rule, which fires at ``k = 0`` and gives the same ``Φ̂(0) = Φ̂(1)``).

With ``m = 1`` every form is the SISO scheme of :class:`mfacjax.controllers.MFAC` except the reset
rule (here ``|φ̂_p| < b2``, ``|φ̂_p| > α b2`` or a sign change of ``φ̂_p``; there ``‖φ̂‖ ≤ ε``,
``‖ΔH‖ ≤ ε`` or a sign change of ``φ̂_p``, resetting the whole vector).

Shapes are for one loop; add a batch axis with ``jax.vmap``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array

from mfacjax import constraints as C
from mfacjax._validate import _concrete, check_int, check_interval, float_dtype
from mfacjax.controllers.limits import Limits, apply_limits, limits


class MIMOParams(NamedTuple):
    """Traced gains of one MIMO MFAC loop.

    lam:    λ > 0, weight on ``‖Δu(k)‖²``, shape ().
    rho:    step factors ``ρ_l ∈ (0, 1]``, one per block of ``Φ``, shape (L,).
    mu:     μ > 0, weight on the change of ``Φ̂``, shape ().
    eta:    η ∈ (0, 1], estimator step factor, shape ().
    b1:     bound on the off-diagonal pivot elements, ``b1 > 0``, shape ().
    b2:     lower bound on the diagonal pivot elements, ``b2 > b1 (2α + 1)(m − 1)``, shape ().
    alpha:  ``α ≥ 1``: the diagonal pivot elements are kept in ``[b2, α b2]``, shape ().
    Phi1:   initial / reset PPJM ``Φ̂(1)``, shape (m, mL).
    limits: saturation and rate limit of the applied inputs, per channel (shape (m,) each; the
            same :class:`~mfacjax.controllers.limits.Limits` as the SISO controllers).
    """

    lam: Array
    rho: Array
    mu: Array
    eta: Array
    b1: Array
    b2: Array
    alpha: Array
    Phi1: Array
    limits: Limits

    def constraints(self) -> dict[str, C.Interval]:
        # b2 > b1 (2α + 1)(m − 1) couples three fields: checked in MIMOMFAC.params, not tunable here.
        return {"lam": C.positive(), "rho": C.unit(), "mu": C.positive(), "eta": C.unit()}


class MIMOState(NamedTuple):
    """Controller memory at the start of step ``k``.

    Phi:       ``Φ̂(k−1)``, shape (m, mL).
    dH:        ``ΔH(k−1) = [Δy(k−1); …; Δy(k−Ly); Δu(k−1); …; Δu(k−Lu)]``, shape (mL,).
    y_prev:    ``y(k−1)``, shape (m,).
    u_prev:    ``u(k−1)`` (applied), shape (m,).
    dhat_prev: ``d̂(k−1)``, shape (m,).
    """

    Phi: Array
    dH: Array
    y_prev: Array
    u_prev: Array
    dhat_prev: Array


class MIMOInputs(NamedTuple):
    """What the controller receives at step ``k``: ``y(k)``, ``y*(k+1)``, ``d̂(k)``; each (m,)."""

    y: Array
    y_ref_next: Array
    dhat: Array


class MIMOOutputs(NamedTuple):
    """``u(k)`` applied (m,), ``u_raw(k)`` before limits (m,), ``Φ̂(k)`` (m, mL), ``ΔH(k)`` (mL,)."""

    u: Array
    u_raw: Array
    Phi: Array
    dH: Array


def _per_channel(name: str, value, m: int, dtype) -> Array:
    arr = jnp.asarray(value, dtype=dtype)
    if arr.ndim == 0:
        arr = jnp.full((m,), arr)
    if arr.shape != (m,):
        raise ValueError(f"{name} must be a scalar or have shape (m,) = ({m},), got shape {arr.shape}")
    return arr


@dataclasses.dataclass(frozen=True)
class MIMOMFAC:
    """MIMO MFAC with ``m`` channels and windows ``(Ly, Lu)`` (static, hashable configuration).

    Attributes:
      m:  number of inputs = number of outputs, ``m ≥ 1``.
      Ly: output window length, ``Ly ≥ 0``.
      Lu: input window length, ``Lu ≥ 1``.
    """

    m: int = 2
    Ly: int = 0
    Lu: int = 1

    def __post_init__(self) -> None:
        check_int("m", self.m, 1)
        check_int("Ly", self.Ly, 0)
        check_int("Lu", self.Lu, 1)

    @property
    def L(self) -> int:
        """Number of blocks of ``Φ``: ``Ly + Lu``."""
        return self.Ly + self.Lu

    @property
    def pivot(self) -> int:
        """0-based first column of the pivot block ``Φ_p`` (coefficient of ``Δu(k)``): ``Ly·m``."""
        return self.Ly * self.m

    @property
    def name(self) -> str:
        if (self.Ly, self.Lu) == (0, 1):
            return f"MIMO-CFDL(m={self.m})"
        if self.Ly == 0:
            return f"MIMO-PFDL(m={self.m}, Lu={self.Lu})"
        return f"MIMO-FFDL(m={self.m}, Ly={self.Ly}, Lu={self.Lu})"

    # ------------------------------------------------------------------ construction
    def params(
        self,
        lam: float = 0.01,
        rho: float | Array = 0.5,
        mu: float = 1.0,
        eta: float = 0.5,
        b1: float = 0.3,
        b2: float = 1.3,
        alpha: float = 1.5,
        Phi1: Array | None = None,
        *,
        Phi_p1: Array | None = None,
        u_min: float | Array = -math.inf,
        u_max: float | Array = math.inf,
        du_max: float | Array = math.inf,
        dtype=None,
    ) -> MIMOParams:
        """Validated gains (defaults: the source's PFDL/FFDL gains for the coupled 2 × 2 plant).

        ``rho`` is a scalar (shared by all blocks) or shape (L,). ``Phi1`` is the full m × mL
        initial PPJM; if omitted it is ``Phi_p1`` in the pivot block and zero elsewhere, with
        ``Phi_p1`` defaulting to 1.5 on the diagonal and 0.1 off it. ``u_min``, ``u_max``,
        ``du_max`` are scalars or per channel (m,).

        Raises ``ValueError`` naming the parameter and its allowed range: ``lambda > 0``,
        ``rho ∈ (0, 1]``, ``mu > 0``, ``eta ∈ (0, 1]``, ``b1 > 0``, ``b2 > 0``, ``alpha ≥ 1``,
        ``b2 > b1 (2 alpha + 1)(m − 1)`` (diagonal dominance), ``Phi1`` of shape (m, mL)
        (square for CFDL), its pivot diagonal non-zero and inside ``[b2, alpha b2]`` and its
        pivot off-diagonal inside ``[−b1, b1]`` (so that a reset lands in the set the reset
        keeps the estimate in), ``du_max ≥ 0``, ``u_min < u_max``.
        """
        m, L, c0 = self.m, self.L, self.pivot
        dt = float_dtype(dtype)
        check_interval("lambda", lam, 0.0)
        rho_arr = jnp.asarray(rho, dtype=dt)
        if rho_arr.ndim == 0:
            rho_arr = jnp.full((L,), rho_arr)
        if rho_arr.shape != (L,):
            raise ValueError(f"rho must be a scalar or have length L = Ly + Lu = {L}, got shape {rho_arr.shape}")
        check_interval("rho", rho_arr, 0.0, 1.0, hi_open=False)
        check_interval("mu", mu, 0.0)
        check_interval("eta", eta, 0.0, 1.0, hi_open=False)
        check_interval("b1", b1, 0.0)
        check_interval("b2", b2, 0.0)
        check_interval("alpha", alpha, 1.0, lo_open=False)
        cb1, cb2, cal = _concrete(b1), _concrete(b2), _concrete(alpha)
        if cb1 is not None and cb2 is not None and cal is not None:
            bound = float(cb1) * (2.0 * float(cal) + 1.0) * (m - 1)
            if not float(cb2) > bound:
                raise ValueError(
                    f"b2 must satisfy b2 > b1 (2 alpha + 1)(m - 1) = {bound:g} (diagonal dominance), got b2 = "
                    f"{float(cb2):g}"
                )

        if Phi1 is None:
            if Phi_p1 is None:
                Phi_p1 = 1.5 * np.eye(m) + 0.1 * (np.ones((m, m)) - np.eye(m))
            Pp = jnp.asarray(Phi_p1, dtype=dt)
            if Pp.shape != (m, m):
                raise ValueError(f"Phi_p1 must have shape (m, m) = ({m}, {m}), got {Pp.shape}")
            Phi1 = jnp.zeros((m, m * L), dt).at[:, c0 : c0 + m].set(Pp)
        Phi1 = jnp.asarray(Phi1, dtype=dt)
        if Phi1.shape != (m, m * L):
            extra = " (CFDL: a square m × m pseudo-Jacobian)" if L == 1 else ""
            raise ValueError(f"Phi1 must have shape (m, m·L) = ({m}, {m * L}){extra}, got {Phi1.shape}")
        P1 = _concrete(Phi1)
        if P1 is not None and cb1 is not None and cb2 is not None and cal is not None:
            Pp = P1[:, c0 : c0 + m]
            diag = np.abs(np.diag(Pp))
            if np.any(diag == 0.0):
                raise ValueError(f"Phi1 pivot diagonal must be non-zero, got {np.diag(Pp)}")
            lo, hi = float(cb2), float(cal) * float(cb2)
            if np.any(diag < lo) or np.any(diag > hi):
                raise ValueError(
                    f"Phi1 pivot diagonal |Phi1_ii| must lie in [b2, alpha*b2] = [{lo:g}, {hi:g}], got {np.diag(Pp)}"
                )
            off = np.abs(Pp[~np.eye(m, dtype=bool)])
            if np.any(off > float(cb1)):
                raise ValueError(
                    f"Phi1 pivot off-diagonal |Phi1_ij| must lie in [0, b1] = [0, {float(cb1):g}], got {Pp}"
                )

        lim = limits(
            *(_per_channel(n, v, m, dt) for n, v in (("u_min", u_min), ("u_max", u_max), ("du_max", du_max))), dtype=dt
        )
        s = lambda v: jnp.asarray(v, dtype=dt)  # noqa: E731
        return MIMOParams(
            lam=s(lam), rho=rho_arr, mu=s(mu), eta=s(eta), b1=s(b1), b2=s(b2), alpha=s(alpha), Phi1=Phi1, limits=lim,
        )

    def init(self, params: MIMOParams, y_prev: float | Array = 0.0, u_prev: float | Array = 0.0) -> MIMOState:
        """State before step 0: ``y(−1)``, ``u(−1)`` (zero by default), ``d̂(−1) = 0``,
        ``ΔH(−1) = 0``, ``Φ̂(−1) = Φ̂(1)`` (so ``Φ̂(0) = Φ̂(1)``, see the module docstring)."""
        dt = params.Phi1.dtype
        z = jnp.zeros((self.m,), dt)
        return MIMOState(
            Phi=params.Phi1,
            dH=jnp.zeros((self.m * self.L,), dt),
            y_prev=z + y_prev,
            u_prev=z + u_prev,
            dhat_prev=z,
        )

    # ------------------------------------------------------------------ dynamics
    def estimate(self, params: MIMOParams, state: MIMOState, dy: Array) -> Array:
        """``Φ̂(k)`` from ``Φ̂(k−1)``, ``ΔH(k−1)``, ``Δy(k)``, ``d̂(k−1)``: projection then reset."""
        dH = state.dH
        h2 = jnp.sum(dH * dH)
        innov = dy - state.Phi @ dH - state.dhat_prev
        Phi = state.Phi + params.eta * jnp.outer(innov, dH) / (params.mu + h2)
        return self.reset(params, Phi)

    def reset(self, params: MIMOParams, Phi: Array) -> Array:
        """Element-wise reset of the pivot block of ``Phi`` (m, mL) against ``Φ̂(1)``."""
        m, c0 = self.m, self.pivot
        P = Phi[:, c0 : c0 + m]
        P1 = params.Phi1[:, c0 : c0 + m]
        a = jnp.abs(P)
        flip = jnp.sign(P) != jnp.sign(P1)
        diag_bad = (a < params.b2) | (a > params.alpha * params.b2) | flip
        off_bad = (a > params.b1) | flip
        bad = jnp.where(jnp.eye(m, dtype=bool), diag_bad, off_bad)
        return Phi.at[:, c0 : c0 + m].set(jnp.where(bad, P1, P))

    def step(self, params: MIMOParams, state: MIMOState, inputs: MIMOInputs) -> tuple[MIMOState, MIMOOutputs]:
        """One sample: estimator, reset, law, rate limit, saturation (module docstring)."""
        m, Ly, L, c0 = self.m, self.Ly, self.L, self.pivot
        y, y_ref_next, dhat = inputs
        dy = y - state.y_prev
        Phi = self.estimate(params, state, dy)

        dH_prev = state.dH
        # ΔH(k) without its Δu(k) block: Δy(k), …, Δy(k−Ly+1) and Δu(k−1), …, Δu(k−Lu+1).
        dy_win = jnp.concatenate([dy, dH_prev[: (Ly - 1) * m]]) if Ly > 0 else dH_prev[:0]
        du_past = dH_prev[Ly * m : (L - 1) * m]
        window = jnp.concatenate([dy_win, jnp.zeros((m,), dy.dtype), du_past])
        correction = Phi @ (jnp.repeat(params.rho, m) * window)  # the pivot slot of `window` is 0
        Pp = Phi[:, c0 : c0 + m]
        vec = params.rho[Ly] * (y_ref_next - y - dhat) - correction
        u_raw = state.u_prev + Pp.T @ vec / (params.lam + jnp.sum(Pp * Pp))

        u = apply_limits(params.limits, u_raw, state.u_prev)
        du = u - state.u_prev
        dH = jnp.concatenate([dy_win, du, du_past])
        new = MIMOState(Phi=Phi, dH=dH, y_prev=y, u_prev=u, dhat_prev=dhat)
        return new, MIMOOutputs(u=u, u_raw=u_raw, Phi=Phi, dH=dH)


def mimo_cfdl(m: int = 2) -> MIMOMFAC:
    """Compact-form MIMO MFAC: ``(Ly, Lu) = (0, 1)``, Φ the m × m pseudo-Jacobian."""
    return MIMOMFAC(m, 0, 1)


def mimo_pfdl(L: int, m: int = 2) -> MIMOMFAC:
    """Partial-form MIMO MFAC with input window ``L``: ``(Ly, Lu) = (0, L)``."""
    check_int("L", L, 1)
    return MIMOMFAC(m, 0, L)


def mimo_ffdl(Ly: int, Lu: int, m: int = 2) -> MIMOMFAC:
    """Full-form MIMO MFAC with output window ``Ly`` and input window ``Lu``."""
    return MIMOMFAC(m, Ly, Lu)
