"""3-D line-of-sight guidance along a path of lines and arcs: a block of the protocol (docs/autopilot.md §1).

The path (:class:`mfacjax.guidance.paths.PathGeometry`) is a sequence of elements ``i``, each a
straight line or a circular arc from ``a_i`` to ``b_i`` (NED, ``down`` = depth), of horizontal
length ``L_i``; the polyline through waypoints ``p_0 … p_{M−1}`` is the path of lines
``p_i → p_{i+1}`` (sharp corners), a :class:`~mfacjax.guidance.paths.Path` with a turn radius
joins its legs by arcs. On a **line** the horizontal path angle and the flight-path angle are

    π_h = atan2(E_b − E_a, N_b − N_a),     γ_p = atan2(D_a − D_b, L_i)

(``γ_p > 0`` climbs), and from the vehicle's measured position the along-track distance ``s``,
the horizontal cross-track error ``y_e`` (positive to starboard of the path) and the
vertical-track error ``z_e`` (positive below the path) are

    s   =  (N − N_a) cos π_h + (E − E_a) sin π_h
    y_e = −(N − N_a) sin π_h + (E − E_a) cos π_h
    z_e =   D − (D_a + (s / L_i)(D_b − D_a))

On an **arc** of centre ``c``, radius ``R``, turn direction ``σ`` (+1 starboard) and angle
``span`` (``L_i = R span``), with ``(ρ, φ)`` the position's polar coordinates about ``c`` (φ
from north) and ``φ_m`` the polar angle of the arc's middle, the projection is radial:

    s   = R (wrap(σ (φ − φ_m)) + span/2),    y_e = σ (R − ρ),    π_h(s) = φ + σ π/2

(the tangent angle at the projection), ``z_e`` and ``γ_p`` as on a line. ``path_s = s0_i +
clip(s, 0, L_i)`` is the arc length along the whole path of the projection on the active element.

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

Switching by arc length (Fossen 2021 §12.3, acceptance radius ``R``): the element index — an
``int32`` in the scan state — advances when ``s ≥ L_i − R`` at a sharp vertex (the vehicle is
within ``R`` of the end of the element, measured along it; a vehicle that misses the radius circle
still switches) and when ``s ≥ L_i`` at a tangent join (a line into an arc or out of one: the
reference is continuous there). The horizontal integral state is reset at a switch (the crab
angle depends on the new course; ``LOS(reset_at_joins=False)``: only at a sharp vertex, kept
through a tangent join, where the course is continuous); the vertical one is kept. On the last element the path is
*complete* once ``s ≥ L_last − R``; the guidance then keeps steering along its extension.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax._validate import float_dtype
from mfacjax.trig import arctan, atan2, wrap_pi
from mfacjax.guidance.paths import Path, PathGeometry, arc_coordinates
from mfacjax.guidance.paths import waypoints as _check_waypoints

MODES = ("los", "ilos", "alos")


class LOSParams(NamedTuple):
    """waypoints (M, 3) NED [m] (the vertices; the corner metric reads them); lookahead Δ_h, lookahead_v Δ_v [m]; kappa
    κ, kappa_v κ_v (ILOS, ≥ 0); gamma γ_h, gamma_v γ_v (ALOS adaptation gains [1/(m s)], ≥ 0); crab_max β_max [rad]
    (ALOS projection, horizontal), crab_max_v (vertical); acceptance R [m]; pitch_max θ_max [rad]; T sample time [s];
    path: the elements followed (:class:`~mfacjax.guidance.paths.PathGeometry`)."""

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
    path: PathGeometry

    def constraints(self) -> dict[str, C.Interval]:
        nn, pos = C.nonnegative(), C.positive()
        return {"lookahead": pos, "lookahead_v": pos, "kappa": nn, "kappa_v": nn, "gamma": nn, "gamma_v": nn,
                "crab_max": C.Interval(0.0, math.pi / 2), "crab_max_v": C.Interval(0.0, math.pi / 2), "acceptance": pos,
                "pitch_max": C.Interval(0.0, math.pi / 2), **({} if self.T is None else {"T": pos})}


class LOSState(NamedTuple):
    segment: Array  # int32 index i of the active path element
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
    along_track: Array     # s on the active element [m]
    path_angle: Array      # π_h [rad]
    flight_path_angle: Array  # γ_p [rad]
    segment: Array         # int32 active element (after switching)
    done: Array            # bool
    path_s: Array          # arc length along the whole path of the projection on the active element [m]


@dataclasses.dataclass(frozen=True)
class LOS:
    """Line-of-sight guidance block (static: ``mode`` in ``("los", "ilos", "alos")``).

    ``reset_at_joins`` (static): ``True`` (default) resets the horizontal integral state at every
    switch (module docstring); ``False`` resets it only at a sharp vertex and keeps it through a
    tangent join (a line into an arc or out of one), where the course — and with it the crab angle
    β̂ estimates — is continuous. Why: at a tangent join the reset makes ψ_R jump by β̂ at the
    switching step, and which sample that is changes with the gains in steps of one sample; a
    gain change of 1e-3 moves the reset by one sample and changes the run (docs/tuning.md, "Jumps
    in the Lv.2 cost: cause and removal"). Without it the reference is continuous in time at a
    tangent join and the switching step only selects between two projections that agree there.
    """

    mode: str = "alos"
    reset_at_joins: bool = True

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")

    def params(
        self,
        waypoints,
        *,
        lookahead: float = 20.0,
        lookahead_v: float = 20.0,
        kappa: float = 1.0,
        kappa_v: float = 1.0,
        gamma: float = 1e-3,
        gamma_v: float = 1e-3,
        crab_max: float = math.radians(15.0),
        crab_max_v: float = math.radians(5.0),
        acceptance: float = 10.0,
        pitch_max: float = math.radians(20.0),
        T: float = 0.1,
        dtype=None,
    ) -> LOSParams:
        """Validated parameters (``ValueError`` naming the field and its range). ``waypoints``:
        an array ``(M, 3)`` (the polyline, sharp corners) or a :class:`~mfacjax.guidance.paths.Path`
        (legs joined by arcs of its turn radius)."""
        dt = float_dtype(dtype)
        path = waypoints if isinstance(waypoints, Path) else None
        wp = jnp.asarray(_check_waypoints(waypoints), dt)
        geom = (
            Path(tuple(map(tuple, _check_waypoints(waypoints))), 0.0).geometry(dt)
            if path is None
            else path.geometry(dt)
        )
        vals = (lookahead, lookahead_v, kappa, kappa_v, gamma, gamma_v, crab_max, crab_max_v, acceptance, pitch_max, T)
        return C.validate(LOSParams(wp, *(jnp.asarray(v, dt) for v in vals), geom))

    def init(self, params: LOSParams) -> LOSState:
        z = jnp.zeros((), params.lookahead.dtype)
        return LOSState(segment=jnp.int32(0), y_int=z, z_int=z, done=jnp.zeros((), bool))

    @staticmethod
    def geometry(params: LOSParams, segment: Array, inputs: LOSInputs):
        """``(s, y_e, z_e, π_h, γ_p, L)`` of element ``segment`` at the position ``inputs``."""
        g = params.path
        a, b = g.start[segment], g.end[segment]
        dn, de, dd = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        L = jnp.sqrt(dn * dn + de * de)
        pi_h = atan2(de, dn)
        c, s_ = dn / L, de / L
        xn, xe = inputs.north - a[0], inputs.east - a[1]
        s = xn * c + xe * s_
        y_e = -xn * s_ + xe * c
        if g.arc.shape[0]:  # static: the path has arcs
            row = g.arc[segment]
            arc = row[0] != 0
            d, y_a, pi_a, _ = arc_coordinates(row, inputs.north, inputs.east)
            L_a = g.length[segment]
            s = jnp.where(arc, L_a * (0.5 + d / row[7]), s)
            y_e, pi_h = jnp.where(arc, y_a, y_e), jnp.where(arc, wrap_pi(pi_a), pi_h)
            L = jnp.where(arc, L_a, L)
        gamma_p = atan2(-dd, L)
        z_e = inputs.down - (a[2] + (s / L) * dd)
        return s, y_e, z_e, pi_h, gamma_p, L

    @staticmethod
    def reached(params: LOSParams, segment: Array, inputs: LOSInputs) -> Array:
        """Whether the vehicle has reached the end of element ``segment``: ``s ≥ L − R`` on a line
        (``s ≥ L`` at a tangent join); on an arc (always ending at a tangent join) ``s ≥ L``,
        i.e. ``d ≥ span/2``, tested without an angle: the position lies on the far side of the
        end radius and on the turn's side of the middle radius."""
        g = params.path
        s, _, _, _, _, L = LOS.geometry(params._replace(path=g._replace(arc=g.arc[:0])), segment, inputs)
        if not g.arc.shape[0]:
            return s >= L - params.acceptance
        row, b = g.arc[segment], g.end[segment]
        sg = row[0]
        vn, ve = inputs.north - row[1], inputs.east - row[2]
        past_end = sg * ((b[0] - row[1]) * ve - (b[1] - row[2]) * vn) >= 0.0
        past_mid = sg * (row[4] * ve - row[5] * vn) >= 0.0
        return jnp.where(sg != 0.0, past_end & past_mid, s >= L - params.acceptance * row[8])

    def step(self, params: LOSParams, state: LOSState, inputs: LOSInputs) -> tuple[LOSState, LOSOutputs]:
        g = params.path
        last = g.start.shape[0] - 1
        reached = self.reached(params, state.segment, inputs)
        switch = reached & (state.segment < last)
        seg = jnp.where(switch, state.segment + 1, state.segment).astype(jnp.int32)
        done = state.done | (reached & (state.segment == last))
        reset = switch
        if not self.reset_at_joins and g.arc.shape[0]:  # static; without arcs every vertex is sharp
            row = g.arc[state.segment]
            reset = switch & (row[0] == 0.0) & (row[8] != 0.0)  # a line ending at a sharp vertex
        y_int = jnp.where(reset, jnp.zeros_like(state.y_int), state.y_int)
        z_int = state.z_int
        s, y_e, z_e, pi_h, gamma_p, L = self.geometry(params, seg, inputs)
        D, Dv, T = params.lookahead, params.lookahead_v, params.T
        if self.mode == "los":
            psi = pi_h - arctan(y_e / D)
            theta = gamma_p + arctan(z_e / Dv)
        elif self.mode == "ilos":
            ye_i = y_e + params.kappa * y_int
            ze_i = z_e + params.kappa_v * z_int
            psi = pi_h - arctan(ye_i / D)
            theta = gamma_p + arctan(ze_i / Dv)
            y_int = y_int + T * D * y_e / (D * D + ye_i * ye_i)
            z_int = z_int + T * Dv * z_e / (Dv * Dv + ze_i * ze_i)
        else:
            psi = pi_h - y_int - arctan(y_e / D)
            theta = gamma_p + z_int + arctan(z_e / Dv)
            y_int = jnp.clip(
                y_int + T * params.gamma * D * y_e / jnp.sqrt(D * D + y_e * y_e), -params.crab_max, params.crab_max
            )
            z_int = jnp.clip(
                z_int + T * params.gamma_v * Dv * z_e / jnp.sqrt(Dv * Dv + z_e * z_e),
                -params.crab_max_v,
                params.crab_max_v,
            )
        theta = jnp.clip(theta, -params.pitch_max, params.pitch_max)
        out = LOSOutputs(psi_ref=wrap_pi(psi), theta_ref=theta, cross_track=y_e, vertical_track=z_e, along_track=s,
                         path_angle=pi_h, flight_path_angle=gamma_p, segment=seg, done=done,
                         path_s=g.s0[seg] + jnp.clip(s, 0.0, L))
        return LOSState(segment=seg, y_int=y_int, z_int=z_int, done=done), out
