"""Plain NumPy port of the guarded autopilot loop step (the benchmark's yardstick).

The same algorithm as :func:`mfacjax.scenarios.lv2_controllers.build_autopilot` with the ``"ieso_ffdl"``
controller (docs/autopilot.md §2, docs/equations.md §1–5), batched over the seeds: every signal
is an array of shape (B,), the 64 wave components and the cross-flow strips are (N, B) arrays.
Step ``k`` in causal order:

1. ocean at the true position: current ``(V_c cos β_c, V_c sin β_c, 0)`` plus the wave orbital
   velocity/acceleration ``Σ a_i ω_i e^{−k_i z} (cos θ_i, sin θ_i)``, ``θ_i = ω_i t − k_i (N cos χ
   + E sin χ) + ε_i`` (:mod:`mfacjax.ocean.waves`);
2. sensors: ``y_meas = y + σ z`` for position, depth, attitude, DVL velocity and rates (``z`` a
   (12, B) standard-normal draw per step, or given);
3. navigation: ``p̂(k) = p̂⁻(k) + K_nav (p_meas − p̂⁻(k))``, then ``p̂⁻(k+1) = p̂(k) + T R_meas ν_meas``;
4. ALOS guidance with waypoint switching (acceptance radius, crab-angle projection);
5. heading (wrapped) and pitch channels: FFDL(Ly, Lu)-MFAC with the projection PG estimator
   (on the increments normalised by the nominal scales ``s_i`` when the params hold them:
   ``h_i = ΔH_i / s_i``) and its reset rule, and the data-model IESO (bandwidth gains, rate
   limiter);
6. PI rate loops ``r_c − r → δ_r`` and ``q − q_c → δ_s`` (incremental form, setpoint weight
   ``b`` when given, rate limit then saturation at the fin limits), on the measured rate or, for
   a low-passed rate loop (``LowPassParams``), on ``y_f(k) = a y_f(k−1) + (1 − a) y(k)``,
   ``a = τ/(τ + T)``, ``y_f(0) = y(0)``;
7. the 6-DOF T-SEA I (:mod:`mfacjax.plants.auv.vehicle`, equations ported from
   ``benchmarks/vehicle_numba.py``): ``n_sub`` RK4 sub-steps of ``T/n_sub`` with the inputs held,
   the cross-flow integral in closed form (or ``n_strips`` strips), the fin and shaft lags solved
   exactly per sub-step (``actuators="exact"``) or integrated with the body;
8. path errors, monitors (surfaced after having dived, working depth, corridor), streaming metrics, fin activity,
   shaft energy, corner deviation, completion step; the guard (non-finite commands/state, then the
   monitor code) sets the status per seed and freezes a flagged seed's state.

Parameters are the JAX loop's own (``jax.device_get(loop.params(...))``: the same NamedTuples
with NumPy leaves), so both loops run the same numbers. The ocean realisation (current
direction, wave amplitudes, frequencies, phases, heading) is per seed and given by the caller
(:class:`OceanRealisation`); the sensor noise is drawn by ``noise(k)``. Units: SI, angles in rad.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

NEVER = np.iinfo(np.int32).max  # k_done / k_fail of a run that never completed / failed
# Status codes (mfacjax.base.Status)
OK, NONFINITE_INPUT, NONFINITE_OUTPUT, SURFACED, LEFT_DEPTH, LEFT_CORRIDOR, NOT_COMPLETED = 0, 1, 2, 5, 6, 7, 8
VEHICLE = ("north", "east", "down", "roll", "pitch", "yaw", "u", "v", "w", "p", "q", "r", "rudder", "stern", "rpm")
SIGNALS = ("cross_track", "depth", "heading", "pitch")
ACC = ("n", "sum_e2", "sum_abs_e", "max_abs_e", "sum_abs_du")


class OceanRealisation(NamedTuple):
    """One ocean per seed: current speed and direction (B,) [m/s, rad]; wave amplitude [m],
    ω [rad/s], wavenumber [rad/m], phase [rad], each (N, B); wave heading χ (B,) [rad]."""

    current_speed: np.ndarray
    current_direction: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray
    wavenumber: np.ndarray
    phase: np.ndarray
    heading: np.ndarray


def wrap_pi(x: np.ndarray) -> np.ndarray:
    """Angle wrapped to (−π, π] [rad] (the same formula as :func:`mfacjax.angles.wrap_pi`)."""
    return np.pi - np.mod(np.pi - x, 2.0 * np.pi)


def _fold(terms, like):
    """Left fold ``((t0 + t1) + t2) …`` (the library's :func:`mfacjax.estimators.fold_sum`)."""
    terms = list(terms)
    if not terms:
        return np.zeros_like(like)
    s = terms[0]
    for t in terms[1:]:
        s = s + t
    return s


def _clip(x, lo, hi):
    return np.minimum(np.maximum(x, lo), hi)


def _crossflow(a, b, L):
    """``(∫|a + bx|(a + bx) dx, ∫ x|a + bx|(a + bx) dx)`` over [−L/2, L/2] (as the library's
    ``crossflow_integrals``: polynomial without a sign change, ``|s|³`` closed form with one)."""
    sgn = np.sign(a)
    f_poly, m_poly = sgn * (a * a * L + b * b * L**3 / 12.0), sgn * a * b * L**3 / 6.0
    change = np.abs(a) < 0.5 * L * np.abs(b)
    bs = np.where(change, b, 1.0)
    s1, s2 = a - 0.5 * L * bs, a + 0.5 * L * bs
    c1, c2 = np.abs(s1) * s1 * s1, np.abs(s2) * s2 * s2
    d3 = c2 - c1
    return (np.where(change, d3 / (3.0 * bs), f_poly),
            np.where(change, ((s2 * c2 - s1 * c1) / 4.0 - a * d3 / 3.0) / (bs * bs), m_poly))


def _lag_exact(x0, cmd, lim, T, rate, t):
    """The lag with rate limit solved exactly at ``t``, the command held (as ``lag_rate_exact``)."""
    c = _clip(cmd, -lim, lim)
    e0 = c - x0
    a, sgn = np.abs(e0), np.sign(e0)
    t1 = np.maximum(a - rate * T, 0.0) / rate
    decay = sgn * np.minimum(a, rate * T) * np.exp((np.minimum(t1, t) - t) / T)
    return c - np.where(t < t1, sgn * (a - rate * t), decay)


def _inv_sym3(m11, m12, m13, m22, m23, m33):
    c11 = m22 * m33 - m23 * m23
    c12 = m13 * m23 - m12 * m33
    c13 = m12 * m23 - m13 * m22
    c22 = m11 * m33 - m13 * m13
    c23 = m12 * m13 - m11 * m23
    c33 = m11 * m22 - m12 * m12
    inv = 1.0 / (m11 * c11 + m12 * c12 + m13 * c13)
    return c11 * inv, c12 * inv, c13 * inv, c22 * inv, c23 * inv, c33 * inv


def _apply_sym3(c, x1, x2, x3):
    c11, c12, c13, c22, c23, c33 = c
    return c11 * x1 + c12 * x2 + c13 * x3, c12 * x1 + c22 * x2 + c23 * x3, c13 * x1 + c23 * x2 + c33 * x3


class NumpyAutopilot:
    """The guarded IESO-FFDL-MFAC autopilot loop on (B,) NumPy arrays.

    Args:
      params: the JAX loop's params as NumPy (``jax.device_get(autopilot("ieso_ffdl").params(...))``).
      Ly, Lu: FFDL windows of both attitude channels (the loop's ``Autopilot.Ly/Lu``).
      n_sub, n_strips, actuators: RK4 sub-steps per sample, cross-flow strips (``None``: closed
        form) and the lag integration (the vehicle's ``AUV`` config).
      corner_radius: [m] radius around inner waypoints for the corner deviation.
    """

    def __init__(self, params: dict, *, Ly: int = 1, Lu: int = 1, n_sub: int = 1, n_strips: int | None = None,
                 actuators: str = "exact", corner_radius: float = 30.0):
        self.p = params
        for name in ("heading", "pitch"):
            if getattr(params[name], "kappa", None) is not None:
                raise ValueError(
                    f"the port runs channels without the estimate applied outside the law; {name}.kappa is set"
                )
        self.Ly, self.Lu, self.L = Ly, Lu, Ly + Lu
        self.n_sub, self.n_strips, self.actuators = n_sub, n_strips, actuators
        pv = params["vehicle"]
        self.dt = pv.mass.dtype
        dt = self.dt
        self.minv = (
            _inv_sym3(
                pv.mass + pv.added_u,
                np.zeros_like(pv.mass),
                pv.mass * pv.z_g,
                pv.mass + pv.added_w,
                -pv.mass * pv.x_g,
                pv.Iy + pv.mass * (pv.x_g**2 + pv.z_g**2) + pv.added_q,
            ),
            _inv_sym3(
                pv.mass + pv.added_v,
                -pv.mass * pv.z_g,
                pv.mass * pv.x_g,
                pv.Ix + pv.mass * pv.z_g**2 + pv.added_p,
                -pv.mass * pv.x_g * pv.z_g,
                pv.Iz + pv.mass * pv.x_g**2 + pv.added_r,
            ),
        )
        L = pv.length
        if n_strips is not None:
            self.strip_x = (((np.arange(n_strips) + 0.5) / n_strips - 0.5).astype(dt) * L)[:, None]  # (n_strips, 1) [m]
        self.kcf = 0.5 * pv.rho * pv.diameter * pv.cd_crossflow * (1.0 if n_strips is None else L / n_strips)
        # guidance: per-segment geometry (the same arithmetic as LOS.geometry, tabulated once)
        wp = params["guidance"].waypoints
        a, b = wp[:-1], wp[1:]
        self.seg_a = a
        self.seg_dn, self.seg_de, self.seg_dd = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1], b[:, 2] - a[:, 2]
        self.seg_L = np.sqrt(self.seg_dn * self.seg_dn + self.seg_de * self.seg_de)
        self.seg_pi = np.arctan2(self.seg_de, self.seg_dn)
        self.seg_gamma = np.arctan2(-self.seg_dd, self.seg_L)
        self.seg_c, self.seg_s = self.seg_dn / self.seg_L, self.seg_de / self.seg_L
        self.seg_L2 = (self.seg_dn * self.seg_dn + self.seg_de * self.seg_de)[:, None]
        self.inner = wp[1:-1]
        self.corner_r2 = corner_radius**2
        self.c_stage = np.asarray([0.0, 0.5, 0.5, 1.0], dt)
        self.w_stage = np.asarray([1.0, 2.0, 2.0, 1.0], dt)

    # ------------------------------------------------------------------ init
    def init(self, ocean: OceanRealisation) -> dict[str, np.ndarray]:
        """State before step 0 for B = ``len(ocean.heading)`` seeds: the vehicle at rest at the
        origin, channels and rate loops at their start-up convention, empty metrics."""
        dt, p = self.dt, self.p
        B = ocean.heading.shape[0]
        z = np.zeros(B, dt)
        s = {f: z.copy() for f in VEHICLE}
        s.update(nav_n=z.copy(), nav_e=z.copy(), nav_d=z.copy(), seg=np.zeros(B, np.int32), y_int=z.copy(),
                 z_int=z.copy(), done=np.zeros(B, bool))
        for ch in ("h", "p"):
            phi1 = p["heading" if ch == "h" else "pitch"].controller.pg.phi1
            for i in range(self.L):
                s[f"{ch}_phi{i}"] = z + phi1[i]
                s[f"{ch}_dH{i}"] = z.copy()
            s.update({f"{ch}_y_prev": z.copy(), f"{ch}_u_prev": z.copy(), f"{ch}_dhat_prev": z.copy(),
                      f"{ch}_y_hat": z.copy(), f"{ch}_f_hat": z.copy()})  # ŷ(0) = y(0) = 0
        for r in ("yr", "pr"):
            s.update(
                {
                    f"{r}_e_prev": z.copy(),
                    f"{r}_y_prev": z.copy(),
                    f"{r}_d_prev": z.copy(),
                    f"{r}_u_prev": z.copy(),
                    f"{r}_first": np.ones(B, bool),
                    f"{r}_y_f": z.copy(),
                    f"{r}_lp_first": np.ones(B, bool),
                }
            )
        for n in SIGNALS:
            for a in ACC:
                s[f"acc_{n}_{a}"] = z.copy()
        s.update(fin_tv=z.copy(), energy=z.copy(), corner_max=z.copy(), k_done=np.full(B, NEVER, np.int32),
                 dived=np.zeros(B, bool))
        s.update(status=np.zeros(B, np.int32), k_fail=np.full(B, NEVER, np.int32), gk=np.zeros(B, np.int32))
        # the ocean realisation, precomputed per seed (constant over the run)
        self.ocean = ocean
        self.cur_n = ocean.current_speed * np.cos(ocean.current_direction)
        self.cur_e = ocean.current_speed * np.sin(ocean.current_direction)
        self.wave_ch, self.wave_sh = np.cos(ocean.heading), np.sin(ocean.heading)
        self.omega2 = ocean.omega**2
        return s

    # ------------------------------------------------------------------ blocks
    def fluid(self, k: int, north, east, down):
        """NED fluid velocity and acceleration at the vehicle at t = k T (current + waves)."""
        o = self.ocean
        t = self.dt.type(k) * self.p["ocean"].waves.sample_time
        z = np.maximum(down, 0.0)
        th = o.omega * t - o.wavenumber * (north * self.wave_ch + east * self.wave_sh) + o.phase
        c, s = np.cos(th), np.sin(th)
        decay = o.amplitude * np.exp(-o.wavenumber * z)
        aw, aw2 = decay * o.omega, decay * self.omega2
        uh, wd = np.sum(aw * c, axis=0), np.sum(aw * s, axis=0)
        ah, ad = -np.sum(aw2 * s, axis=0), np.sum(aw2 * c, axis=0)
        return (
            self.cur_n + uh * self.wave_ch,
            self.cur_e + uh * self.wave_sh,
            wd,
            ah * self.wave_ch,
            ah * self.wave_sh,
            ad,
        )

    def derivatives(self, x, cmd, fl):
        """ẋ of the 15 vehicle states (actuators + 6-DOF body; :meth:`mfacjax.plants.auv.AUV.derivatives`)."""
        P = self.p["vehicle"]
        north, east, down, phi, th, psi, u, v, w, pr, q, r, x_rud, x_ste, x_rpm = x
        sphi, cphi, sth, cth, spsi, cpsi = np.sin(phi), np.cos(phi), np.sin(th), np.cos(th), np.sin(psi), np.cos(psi)
        R11, R12, R13 = cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth
        R21, R22, R23 = spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi
        R31, R32, R33 = -sth, cth * sphi, cth * cphi
        fvn, fve, fvd, fan, fae, fad = fl
        uc, vc, wc = (
            R11 * fvn + R21 * fve + R31 * fvd,
            R12 * fvn + R22 * fve + R32 * fvd,
            R13 * fvn + R23 * fve + R33 * fvd,
        )
        a1f, a2f, a3f = (
            R11 * fan + R21 * fae + R31 * fad,
            R12 * fan + R22 * fae + R32 * fad,
            R13 * fan + R23 * fae + R33 * fad,
        )
        dnu1, dnu2, dnu3 = a1f - (q * wc - r * vc), a2f - (r * uc - pr * wc), a3f - (pr * vc - q * uc)
        ur, vr, wr = u - uc, v - vc, w - wc
        rho = P.rho
        Ur2 = ur * ur + vr * vr + wr * wr
        pos = Ur2 > 1e-12
        Ur = np.where(pos, np.sqrt(np.where(pos, Ur2, 1.0)), 0.0)
        pos_a = (ur * ur + wr * wr) > 1e-12
        alpha = np.where(pos_a, np.arctan2(np.where(pos_a, wr, 0.0), np.where(pos_a, ur, 1.0)), 0.0)
        ca, sa = np.cos(alpha), np.sin(alpha)
        dr = _clip(x_rud, -P.fin_max, P.fin_max)
        ds = _clip(x_ste, -P.fin_max, P.fin_max)
        n_rpm = _clip(x_rpm, -P.rpm_max, P.rpm_max)
        qS = 0.5 * rho * Ur2 * P.hull_area
        CL = P.cl_alpha * alpha
        FD = qS * (P.cd0 + P.k_induced * CL * CL)
        FL = qS * CL
        X_ld, Z_ld = -ca * FD + sa * FL, -sa * FD - ca * FL
        kcf = self.kcf
        if self.n_strips is None:  # the integral over the hull in closed form
            sh, sxh = _crossflow(vr, r, P.length)
            sv, sxv = _crossflow(wr, -q, P.length)
            Y_cf, N_cf, Z_cf, M_cf = -kcf * sh, -kcf * sxh, -kcf * sv, kcf * sxv
        else:  # midpoint strips: (n_strips, B)
            xs = self.strip_x
            uh, uv = vr + xs * r, wr - xs * q
            ah, av = np.abs(uh) * uh, np.abs(uv) * uv
            Y_cf, N_cf = -kcf * np.sum(ah, axis=0), -kcf * np.sum(xs * ah, axis=0)
            Z_cf, M_cf = -kcf * np.sum(av, axis=0), kcf * np.sum(xs * av, axis=0)
        nps = n_rpm / 60.0
        Dp = P.prop_diameter
        Va = (1.0 - P.wake_fraction) * Ur
        an = np.abs(nps)
        fwd = nps > 0
        X_prop = rho * Dp**4 * (P.kt0 * an * nps + np.where(fwd, P.kt_slope * (Va / Dp) * an, 0.0))
        K_prop = rho * Dp**5 * (P.kq0 * an * nps + np.where(fwd, P.kq_slope * (Va / Dp) * an, 0.0))
        Lr = 0.5 * rho * (ur * ur + vr * vr) * P.rudder_area * P.rudder_cl
        Ls = 0.5 * rho * (ur * ur + wr * wr) * P.stern_area * P.stern_cl
        Y_r, Z_s = -Lr * dr, -Ls * ds
        X_fin = -Lr * dr * dr - Ls * ds * ds
        m, xg, zg = P.mass, P.x_g, P.z_g
        # rigid-body Coriolis, velocity-independent form: f = m ω × (v + ω × r_g), r_g = (x_g, 0, z_g)
        vg1, vg2, vg3 = u + q * zg, v + (r * xg - pr * zg), w - q * xg
        f1, f2, f3 = m * (q * vg3 - r * vg2), m * (r * vg1 - pr * vg3), m * (pr * vg2 - q * vg1)
        C4 = -zg * f2 + (q * (P.Iz * r) - r * (P.Iy * q))
        C5 = (zg * f1 - xg * f3) + (r * (P.Ix * pr) - pr * (P.Iz * r))
        C6 = xg * f2 + (pr * (P.Iy * q) - q * (P.Ix * pr))
        A1, A2, A3, A4, A5, A6 = P.added_u, P.added_v, P.added_w, P.added_p, P.added_q, P.added_r
        CA2, CA3 = -A3 * wr * pr, A2 * vr * pr
        CA4 = (A2 - A3) * vr * wr + (A6 - A5) * q * r
        CA5, CA6 = (A4 - A6) * r * pr, (A5 - A4) * pr * q
        D1 = P.damp_u * np.exp(-P.damp_u_decay * Ur) * ur
        W, Bu = m * P.g, P.buoyancy
        WB, zgb, xgb = W - Bu, zg * W - P.z_b * Bu, xg * W - P.x_b * Bu
        mfl = Bu / P.g
        FK1, FK2, FK3 = mfl * a1f, mfl * a2f, mfl * a3f
        F1 = (1.0 - P.thrust_deduction) * X_prop + X_fin + X_ld + A1 * dnu1 + FK1 - f1 - D1 - WB * sth
        F2 = Y_r + Y_cf + A2 * dnu2 + FK2 - f2 - CA2 - P.damp_v * vr + WB * cth * sphi
        F3 = Z_s + Z_ld + Z_cf + A3 * dnu3 + FK3 - f3 - CA3 - P.damp_w * wr + WB * cth * cphi
        F4 = P.prop_roll_scale * K_prop - P.z_b * FK2 - C4 - CA4 - P.damp_p * pr - zgb * cth * sphi
        F5 = (
            -P.stern_x * Z_s
            + M_cf
            + (P.z_b * FK1 - P.x_b * FK3)
            - C5
            - CA5
            - P.damp_q * q
            - (zgb * sth + xgb * cth * cphi)
        )
        F6 = P.rudder_x * Y_r + N_cf + P.x_b * FK2 - C6 - CA6 - P.damp_r * r + xgb * cth * sphi
        lon, lat = self.minv
        du, dw, dq = _apply_sym3(lon, F1, F3, F5)
        dv, dp, dr_ = _apply_sym3(lat, F2, F4, F6)
        tth = sth / cth
        dphi = pr + (q * sphi + r * cphi) * tth
        dth = q * cphi - r * sphi
        dpsi = (q * sphi + r * cphi) / cth

        def lag(cur, c, lim, T, rate):
            return _clip((_clip(c, -lim, lim) - cur) / T, -rate, rate)

        return (R11 * u + R12 * v + R13 * w, R21 * u + R22 * v + R23 * w, R31 * u + R32 * v + R33 * w, dphi, dth, dpsi,
                du, dv, dw, dp, dq, dr_,
                lag(x_rud, cmd[0], P.fin_max, P.fin_time_constant, P.fin_rate_max),
                lag(x_ste, cmd[1], P.fin_max, P.fin_time_constant, P.fin_rate_max),
                lag(x_rpm, cmd[2], P.rpm_max, P.rpm_time_constant, P.rpm_rate_max))

    def vehicle_step(self, x, cmd, fl):
        """One sample: ``n_sub`` RK4 sub-steps of ``h = T/n_sub``, inputs held (stages summed as
        the library's loop form: ``acc = Σ w_i k_i``, ``x + (h/6) acc``)."""
        P = self.p["vehicle"]
        h = P.sample_time / self.n_sub
        exact = self.actuators == "exact"
        lags = ((cmd[0], P.fin_max, P.fin_time_constant, P.fin_rate_max),
                (cmd[1], P.fin_max, P.fin_time_constant, P.fin_rate_max),
                (cmd[2], P.rpm_max, P.rpm_time_constant, P.rpm_rate_max))
        for _ in range(self.n_sub):
            if exact:  # the actuators at h/2 and h, exactly; the stages see them at 0, h/2, h/2, h
                at = {c: tuple(_lag_exact(x[12 + j], *lags[j], c * h) for j in range(3)) for c in (0.5, 1.0)}
            k = tuple(np.zeros_like(xi) for xi in x)
            acc = k
            for c, wgt in zip(self.c_stage, self.w_stage):
                ch = c * h
                xs = tuple(xi + ch * ki for xi, ki in zip(x, k))
                if exact and c > 0:
                    xs = xs[:12] + at[float(c)]
                k = self.derivatives(xs, cmd, fl)
                acc = tuple(a + wgt * ki for a, ki in zip(acc, k))
            x = tuple(xi + (h / 6.0) * a for xi, a in zip(x, acc))
            if exact:
                x = x[:12] + at[1.0]
        return x

    def guidance(self, s, n, e, d):
        """ALOS with waypoint switching (:class:`mfacjax.guidance.LOS`, mode ``"alos"``)."""
        g = self.p["guidance"]
        last = self.seg_L.shape[0] - 1
        seg = s["seg"]

        def geom(i):
            a = self.seg_a[i]
            c, sn, L = self.seg_c[i], self.seg_s[i], self.seg_L[i]
            xn, xe = n - a[:, 0], e - a[:, 1]
            along = xn * c + xe * sn
            return along, -xn * sn + xe * c, d - (a[:, 2] + (along / L) * self.seg_dd[i]), L

        along, _, _, L = geom(seg)
        reached = along >= L - g.acceptance
        switch = reached & (seg < last)
        seg_new = np.where(switch, seg + 1, seg).astype(np.int32)
        done = s["done"] | (reached & (seg == last))
        y_int = np.where(switch, 0.0, s["y_int"])
        _, y_e, z_e, _ = geom(seg_new)
        D, Dv, T = g.lookahead, g.lookahead_v, g.T
        psi = self.seg_pi[seg_new] - y_int - np.arctan(y_e / D)
        theta = self.seg_gamma[seg_new] + s["z_int"] + np.arctan(z_e / Dv)
        y_int = _clip(y_int + T * g.gamma * D * y_e / np.sqrt(D * D + y_e * y_e), -g.crab_max, g.crab_max)
        z_int = _clip(s["z_int"] + T * g.gamma_v * Dv * z_e / np.sqrt(Dv * Dv + z_e * z_e), -g.crab_max_v, g.crab_max_v)
        theta = _clip(theta, -g.pitch_max, g.pitch_max)
        return wrap_pi(psi), theta, dict(seg=seg_new, y_int=y_int, z_int=z_int, done=done)

    def channel(self, ch: str, cp, op, s, y, y_ref, wrap: bool):
        """IESO-FFDL-MFAC channel (:class:`mfacjax.loops.channel.Channel`): d̂(k), PG update with
        reset, the law, limits, then the observer correction/prediction. Returns (u, Δu, new state)."""
        Ly, L, piv = self.Ly, self.L, self.Ly
        phi_prev = [s[f"{ch}_phi{i}"] for i in range(L)]
        dH_prev = [s[f"{ch}_dH{i}"] for i in range(L)]
        f_hat, y_hat = s[f"{ch}_f_hat"], s[f"{ch}_y_hat"]
        To = op.T
        dhat = To * (0.0 + f_hat)  # f_ff = 0 (no learned feedforward in a single trial)
        dy, err = y - s[f"{ch}_y_prev"], y_ref - y
        if wrap:
            dy, err = wrap_pi(dy), wrap_pi(err)
        pg = cp.pg
        sc = tuple(getattr(pg, "scale", ()))
        hn = [h / c for h, c in zip(dH_prev, sc)] if sc else dH_prev
        h2 = _fold((h * h for h in hn), dy)
        innov = dy - _fold((f * h for f, h in zip(phi_prev, dH_prev)), dy) - s[f"{ch}_dhat_prev"]
        gain = pg.eta * innov / (pg.mu + h2)
        step = [h / c for h, c in zip(hn, sc)] if sc else hn
        phi = [f + gain * h for f, h in zip(phi_prev, step)]
        eps2 = pg.eps * pg.eps
        reset = (_fold((f * f for f in phi), dy) <= eps2) | (h2 <= eps2) | (np.sign(phi[piv]) != np.sign(pg.phi1[piv]))
        phi = [np.where(reset, p1, f) for p1, f in zip(pg.phi1, phi)]
        dy_win = ([dy] + dH_prev[: Ly - 1]) if Ly > 0 else []
        du_past = dH_prev[Ly: L - 1]
        rho = cp.rho
        corr = _fold((r_ * f * h for r_, f, h in zip(rho[:Ly], phi[:Ly], dy_win)), dy) + _fold(
            (r_ * f * h for r_, f, h in zip(rho[piv + 1:], phi[piv + 1:], du_past)), dy)
        u_prev = s[f"{ch}_u_prev"]
        phi_p = phi[piv]
        u_raw = u_prev + phi_p * (rho[piv] * (err - dhat) - corr) / (cp.lam + phi_p * phi_p)
        lim = cp.limits
        u = _clip(_clip(u_raw, u_prev - lim.du_max, u_prev + lim.du_max), lim.u_min, lim.u_max)
        du = u - u_prev
        dH = dy_win + [du] + du_past
        increment = _fold((f * h for f, h in zip(phi, dH)), dy)
        # observer: e(k), ŷ(k+1), f̂(k+1) (bandwidth gains, rate limiter)
        w0 = op.omega0
        b1, b2 = 2.0 * w0, w0 * w0
        eo = y - y_hat
        if wrap:
            eo = wrap_pi(eo)
        y_hat_next = y_hat + increment + To * (0.0 + f_hat) + To * b1 * eo
        if wrap:
            y_hat_next = wrap_pi(y_hat_next)
        f_next = f_hat + _clip(To * b2 * eo, -op.xi, op.xi)
        new = {f"{ch}_phi{i}": phi[i] for i in range(L)}
        new.update({f"{ch}_dH{i}": dH[i] for i in range(L)})
        new.update({f"{ch}_y_prev": y, f"{ch}_u_prev": u, f"{ch}_dhat_prev": dhat, f"{ch}_y_hat": y_hat_next,
                    f"{ch}_f_hat": f_next})
        return u, du, new

    @staticmethod
    def rate_loop(r: str, pp, s, y, y_ref):
        """Incremental PID (:class:`mfacjax.controllers.PID`) with the fin limits, on the
        low-passed measurement for ``LowPassParams`` (:class:`mfacjax.controllers.base.LowPass`)."""
        new = {}
        tau, T_lp, pp = low_pass(pp)
        if tau is not None:
            lp = tau / (tau + T_lp)
            y = np.where(s[f"{r}_lp_first"], y, lp * s[f"{r}_y_f"] + (1.0 - lp) * y)
            new = {f"{r}_y_f": y, f"{r}_lp_first": np.zeros_like(s[f"{r}_lp_first"])}
        e = y_ref - y
        first = s[f"{r}_first"]
        e_prev = np.where(first, e, s[f"{r}_e_prev"])
        y_prev = np.where(first, y, s[f"{r}_y_prev"])
        a = pp.tf / (pp.tf + pp.T)
        d = a * s[f"{r}_d_prev"] - pp.kd * (1.0 - a) / pp.T * (y - y_prev)
        de = e - e_prev
        if getattr(pp, "b", None) is not None:  # setpoint weight: b Δy* − Δy = Δe + (b − 1) Δy*
            de = de + (pp.b - 1.0) * (de + (y - y_prev))
        u_prev = s[f"{r}_u_prev"]
        u_raw = u_prev + pp.kp * de + pp.ki * pp.T * e + (d - s[f"{r}_d_prev"])
        lim = pp.limits
        u = _clip(_clip(u_raw, u_prev - lim.du_max, u_prev + lim.du_max), lim.u_min, lim.u_max)
        return u, {f"{r}_e_prev": e, f"{r}_y_prev": y, f"{r}_d_prev": d, f"{r}_u_prev": u,
                   f"{r}_first": np.zeros_like(first), **new}

    def path_errors(self, n, e, d):
        """Horizontal distance to the polyline, depth error at its nearest point, 3-D distance."""
        a = self.seg_a
        dn, de = self.seg_dn[:, None], self.seg_de[:, None]
        t = _clip(((n - a[:, 0:1]) * dn + (e - a[:, 1:2]) * de) / self.seg_L2, 0.0, 1.0)
        hn, he = n - (a[:, 0:1] + t * dn), e - (a[:, 1:2] + t * de)
        h2 = hn * hn + he * he
        i = np.argmin(h2, axis=0)
        cols = np.arange(n.shape[0])
        ti, h2i = t[i, cols], h2[i, cols]
        dz = d - (a[i, 2] + ti * self.seg_dd[i])
        return np.sqrt(h2i + 1e-12), dz, np.sqrt(h2i + dz * dz + 1e-12)

    # ------------------------------------------------------------------ the loop step
    def step(self, s: dict, k: int, z: np.ndarray | None) -> tuple[dict, dict]:
        """Step ``k`` of every seed; ``z`` the (12, B) sensor-noise draw (``None``: no noise)."""
        p = self.p
        pv, sea, sens = p["vehicle"], p["sea"], p["ocean"].sensors
        T = pv.sample_time
        x = tuple(s[f] for f in VEHICLE)
        fl = self.fluid(k, s["north"], s["east"], s["down"])
        if z is None:
            m = x[:12]
        else:
            sig = (sens.sigma_position, sens.sigma_position, sens.sigma_depth, sens.sigma_attitude, sens.sigma_attitude,
                   sens.sigma_attitude, sens.sigma_velocity, sens.sigma_velocity, sens.sigma_velocity, sens.sigma_rate,
                   sens.sigma_rate, sens.sigma_rate)
            m = tuple(xi + si * z[i] for i, (xi, si) in enumerate(zip(x[:12], sig)))
        m_n, m_e, m_d, m_roll, m_pitch, m_yaw, m_u, m_v, m_w, m_p, m_q, m_r = m
        Kn = p["navigation"].gain
        nn = s["nav_n"] + Kn * (m_n - s["nav_n"])
        ne = s["nav_e"] + Kn * (m_e - s["nav_e"])
        nd = s["nav_d"] + Kn * (m_d - s["nav_d"])
        psi_ref, theta_ref, g_new = self.guidance(s, nn, ne, nd)
        r_cmd, du_h, h_new = self.channel(
            "h", p["heading"].controller, p["heading"].observer, s, wrap_pi(m_yaw), psi_ref, True
        )
        q_cmd, du_p, p_new = self.channel("p", p["pitch"].controller, p["pitch"].observer, s, m_pitch, theta_ref, False)
        rudder_cmd, yr_new = self.rate_loop("yr", p["yaw_rate"], s, m_r, r_cmd)
        stern_cmd, pr_new = self.rate_loop("pr", p["pitch_rate"], s, -m_q, -q_cmd)
        x1 = self.vehicle_step(x, (rudder_cmd, stern_cmd, sea.rpm), fl)
        # dead reckoning with the measured attitude and DVL velocity
        cph, sph, cth, sth, cps, sps = (
            np.cos(m_roll),
            np.sin(m_roll),
            np.cos(m_pitch),
            np.sin(m_pitch),
            np.cos(m_yaw),
            np.sin(m_yaw),
        )
        vn = cps * cth * m_u + (-sps * cph + cps * sth * sph) * m_v + (sps * sph + cps * cph * sth) * m_w
        ve = sps * cth * m_u + (cps * cph + sph * sth * sps) * m_v + (-cps * sph + sth * sps * cph) * m_w
        vd = -sth * m_u + cth * sph * m_v + cth * cph * m_w
        new = dict(zip(VEHICLE, x1))
        new.update(
            nav_n=nn + T * vn, nav_e=ne + T * ve, nav_d=nd + T * vd, **g_new, **h_new, **p_new, **yr_new, **pr_new
        )
        n1, e1, d1 = new["north"], new["east"], new["down"]
        h, dz, dist = self.path_errors(n1, e1, d1)
        e_psi = wrap_pi(psi_ref - new["yaw"])
        e_th = theta_ref - new["pitch"]
        saf = p["safety"]
        old_done = s["done"]
        flag = np.where((dist > saf.corridor) & ~old_done, LEFT_CORRIDOR, OK)
        flag = np.where(d1 > saf.max_depth, LEFT_DEPTH, flag)
        # surfaced = back above surface_depth after having been deeper than dive_depth (the launch at the surface is no
        # failure)
        dived = s["dived"] | (d1 > saf.dive_depth)
        flag = np.where(dived & (d1 < saf.surface_depth), SURFACED, flag).astype(np.int32)
        active = ~old_done
        va = active.astype(self.dt)
        for name, err, du in (
            ("cross_track", h, rudder_cmd - s["yr_u_prev"]),
            ("depth", dz, stern_cmd - s["pr_u_prev"]),
            ("heading", e_psi, du_h),
            ("pitch", e_th, du_p),
        ):
            e0 = np.where(active, err, 0.0)
            ae = np.abs(e0)
            pre = f"acc_{name}_"
            new[pre + "n"] = s[pre + "n"] + va
            new[pre + "sum_e2"] = s[pre + "sum_e2"] + e0 * e0
            new[pre + "sum_abs_e"] = s[pre + "sum_abs_e"] + ae
            new[pre + "max_abs_e"] = np.maximum(s[pre + "max_abs_e"], ae)
            new[pre + "sum_abs_du"] = s[pre + "sum_abs_du"] + np.abs(np.where(active, du, 0.0))
        fin = np.abs(new["rudder"] - s["rudder"]) + np.abs(new["stern"] - s["stern"])
        power = 2.0 * np.pi * pv.rho * pv.prop_diameter**5 * pv.kq0 * np.abs(new["rpm"] / 60.0) ** 3
        if self.inner.shape[0]:
            near = np.min((self.inner[:, 0:1] - n1) ** 2 + (self.inner[:, 1:2] - e1) ** 2, axis=0) < self.corner_r2
        else:
            near = np.zeros_like(active)
        new["fin_tv"] = s["fin_tv"] + np.where(active, fin, 0.0)
        new["energy"] = s["energy"] + np.where(active, power * T, 0.0)
        new["corner_max"] = np.where(active & near, np.maximum(s["corner_max"], h), s["corner_max"])
        new["k_done"] = np.where((s["k_done"] == NEVER) & g_new["done"], np.int32(k), s["k_done"]).astype(np.int32)
        new["dived"] = dived
        # guard: non-finite commands, then non-finite state, then the monitor flag; freeze flagged seeds
        fin_u = np.isfinite(r_cmd) & np.isfinite(q_cmd) & np.isfinite(rudder_cmd) & np.isfinite(stern_cmd)
        fin_y = np.ones_like(active)
        for f in VEHICLE[:12]:
            fin_y &= np.isfinite(new[f])
        code = np.where(fin_u, np.where(fin_y, OK, NONFINITE_OUTPUT), NONFINITE_INPUT)
        was_ok = s["status"] == OK
        status = np.where(was_ok, code, s["status"])
        failed = status != OK
        k_fail = np.where(was_ok & failed, s["gk"] + 1, s["k_fail"])
        newly = was_ok & (status == OK) & (flag != OK)
        status = np.where(newly, flag, status).astype(np.int32)
        k_fail = np.where(newly, s["gk"] + 1, k_fail).astype(np.int32)
        freeze = failed | newly
        out = {key: np.where(freeze, s[key], v) for key, v in new.items()}
        out.update(status=status, k_fail=k_fail, gk=s["gk"] + 1)
        outputs = dict(zip(VEHICLE[:12], x1[:12]), psi_ref=psi_ref, theta_ref=theta_ref, r_cmd=r_cmd, q_cmd=q_cmd,
                       rudder_cmd=rudder_cmd, stern_cmd=stern_cmd, cross_track=h, depth_error=dz, flag=flag)
        return out, outputs

    # ------------------------------------------------------------------ run
    def run(self, ocean: OceanRealisation, K: int, noise: Callable[[int], np.ndarray] | None = None,
            record: tuple[str, ...] = ()) -> dict[str, Any]:
        """K steps of every seed. ``noise(k)``: the (12, B) sensor draw of step k (``None``: noise
        off). Returns ``final`` (state dict), ``metrics``, ``status``, ``k_fail`` (B,) and the
        ``record``-ed outputs as (B, K) arrays."""
        s = self.init(ocean)
        rec = {n: [] for n in record}
        for k in range(K):
            s, o = self.step(s, k, None if noise is None else noise(k))
            for n in record:
                rec[n].append(o[n])
        done = s["k_done"] != NEVER
        incomplete = (s["status"] == OK) & ~done
        status = np.where(incomplete, NOT_COMPLETED, s["status"]).astype(np.int32)
        k_fail = np.where(incomplete, s["gk"], s["k_fail"]).astype(np.int32)
        return {"final": s, "metrics": self.metrics(s), "status": status, "k_fail": k_fail,
                "trajectory": {n: np.stack(v, axis=1) for n, v in rec.items()}}

    def metrics(self, s: dict) -> dict[str, np.ndarray]:
        """The loop's metrics (names of :meth:`mfacjax.loops.autopilot.Autopilot.metrics`)."""
        T = self.p["vehicle"].sample_time
        out = {}
        for name in SIGNALS:
            a = {k: s[f"acc_{name}_{k}"] for k in ACC}
            has = a["n"] > 0
            n = np.maximum(a["n"], 1.0)
            raw = {"rmse": np.sqrt(a["sum_e2"] / n), "iae": T * a["sum_abs_e"], "ise": T * a["sum_e2"],
                   "max_abs_e": a["max_abs_e"], "effort": a["sum_abs_du"]}
            out.update({f"{name}_{k}": np.where(has, v, np.nan) for k, v in raw.items()})
        out["fin_activity"] = s["fin_tv"]
        out["energy"] = s["energy"]
        out["corner_deviation"] = s["corner_max"]
        out["completion_time"] = np.where(s["k_done"] == NEVER, np.nan, (s["k_done"] + 1).astype(self.dt) * T)
        return out


def low_pass(pp: Any) -> tuple[Any, Any, Any]:
    """``(τ, T, PID params)`` of a rate loop's measurement low-pass: a ``LowPass(PID)`` wrapper
    (``tau``, ``T``, ``inner``) or the PID's own ``tm``; ``(None, None, pp)`` without one."""
    if hasattr(pp, "inner"):
        return pp.tau, pp.T, pp.inner
    if getattr(pp, "tm", None) is not None:
        return pp.tm, pp.T, pp
    return None, None, pp


def rng_noise(B: int, dtype, seed: int = 0) -> Callable[[int], np.ndarray]:
    """Sensor noise drawn by NumPy (a different realisation from JAX's, the same cost per step)."""
    rng = np.random.default_rng(seed)
    return lambda k: rng.standard_normal((12, B), dtype=np.dtype(dtype))


def ocean_from_jax(loop: Any, params: Any, keys: Any) -> OceanRealisation:
    """The JAX loop's ocean realisation per seed (current after the loop's direction rule, waves),
    as NumPy: what ``loop.init(params, key)`` draws, so both loops sail the same sea."""
    import jax

    st = jax.device_get(jax.vmap(lambda k: loop.init(params, k))(keys))
    inner = st
    while hasattr(inner, "loop"):  # below the Guard and Metrics wrappers
        inner = inner.loop
    oc = inner["ocean"]
    w = oc.waves
    return OceanRealisation(
        np.asarray(oc.current.speed),
        np.asarray(oc.current.direction),
        np.asarray(w.amplitude).T,
        np.asarray(w.omega).T,
        np.asarray(w.wavenumber).T,
        np.asarray(w.phase).T,
        np.asarray(w.heading),
    )


def noise_from_jax(loop: Any, params: Any, keys: Any, K: int) -> np.ndarray:
    """The JAX loop's sensor draws ``z`` (K, 12, B): ``mfacjax.rng.normals(sensor stream, k, 12)``
    (drawn by JAX: NumPy has no ``erfinv``; the draws are an input of the step, not part of it)."""
    import jax
    import jax.numpy as jnp

    from mfacjax import rng

    st = jax.vmap(lambda k: loop.init(params, k))(keys)
    inner = st
    while hasattr(inner, "loop"):  # below the Guard and Metrics wrappers
        inner = inner.loop
    streams = inner["ocean"].sensors
    dt = params["ocean"].sensors.sigma_depth.dtype
    draw = jax.vmap(lambda s: jax.vmap(lambda k: jnp.stack(rng.normals(s, k, 12, dt)))(jnp.arange(K)))
    return np.transpose(np.asarray(draw(streams)), (1, 2, 0))

