"""The IESO on the iteration axis (docs/learning.md §4): a repeatable residual learned over trials
and handed to the heading observer as its feedforward.

With the heading loop's data-model residual ``r_j(k) = ψ_j(k+1) − ψ_j(k) − φ̂_j(k)ᵀ ΔH_j(k)`` (the
autopilot's ``residual_heading``), on the arc-length grid,

    ŵ_j+1 = ŵ_j + γ ( Q[S_ℓ r_j] − ŵ_j ),     0 < γ ≤ 1 (forgetting),    ŵ_1 = 0,

and the observer's estimate in trial ``j`` is ``d̂_j(k) = ŵ_j(k) + T f̂_j(k)``: ``ŵ/T`` enters as the
observer's feedforward ``f_ff`` (docs/equations.md §4), so that ``f̂`` estimates only what the
profile does not hold, and the channel applies ``d̂`` as it applies any estimate (in the law, or
outside it with ``κ``). A separate hypothesis from the error-based learning: it helps only where
the repeatable residual is not zero.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp

from mfacjax.learning import align
from mfacjax.learning.base import Aligned, Recorded, TrialState


@dataclasses.dataclass(frozen=True)
class IterationIESO(Aligned):
    """The iteration-axis IESO of the heading channel (module docstring); ``gamma`` γ ∈ (0, 1], ``lead`` ℓ ≥ 0 and
    ``q`` (odd) in grid points. Needs an observer in the heading channel (else nothing is applied)."""

    gamma: float = 0.5
    lead: int = 3
    q: int = 25
    keep_current: bool = True

    def __post_init__(self) -> None:
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma}")
        if self.lead < 0 or self.q < 1 or self.q % 2 == 0:
            raise ValueError(f"lead must be >= 0 and q an odd integer >= 1, got lead={self.lead}, q={self.q}")

    def init(self, params: dict, xs: Any) -> TrialState:
        return self.start(params, xs, jnp.zeros_like(xs.f_ff_heading))

    def apply(self, state: TrialState, params: dict, xs: Any):
        w = self.in_time(state, state.learned)
        return self.sea(state, params), xs._replace(f_ff_heading=w / params["sample_time"].astype(w.dtype))

    def update(self, state: TrialState, params: dict, rec: Recorded) -> TrialState:
        st = self.advance(state, rec, state.learned)
        r = self.onto_grid(st, rec, rec.residual_heading)
        w = state.learned
        return st._replace(learned=w + self.gamma * (align.zero_phase_average(align.lead(r, self.lead), self.q) - w))
