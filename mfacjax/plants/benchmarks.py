"""Discrete-time SISO benchmark plants of the MFAC literature.

Every plant is a Moore block: ``params(...)`` builds validated traced parameters,
``init(params) -> state``, ``output(params, state) -> y(k)`` and
``step(params, state, PlantInputs) -> (state, y(k+1))``. States are tuples of scalars (the
native layout the time scan runs on). The additive disturbance ``d(k)`` of the data model
(docs/equations.md §1) enters the output update: ``y(k+1) = f(·) + d(k)``.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax import trig
from mfacjax._validate import float_dtype, numbers


class PlantInputs(NamedTuple):
    """``u(k)`` applied input, ``k`` integer step index, ``d(k)`` additive output disturbance."""

    u: Array
    k: Array
    d: Array


class PaperBenchmarkParams(NamedTuple):
    """``a(k) = a_bias + a_amp · sin(2πk / a_period)``; paper: 1, 1, 1500 (a_period in steps)."""

    a_bias: Array
    a_amp: Array
    a_period: Array

    def constraints(self) -> dict[str, C.Interval]:
        return {"a_bias": C.Interval(), "a_amp": C.Interval(), "a_period": C.positive()}


class PaperBenchmarkState(NamedTuple):
    """``y(k)``, shape ()."""

    y: Array


@dataclasses.dataclass(frozen=True)
class PaperBenchmark:
    """The paper's nonlinear benchmark (docs/equations.md §6, paper 4.1, after Hou & Jin):

        y(k+1) = y(k) / (1 + y(k)²) + u(k)² + a(k) u(k),   a(k) = 1 + sin(2πk/1500)

    ``∂y(k+1)/∂u(k) = 2u + a(k)``: the sign of the input gain flips when ``u < −a(k)/2``, and
    ``a(k)`` falls to 0 near ``k = 1125``, so runs much longer than ~700 steps lose the MFAC
    assumptions (quasi-linearity) and are expected to fail (flagged by the loop's guard).
    """

    name: str = "paper"

    def params(
        self, a_bias: float = 1.0, a_amp: float = 1.0, a_period: float = 1500.0, dtype=None
    ) -> PaperBenchmarkParams:
        """Validated parameters: ``a_bias``, ``a_amp`` finite, ``a_period > 0``."""
        p = PaperBenchmarkParams(*numbers(float_dtype(dtype), a_bias=a_bias, a_amp=a_amp, a_period=a_period))
        return C.validate(p)

    def init(self, params: PaperBenchmarkParams, y0: float | Array = 0.0) -> PaperBenchmarkState:
        return PaperBenchmarkState(y=jnp.zeros((), params.a_bias.dtype) + y0)

    def output(self, params: PaperBenchmarkParams, state: PaperBenchmarkState) -> Array:
        return state.y

    def step(
        self, params: PaperBenchmarkParams, state: PaperBenchmarkState, inputs: PlantInputs
    ) -> tuple[PaperBenchmarkState, Array]:
        y = state.y
        u, k, d = inputs
        a = params.a_bias + params.a_amp * trig.sin(2.0 * jnp.pi * k.astype(y.dtype) / params.a_period)
        y_next = y / (1.0 + y * y) + u * u + a * u + d
        return PaperBenchmarkState(y=y_next), y_next


class HouSwitchedParams(NamedTuple):
    """``k_switch``: step after which the second structure is active (Hou & Jin: 500)."""

    k_switch: Array

    def constraints(self) -> dict[str, C.Interval]:
        return {"k_switch": C.positive()}


class HouSwitchedState(NamedTuple):
    """``y(k)``, ``y(k−1)``, ``y(k−2)``, ``u(k−1)``, shape () each."""

    y: Array
    y1: Array
    y2: Array
    u1: Array


@dataclasses.dataclass(frozen=True)
class HouSwitched:
    """Hou & Jin's switched nonlinear plant (CFDL-MFAC example, IEEE TNN 2011, Example 1):

        y(k+1) = y(k)/(1 + y(k)²) + u(k)³                                           k ≤ 500
        y(k+1) = [y(k) y(k−1) y(k−2) u(k−1) (y(k−2) − 1) + a(k) u(k)]
                 / (1 + y(k−1)² + y(k−2)²),          a(k) = round(k/500)            k > 500

    Both structure and order change at the switch; a classic test of MFAC's model-freeness.
    ``round`` is MATLAB's (halves away from zero), as in the authors' MATLAB simulations:
    ``a(1250) = round(2.5) = 3`` (``jnp.round`` would give 2, half to even).
    """

    name: str = "hou_switched"

    def params(self, k_switch: float = 500.0, dtype=None) -> HouSwitchedParams:
        return C.validate(HouSwitchedParams(k_switch=jnp.asarray(k_switch, dtype=float_dtype(dtype))))

    def init(self, params: HouSwitchedParams, y0: float | Array = 0.0) -> HouSwitchedState:
        zero = jnp.zeros((), params.k_switch.dtype)
        return HouSwitchedState(y=zero + y0, y1=zero, y2=zero, u1=zero)

    def output(self, params: HouSwitchedParams, state: HouSwitchedState) -> Array:
        return state.y

    def step(
        self, params: HouSwitchedParams, state: HouSwitchedState, inputs: PlantInputs
    ) -> tuple[HouSwitchedState, Array]:
        y0, y1, y2, u1 = state
        u, k, d = inputs
        first = y0 / (1.0 + y0 * y0) + u * u * u
        kk = k.astype(y0.dtype)
        a = jnp.floor(kk / params.k_switch + 0.5)  # MATLAB round for k ≥ 0
        second = (y0 * y1 * y2 * u1 * (y2 - 1.0) + a * u) / (1.0 + y1 * y1 + y2 * y2)
        y_next = jnp.where(kk <= params.k_switch, first, second) + d
        return HouSwitchedState(y=y_next, y1=y0, y2=y1, u1=u), y_next


