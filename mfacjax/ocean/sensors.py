"""White Gaussian sensor noise on what the vehicle's sensors see.

``y_meas = y + σ · N(0, 1)`` per channel, independent: channel ``i`` at step ``k`` is draw ``i`` of
width 12 of the ocean's sensor stream (:func:`mfacjax.rng.normal`): position N, E [m] (σ_position), depth [m] (σ_depth),
attitude φ, θ, ψ [rad] (σ_attitude), rates p, q, r [rad/s] (σ_rate), body velocities u, v, w [m/s] (σ_velocity, a DVL).
Defaults: 0.5 m, 0.05 m, 0.2°, 0.1°/s, 0.01 m/s. Speed and actuator states pass through unchanged.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax import rng
from mfacjax._validate import float_dtype


class SensorParams(NamedTuple):
    sigma_position: Array
    sigma_depth: Array
    sigma_attitude: Array
    sigma_rate: Array
    sigma_velocity: Array

    def constraints(self):
        return {f: C.nonnegative() for f in self._fields}


@dataclasses.dataclass(frozen=True)
class Sensors:
    """``measure(params, stream, k, y) -> y_meas`` for a vehicle output ``y`` (an ``AUVOutput``)."""

    def params(self, sigma_position=0.5, sigma_depth=0.05, sigma_attitude=math.radians(0.2),
               sigma_rate=math.radians(0.1), sigma_velocity=0.01, dtype=None) -> SensorParams:
        dt = float_dtype(dtype)
        return C.validate(SensorParams(*(jnp.asarray(v, dt) for v in (sigma_position, sigma_depth, sigma_attitude,
                                                                      sigma_rate, sigma_velocity))))

    def measure(self, params: SensorParams, stream: rng.Stream, k: Array, y):
        dt = params.sigma_depth.dtype
        z = rng.normals(stream, k, 12, dt)
        sp, sd, sa, sr, sv = params
        sig = (sp, sp, sd, sa, sa, sa, sv, sv, sv, sr, sr, sr)
        noisy = [getattr(y, f) + s * z[i] for i, (f, s) in enumerate(zip(y._fields[:12], sig))]
        return y._replace(**dict(zip(y._fields[:12], noisy)))
