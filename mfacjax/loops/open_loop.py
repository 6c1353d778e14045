"""The open-loop vehicle in its ocean: a loop of the protocol, run by :mod:`mfacjax.sim`.

Step ``k`` (the causal order of the ocean's loop step, :mod:`mfacjax.ocean.ocean`)::

    s_o, fluid = ocean.step(p_o, s_o, OceanInputs(k, N, E, D))        # fluid at the vehicle, t = kT
    s_c, cmd   = schedule.command(p_c, s_c, y(k), x_k)                # commands (δr, δs, n)
    s_v, y     = vehicle.step(p_v, s_v, AUVInputs.with_fluid(*cmd, fluid))

The commands come from the per-step inputs ``xs`` (:class:`OpenLoopInputs`: ``k``, rudder, stern
plane, shaft speed), possibly rewritten by a ``schedule`` — a small block of the state, e.g.
:class:`ZigZag`, which switches the rudder on the heading. ``OpenLoop.init(params, key)`` starts
the vehicle at ``params.initial`` (an :class:`~mfacjax.plants.auv.AUVState`, traced) and draws
the ocean from ``key`` (one key, one ocean). Run it with :func:`mfacjax.sim.rollout` (one run) or
:func:`mfacjax.sim.simulate` (a batch of seeds).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax._validate import float_dtype
from mfacjax.geometry import ned_to_body, rotation
from mfacjax.ocean import FluidAtVehicle, Ocean, OceanInputs, OceanParams, OceanState
from mfacjax.plants.auv import AUV, AUVInputs, AUVOutput, AUVParams, AUVState


class OpenLoopInputs(NamedTuple):
    """Per step ``k``: the step index and the commanded rudder, stern plane [rad], shaft speed [rpm]."""

    k: Array
    rudder: Array
    stern: Array
    rpm: Array


class OpenLoopParams(NamedTuple):
    vehicle: AUVParams
    ocean: OceanParams
    initial: AUVState
    schedule: Any = None


class OpenLoopState(NamedTuple):
    vehicle: AUVState
    ocean: OceanState
    schedule: Any = None


class OpenLoopOutputs(NamedTuple):
    """Step ``k``: ``t = (k+1) T`` and the vehicle output ``y(k+1)``; the commands applied over the
    sample; the fluid at the vehicle during it; the body velocity through the water
    ``(u_r, v_r, w_r)`` of ``y(k+1)`` relative to that fluid."""

    t: Array
    y: AUVOutput
    rudder_cmd: Array
    stern_cmd: Array
    rpm_cmd: Array
    fluid: FluidAtVehicle
    ur: Array
    vr: Array
    wr: Array


class ZigZagParams(NamedTuple):
    """rudder [rad] (the first deflection, to starboard if positive), heading [rad] (the check
    angle of heading change), k_execute (the step of the first rudder execute)."""

    rudder: Array
    heading: Array
    k_execute: Array


class ZigZagState(NamedTuple):
    sign: Array      # +1: rudder to +δ, −1: to −δ
    psi0: Array      # heading at the execute


@dataclasses.dataclass(frozen=True)
class ZigZag:
    """Zig-zag δ/ψ schedule: zero rudder before ``k_execute``; then ``+δ`` until the heading has
    changed by ``+ψ`` from its value at the execute, then ``−δ`` until ``−ψ``, and so on. Stern
    plane and shaft speed come from the inputs."""

    def params(self, rudder, heading, k_execute, dtype=None) -> ZigZagParams:
        dt = float_dtype(dtype)
        return ZigZagParams(jnp.asarray(rudder, dt), jnp.asarray(heading, dt), jnp.asarray(k_execute, jnp.int32))

    def init(self, params: ZigZagParams) -> ZigZagState:
        dt = params.rudder.dtype
        return ZigZagState(jnp.ones((), dt), jnp.zeros((), dt))

    def command(self, params: ZigZagParams, state: ZigZagState, y: AUVOutput, x: OpenLoopInputs):
        k = x.k
        active = k >= params.k_execute
        psi0 = jnp.where(k == params.k_execute, y.yaw, state.psi0)
        dpsi = y.yaw - psi0
        sign = jnp.where(active & (state.sign > 0) & (dpsi >= params.heading), -1.0, state.sign)
        sign = jnp.where(active & (sign < 0) & (dpsi <= -params.heading), 1.0, sign)
        rudder = jnp.where(active, sign * params.rudder, 0.0)
        return ZigZagState(sign, psi0), (rudder, x.stern, x.rpm)


@dataclasses.dataclass(frozen=True)
class OpenLoop:
    """Vehicle + ocean, commands from the inputs (or a ``schedule`` of the state)."""

    vehicle: AUV = AUV()
    ocean: Ocean = Ocean(current=False, waves=False, noise=False)
    schedule: Any = None

    def params(self, vehicle: AUVParams, ocean: OceanParams, initial: AUVState | None = None,
               schedule: Any = None) -> OpenLoopParams:
        if initial is None:
            initial = self.vehicle.init(vehicle)
        if (schedule is None) != (self.schedule is None):
            raise ValueError("schedule params must be given exactly when the loop has a schedule")
        return OpenLoopParams(vehicle, ocean, initial, schedule)

    def inputs(self, rudder, stern, rpm, dtype=None) -> OpenLoopInputs:
        """Per-step command arrays (length K) as the loop's ``xs``."""
        rudder, stern, rpm = (jnp.asarray(a, dtype) for a in (rudder, stern, rpm))
        return OpenLoopInputs(jnp.arange(rudder.shape[0], dtype=jnp.int32), rudder, stern, rpm)

    def init(self, params: OpenLoopParams, key: Array) -> OpenLoopState:
        sched = None if self.schedule is None else self.schedule.init(params.schedule)
        return OpenLoopState(params.initial, self.ocean.init(params.ocean, key), sched)

    def step(self, params: OpenLoopParams, state: OpenLoopState, x: OpenLoopInputs):
        pv = params.vehicle
        s = state.vehicle
        so, fluid = self.ocean.step(params.ocean, state.ocean, OceanInputs(x.k, s.north, s.east, s.down))
        if self.schedule is None:
            sc, cmd = None, (x.rudder, x.stern, x.rpm)
        else:
            sc, cmd = self.schedule.command(params.schedule, state.schedule, self.vehicle.output(pv, s), x)
        s, y = self.vehicle.step(pv, s, AUVInputs.with_fluid(*cmd, fluid))
        ur, vr, wr = _to_body(y, fluid)
        dt = pv.mass.dtype
        t = (jnp.asarray(x.k, dt) + 1.0) * pv.sample_time
        out = OpenLoopOutputs(t, y, *(jnp.asarray(c, dt) for c in cmd), fluid, y.u - ur, y.v - vr, y.w - wr)
        return OpenLoopState(s, so, sc), out


def _to_body(y: AUVOutput, f: FluidAtVehicle):
    """The fluid velocity ``Rᵀ(φ, θ, ψ) v_f`` in body axes at the attitude of ``y``."""
    return ned_to_body(rotation(y.roll, y.pitch, y.yaw), f.vn, f.ve, f.vd)
