"""Discrete-time SISO benchmark plants of the MFAC literature.

Every plant follows the component protocol: ``params(...)`` builds traced parameters,
``init(params) -> PlantState`` and ``step(params, state, PlantInputs) -> (state, y(k+1))``, with
``output(state) -> y(k)``. The state is one array ``x`` of shape (n,) (one carry leaf).
The additive disturbance ``d(k)`` of the data model (SPEC §1) enters the output update:
``y(k+1) = f(·) + d(k)``.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax._validate import float_dtype


class PlantState(NamedTuple):
    """Plant memory, shape (n,); ``x[0]`` is always the current output ``y(k)``."""

    x: Array


class PlantInputs(NamedTuple):
    """``u(k)`` applied input, ``k`` integer step index, ``d(k)`` additive output disturbance."""

    u: Array
    k: Array
    d: Array


class PaperBenchmarkParams(NamedTuple):
    """``a(k) = a_bias + a_amp · sin(2πk / a_period)``; paper: 1, 1, 1500."""

    a_bias: Array
    a_amp: Array
    a_period: Array


@dataclasses.dataclass(frozen=True)
class PaperBenchmark:
    """The paper's nonlinear benchmark (SPEC §6, paper 4.1, after Hou & Jin):

        y(k+1) = y(k) / (1 + y(k)²) + u(k)² + a(k) u(k),   a(k) = 1 + sin(2πk/1500)

    ``∂y(k+1)/∂u(k) = 2u + a(k)``: the sign of the input gain flips when ``u < −a(k)/2``, and
    ``a(k)`` falls to 0 near ``k = 1125``, so runs much longer than ~700 steps lose the MFAC
    assumptions (quasi-linearity, Assumption 4) and are expected to diverge (flagged by ``sim``).
    """

    name: str = "paper"
    n_state: int = 1

    def params(self, a_bias: float = 1.0, a_amp: float = 1.0, a_period: float = 1500.0, dtype=None) -> PaperBenchmarkParams:
        return PaperBenchmarkParams(*(jnp.asarray(v, dtype=float_dtype(dtype)) for v in (a_bias, a_amp, a_period)))

    def init(self, params: PaperBenchmarkParams, y0: float | Array = 0.0) -> PlantState:
        return PlantState(x=jnp.zeros((1,), params.a_bias.dtype) + y0)

    def output(self, state: PlantState) -> Array:
        return state.x[0]

    def step(self, params: PaperBenchmarkParams, state: PlantState, inputs: PlantInputs) -> tuple[PlantState, Array]:
        y = state.x[0]
        u, k, d = inputs
        a = params.a_bias + params.a_amp * jnp.sin(2.0 * jnp.pi * k / params.a_period)
        y_next = y / (1.0 + y * y) + u * u + a * u + d
        return PlantState(x=y_next[None]), y_next


class HouSwitchedParams(NamedTuple):
    """``k_switch``: step after which the second structure is active (Hou & Jin: 500)."""

    k_switch: Array


@dataclasses.dataclass(frozen=True)
class HouSwitched:
    """Hou & Jin's switched nonlinear plant (CFDL-MFAC example, IEEE TNN 2011, Example 1):

        y(k+1) = y(k)/(1 + y(k)²) + u(k)³                                           k ≤ 500
        y(k+1) = [y(k) y(k−1) y(k−2) u(k−1) (y(k−2) − 1) + a(k) u(k)]
                 / (1 + y(k−1)² + y(k−2)²),          a(k) = round(k/500)            k > 500

    Both structure and order change at the switch; a classic test of MFAC's model-freeness.
    State ``x = [y(k), y(k−1), y(k−2), u(k−1)]``.
    """

    name: str = "hou_switched"
    n_state: int = 4

    def params(self, k_switch: float = 500.0, dtype=None) -> HouSwitchedParams:
        return HouSwitchedParams(k_switch=jnp.asarray(k_switch, dtype=float_dtype(dtype)))

    def init(self, params: HouSwitchedParams, y0: float | Array = 0.0) -> PlantState:
        return PlantState(x=jnp.zeros((4,), params.k_switch.dtype).at[0].set(y0))

    def output(self, state: PlantState) -> Array:
        return state.x[0]

    def step(self, params: HouSwitchedParams, state: HouSwitchedParams, inputs: PlantInputs) -> tuple[PlantState, Array]:
        y0, y1, y2, u1 = state.x[0], state.x[1], state.x[2], state.x[3]
        u, k, d = inputs
        first = y0 / (1.0 + y0 * y0) + u * u * u
        a = jnp.round(k / params.k_switch)
        second = (y0 * y1 * y2 * u1 * (y2 - 1.0) + a * u) / (1.0 + y1 * y1 + y2 * y2)
        y_next = jnp.where(k <= params.k_switch, first, second) + d
        return PlantState(x=jnp.stack([y_next, y0, y1, u])), y_next
