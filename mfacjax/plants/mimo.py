"""A coupled two-input two-output nonlinear benchmark of the MIMO MFAC literature.

Source: the coupled MIMO example of the PFDL/FFDL-MFAC programs ``chap8_05_PFDL_MIMO_MFAC.m`` and
``chap8_06_FFDL_MIMO_MFAC.m`` of the Chinese textbook *System Identification and Adaptive Control —
MATLAB Simulation* (系统辨识与自适应控制MATLAB仿真, 3rd ed., ch. 8, on MFAC after Hou & Jin,
*Model Free Adaptive Control*, CRC 2013, ch. 4–5, and IEEE TNN 22(12):2173–2188, 2011), read from
the public copy in the GitHub repository ``inhowe/Matlab-Code``. Those programs also give the
references (:func:`mimo_reference`) and the controller gains used as defaults in
:meth:`mfacjax.controllers.mimo.MIMOMFAC.params`. The plant equations are read from that code,
index-shifted so that step ``k`` maps ``u(k)`` to ``y(k+1)``; they were not checked against the
printed book or paper (see docs/mimo.md).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array

from mfacjax import trig
from mfacjax._validate import float_dtype, numbers


class MIMOPlantState(NamedTuple):
    """``y(k)``, ``y(k−1)``, ``u(k−1)``; each shape (2,)."""

    y: Array
    y_prev: Array
    u_prev: Array


class MIMOPlantInputs(NamedTuple):
    """``u(k)`` applied input (2,), ``k`` step index, ``d(k)`` additive output disturbance (2,)."""

    u: Array
    k: Array
    d: Array


class CoupledParams(NamedTuple):
    """Coefficients of :class:`HouCoupled2x2` (source values in brackets), all shape ().

    a1 [0.8]: self-feedback ``−a1 sin y1(k)`` and ``−a1 y2(k)``.
    a2 [0.16]: ``−a2 y_i(k−1)``.
    g1 [1.7], g2 [2.0]: delayed own-input gains ``g_i u_i(k−1)``.
    c12 [−0.5], c21 [0.3]: linear parts of the cross couplings through ``u_j(k−1)``.
    """

    a1: Array
    a2: Array
    g1: Array
    g2: Array
    c12: Array
    c21: Array


@dataclasses.dataclass(frozen=True)
class HouCoupled2x2:
    """Coupled nonlinear 2 × 2 benchmark (Moore block)::

        y1(k+1) = −a1 sin y1(k) − a2 y1(k−1) + u1(k) + g1 u1(k−1)
                  + c12 u2(k−1) + u2(k−1) / (1 + u2(k−1)²)                      + d1(k)
        y2(k+1) = −a1 y2(k)     − a2 y2(k−1) + u2(k) + g2 u2(k−1)
                  + c21 u1(k−1) + u1(k−1) / (1 + u1(k−1)²)                      + d2(k)

    with ``a1 = 0.8, a2 = 0.16, g1 = 1.7, g2 = 2, c12 = −0.5, c21 = 0.3`` (source).

    Properties (docs/mimo.md):

    * Input gain: ``∂y(k+1)/∂u(k) = I`` everywhere — constant, positive and diagonal, so the
      sign and diagonal-dominance assumptions of MIMO MFAC hold for the pivot block.
      The coupling enters one step later, through ``u_j(k−1)``: the cross gains
      ``c12 + (1 − v²)/(1 + v²)² ∈ [−0.625, 0.5]`` and ``c21 + (1 − v²)/(1 + v²)² ∈ [0.175, 1.3]``.
    * Non-minimum phase: linearized about any operating point the transmission zeros are the
      roots of ``z² + 3.7 z + 3.4 − c̃12 c̃21`` with the cross gains above; for every value in
      their range both zeros lie outside the unit circle (at ``u = 0``: ``z ≈ −1.03, −2.67``;
      the diagonal alone has zeros at −1.7 and −2). An inverting (λ → 0, one-step deadbeat)
      controller would be unstable; MFAC's λ‖Δu‖² weight and the projection estimator are what
      keep it bounded — λ must not be driven to 0 by a tuner.
    * Poles at ``u = 0, y = 0``: ``z² + 0.8 z + 0.16`` (double at −0.4) for each channel: stable.
    """

    name: str = "hou_coupled_2x2"
    m: int = 2
    source: str = (
        "MIMO PFDL/FFDL-MFAC example (after Hou & Jin, Model Free Adaptive Control, CRC 2013, ch. 4-5) of "
        "'System Identification and Adaptive Control - MATLAB Simulation' (3rd ed.), ch. 8, "
        "chap8_05_PFDL_MIMO_MFAC.m / chap8_06_FFDL_MIMO_MFAC.m (GitHub inhowe/Matlab-Code)"
    )

    def params(
        self,
        a1: float = 0.8,
        a2: float = 0.16,
        g1: float = 1.7,
        g2: float = 2.0,
        c12: float = -0.5,
        c21: float = 0.3,
        dtype=None,
    ) -> CoupledParams:
        dt = float_dtype(dtype)
        return CoupledParams(*numbers(dt, a1=a1, a2=a2, g1=g1, g2=g2, c12=c12, c21=c21))

    def init(self, params: CoupledParams, y0: float | Array = 0.0) -> MIMOPlantState:
        """``y(0) = y0`` (0 by default), ``y(−1) = 0``, ``u(−1) = 0``."""
        z = jnp.zeros((2,), params.a1.dtype)
        return MIMOPlantState(y=z + y0, y_prev=z, u_prev=z)

    def output(self, params: CoupledParams, state: MIMOPlantState) -> Array:
        return state.y

    def step(
        self, params: CoupledParams, state: MIMOPlantState, inputs: MIMOPlantInputs
    ) -> tuple[MIMOPlantState, Array]:
        u, _k, d = inputs
        y, yp, up = state
        p = params
        sat = up / (1.0 + up * up)  # u_j(k−1) / (1 + u_j(k−1)²)
        y1 = -p.a1 * trig.sin(y[0]) - p.a2 * yp[0] + u[0] + p.g1 * up[0] + p.c12 * up[1] + sat[1]
        y2 = -p.a1 * y[1] - p.a2 * yp[1] + u[1] + p.g2 * up[1] + p.c21 * up[0] + sat[0]
        y_next = jnp.stack([y1, y2]) + d
        return MIMOPlantState(y=y_next, y_prev=y, u_prev=jnp.asarray(u, y.dtype)), y_next


def mimo_reference(steps: int) -> np.ndarray:
    """References ``y*(0…K)`` of the source (K = ``steps``), float64, shape (K+1, 2)::

        y1*(k) = 2 sin(k/50) + 5 cos(k/20),     y2*(k) = 5 sin(k/50) + 2 cos(k/20)

    Step ``k`` of a loop receives ``y*(k+1)``; ``y*(0)`` (= [5, 2]) is never used.
    """
    k = np.arange(steps + 1, dtype=np.float64)
    return np.stack(
        [2.0 * np.sin(k / 50.0) + 5.0 * np.cos(k / 20.0), 5.0 * np.sin(k / 50.0) + 2.0 * np.cos(k / 20.0)], axis=-1
    )
