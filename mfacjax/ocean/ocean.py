"""The ocean block: current + waves + sensor noise, all drawn from one key.

Loop step::

    s_ocean, fluid = ocean.step(p_ocean, s_ocean, OceanInputs(k, north, east, down))
    s_v, y = vehicle.step(p_v, s_v, AUVInputs.with_fluid(δr, δs, n, fluid))
    y_meas = ocean.measure(p_ocean, s_ocean, k, y)

``fluid`` holds the NED fluid velocity (current + wave orbital velocity) and acceleration (wave
orbital acceleration; the current's Gauss–Markov drift is too slow to count) at the vehicle, at
time ``t = k T``, and the position-dependent yaw moment ``N_d`` there
(:mod:`mfacjax.ocean.yaw_moment`; 0 by default), which ``AUVInputs.with_fluid`` hands to the
vehicle as its external moment. One key is one ocean: ``init(params, key)`` splits it into the current, the wave
realisation and the sensor-noise streams.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from mfacjax import rng
from mfacjax.ocean.current import Current, CurrentParams, CurrentState
from mfacjax.ocean.sensors import SensorParams, Sensors
from mfacjax.ocean.waves import WaveParams, Waves, WaveState
from mfacjax.ocean.yaw_moment import YawMomentParams, yaw_moment, yaw_moment_params


class OceanParams(NamedTuple):
    current: CurrentParams
    waves: WaveParams
    sensors: SensorParams
    yaw_moment: YawMomentParams


class OceanState(NamedTuple):
    current: CurrentState
    waves: WaveState
    sensors: rng.Stream  # per-step stream of the sensor noise


class OceanInputs(NamedTuple):
    """Step index ``k`` and the vehicle's NED position (``down`` = depth, m)."""

    k: Array
    north: Array
    east: Array
    down: Array


class FluidAtVehicle(NamedTuple):
    """NED fluid velocity (vn, ve, vd) [m/s] and acceleration (an, ae, ad) [m/s²] at the vehicle,
    the wave elevation above it [m] and the position-dependent yaw moment N_d [N·m]."""

    vn: Array
    ve: Array
    vd: Array
    an: Array
    ae: Array
    ad: Array
    elevation: Array
    yaw_moment: Array


@dataclasses.dataclass(frozen=True)
class Ocean:
    """Static configuration: which parts are on, wave components, spectrum and band layout
    (:class:`~mfacjax.ocean.waves.Waves`), varying current. :data:`REFERENCE_OCEAN` is the wave
    field of the accuracy reference (64 equal-width bands; docs/vehicle.md)."""

    current: bool = True
    waves: bool = True
    noise: bool = True
    n_waves: int = 64
    spectrum: str = "pm"
    varying_current: bool = False
    wave_bands: str = "uniform"

    def _parts(self):
        return Current(varying=self.varying_current), Waves(self.n_waves, self.spectrum, self.wave_bands), Sensors()

    def params(self, *, current_speed=0.2, hs=0.5, tp=3.5, sample_time=0.1, current=None, waves=None,
               sensors=None, yaw_moment=None, dtype=None) -> OceanParams:
        """Sea state 2 / Lv.2 defaults: current 0.2 m/s, H_s 0.5 m, T_p 3.5 s, no yaw moment.
        ``current``, ``waves``, ``sensors``, ``yaw_moment``: dicts of keyword arguments of the
        parts' ``params`` (:func:`~mfacjax.ocean.yaw_moment.yaw_moment_params`)."""
        c, w, s = self._parts()
        return OceanParams(
            c.params(current_speed, sample_time=sample_time, dtype=dtype, **(current or {})),
            w.params(hs, tp, sample_time=sample_time, dtype=dtype, **(waves or {})),
            s.params(dtype=dtype, **(sensors or {})),
            yaw_moment_params(dtype=dtype, **(yaw_moment or {})),
        )

    def init(self, params: OceanParams, key: Array) -> OceanState:
        c, w, _ = self._parts()
        kc, kw, ks = jax.random.split(key, 3)
        return OceanState(c.init(params.current, kc), w.init(params.waves, kw), rng.stream(ks))

    def step(self, params: OceanParams, state: OceanState, inputs: OceanInputs):
        c, w, _ = self._parts()
        k, north, east, down = inputs
        dt = params.waves.hs.dtype
        zero = jnp.zeros((), dt)
        cs, (cn, ce, cd) = c.step(params.current, state.current, k)
        if not self.current:
            cn, ce, cd = zero, zero, zero
        if self.waves:
            t = jnp.asarray(k, dt) * params.waves.sample_time
            wk = w.kinematics(params.waves, state.waves, t, north, east, down)
        else:
            wk = (zero,) * 7
        fluid = FluidAtVehicle(cn + wk[1], ce + wk[2], cd + wk[3], wk[4], wk[5], wk[6], wk[0],
                               yaw_moment(params.yaw_moment, north, east))
        return state._replace(current=cs), fluid

    def measure(self, params: OceanParams, state: OceanState, k: Array, y):
        if not self.noise:
            return y
        return Sensors().measure(params.sensors, state.sensors, k, y)


#: The ocean of the accuracy reference (docs/vehicle.md): 64 wave components in equal-width bands.
REFERENCE_OCEAN = Ocean(n_waves=64, wave_bands="uniform")
