"""Ocean current in the NED frame.

Horizontal current of speed ``V_c`` [m/s] towards the direction ``β_c`` [rad, from north, clockwise]:
``v_c = (V_c cos β_c, V_c sin β_c, 0)`` (NED). The direction is drawn per seed, uniform on
``[0, 2π)`` (unless given); the speed is ``speed`` (0.2 m/s default).

Optional first-order Gauss–Markov variation about the drawn values (``varying=True``), integrated
by Euler–Maruyama at the sample period ``T``::

    V̇_c = −μ_V (V_c − V̄_c) + w_V,      β̇_c = −μ_β (β_c − β̄_c) + w_β,

``w`` white with intensities ``σ_V``, ``σ_β`` (per-step increments ``σ √T · N(0, 1)``), each clipped
to ``[V_min, V_max]`` and ``β̄_c ± β_max``. One key is one current: the increments of step ``k`` are draws
0 (speed) and 1 (direction) of width 2 of its per-step stream (:func:`mfacjax.rng.normal`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax import rng
from mfacjax._validate import check_order, float_dtype
from mfacjax.trig import sincos


class CurrentParams(NamedTuple):
    """speed [m/s]; mu_speed, mu_dir [1/s]; sigma_speed [m/s/√s], sigma_dir [rad/√s];
    speed_min, speed_max [m/s]; dir_max [rad] (largest deviation from the drawn direction);
    sample_time [s]."""

    speed: Array
    mu_speed: Array
    sigma_speed: Array
    speed_min: Array
    speed_max: Array
    mu_dir: Array
    sigma_dir: Array
    dir_max: Array
    sample_time: Array

    def constraints(self):
        nn = C.nonnegative()
        return {"speed": nn, "mu_speed": nn, "sigma_speed": nn, "speed_min": nn, "speed_max": nn,
                "mu_dir": nn, "sigma_dir": nn, "dir_max": nn, "sample_time": C.positive()}


class CurrentState(NamedTuple):
    stream: rng.Stream  # per-step stream of the Gauss–Markov increments (width 2: speed, direction)
    speed: Array
    direction: Array
    mean_speed: Array
    mean_direction: Array


@dataclasses.dataclass(frozen=True)
class Current:
    """NED current block: ``init(params, key)``, ``step(params, state, k) -> (state, (vn, ve, vd))``."""

    varying: bool = False
    random_direction: bool = True

    def params(self, speed=0.2, *, mu_speed=0.01, sigma_speed=0.005, speed_min=0.0, speed_max=0.5,
               mu_dir=0.01, sigma_dir=0.002, dir_max=math.radians(30.0), sample_time=0.1, dtype=None) -> CurrentParams:
        dt = float_dtype(dtype)
        p = CurrentParams(*(jnp.asarray(v, dt) for v in (speed, mu_speed, sigma_speed, speed_min, speed_max,
                                                          mu_dir, sigma_dir, dir_max, sample_time)))
        check_order("speed_min", speed_min, "speed_max", speed_max)
        return C.validate(p)

    def init(self, params: CurrentParams, key: Array, direction: Array | float | None = None) -> CurrentState:
        dt = params.speed.dtype
        k_dir, k_run = jax.random.split(key)
        if direction is None:
            if self.random_direction:
                direction = jax.random.uniform(k_dir, (), dt, 0.0, 2.0 * math.pi)
            else:
                direction = 0.0
        direction = jnp.asarray(direction, dt)
        return CurrentState(rng.stream(k_run), params.speed, direction, params.speed, direction)

    def velocity(self, state: CurrentState):
        s, c = sincos(state.direction)
        return state.speed * c, state.speed * s, jnp.zeros_like(state.speed)

    def step(self, params: CurrentParams, state: CurrentState, k: Array):
        if self.varying:
            z = rng.normals(state.stream, k, 2, state.speed.dtype)
            T = params.sample_time
            sq = jnp.sqrt(T)
            V = state.speed + T * (-params.mu_speed * (state.speed - state.mean_speed)) + params.sigma_speed * sq * z[0]
            V = jnp.clip(V, params.speed_min, params.speed_max)
            b = (
                state.direction
                + T * (-params.mu_dir * (state.direction - state.mean_direction))
                + params.sigma_dir * sq * z[1]
            )
            b = jnp.clip(b, state.mean_direction - params.dir_max, state.mean_direction + params.dir_max)
            state = state._replace(speed=V, direction=b)
        return state, self.velocity(state)
