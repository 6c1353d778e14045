"""3-D line-of-sight guidance along a waypoint path: a block of the protocol (docs/autopilot.md §1).

The path is the polyline through waypoints ``p_0 … p_{M−1}`` (NED, ``down`` = depth). Segment
``i`` runs from ``p_i`` to ``p_{i+1}``; its horizontal path angle and flight-path angle are

    π_h = atan2(E_{i+1} − E_i, N_{i+1} − N_i),     γ_p = atan2(D_i − D_{i+1}, L_i)   (L_i: horizontal length)

(``γ_p > 0`` climbs). From the vehicle's measured position the along-track distance ``s``, the
horizontal cross-track error ``y_e`` (positive to starboard of the path) and the vertical-track
error ``z_e`` (positive below the path) are

    s   =  (N − N_i) cos π_h + (E − E_i) sin π_h
    y_e = −(N − N_i) sin π_h + (E − E_i) cos π_h
    z_e =   D − (D_i + (s / L_i)(D_{i+1} − D_i))

Heading reference (Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed.,
2021, ch. 12), look-ahead ``Δ_h``:

* ``"los"``:  ψ_R = π_h − atan(y_e / Δ_h)          — points at the path point ``Δ_h`` ahead of ``s``.
* ``"ilos"`` (Børhaug, Pavlov & Pettersen, CDC 2008; Fossen 2021 §12.4):
  ψ_R = π_h − atan((y_e + κ y_int) / Δ_h),   ẏ_int = Δ_h y_e / (Δ_h² + (y_e + κ y_int)²).
* ``"alos"`` (Fossen, Pettersen & Galeazzi 2015 / Fossen 2021 §12.4; 3-D: Fossen & Aguiar,
  Automatica 2024): ψ_R = π_h − β̂ − atan(y_e / Δ_h),   β̂̇ = γ_h Δ_h y_e / √(Δ_h² + y_e²),
  β̂ projected onto ``[−β_max, β_max]`` (``α̂`` onto ``[−α_max, α_max]``).

The pitch reference is the vertical-plane counterpart (look-ahead ``Δ_v``), with the same mode:
``θ_R = γ_p + atan(z_e / Δ_v)`` (LOS), ``γ_p + atan((z_e + κ_v z_int)/Δ_v)`` (ILOS) or
``γ_p + α̂ + atan(z_e/Δ_v)`` (ALOS; α̂ the vertical crab, i.e. the angle of attack the pitch loop
must hold), clipped to ``±θ_max``. The integral/adaptive states are integrated by forward Euler
with the sample time ``T``.

Waypoint switching (Fossen 2021 §12.3, acceptance radius ``R``): the segment index — an ``int32``
in the scan state — advances when ``s ≥ L_i − R`` (the vehicle is within ``R`` of the end of the
segment, measured along it; a vehicle that misses the radius circle still switches). The
horizontal integral state is reset at a switch (the crab angle depends on the new course); the
vertical one is kept. On the last segment the path is *complete* once ``s ≥ L_last − R``; the
guidance then keeps steering along the extension of the last segment.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax._validate import float_dtype
from mfacjax.angles import wrap_pi
from mfacjax.guidance.paths import waypoints as _check_waypoints

MODES = ("los", "ilos", "alos")


class LOSParams(NamedTuple):
    """waypoints (M, 3) NED [m]; lookahead Δ_h, lookahead_v Δ_v [m]; kappa κ, kappa_v κ_v (ILOS,
    ≥ 0); gamma γ_h, gamma_v γ_v (ALOS adaptation gains [1/(m s)], ≥ 0); crab_max β_max [rad]
    (ALOS projection, horizontal), crab_max_v (vertical); acceptance R [m]; pitch_max θ_max [rad]; T sample time [s]."""

    waypoints: Array
    lookahead: Array
    lookahead_v: Array
    kappa: Array
    kappa_v: Array
    gamma: Array
    gamma_v: Array
    crab_max: Array
    crab_max_v: Array
    acceptance: Array
    pitch_max: Array
    T: Array

    def constraints(self) -> dict[str, C.Interval]:
        nn, pos = C.nonnegative(), C.positive()
        return {"lookahead": pos, "lookahead_v": pos, "kappa": nn, "kappa_v": nn, "gamma": nn, "gamma_v": nn,
                "crab_max": C.Interval(0.0, math.pi / 2), "crab_max_v": C.Interval(0.0, math.pi / 2), "acceptance": pos,
                "pitch_max": C.Interval(0.0, math.pi / 2), **({} if self.T is None else {"T": pos})}


class LOSState(NamedTuple):
    segment: Array  # int32 index i of the active segment p_i → p_{i+1}
    y_int: Array    # ILOS integral state [m], or ALOS β̂ [rad]
    z_int: Array    # vertical counterpart (z_int [m] or α̂ [rad])
    done: Array     # bool: the final waypoint has been reached


class LOSInputs(NamedTuple):
    """The vehicle's (measured) NED position [m]."""

    north: Array
    east: Array
    down: Array


class LOSOutputs(NamedTuple):
    psi_ref: Array         # ψ_R in (−π, π] [rad]
    theta_ref: Array       # θ_R [rad]
    cross_track: Array     # y_e [m]
    vertical_track: Array  # z_e [m]
    along_track: Array     # s on the active segment [m]
    path_angle: Array      # π_h [rad]
    flight_path_angle: Array  # γ_p [rad]
    segment: Array         # int32 active segment (after switching)
    done: Array            # bool


@dataclasses.dataclass(frozen=True)
class LOS:
    """Line-of-sight guidance block (static: ``mode`` in ``("los", "ilos", "alos")``)."""

    mode: str = "alos"

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")

    def params(self, waypoints, *, lookahead: float = 20.0, lookahead_v: float = 20.0, kappa: float = 1.0,
               kappa_v: float = 1.0, gamma: float = 1e-3, gamma_v: float = 1e-3, crab_max: float = math.radians(15.0),
               crab_max_v: float = math.radians(5.0), acceptance: float = 10.0, pitch_max: float = math.radians(20.0), T: float = 0.1, dtype=None) -> LOSParams:
        """Validated parameters (``ValueError`` naming the field and its range)."""
        dt = float_dtype(dtype)
        wp = jnp.asarray(_check_waypoints(waypoints), dt)
        vals = (lookahead, lookahead_v, kappa, kappa_v, gamma, gamma_v, crab_max, crab_max_v, acceptance, pitch_max, T)
        return C.validate(LOSParams(wp, *(jnp.asarray(v, dt) for v in vals)))

    def init(self, params: LOSParams) -> LOSState:
        z = jnp.zeros((), params.lookahead.dtype)
        return LOSState(segment=jnp.int32(0), y_int=z, z_int=z, done=jnp.zeros((), bool))

    @staticmethod
    def geometry(params: LOSParams, segment: Array, inputs: LOSInputs):
        """``(s, y_e, z_e, π_h, γ_p, L)`` of segment ``segment`` at the position ``inputs``."""
        wp = params.waypoints
        a, b = wp[segment], wp[segment + 1]
        dn, de, dd = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        L = jnp.sqrt(dn * dn + de * de)
        pi_h = jnp.arctan2(de, dn)
        gamma_p = jnp.arctan2(-dd, L)
        c, s_ = dn / L, de / L
        xn, xe = inputs.north - a[0], inputs.east - a[1]
        s = xn * c + xe * s_
        y_e = -xn * s_ + xe * c
        z_e = inputs.down - (a[2] + (s / L) * dd)
        return s, y_e, z_e, pi_h, gamma_p, L

    def step(self, params: LOSParams, state: LOSState, inputs: LOSInputs) -> tuple[LOSState, LOSOutputs]:
        last = params.waypoints.shape[0] - 2
        s, _, _, _, _, L = self.geometry(params, state.segment, inputs)
        reached = s >= L - params.acceptance
        switch = reached & (state.segment < last)
        seg = jnp.where(switch, state.segment + 1, state.segment).astype(jnp.int32)
        done = state.done | (reached & (state.segment == last))
        y_int = jnp.where(switch, jnp.zeros_like(state.y_int), state.y_int)
        z_int = state.z_int
        s, y_e, z_e, pi_h, gamma_p, L = self.geometry(params, seg, inputs)
        D, Dv, T = params.lookahead, params.lookahead_v, params.T
        if self.mode == "los":
            psi = pi_h - jnp.arctan(y_e / D)
            theta = gamma_p + jnp.arctan(z_e / Dv)
        elif self.mode == "ilos":
            ye_i = y_e + params.kappa * y_int
            ze_i = z_e + params.kappa_v * z_int
            psi = pi_h - jnp.arctan(ye_i / D)
            theta = gamma_p + jnp.arctan(ze_i / Dv)
            y_int = y_int + T * D * y_e / (D * D + ye_i * ye_i)
            z_int = z_int + T * Dv * z_e / (Dv * Dv + ze_i * ze_i)
        else:
            psi = pi_h - y_int - jnp.arctan(y_e / D)
            theta = gamma_p + z_int + jnp.arctan(z_e / Dv)
            y_int = jnp.clip(y_int + T * params.gamma * D * y_e / jnp.sqrt(D * D + y_e * y_e), -params.crab_max, params.crab_max)
            z_int = jnp.clip(z_int + T * params.gamma_v * Dv * z_e / jnp.sqrt(Dv * Dv + z_e * z_e), -params.crab_max_v, params.crab_max_v)
        theta = jnp.clip(theta, -params.pitch_max, params.pitch_max)
        out = LOSOutputs(psi_ref=wrap_pi(psi), theta_ref=theta, cross_track=y_e, vertical_track=z_e, along_track=s,
                         path_angle=pi_h, flight_path_angle=gamma_p, segment=seg, done=done)
        return LOSState(segment=seg, y_int=y_int, z_int=z_int, done=done), out
