"""The navigation filter: a complementary filter of position fixes and DVL dead reckoning.

With the position fix ``p_meas(k)`` (north, east, down [m]), the measured attitude ``(φ, θ, ψ)``
and the measured body velocity ``ν_meas = (u, v, w)`` [m/s] of step ``k``,

    p̂(k)     = p̂⁻(k) + K_nav (p_meas(k) − p̂⁻(k))              (correction, K_nav ∈ (0, 1])
    p̂⁻(k+1)  = p̂(k) + T R(φ, θ, ψ) ν_meas                      (prediction, :mod:`mfacjax.geometry`)

``K_nav = 1`` uses the raw fixes. ``p̂(k)`` is the output (what guidance sees); the state is the
prediction ``p̂⁻``. The filter starts at ``p̂⁻(0) = p(0)`` (the launch position is known).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax._validate import float_dtype
from mfacjax.geometry import body_to_ned, rotation


class NavigationParams(NamedTuple):
    """gain: the position-fix gain ``K_nav`` ∈ (0, 1] per sample; T: sample period [s]."""

    gain: Array
    T: Array

    def constraints(self) -> dict[str, C.Interval]:
        # T is None inside a loop that holds one sample period for all its blocks (not a gain)
        return {"gain": C.unit(), **({} if self.T is None else {"T": C.positive()})}


class NavigationState(NamedTuple):
    """The predicted position ``p̂⁻(k)`` [m]."""

    north: Array
    east: Array
    down: Array


class NavigationOutputs(NamedTuple):
    """The corrected position ``p̂(k)`` [m]."""

    north: Array
    east: Array
    down: Array


@dataclasses.dataclass(frozen=True)
class Navigation:
    """Complementary position filter (no static configuration). ``step`` takes the measured
    vehicle output (any record with ``north, east, down, roll, pitch, yaw, u, v, w``)."""

    def params(self, gain: float = 0.05, *, T: float = 0.1, dtype=None) -> NavigationParams:
        dt = float_dtype(dtype)
        return C.validate(NavigationParams(jnp.asarray(gain, dt), jnp.asarray(T, dt)))

    def init(self, params: NavigationParams, y0: Any) -> NavigationState:
        z = jnp.zeros((), params.gain.dtype)
        return NavigationState(y0.north + z, y0.east + z, y0.down + z)

    def step(
        self, params: NavigationParams, state: NavigationState, m: Any
    ) -> tuple[NavigationState, NavigationOutputs]:
        K, T = params.gain, params.T
        nn = state.north + K * (m.north - state.north)
        ne = state.east + K * (m.east - state.east)
        nd = state.down + K * (m.down - state.down)
        vn, ve, vd = body_to_ned(rotation(m.roll, m.pitch, m.yaw), m.u, m.v, m.w)
        return NavigationState(nn + T * vn, ne + T * ve, nd + T * vd), NavigationOutputs(nn, ne, nd)
