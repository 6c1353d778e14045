"""The data-driven form of the guidance-level learning: model-free adaptive ILC (MFAILC,
docs/learning.md §3), on the heading channel, per grid point ``i`` along the trials ``j``.

Data model along the iteration axis: ``e_y,j(i+ℓ) = e_y,j−1(i+ℓ) + φ_j(i) Δ_j ψ_ff(i)``, with the
pseudo-gradient estimated by the projection rule

    φ̂_j(i) = φ̂_j−1(i) + η Δ_j−1ψ_ff(i) [Δ_j−1 e_y(i+ℓ) − φ̂_j−1(i) Δ_j−1ψ_ff(i)] / (μ_I + Δ_j−1ψ_ff(i)²),

reset to ``φ̂_1`` where ``|φ̂_j| ≤ ε``, ``|Δ_j−1ψ_ff| ≤ ε`` or its sign differs from ``φ̂_1 > 0``,
and the learning law

    ψ_ff,j(i) = sat( Q[ ψ_ff,j−1 − ρ_I φ̂_j / (λ_I + φ̂_j²) S_ℓ e_y,j−1 ](i) ).

``μ_I`` is commensurate with ``Δψ_ff²`` (≈ 1e-3 rad²). ``φ̂_1`` defaults to trial 1's ``|P|`` at
the lowest frequency (:mod:`mfacjax.learning.ilc`), ``ℓ`` to the design rule's lead: with
``λ_I ≪ φ̂_1²`` the first step is the ILC with ``L = ρ_I/φ̂_1`` (so ``ρ_I`` plays α's part).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from mfacjax.learning import align
from mfacjax.learning.base import Aligned, Recorded, TrialState, Watch, cross_track, guarded_update, watch_init
from mfacjax.learning.ilc import GUARD, ChannelDesign, Design, _design0


class MFAILCLearned(NamedTuple):
    psi_ff: Array     # (K,) the profile of the next trial, on the grid [rad]
    psi_prev: Array   # (K,) ψ_ff of the trial before [rad]
    e_prev: Array     # (K,) that trial's e_y on the grid [m]
    phi: Array        # (K,) φ̂ [m/rad]
    phi1: Array       # φ̂_1 [m/rad]
    design: Design    # trial 1's design of the heading channel (lead, check)
    watch: Watch      # the measured-error guard (status: LEARNING / REFUSED / DIVERGED)


@dataclasses.dataclass(frozen=True)
class MFAILC(Aligned):
    """MFAILC of the heading channel (module docstring), for :func:`mfacjax.sim.run_trials`.
    ``design``: Q width and lead (:class:`~mfacjax.learning.ilc.ChannelDesign`; its ``gain`` is not
    used); ``eta`` η ∈ (0, 2), ``mu`` μ_I > 0 [rad²], ``rho`` ρ_I ∈ (0, 1], ``lam`` λ_I ≥ 0
    [m²/rad²], ``eps`` ε, ``phi1`` φ̂_1 > 0 [m/rad] (``None``: from trial 1), ``limit`` [rad],
    ``guard`` g > 1 of the measured-error guard (``math.inf``: off). A design that fails the check
    after trial 1 (:class:`~mfacjax.learning.ilc.Design` ``ok`` false) learns nothing; the guard
    stops the channel as in :mod:`~mfacjax.learning.ilc` (two consecutive rises ``ρ > g``, or a
    failed trial after a valid one: the profile before restored)."""

    design: ChannelDesign = ChannelDesign()
    eta: float = 0.5
    mu: float = 1e-3
    rho: float = 0.5
    lam: float = 1.0
    eps: float = 1e-5
    phi1: float | None = None
    limit: float = math.radians(20.0)
    keep_current: bool = True
    guard: float = GUARD

    def __post_init__(self) -> None:
        if not self.guard > 1.0:
            raise ValueError(f"guard must be > 1 (math.inf: off), got {self.guard}")
        for name, ok in (
            ("eta", 0 < self.eta < 2),
            ("mu", self.mu > 0),
            ("rho", 0 < self.rho <= 1),
            ("lam", self.lam >= 0),
            ("eps", self.eps > 0),
            ("phi1", self.phi1 is None or self.phi1 > 0),
        ):
            if not ok:
                raise ValueError(
                    f"{name} out of range: eta in (0, 2), mu > 0, rho in (0, 1], lam >= 0, eps > 0, phi1 > 0; got "
                    f"{getattr(self, name)}"
                )

    def init(self, params: dict, xs: Any) -> TrialState:
        K, dt = xs.k.shape[0], xs.f_ff_heading.dtype
        z, zk = jnp.zeros((), dt), jnp.zeros((K,), dt)
        return self.start(params, xs, MFAILCLearned(zk, zk, zk, zk, z, _design0(dt), watch_init(K, dt)))

    def apply(self, state: TrialState, params: dict, xs: Any):
        return self.sea(state, params), xs._replace(psi_ff=self.in_time(state, state.learned.psi_ff))

    def update(self, state: TrialState, params: dict, rec: Recorded) -> TrialState:
        lr = state.learned
        first = state.trial == 0
        st = self.advance(state, rec, lr)
        new = self.design.make(rec, params, "heading")
        d = jax.tree.map(lambda n, o: jnp.where(first, n, o), new, lr.design)
        phi1 = jnp.where(first, d.dc_gain if self.phi1 is None else jnp.asarray(self.phi1, d.dc_gain.dtype), lr.phi1)
        e = self.onto_grid(st, rec, cross_track(params, rec))
        dpsi = lr.psi_ff - lr.psi_prev
        de = align.lead(e - lr.e_prev, d.lead)
        phi = lr.phi + self.eta * dpsi * (de - lr.phi * dpsi) / (self.mu + dpsi * dpsi)
        reset = (jnp.abs(phi) <= self.eps) | (jnp.abs(dpsi) <= self.eps) | (jnp.sign(phi) != jnp.sign(phi1)) | first
        phi = jnp.where(reset, phi1, phi)
        step = self.rho * phi / (self.lam + phi * phi) * align.lead(e, d.lead)
        psi = jnp.clip(align.zero_phase_average(lr.psi_ff - step, self.design.q), -self.limit, self.limit)
        psi, wt = guarded_update(
            lr.watch,
            trial=st.trial,
            ok=d.ok,
            grid=self.grid(st, e.shape[-1], e.dtype),
            e=e,
            rec=rec,
            ff=lr.psi_ff,
            learned=psi,
            factor=self.guard,
        )
        return st._replace(learned=MFAILCLearned(psi, lr.psi_ff, e, phi, phi1, d, wt))
