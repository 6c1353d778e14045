"""A 6-DOF torpedo-shaped AUV in Fossen's form, as a Moore block.

Equations of motion (body frame, origin CO at the centre of buoyancy; NED earth frame)::

    M ν̇ = τ_act + τ_lift/drag(ν_r) + τ_crossflow(ν_r) − C_RB(ω) ν − C_A(ν_r) ν_r − D(ν_r) ν_r
          − g(η) + M_A ν̇_c + τ_FK
    η̇  = J(η) ν,      ν_r = ν − ν_c,      ν_c = [Rᵀ(Θ) v_f ; 0],   ν̇_c = [Rᵀ a_f − ω × ν_c,1:3 ; 0]

with ``η = (N, E, D, φ, θ, ψ)``, ``ν = (u, v, w, p, q, r)`` the velocity over ground, ``v_f`` and
``a_f`` the fluid velocity and acceleration (NED) at the vehicle (current + wave orbital motion,
inputs of :meth:`AUV.step`), ``M = M_RB + M_A``:

* ``M_RB``: rigid body with the CG at ``r_g = (x_g, 0, z_g)`` (``z_g > 0``: CG below the CB),
  ``M_RB = Hᵀ(r_g) diag(m, m, m, Ix, Iy, Iz) H(r_g)``; ``C_RB(ω) ν = [m ω × v_g ;
  r_g × (m ω × v_g) + ω × (I_g ω)]`` with ``v_g = v + ω × r_g`` (the velocity-independent form,
  Fossen 2021 §3.3, for which the equations hold in ``ν`` as well as in ``ν_r`` for a constant
  irrotational current).
* ``M_A = diag(A_u, A_v, A_w, A_p, A_q, A_r)`` (prolate spheroid), ``C_A(ν_r) ν_r =
  [ω × (A_1 v_r) ; v_r × (A_1 v_r) + ω × (A_2 ω)]`` when ``munk=True``; by default (Fossen's
  REMUS 100) the Munk couplings are dropped: the entries (1,5),(1,6),(2,6),(3,5) and their
  transposes (5,1),(5,3),(6,1),(6,2) of ``C_A`` are set to zero.
* ``D(ν_r) ν_r``: linear, diagonal, ``d_u`` fading as ``exp(−c U_r)``.
* ``τ_lift/drag``: hull as a low-aspect wing in the vertical plane, angle of attack
  ``α = atan2(w_r, u_r)``: ``F_D = ½ρU_r² S (CD_0 + k_i CL²)``, ``F_L = ½ρU_r² S CL_α α``,
  ``X = −cos α F_D + sin α F_L``, ``Z = −sin α F_D − cos α F_L``.
* ``τ_crossflow``: strip theory over the length ``L``, ``Y = −½ρ D C_d,2D ∫ |v_r + x r|(v_r + x r) dx``,
  ``N = ∫ x dY``, ``Z = −½ρ D C_d,2D ∫ |w_r − x q|(w_r − x q) dx``, ``M = −∫ x dZ`` over
  ``x ∈ [−L/2, L/2]``, in closed form (:func:`crossflow_integrals`; default ``n_strips=None``) or,
  with ``n_strips = n``, by ``n`` midpoint strips (the earlier model, kept for comparison).
* ``g(η)``: restoring forces of weight ``W = m g`` at the CG and buoyancy ``B`` at the CB.
* ``τ_FK = [(B/g) Rᵀ a_f ; r_b × (B/g) Rᵀ a_f]``: the Froude–Krylov force of the accelerating
  fluid; with ``M_A ν̇_c`` it is the inertial (Morison) wave force. The local acceleration stands
  for the acceleration along the vehicle's path (the convective part is neglected).
* ``τ_act``: propeller ``X = (1 − t) ρ D_p⁴ (K_T0 |n| n + K_T' (V_a/D_p) |n|)`` for ``n > 0``
  (``V_a = (1 − w) U_r``), ``ρ D_p⁴ K_T0 |n| n`` otherwise, roll moment
  ``K = c_K ρ D_p⁵ (K_Q0 |n| n + K_Q' (V_a/D_p) |n|)``; rudder ``Y_δ = −½ρ(u_r² + v_r²) A_r CL_r δ_r``
  at ``x_r``, ``N = x_r Y_δ``, drag ``−½ρ(u_r² + v_r²) A_r CL_r δ_r²``; stern planes
  ``Z_δ = −½ρ(u_r² + w_r²) A_s CL_s δ_s`` at ``x_s``, ``M = −x_s Z_δ``, drag likewise.

* ``τ_ext``: an external body force/moment ``(X, Y, Z, K, M, N)`` [N, N·m] (input
  ``AUVInputs.tau_ext``, zeros by default), added to ``τ`` (e.g. the ocean's position-dependent
  yaw moment ``N_d``).

Parameter jumps and fin bias (``AUVParams.jump``, ``AUVParams.bias``): from the sample whose
start time ``t = AUVInputs.t`` reaches ``jump.t`` [s] (``inf``: never) the rudder and stern-plane
lift slopes are ``CL_r × jump.rudder`` and ``CL_s × jump.stern`` (loss of fin effectiveness), the
mass matrix is ``jump.inertia × (M_RB + M_A)`` in ``M ν̇ = τ − …`` (weight, buoyancy and the
Coriolis terms unchanged) and the shaft-speed command is ``n_c × jump.shaft``; the jump is held
over the sample. The fins act at ``δ + bias`` (a constant misalignment ``bias.rudder``,
``bias.stern`` [rad], from the start). Defaults (factors 1, bias 0, ``t = inf``) leave the model
unchanged bit for bit.

Sign conventions (Fossen's): NED with ``z`` (depth) down, ``θ > 0`` nose up. A positive rudder
angle ``δ_r`` gives a yaw moment ``N > 0`` and turns the vehicle to starboard (``r > 0``, heading
increasing). A positive stern-plane angle ``δ_s`` gives a pitch moment ``M < 0`` and pitches the
nose down (``θ < 0``), so the vehicle dives (depth increasing). Positive shaft speed drives it ahead.

Actuators (rudder, stern planes, shaft speed): the command is saturated, then a first-order lag
with a rate limit, ``ẋ = clip((sat(x_c) − x)/T, −ẋ_max, ẋ_max)``. With ``actuators="exact"``
(default) this is solved in closed form over each sub-step (the command is held): with
``e₀ = sat(x_c) − x₀``, the actuator slews at ``ẋ_max`` until ``|e| = ẋ_max T`` (at
``t₁ = max(|e₀| − ẋ_max T, 0)/ẋ_max``) and then decays as ``e(t) = ±min(|e₀|, ẋ_max T) e^{−(t − t₁)/T}``
(:func:`lag_rate_exact`); the body's RK4 stages see the exact actuator values at their times
(``0, h/2, h/2, h``). With ``actuators="rk4"`` the lag is integrated by RK4 with the body (its
kinks, where the rate limit starts or stops, cost RK4 its order at large steps).

Kinematics: ``J(η) = diag(R_zyx(φ, θ, ψ), T_zyx(φ, θ))``, Euler angles (zyx). ``T_zyx`` is
singular at ``θ = ±90°`` (``1/cos θ``): the singularity is accepted — a torpedo AUV never flies
vertically; the model is not valid near it (no quaternions).

Integration: classical 4th-order Runge–Kutta (global error O(h⁴)), ``n_sub`` sub-steps of
``h = T/n_sub`` per sample ``T``; the inputs (commands, fluid velocity/acceleration) are held over
the sample (zero-order hold). The default (``n_sub = 1``, closed-form cross-flow, exact actuators)
meets the accuracy budget of ``docs/vehicle.md`` against the reference :data:`REFERENCE`
(RK4 at h = 0.01 s for T = 0.1 s, cross-flow integral exact) at 2.45× the throughput of the
earlier n_sub = 5 / 20-strip model; ``actuators="rk4"`` is 14 % faster still, but only stable
while every lag constant exceeds h/2.78.

Safe functions: ``U_r`` and ``α`` use double-``where`` guards, so ``jax.grad`` is finite from rest.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax._validate import check_int, check_interval, float_dtype
from mfacjax.geometry import ned_to_body, rotation, rotation_sc
from mfacjax.plants.auv import presets as _presets
from mfacjax.trig import atan2, sincos

_TINY = 1e-12
ACTUATORS = ("exact", "rk4")


class AUVJump(NamedTuple):
    """Parameter jumps at ``t`` [s] (``inf``: none): rudder and stern-plane effectiveness factors
    (lift slope × factor), inertia-and-added-mass factor (mass matrix × factor), shaft-speed
    factor (command × factor). All traced: ``vehicle.jump.rudder`` etc. by path."""

    t: Array
    rudder: Array
    stern: Array
    inertia: Array
    shaft: Array

    def constraints(self) -> dict[str, C.Interval]:
        return {
            "t": C.Interval(0.0, math.inf, lo_open=False, hi_open=False),
            "rudder": C.Interval(0.0, 2.0, False, False),
            "stern": C.Interval(0.0, 2.0, False, False),
            "inertia": C.Interval(0.5, 2.0, False, False),
            "shaft": C.Interval(0.0, 1.5, False, False),
        }


class FinBias(NamedTuple):
    """Constant fin misalignment [rad]: the rudder and stern planes act at ``δ + bias``."""

    rudder: Array
    stern: Array

    def constraints(self) -> dict[str, C.Interval]:
        lim = C.Interval(-0.2, 0.2, False, False)
        return {"rudder": lim, "stern": lim}


#: The defaults of the jumps (none) and of the fin bias (none).
NO_JUMP = {"t": math.inf, "rudder": 1.0, "stern": 1.0, "inertia": 1.0, "shaft": 1.0}
NO_BIAS = {"rudder": 0.0, "stern": 0.0}


class AUVParams(NamedTuple):
    """Traced vehicle parameters (all shape (), SI units, angles in rad, shaft speed in rpm).

    Environment: rho [kg/m³], g [m/s²]. Rigid body: mass [kg], buoyancy [N], CG (x_g, z_g) and
    CB (x_b, z_b) w.r.t. the CO [m], Ix, Iy, Iz about the CG [kg m²]. Added mass (positive
    values, −X_u̇ …): added_u … added_r. Linear damping d_u … d_r [N s/m, N m s], surge fade rate
    damp_u_decay [s/m]. Hull: length, diameter [m], cross-flow coefficient cd_crossflow, planform
    hull_area [m²], cd0, cl_alpha [1/rad], k_induced. Fins: rudder/stern area [m²], lift slope cl
    [1/rad], position x [m]. Propeller: prop_diameter [m], kt0, kt_slope, kq0, kq_slope,
    wake_fraction, thrust_deduction, prop_roll_scale. Actuators: fin_max [rad], fin_rate_max
    [rad/s], fin_time_constant [s], rpm_max [rpm], rpm_rate_max [rpm/s], rpm_time_constant [s].
    sample_time [s]: the controller sample period ``T``. jump (:class:`AUVJump`) and bias
    (:class:`FinBias`): parameter jumps at a time and a constant fin bias (module docstring).
    """

    rho: Array
    g: Array
    mass: Array
    buoyancy: Array
    x_g: Array
    z_g: Array
    x_b: Array
    z_b: Array
    Ix: Array
    Iy: Array
    Iz: Array
    added_u: Array
    added_v: Array
    added_w: Array
    added_p: Array
    added_q: Array
    added_r: Array
    damp_u: Array
    damp_v: Array
    damp_w: Array
    damp_p: Array
    damp_q: Array
    damp_r: Array
    damp_u_decay: Array
    length: Array
    diameter: Array
    cd_crossflow: Array
    hull_area: Array
    cd0: Array
    cl_alpha: Array
    k_induced: Array
    rudder_area: Array
    rudder_cl: Array
    rudder_x: Array
    stern_area: Array
    stern_cl: Array
    stern_x: Array
    prop_diameter: Array
    kt0: Array
    kt_slope: Array
    kq0: Array
    kq_slope: Array
    wake_fraction: Array
    thrust_deduction: Array
    prop_roll_scale: Array
    fin_max: Array
    fin_rate_max: Array
    fin_time_constant: Array
    rpm_max: Array
    rpm_rate_max: Array
    rpm_time_constant: Array
    sample_time: Array
    jump: AUVJump
    bias: FinBias

    def constraints(self) -> dict[str, C.Interval]:
        pos, nn, free = C.positive(), C.nonnegative(), C.Interval()
        out = {f: pos for f in self._fields if f not in ("jump", "bias")}
        for f in ("x_g", "z_g", "x_b", "z_b", "rudder_x", "stern_x", "kt_slope", "kq_slope"):
            out[f] = free
        for f in ("buoyancy", "added_u", "added_v", "added_w", "added_p", "added_q", "added_r",
                  "damp_u", "damp_v", "damp_w", "damp_p", "damp_q", "damp_r", "damp_u_decay",
                  "cd_crossflow", "cd0", "cl_alpha", "k_induced", "rudder_area", "rudder_cl",
                  "stern_area", "stern_cl", "kt0", "kq0", "prop_roll_scale"):
            out[f] = nn
        out["fin_max"] = C.Interval(0.0, math.pi / 2, hi_open=True)
        out["wake_fraction"] = C.Interval(0.0, 1.0, lo_open=False)
        out["thrust_deduction"] = C.Interval(0.0, 1.0, lo_open=False)
        return out


class AUVState(NamedTuple):
    """Position N, E, D [m]; Euler angles φ, θ, ψ [rad]; body velocities u, v, w [m/s] (over
    ground); rates p, q, r [rad/s]; actual rudder, stern-plane angles [rad] and shaft speed [rpm]."""

    north: Array
    east: Array
    down: Array
    roll: Array
    pitch: Array
    yaw: Array
    u: Array
    v: Array
    w: Array
    p: Array
    q: Array
    r: Array
    rudder: Array
    stern: Array
    rpm: Array


class AUVInputs(NamedTuple):
    """Commands (rudder, stern plane [rad], shaft speed [rpm]) and the fluid velocity and
    acceleration (NED, [m/s], [m/s²]) at the vehicle: current plus wave orbital motion, from
    :class:`mfacjax.ocean.Ocean`; ``tau_ext`` an external body force/moment (6,) ``(X, Y, Z, K,
    M, N)`` [N, N·m] (0: none); ``t`` the time at the start of the sample [s] (for the parameter
    jumps). ``AUVInputs.calm(δr, δs, n)`` for still water."""

    rudder_cmd: Array
    stern_cmd: Array
    rpm_cmd: Array
    fluid_vn: Array = 0.0
    fluid_ve: Array = 0.0
    fluid_vd: Array = 0.0
    fluid_an: Array = 0.0
    fluid_ae: Array = 0.0
    fluid_ad: Array = 0.0
    tau_ext: Array = 0.0
    t: Array = 0.0

    @classmethod
    def calm(cls, rudder_cmd, stern_cmd, rpm_cmd) -> "AUVInputs":
        return cls(rudder_cmd, stern_cmd, rpm_cmd)

    @classmethod
    def with_fluid(cls, rudder_cmd, stern_cmd, rpm_cmd, fluid, *, tau_ext=None, t=0.0) -> "AUVInputs":
        """Commands plus an ocean output (anything with ``vn, ve, vd, an, ae, ad``; its
        ``yaw_moment`` [N·m], when it has one, goes into ``tau_ext``), an external force/moment
        ``tau_ext`` (6,) added to it, and the time ``t`` [s]."""
        n_d = getattr(fluid, "yaw_moment", None)
        if n_d is not None:
            z = jnp.zeros_like(n_d)
            ocean = jnp.stack([z, z, z, z, z, n_d])
            tau_ext = ocean if tau_ext is None else ocean + tau_ext
        return cls(rudder_cmd, stern_cmd, rpm_cmd, fluid.vn, fluid.ve, fluid.vd, fluid.an, fluid.ae, fluid.ad,
                   0.0 if tau_ext is None else tau_ext, t)


class AUVOutput(NamedTuple):
    """What the sensors see: position (N, E, D), attitude (φ, θ, ψ), body velocities through the
    ground (u, v, w), rates (p, q, r), speed over ground U, and the actual actuator states."""

    north: Array
    east: Array
    down: Array
    roll: Array
    pitch: Array
    yaw: Array
    u: Array
    v: Array
    w: Array
    p: Array
    q: Array
    r: Array
    speed: Array
    rudder: Array
    stern: Array
    rpm: Array


def safe_norm(*xs: Array) -> Array:
    """``√(Σ x²)`` with a finite (zero) gradient at the origin."""
    s = sum(x * x for x in xs)
    pos = s > _TINY
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, s, 1.0)), 0.0)


def safe_atan2(y: Array, x: Array) -> Array:
    """``atan2(y, x)``, 0 with a zero gradient at ``(0, 0)``."""
    pos = (x * x + y * y) > _TINY
    return jnp.where(pos, atan2(jnp.where(pos, y, 0.0), jnp.where(pos, x, 1.0)), 0.0)


def crossflow_integrals(a: Array, b: Array, length: Array) -> tuple[Array, Array]:
    """``(∫ |s| s dx, ∫ x |s| s dx)`` over ``x ∈ [−L/2, L/2]`` for ``s = a + b x`` (exact).

    Without a sign change of ``s`` on the hull (``|a| ≥ |b| L/2``, which covers ``b → 0``) the
    integrand is ``σ s²`` (``σ = sign a``): ``σ (a² L + b² L³/12)`` and ``σ a b L³/6``. With one,
    from ``∫ |s| s ds = |s|³/3`` and ``∫ |s| s² ds = s |s|³/4`` between ``s₁ = a − bL/2`` and
    ``s₂ = a + bL/2``: ``(|s₂|³ − |s₁|³)/(3b)`` and ``((s₂|s₂|³ − s₁|s₁|³)/4 − a(|s₂|³ − |s₁|³)/3)/b²``
    (here ``|b| > 2|a|/L``, so no division by a small ``b``; the divisor is guarded for ``jax.grad``).
    Shapes: element-wise; units: ``[a]² m`` and ``[a]² m²``.
    """
    L = length
    L3 = L * L * L
    sgn = jnp.sign(a)
    f_poly = sgn * (a * a * L + b * b * L3 / 12.0)
    m_poly = sgn * a * b * L3 / 6.0
    change = jnp.abs(a) < 0.5 * L * jnp.abs(b)
    bs = jnp.where(change, b, 1.0)
    s1, s2 = a - 0.5 * L * bs, a + 0.5 * L * bs
    c1, c2 = jnp.abs(s1) * s1 * s1, jnp.abs(s2) * s2 * s2  # |s|³
    d3 = c2 - c1
    f_kink = d3 / (3.0 * bs)
    m_kink = ((s2 * c2 - s1 * c1) / 4.0 - a * d3 / 3.0) / (bs * bs)
    return jnp.where(change, f_kink, f_poly), jnp.where(change, m_kink, m_poly)


def lag_rate_exact(x0: Array, cmd: Array, lim: Array, T: Array, rate: Array, t) -> Array:
    """Exact solution at time ``t`` [s] of ``ẋ = clip((clip(c, ±lim) − x)/T, ±rate)`` from ``x0``,
    the command ``c`` held: slew at ``rate`` while ``|e| > rate T`` (``e = clip(c) − x``), then
    ``e(t) = ±min(|e₀|, rate T) exp(−(t − t₁)/T)``; ``t₁ = max(|e₀| − rate T, 0)/rate``."""
    c = jnp.clip(cmd, -lim, lim)
    e0 = c - x0
    a = jnp.abs(e0)
    sgn = jnp.sign(e0)
    RT = rate * T
    t1 = jnp.maximum(a - RT, 0.0) / rate
    slew = sgn * (a - rate * t)
    decay = sgn * jnp.minimum(a, RT) * jnp.exp((jnp.minimum(t1, t) - t) / T)
    return c - jnp.where(t < t1, slew, decay)


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _inv_sym3(m11, m12, m13, m22, m23, m33):
    """Inverse of a symmetric 3×3 matrix by cofactors: returns the 6 distinct entries."""
    c11 = m22 * m33 - m23 * m23
    c12 = m13 * m23 - m12 * m33
    c13 = m12 * m23 - m13 * m22
    c22 = m11 * m33 - m13 * m13
    c23 = m12 * m13 - m11 * m23
    c33 = m11 * m22 - m12 * m12
    det = m11 * c11 + m12 * c12 + m13 * c13
    inv = 1.0 / det
    return c11 * inv, c12 * inv, c13 * inv, c22 * inv, c23 * inv, c33 * inv


def mass_matrix(p: AUVParams) -> Array:
    """The 6×6 ``M = M_RB + M_A`` (for inspection and tests; the step uses its 3×3 blocks)."""
    m, xg, zg = p.mass, p.x_g, p.z_g
    z = jnp.zeros_like(m)
    rows = [
        [m + p.added_u, z, z, z, m * zg, z],
        [z, m + p.added_v, z, -m * zg, z, m * xg],
        [z, z, m + p.added_w, z, -m * xg, z],
        [z, -m * zg, z, p.Ix + m * zg**2 + p.added_p, z, -m * xg * zg],
        [m * zg, z, -m * xg, z, p.Iy + m * (xg**2 + zg**2) + p.added_q, z],
        [z, m * xg, z, -m * xg * zg, z, p.Iz + m * xg**2 + p.added_r],
    ]
    return jnp.stack([jnp.stack(r) for r in rows])


def _minv_blocks(p: AUVParams):
    """``M⁻¹`` as two symmetric 3×3 blocks (y_g = 0: longitudinal (u, w, q), lateral (v, p, r))."""
    m, xg, zg = p.mass, p.x_g, p.z_g
    lon = _inv_sym3(m + p.added_u, jnp.zeros_like(m), m * zg, m + p.added_w, -m * xg,
                    p.Iy + m * (xg**2 + zg**2) + p.added_q)
    lat = _inv_sym3(m + p.added_v, -m * zg, m * xg, p.Ix + m * zg**2 + p.added_p, -m * xg * zg,
                    p.Iz + m * xg**2 + p.added_r)
    return lon, lat


def _apply_sym3(c, x1, x2, x3):
    c11, c12, c13, c22, c23, c33 = c
    return (c11 * x1 + c12 * x2 + c13 * x3, c12 * x1 + c22 * x2 + c23 * x3, c13 * x1 + c23 * x2 + c33 * x3)


@dataclasses.dataclass(frozen=True)
class AUV:
    """6-DOF AUV block (see the module docstring for the equations).

    Static configuration: ``preset`` (``"remus100"`` or ``"tsea1"``: the default values of
    :meth:`params`), ``n_sub`` RK4 sub-steps per sample, ``n_strips`` cross-flow strips (``None``:
    the integral in closed form), ``actuators`` (``"exact"``: the fin and shaft lags solved in
    closed form per sub-step; ``"rk4"``: integrated with the body), ``munk`` (keep the full
    added-mass Coriolis matrix; Fossen's REMUS 100 drops the Munk couplings), ``unroll`` (unroll
    the RK4 stages and sub-steps: faster steps, ~4·n_sub× longer compile). The defaults are the
    model chosen against the accuracy budget (docs/vehicle.md); :data:`REFERENCE` is the
    reference it is measured against.
    """

    preset: str = "remus100"
    n_sub: int = 1
    n_strips: int | None = None
    actuators: str = "exact"
    munk: bool = False
    unroll: bool = False

    def __post_init__(self):
        if self.preset not in _presets.PRESETS:
            raise ValueError(f"preset must be one of {sorted(_presets.PRESETS)}, got {self.preset!r}")
        check_int("n_sub", self.n_sub, 1)
        if self.n_strips is not None:
            check_int("n_strips", self.n_strips, 1)
        if self.actuators not in ACTUATORS:
            raise ValueError(f"actuators must be one of {ACTUATORS}, got {self.actuators!r}")

    # ------------------------------------------------------------------ protocol
    def params(self, sample_time: float = 0.1, substep: float | None = None, dtype=None, **overrides) -> AUVParams:
        """Preset values, with any field of :class:`AUVParams` overridden by keyword.

        ``substep``, when given, must lie in ``(0, sample_time]`` and equal ``sample_time/n_sub``
        (the number of sub-steps is static: build ``AUV(n_sub=...)`` for another one).
        """
        values = _presets.preset_values(self.preset)
        values.update(jump=dict(NO_JUMP), bias=dict(NO_BIAS))
        unknown = set(overrides) - set(AUVParams._fields)
        if unknown:
            raise TypeError(f"unknown AUV parameter(s) {sorted(unknown)}; fields are {AUVParams._fields}")
        for name, kind in (("jump", AUVJump), ("bias", FinBias)):
            given = overrides.pop(name, None)
            given = given._asdict() if hasattr(given, "_asdict") else dict(given or {})
            bad = set(given) - set(kind._fields)
            if bad:
                raise TypeError(f"unknown {name} field(s) {sorted(bad)}; fields are {kind._fields}")
            values[name].update(given)
        values.update(overrides)
        values["sample_time"] = sample_time
        check_interval("sample_time", sample_time, 0.0)
        if substep is not None:
            check_interval("substep", substep, 0.0, float(sample_time), hi_open=False)
            if abs(float(sample_time) / float(substep) - self.n_sub) > 1e-6:
                raise ValueError(
                    f"substep must equal sample_time / n_sub = {float(sample_time) / self.n_sub:g}, got {substep:g} "
                    f"(use AUV(n_sub={max(1, round(float(sample_time) / float(substep)))}))"
                )
        dt = float_dtype(dtype)
        nested = {"jump": AUVJump, "bias": FinBias}
        p = AUVParams(**{f: (nested[f](**{k: jnp.asarray(v, dtype=dt) for k, v in values[f].items()}) if f in nested
                             else jnp.asarray(values[f], dtype=dt)) for f in AUVParams._fields})
        C.validate(p.jump, "jump.")
        C.validate(p.bias, "bias.")
        return C.validate(p)

    def init(self, params: AUVParams, *, north=0.0, east=0.0, down=0.0, roll=0.0, pitch=0.0, yaw=0.0,
             u=0.0, v=0.0, w=0.0, p=0.0, q=0.0, r=0.0, rudder=0.0, stern=0.0, rpm=0.0) -> AUVState:
        dt = params.mass.dtype
        vals = (north, east, down, roll, pitch, yaw, u, v, w, p, q, r, rudder, stern, rpm)
        return AUVState(*(jnp.asarray(x, dtype=dt) for x in vals))

    def output(self, params: AUVParams, state: AUVState) -> AUVOutput:
        s = state
        return AUVOutput(s.north, s.east, s.down, s.roll, s.pitch, s.yaw, s.u, s.v, s.w, s.p, s.q, s.r,
                         safe_norm(s.u, s.v, s.w), s.rudder, s.stern, s.rpm)

    def step(self, params: AUVParams, state: AUVState, inputs: AUVInputs) -> tuple[AUVState, AUVOutput]:
        dt = params.mass.dtype
        inputs = AUVInputs(*(jnp.asarray(x, dtype=dt) for x in inputs))
        params, minv, rpm_factor = self.jumped(params, inputs.t)
        inputs = inputs._replace(rpm_cmd=inputs.rpm_cmd * rpm_factor)
        h = params.sample_time / self.n_sub
        f = lambda x: self.derivatives(params, x, inputs, minv)  # noqa: E731
        exact = self.actuators == "exact"

        def add(x, k, c):
            return AUVState(*(xi + c * ki for xi, ki in zip(x, k)))

        def acts(x):
            """The actuators at ``h/2`` and ``h`` from ``x`` (exact; the command is held)."""
            p = params
            lims = ((x.rudder, inputs.rudder_cmd, p.fin_max, p.fin_time_constant, p.fin_rate_max),
                    (x.stern, inputs.stern_cmd, p.fin_max, p.fin_time_constant, p.fin_rate_max),
                    (x.rpm, inputs.rpm_cmd, p.rpm_max, p.rpm_time_constant, p.rpm_rate_max))
            return tuple(tuple(lag_rate_exact(*a, t) for a in lims) for t in (0.5 * h, h))

        def put(x, a):
            return x._replace(rudder=a[0], stern=a[1], rpm=a[2])

        if self.unroll:
            def rk4(_, x):
                half, full = acts(x) if exact else (None, None)
                at = (lambda y, a: put(y, a)) if exact else (lambda y, a: y)  # noqa: E731
                k1 = f(x)
                k2 = f(at(add(x, k1, 0.5 * h), half))
                k3 = f(at(add(x, k2, 0.5 * h), half))
                k4 = f(at(add(x, k3, h), full))
                new = AUVState(*(xi + (h / 6.0) * (a + 2.0 * b + 2.0 * c + d)
                                 for xi, a, b, c, d in zip(x, k1, k2, k3, k4)))
                return put(new, full) if exact else new
        else:
            # the four stages as a loop: one copy of the right-hand side in the compiled program
            c_stage = jnp.asarray([0.0, 0.5, 0.5, 1.0], dt)
            w_stage = jnp.asarray([1.0, 2.0, 2.0, 1.0], dt)

            def rk4(_, x):
                if exact:
                    half, full = acts(x)
                    x0 = (x.rudder, x.stern, x.rpm)

                def stage(i, carry):
                    k_prev, acc = carry
                    xs = add(x, k_prev, c_stage[i] * h)
                    if exact:  # the exact actuator values at the stage's time 0, h/2, h/2, h
                        xs = put(xs, tuple(jnp.where(i == 0, a0, jnp.where(i == 3, a1, ah))
                                           for a0, ah, a1 in zip(x0, half, full)))
                    k = f(xs)
                    return k, add(acc, k, w_stage[i])

                zero = AUVState(*(jnp.zeros_like(xi) for xi in x))
                _, acc = jax.lax.fori_loop(0, 4, stage, (zero, zero))
                new = add(x, acc, h / 6.0)
                return put(new, full) if exact else new

        if self.n_sub == 1:
            new = rk4(0, state)
        else:
            new = jax.lax.fori_loop(0, self.n_sub, rk4, state, unroll=self.unroll)
        return new, self.output(params, new)

    @staticmethod
    def jumped(params: AUVParams, t: Array):
        """``(params, M⁻¹ blocks, shaft factor)`` in effect at time ``t`` [s]: before
        ``jump.t`` the nominal ones (factors exactly 1), from it the fin lift slopes, the mass
        matrix and the shaft-speed command scaled by the jump's factors."""
        j = params.jump
        on = t >= j.t
        one = jnp.ones_like(j.rudder)
        fr, fs, fi, fn = (jnp.where(on, x, one) for x in (j.rudder, j.stern, j.inertia, j.shaft))
        p = params._replace(rudder_cl=params.rudder_cl * fr, stern_cl=params.stern_cl * fs)
        inv = 1.0 / fi
        minv = tuple(tuple(c * inv for c in block) for block in _minv_blocks(params))
        return p, minv, fn

    # ------------------------------------------------------------------ model
    def derivatives(self, p: AUVParams, x: AUVState, cmd: AUVInputs, minv=None) -> AUVState:
        """``ẋ = f(x, inputs)``: the continuous-time right-hand side (actuators + body)."""
        if minv is None:
            minv = _minv_blocks(p)
        # one sincos per attitude angle, shared by R, the restoring forces and the kinematics
        (sphi, cphi), (sth, cth) = sincos(x.roll), sincos(x.pitch)
        # R (body → NED), zyx
        R = rotation_sc((sphi, cphi), (sth, cth), sincos(x.yaw))
        (R11, R12, R13), (R21, R22, R23), (R31, R32, R33) = R

        def to_body(n, e, d):
            return ned_to_body(R, n, e, d)

        u, v, w, pr, q, r = x.u, x.v, x.w, x.p, x.q, x.r
        om = (pr, q, r)
        # fluid velocity / acceleration in BODY
        uc, vc, wc = to_body(cmd.fluid_vn, cmd.fluid_ve, cmd.fluid_vd)
        af = to_body(cmd.fluid_an, cmd.fluid_ae, cmd.fluid_ad)
        wxc = _cross(om, (uc, vc, wc))
        dnuc = (af[0] - wxc[0], af[1] - wxc[1], af[2] - wxc[2])
        ur, vr, wr = u - uc, v - vc, w - wc

        rho = p.rho
        Ur2 = ur * ur + vr * vr + wr * wr
        Ur = safe_norm(ur, vr, wr)
        alpha = safe_atan2(wr, ur)
        sa, ca = sincos(alpha)

        # actuators (actual values, saturated)
        dr = jnp.clip(x.rudder, -p.fin_max, p.fin_max) + p.bias.rudder
        ds = jnp.clip(x.stern, -p.fin_max, p.fin_max) + p.bias.stern
        n_rpm = jnp.clip(x.rpm, -p.rpm_max, p.rpm_max)

        # hull lift and drag
        qS = 0.5 * rho * Ur2 * p.hull_area
        CL = p.cl_alpha * alpha
        FD = qS * (p.cd0 + p.k_induced * CL * CL)
        FL = qS * CL
        X_ld = -ca * FD + sa * FL
        Z_ld = -sa * FD - ca * FL

        # cross-flow drag: the integral over the length, exact or by midpoint strips
        L = p.length
        kcf = 0.5 * rho * p.diameter * p.cd_crossflow
        if self.n_strips is None:
            sh, sxh = crossflow_integrals(vr, r, L)
            sv, sxv = crossflow_integrals(wr, -q, L)
        else:
            # unrolled over the strips (element-wise under vmap: no (B, n_strips) buffers, no
            # reductions over a short minor axis); strip i at x_i = ((i + ½)/n − ½) L
            dx = L / self.n_strips
            sh = sv = sxh = sxv = 0.0
            for i in range(self.n_strips):
                xi = ((i + 0.5) / self.n_strips - 0.5) * L
                uh = vr + xi * r
                uv = wr - xi * q
                ah, av = jnp.abs(uh) * uh * dx, jnp.abs(uv) * uv * dx
                sh, sxh, sv, sxv = sh + ah, sxh + xi * ah, sv + av, sxv + xi * av
        Y_cf, N_cf = -kcf * sh, -kcf * sxh
        Z_cf, M_cf = -kcf * sv, kcf * sxv

        # propeller
        nps = n_rpm / 60.0
        Dp = p.prop_diameter
        Va = (1.0 - p.wake_fraction) * Ur
        an = jnp.abs(nps)
        fwd = nps > 0
        X_prop = rho * Dp**4 * (p.kt0 * an * nps + jnp.where(fwd, p.kt_slope * (Va / Dp) * an, 0.0))
        K_prop = rho * Dp**5 * (p.kq0 * an * nps + jnp.where(fwd, p.kq_slope * (Va / Dp) * an, 0.0))

        # fins
        qh = 0.5 * rho * (ur * ur + vr * vr)
        qv = 0.5 * rho * (ur * ur + wr * wr)
        Lr = qh * p.rudder_area * p.rudder_cl
        Ls = qv * p.stern_area * p.stern_cl
        Y_r = -Lr * dr
        Z_s = -Ls * ds
        X_fin = -Lr * dr * dr - Ls * ds * ds

        # rigid-body Coriolis (velocity-independent form, absolute ν)
        m = p.mass
        rg = (p.x_g, jnp.zeros_like(m), p.z_g)
        wxr = _cross(om, rg)
        vg = (u + wxr[0], v + wxr[1], w + wxr[2])
        fC = _cross(om, vg)
        fC = (m * fC[0], m * fC[1], m * fC[2])
        Ig_w = (p.Ix * pr, p.Iy * q, p.Iz * r)
        mC = _cross(rg, fC)
        gyro = _cross(om, Ig_w)
        CRB = (fC[0], fC[1], fC[2], mC[0] + gyro[0], mC[1] + gyro[1], mC[2] + gyro[2])

        # added-mass Coriolis
        a1, a2, a3, a4, a5, a6 = p.added_u, p.added_v, p.added_w, p.added_p, p.added_q, p.added_r
        if self.munk:
            A1v = (a1 * ur, a2 * vr, a3 * wr)
            A2w = (a4 * pr, a5 * q, a6 * r)
            t1 = _cross(om, A1v)
            t2 = _cross((ur, vr, wr), A1v)
            t3 = _cross(om, A2w)
            CA = (t1[0], t1[1], t1[2], t2[0] + t3[0], t2[1] + t3[1], t2[2] + t3[2])
        else:
            CA = (
                jnp.zeros_like(ur),
                -a3 * wr * pr,
                a2 * vr * pr,
                (a2 - a3) * vr * wr + (a6 - a5) * q * r,
                (a4 - a6) * r * pr,
                (a5 - a4) * pr * q,
            )

        # linear damping
        Dl = (p.damp_u * jnp.exp(-p.damp_u_decay * Ur) * ur, p.damp_v * vr, p.damp_w * wr,
              p.damp_p * pr, p.damp_q * q, p.damp_r * r)

        # restoring forces
        W, B = m * p.g, p.buoyancy
        WB = W - B
        zgb = p.z_g * W - p.z_b * B
        xgb = p.x_g * W - p.x_b * B
        gv = (WB * sth, -WB * cth * sphi, -WB * cth * cphi,
              zgb * cth * sphi, zgb * sth + xgb * cth * cphi, -xgb * cth * sphi)

        # fluid inertia: added mass on the fluid acceleration + Froude–Krylov at the CB
        mfl = B / p.g
        FK = (mfl * af[0], mfl * af[1], mfl * af[2])
        rb = (p.x_b, jnp.zeros_like(m), p.z_b)
        mFK = _cross(rb, FK)

        tau = (
            (1.0 - p.thrust_deduction) * X_prop + X_fin + X_ld + a1 * dnuc[0] + FK[0],
            Y_r + Y_cf + a2 * dnuc[1] + FK[1],
            Z_s + Z_ld + Z_cf + a3 * dnuc[2] + FK[2],
            p.prop_roll_scale * K_prop + mFK[0],
            -p.stern_x * Z_s + M_cf + mFK[1],
            p.rudder_x * Y_r + N_cf + mFK[2],
        )
        te = jnp.broadcast_to(cmd.tau_ext, (6,))
        tau = tuple(t + te[i] for i, t in enumerate(tau))
        F = tuple(t - c - ca_ - d - gg for t, c, ca_, d, gg in zip(tau, CRB, CA, Dl, gv))
        lon, lat = minv
        du, dw, dq = _apply_sym3(lon, F[0], F[2], F[4])
        dv, dp, dr_ = _apply_sym3(lat, F[1], F[3], F[5])

        # kinematics
        dN = R11 * u + R12 * v + R13 * w
        dE = R21 * u + R22 * v + R23 * w
        dD = R31 * u + R32 * v + R33 * w
        tth = sth / cth
        dphi = pr + (q * sphi + r * cphi) * tth
        dth = q * cphi - r * sphi
        dpsi = (q * sphi + r * cphi) / cth

        # actuators: saturated command, first-order lag, rate limit
        def lag(cur, c, lim, T, rate):
            return jnp.clip((jnp.clip(c, -lim, lim) - cur) / T, -rate, rate)

        d_rud = lag(x.rudder, cmd.rudder_cmd, p.fin_max, p.fin_time_constant, p.fin_rate_max)
        d_ste = lag(x.stern, cmd.stern_cmd, p.fin_max, p.fin_time_constant, p.fin_rate_max)
        d_rpm = lag(x.rpm, cmd.rpm_cmd, p.rpm_max, p.rpm_time_constant, p.rpm_rate_max)
        return AUVState(dN, dE, dD, dphi, dth, dpsi, du, dv, dw, dp, dq, dr_, d_rud, d_ste, d_rpm)

    # ------------------------------------------------------------------ helpers
    def kinetic_energy_relative(self, params: AUVParams, state: AUVState, fluid_ned=(0.0, 0.0, 0.0)) -> Array:
        """``½ ν_rᵀ M ν_r`` (the kinetic energy of the body and its added mass relative to a
        uniform fluid of NED velocity ``fluid_ned``)."""
        s = state
        x = AUVState(*s)
        dt = params.mass.dtype
        phi, th, psi = x.roll, x.pitch, x.yaw
        R = _rot(phi, th, psi)
        vc = R.T @ jnp.asarray(fluid_ned, dt)
        nu_r = jnp.stack([s.u - vc[0], s.v - vc[1], s.w - vc[2], s.p, s.q, s.r])
        return 0.5 * nu_r @ mass_matrix(params) @ nu_r


def _rot(phi, th, psi):
    return jnp.array(rotation(phi, th, psi))


#: The reference of the accuracy budget (docs/vehicle.md): RK4 at h = T/10 (0.01 s at T = 0.1 s),
#: the lags integrated with the body, the cross-flow integral exact. ``dataclasses.replace(REFERENCE,
#: preset=...)`` for another vehicle.
REFERENCE = AUV(n_sub=10, n_strips=None, actuators="rk4")
