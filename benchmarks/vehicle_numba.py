"""numba port of the AUV sample step (actuators + 6-DOF dynamics + RK4 + ocean), for the benchmark.

Same equations as :mod:`mfacjax.plants.auv.vehicle` (Fossen REMUS layout, Munk couplings dropped,
cross-flow integral in closed form for ``n_strips = 0`` or ``n_strips`` midpoint strips, fin and
shaft lags solved exactly per sub-step for ``exact_lags`` or integrated with the body) and
:mod:`mfacjax.ocean` (current + wave orbital
velocity/acceleration at the vehicle, held over the sample). ``P`` is the parameter vector in the
field order of ``AUVParams``; ``X`` a (B, 15) state array in the order of ``AUVState``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from mfacjax.plants.auv.vehicle import AUVParams

IDX = {f: i for i, f in enumerate(AUVParams._fields)}
globals().update({"I_" + f: i for f, i in IDX.items()})


@nb.njit(cache=False, fastmath=False, inline="always")
def _cf(a, b, L):
    """(∫|a + bx|(a + bx) dx, ∫ x|a + bx|(a + bx) dx) over [−L/2, L/2], as crossflow_integrals."""
    if abs(a) < 0.5 * L * abs(b):
        s1 = a - 0.5 * L * b; s2 = a + 0.5 * L * b
        c1 = abs(s1) * s1 * s1; c2 = abs(s2) * s2 * s2
        return (c2 - c1) / (3.0 * b), ((s2 * c2 - s1 * c1) / 4.0 - a * (c2 - c1) / 3.0) / (b * b)
    sg = 1.0 if a > 0 else (-1.0 if a < 0 else 0.0)
    return sg * (a * a * L + b * b * L * L * L / 12.0), sg * a * b * L * L * L / 6.0


@nb.njit(cache=False, fastmath=False, inline="always")
def _lag_exact(x0, cmd, lim, T, rate, t):
    """Exact lag with rate limit at time t, the command held (as lag_rate_exact)."""
    c = min(max(cmd, -lim), lim)
    e0 = c - x0
    a = abs(e0)
    sg = 1.0 if e0 > 0 else (-1.0 if e0 < 0 else 0.0)
    t1 = max(a - rate * T, 0.0) / rate
    if t < t1:
        return c - sg * (a - rate * t)
    return c - sg * min(a, rate * T) * math.exp((min(t1, t) - t) / T)


@nb.njit(cache=False, fastmath=False)
def _rhs(P, x, cmd, fl, out, n_strips):
    rho = P[I_rho]; m = P[I_mass]; B = P[I_buoyancy]; g = P[I_g]
    xg = P[I_x_g]; zg = P[I_z_g]; xb = P[I_x_b]; zb = P[I_z_b]
    phi, th, psi = x[3], x[4], x[5]
    u, v, w, p, q, r = x[6], x[7], x[8], x[9], x[10], x[11]
    sf, cf, st, ct, sp, cp = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th), math.sin(psi), math.cos(psi)
    R11 = cp * ct; R12 = -sp * cf + cp * st * sf; R13 = sp * sf + cp * cf * st
    R21 = sp * ct; R22 = cp * cf + sf * st * sp; R23 = -cp * sf + st * sp * cf
    R31 = -st; R32 = ct * sf; R33 = ct * cf
    uc = R11 * fl[0] + R21 * fl[1] + R31 * fl[2]
    vc = R12 * fl[0] + R22 * fl[1] + R32 * fl[2]
    wc = R13 * fl[0] + R23 * fl[1] + R33 * fl[2]
    a1 = R11 * fl[3] + R21 * fl[4] + R31 * fl[5]
    a2_ = R12 * fl[3] + R22 * fl[4] + R32 * fl[5]
    a3_ = R13 * fl[3] + R23 * fl[4] + R33 * fl[5]
    dnu1 = a1 - (q * wc - r * vc)
    dnu2 = a2_ - (r * uc - p * wc)
    dnu3 = a3_ - (p * vc - q * uc)
    ur, vr, wr = u - uc, v - vc, w - wc
    s2 = ur * ur + vr * vr + wr * wr
    Ur = math.sqrt(s2) if s2 > 1e-12 else 0.0
    alpha = math.atan2(wr, ur) if (ur * ur + wr * wr) > 1e-12 else 0.0
    ca, sa = math.cos(alpha), math.sin(alpha)
    fm = P[I_fin_max]
    dr = min(max(x[12], -fm), fm); ds = min(max(x[13], -fm), fm)
    n = min(max(x[14], -P[I_rpm_max]), P[I_rpm_max])
    qS = 0.5 * rho * s2 * P[I_hull_area]
    CL = P[I_cl_alpha] * alpha
    FD = qS * (P[I_cd0] + P[I_k_induced] * CL * CL); FL = qS * CL
    Xld = -ca * FD + sa * FL; Zld = -sa * FD - ca * FL
    L = P[I_length]
    Ycf = 0.0; Ncf = 0.0; Zcf = 0.0; Mcf = 0.0
    if n_strips == 0:
        k = 0.5 * rho * P[I_diameter] * P[I_cd_crossflow]
        fh, mh = _cf(vr, r, L)
        fv, mv = _cf(wr, -q, L)
        Ycf = -k * fh; Ncf = -k * mh; Zcf = -k * fv; Mcf = k * mv
    else:
        dx = L / n_strips
        k = 0.5 * rho * P[I_diameter] * P[I_cd_crossflow] * dx
        for i in range(n_strips):
            xs = ((i + 0.5) / n_strips - 0.5) * L
            uh = vr + xs * r; uv = wr - xs * q
            fh = -k * abs(uh) * uh; fv = -k * abs(uv) * uv
            Ycf += fh; Ncf += xs * fh; Zcf += fv; Mcf -= xs * fv
    nps = n / 60.0; Dp = P[I_prop_diameter]; Va = (1 - P[I_wake_fraction]) * Ur; an = abs(nps)
    Xp = rho * Dp**4 * (P[I_kt0] * an * nps + (P[I_kt_slope] * (Va / Dp) * an if nps > 0 else 0.0))
    Kp = rho * Dp**5 * (P[I_kq0] * an * nps + (P[I_kq_slope] * (Va / Dp) * an if nps > 0 else 0.0))
    Lr = 0.5 * rho * (ur * ur + vr * vr) * P[I_rudder_area] * P[I_rudder_cl]
    Ls = 0.5 * rho * (ur * ur + wr * wr) * P[I_stern_area] * P[I_stern_cl]
    Yr = -Lr * dr; Zs = -Ls * ds; Xfin = -Lr * dr * dr - Ls * ds * ds
    # rigid-body Coriolis
    vg1 = u + q * zg; vg2 = v + (r * xg - p * zg); vg3 = w - q * xg
    f1 = m * (q * vg3 - r * vg2); f2 = m * (r * vg1 - p * vg3); f3 = m * (p * vg2 - q * vg1)
    Ix, Iy, Iz = P[I_Ix], P[I_Iy], P[I_Iz]
    C1, C2, C3 = f1, f2, f3
    C4 = (0.0 * f3 - zg * f2) + (q * Iz * r - r * Iy * q)
    C5 = (zg * f1 - xg * f3) + (r * Ix * p - p * Iz * r)
    C6 = (xg * f2 - 0.0 * f1) + (p * Iy * q - q * Ix * p)
    A1, A2, A3, A4, A5, A6 = P[I_added_u], P[I_added_v], P[I_added_w], P[I_added_p], P[I_added_q], P[I_added_r]
    CA2 = -A3 * wr * p; CA3 = A2 * vr * p
    CA4 = (A2 - A3) * vr * wr + (A6 - A5) * q * r; CA5 = (A4 - A6) * r * p; CA6 = (A5 - A4) * p * q
    D1 = P[I_damp_u] * math.exp(-P[I_damp_u_decay] * Ur) * ur
    W = m * g; WB = W - B; zgb = zg * W - zb * B; xgb = xg * W - xb * B
    g1 = WB * st; g2 = -WB * ct * sf; g3 = -WB * ct * cf
    g4 = zgb * ct * sf; g5 = zgb * st + xgb * ct * cf; g6 = -xgb * ct * sf
    mf = B / g
    FK1, FK2, FK3 = mf * a1, mf * a2_, mf * a3_
    mFK1 = 0.0 * FK3 - zb * FK2; mFK2 = zb * FK1 - xb * FK3; mFK3 = xb * FK2 - 0.0 * FK1
    F1 = (1 - P[I_thrust_deduction]) * Xp + Xfin + Xld + A1 * dnu1 + FK1 - C1 - D1 - g1
    F2 = Yr + Ycf + A2 * dnu2 + FK2 - C2 - CA2 - P[I_damp_v] * vr - g2
    F3 = Zs + Zld + Zcf + A3 * dnu3 + FK3 - C3 - CA3 - P[I_damp_w] * wr - g3
    F4 = P[I_prop_roll_scale] * Kp + mFK1 - C4 - CA4 - P[I_damp_p] * p - g4
    F5 = -P[I_stern_x] * Zs + Mcf + mFK2 - C5 - CA5 - P[I_damp_q] * q - g5
    F6 = P[I_rudder_x] * Yr + Ncf + mFK3 - C6 - CA6 - P[I_damp_r] * r - g6
    # M^-1 blocks
    m11 = m + A1; m13 = m * zg; m22l = m + A3; m23 = -m * xg; m33 = Iy + m * (xg * xg + zg * zg) + A5
    c11 = m22l * m33 - m23 * m23; c12 = m13 * m23 - 0.0 * m33; c13 = 0.0 * m23 - m13 * m22l
    c22 = m11 * m33 - m13 * m13; c23 = 0.0 * m13 - m11 * m23; c33 = m11 * m22l
    det = m11 * c11 + 0.0 * c12 + m13 * c13
    out[6] = (c11 * F1 + c12 * F3 + c13 * F5) / det
    out[8] = (c12 * F1 + c22 * F3 + c23 * F5) / det
    out[10] = (c13 * F1 + c23 * F3 + c33 * F5) / det
    n11 = m + A2
    n12 = -m * zg
    n13 = m * xg
    n22 = Ix + m * zg * zg + A4
    n23 = -m * xg * zg
    n33 = Iz + m * xg * xg + A6
    e11 = n22 * n33 - n23 * n23; e12 = n13 * n23 - n12 * n33; e13 = n12 * n23 - n13 * n22
    e22 = n11 * n33 - n13 * n13; e23 = n12 * n13 - n11 * n23; e33 = n11 * n22 - n12 * n12
    det2 = n11 * e11 + n12 * e12 + n13 * e13
    out[7] = (e11 * F2 + e12 * F4 + e13 * F6) / det2
    out[9] = (e12 * F2 + e22 * F4 + e23 * F6) / det2
    out[11] = (e13 * F2 + e23 * F4 + e33 * F6) / det2
    out[0] = R11 * u + R12 * v + R13 * w
    out[1] = R21 * u + R22 * v + R23 * w
    out[2] = R31 * u + R32 * v + R33 * w
    out[3] = p + (q * sf + r * cf) * st / ct
    out[4] = q * cf - r * sf
    out[5] = (q * sf + r * cf) / ct
    for j, (lim, T, rate) in enumerate(((fm, P[I_fin_time_constant], P[I_fin_rate_max]),
                                        (fm, P[I_fin_time_constant], P[I_fin_rate_max]),
                                        (P[I_rpm_max], P[I_rpm_time_constant], P[I_rpm_rate_max]))):
        c = min(max(cmd[j], -lim), lim)
        out[12 + j] = min(max((c - x[12 + j]) / T, -rate), rate)


def vehicle_vector(pv) -> np.ndarray:
    """``P``: the scalar leaves of ``AUVParams`` as float64 in field order (a nested field, as
    later model options may add, is NaN here: the port runs their defaults)."""
    return np.array([float(np.asarray(getattr(pv, f))) if np.ndim(getattr(pv, f)) == 0 else np.nan
                     for f in AUVParams._fields], dtype=np.float64)


@nb.njit(cache=False, fastmath=False)
def fluid_at(t, north, east, down, cn, ce, cd, wamp, wom, wk, wph, ch, sh, fl):
    """NED fluid velocity and acceleration at the vehicle into ``fl`` (6,): current ``(cn, ce, cd)``
    plus the waves ``Σ a_i ω_i e^{−k_i z} (cos θ_i, sin θ_i)``, ``θ_i = ω_i t − k_i (N ch + E sh) + ε_i``
    (one seed's (N,) wave arrays; ``ch, sh`` = cos, sin of the wave heading)."""
    z = max(down, 0.0)
    uh = 0.0; wd = 0.0; ah = 0.0; ad = 0.0
    for i in range(wamp.shape[0]):
        thc = wom[i] * t - wk[i] * (north * ch + east * sh) + wph[i]
        c, s = math.cos(thc), math.sin(thc)
        dec = wamp[i] * math.exp(-wk[i] * z)
        aw = dec * wom[i]; aw2 = aw * wom[i]
        uh += aw * c; wd += aw * s; ah -= aw2 * s; ad += aw2 * c
    fl[0] = cn + uh * ch; fl[1] = ce + uh * sh; fl[2] = cd + wd
    fl[3] = ah * ch; fl[4] = ah * sh; fl[5] = ad


@nb.njit(cache=False, fastmath=False)
def sample_step(P, x, cmd, fl, n_sub, n_strips, exact_lags, wk):
    """One sample period of one vehicle, in place on ``x`` (15,): ``n_sub`` RK4 sub-steps with
    ``cmd`` (3,) and ``fl`` held; ``exact_lags``: the actuators solved exactly over each sub-step
    (the body's stages see them at 0, h/2, h/2, h). ``wk``: a (7, 15) work array."""
    h = P[I_sample_time] / n_sub
    k1, k2, k3, k4, xt, ah_, af_ = wk[0], wk[1], wk[2], wk[3], wk[4], wk[5, :3], wk[6, :3]
    for _ in range(n_sub):
        if exact_lags:
            for j in range(3):
                lim = P[I_fin_max] if j < 2 else P[I_rpm_max]
                T = P[I_fin_time_constant] if j < 2 else P[I_rpm_time_constant]
                rate = P[I_fin_rate_max] if j < 2 else P[I_rpm_rate_max]
                ah_[j] = _lag_exact(x[12 + j], cmd[j], lim, T, rate, 0.5 * h)
                af_[j] = _lag_exact(x[12 + j], cmd[j], lim, T, rate, h)
        _rhs(P, x, cmd, fl, k1, n_strips)
        for j in range(15):
            xt[j] = x[j] + 0.5 * h * k1[j]
        if exact_lags:
            xt[12:15] = ah_
        _rhs(P, xt, cmd, fl, k2, n_strips)
        for j in range(15):
            xt[j] = x[j] + 0.5 * h * k2[j]
        if exact_lags:
            xt[12:15] = ah_
        _rhs(P, xt, cmd, fl, k3, n_strips)
        for j in range(15):
            xt[j] = x[j] + h * k3[j]
        if exact_lags:
            xt[12:15] = af_
        _rhs(P, xt, cmd, fl, k4, n_strips)
        for j in range(15):
            x[j] += h / 6.0 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j])
        if exact_lags:
            x[12:15] = af_


@nb.njit(cache=False)
def run_batch(P, X, cmd, cur, wamp, wom, wk, wph, whead, K, n_sub, n_strips, exact_lags=False):
    """K samples for every row of X (in place, one thread). ``cur`` (B, 3) NED current; waves
    (B, N); ``n_strips = 0``: the cross-flow integral in closed form; ``exact_lags``: see
    :func:`sample_step`."""
    work = np.empty((7, 15)); fl = np.empty(6)
    for b in range(X.shape[0]):
        x = X[b]
        ch, sh = math.cos(whead[b]), math.sin(whead[b])
        for kk in range(K):
            fluid_at(kk * P[I_sample_time], x[0], x[1], x[2], cur[b, 0], cur[b, 1], cur[b, 2], wamp[b], wom[b], wk[b],
                     wph[b], ch, sh, fl)
            sample_step(P, x, cmd, fl, n_sub, n_strips, exact_lags, work)
