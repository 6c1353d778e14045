"""numba port of the whole guarded autopilot loop step, ``prange`` over the seeds (all cores).

The same algorithm, step for step, as the NumPy port :class:`autopilot_numpy.NumpyAutopilot`
(docstring there: ocean, sensors, navigation, ALOS guidance, two IESO-FFDL-MFAC channels, PI rate
loops, the 6-DOF vehicle of :mod:`vehicle_numba`, path errors, monitors, metrics, the guard and its
freeze), with one difference in scope: the sensor noise is drawn here, inside the step, by the
project's counter-based stream (:mod:`mfacjax.rng`)::

    c = 12 k + i,   b(c) = h(h(c · 0x9E3779B9 + w1) XOR w0),   h = lowbias32
    float64 draws: m = b(2c) 2^20 + (b(2c+1) >> 12), u = (2m + 1) 2^−52 − 1
    float32 draws: m = b(c) >> 9,                    u = (2m + 1) 2^−23 − 1
    z = √2 erfinv(u)

so that the port does the work the JAX step does (no pre-drawn noise). ``erfinv`` is Winitzki's
closed-form start (relative error < 2·10⁻³) refined by Halley steps on ``erf`` (``erfc`` in the
tails, where ``1 − |u|`` is exact): two steps for float64 draws (to rounding), one for float32
draws (to ~10⁻⁸, below float32 resolution).

Every seed runs its K steps in scalar float64 code on one thread (``prange`` over seeds); the
state of one seed is a flat float64 vector (layout :data:`STATE`), copied into a new one each
step, kept only where the guard does not freeze the seed. A frozen seed keeps stepping from its
frozen state, as in the JAX loop (the same work per step for every seed).

Inputs come from the JAX loop: its params (``pack``), its ocean realisation
(:func:`autopilot_numpy.ocean_from_jax`) and its sensor streams (:func:`sensor_streams`). The
metrics, statuses and failure steps are read from the final state by the NumPy port's own
``metrics`` (one implementation of the metric formulas for both ports).
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

import autopilot_numpy as AN
import vehicle_numba as VN

VEH = AN.VEHICLE
REC_NAMES = VEH[:12] + ("psi_ref", "theta_ref", "r_cmd", "q_cmd", "rudder_cmd", "stern_cmd", "cross_track",
                        "depth_error", "flag")

# scalar parameters (pack), in this order
QN = ["nav_gain", "acceptance", "lookahead", "lookahead_v", "guid_T", "gamma", "gamma_v", "crab_max", "crab_max_v",
      "pitch_max"]
for _c in ("h", "p"):
    QN += [f"{_c}_{n}" for n in ("eta", "mu", "eps", "lam", "du_max", "u_min", "u_max", "To", "omega0", "xi")]
for _r in ("yr", "pr"):  # PID gains and limits, setpoint weight b (1: none), low-pass a = τ/(τ + T) and its flag
    QN += [f"{_r}_{n}" for n in ("tf", "T", "kd", "kp", "ki", "du_max", "u_min", "u_max", "b", "has_b", "lp_a", "lp")]
QN += ["sig_pos", "sig_depth", "sig_att", "sig_vel", "sig_rate", "rpm", "corridor", "max_depth", "dive_depth",
       "surface_depth", "wave_T", "corner_r2", "sample_time"]
globals().update({"Q_" + n: i for i, n in enumerate(QN)})

_M32 = np.uint64(0xFFFFFFFF)
_GOLD, _M1, _M2 = np.uint64(0x9E3779B9), np.uint64(0x7FEB352D), np.uint64(0x846CA68B)
_S16, _S15, _S12, _S9 = np.uint64(16), np.uint64(15), np.uint64(12), np.uint64(9)
NEVER = float(AN.NEVER)


def state_layout(L: int) -> list[str]:
    """Names of the per-seed state vector for FFDL windows of total length ``L`` = Ly + Lu."""
    names = list(VEH) + ["nav_n", "nav_e", "nav_d", "seg", "y_int", "z_int", "done"]
    for ch in ("h", "p"):
        names += [f"{ch}_phi{i}" for i in range(L)] + [f"{ch}_dH{i}" for i in range(L)]
        names += [f"{ch}_{n}" for n in ("y_prev", "u_prev", "dhat_prev", "y_hat", "f_hat")]
    for r in ("yr", "pr"):
        names += [f"{r}_{n}" for n in ("e_prev", "y_prev", "d_prev", "u_prev", "first", "y_f", "lp_first")]
    for s in AN.SIGNALS:
        names += [f"acc_{s}_{a}" for a in AN.ACC]
    return names + ["fin_tv", "energy", "corner_max", "k_done", "dived", "status", "k_fail", "gk"]


# offsets in the state vector that do not depend on L (the channel blocks do: see _offsets)
S_NAV, S_SEG, S_YINT, S_ZINT, S_DONE = 15, 18, 19, 20, 21
S_CH0 = 22


# ----------------------------------------------------------------------------- random draws
@nb.njit(cache=False)
def _h32(x):
    x = x ^ (x >> _S16)
    x = (x * _M1) & _M32
    x = x ^ (x >> _S15)
    x = (x * _M2) & _M32
    return x ^ (x >> _S16)


@nb.njit(cache=False)
def _bits(w0, w1, c):
    return _h32(_h32((((c * _GOLD) & _M32) + w1) & _M32) ^ w0)


@nb.njit(cache=False)
def erfinv(u, halley):
    """erfinv(u) for |u| < 1: Winitzki's start, then ``halley`` Halley steps on erf/erfc."""
    a = 0.147
    ln = math.log((1.0 - u) * (1.0 + u))
    t = 2.0 / (math.pi * a) + 0.5 * ln
    x = math.sqrt(math.sqrt(t * t - ln / a) - t)
    x = x if u >= 0.0 else -x
    au = abs(u)
    for _ in range(halley):
        # f = erf(x) − u, written as erfc(|x|) − (1 − |u|) in the tails (1 − |u| is exact there)
        if au < 0.5:
            f = math.erf(x) - u
        else:
            f = (1.0 - au) - math.erfc(abs(x))
            f = f if x >= 0.0 else -f
        dx = f / (1.1283791670955126 * math.exp(-x * x))
        x = x - dx / (1.0 + x * dx)
    return x


@nb.njit(cache=False)
def normal(w0, w1, k, i, n, f64):
    """Draw ``i`` of the ``n`` standard normals of step ``k`` of the stream (w0, w1) (uint64 words)."""
    c = np.uint64(k * n + i)
    if f64:
        hi = _bits(w0, w1, (c * np.uint64(2)) & _M32)
        lo = _bits(w0, w1, (c * np.uint64(2) + np.uint64(1)) & _M32)
        m = float(hi) * 1048576.0 + float(lo >> _S12)
        u = (2.0 * m + 1.0) * 2.0**-52 - 1.0
        return 1.4142135623730951 * erfinv(u, 2)
    m = float(_bits(w0, w1, c & _M32) >> _S9)
    u = (2.0 * m + 1.0) * 2.0**-23 - 1.0
    return 1.4142135623730951 * erfinv(u, 1)


# ----------------------------------------------------------------------------- blocks
@nb.njit(cache=False)
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


@nb.njit(cache=False)
def _wrap(x):
    return math.pi - (math.pi - x) % (2.0 * math.pi)


@nb.njit(cache=False)
def _sign(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@nb.njit(cache=False)
def _channel(Q, q0, phi1, rho, scale, S, N, o, L, Ly, y, y_ref, wrap):
    """IESO-FFDL-MFAC channel (as NumpyAutopilot.channel) on the state block at offset ``o`` of
    ``S``, written into ``N``; ``q0`` the channel's first index in Q; ``scale`` the PG
    estimator's nominal scales of ΔH (ones without: x / 1 is x exactly). Returns (u, Δu)."""
    piv = Ly
    po, ho, so = o, o + L, o + 2 * L  # phi, dH, scalars (y_prev, u_prev, dhat_prev, y_hat, f_hat)
    f_hat, y_hat = S[so + 4], S[so + 3]
    To = Q[q0 + 7]
    dhat = To * (0.0 + f_hat)
    dy, err = y - S[so], y_ref - y
    if wrap:
        dy, err = _wrap(dy), _wrap(err)
    h2 = 0.0
    fh = 0.0
    for i in range(L):
        hn = S[ho + i] / scale[i]
        h2 += hn * hn
        fh += S[po + i] * S[ho + i]
    innov = dy - fh - S[so + 2]
    gain = Q[q0] * innov / (Q[q0 + 1] + h2)
    p2 = 0.0
    for i in range(L):
        N[po + i] = S[po + i] + gain * (S[ho + i] / scale[i] / scale[i])
        p2 += N[po + i] * N[po + i]
    eps2 = Q[q0 + 2] * Q[q0 + 2]
    if (p2 <= eps2) or (h2 <= eps2) or (_sign(N[po + piv]) != _sign(phi1[piv])):
        for i in range(L):
            N[po + i] = phi1[i]
    # ΔH(k) = [Δy(k), Δy(k−1) …, Δu(k), Δu(k−1) …]: dy window, then the applied Δu, then past Δu
    c1 = 0.0
    for i in range(Ly):
        dwi = dy if i == 0 else S[ho + i - 1]
        c1 += rho[i] * N[po + i] * dwi
    c2 = 0.0
    for j in range(L - Ly - 1):
        c2 += rho[piv + 1 + j] * N[po + piv + 1 + j] * S[ho + Ly + j]
    corr = c1 + c2
    u_prev = S[so + 1]
    ph = N[po + piv]
    u_raw = u_prev + ph * (rho[piv] * (err - dhat) - corr) / (Q[q0 + 3] + ph * ph)
    u = _clip(_clip(u_raw, u_prev - Q[q0 + 4], u_prev + Q[q0 + 4]), Q[q0 + 5], Q[q0 + 6])
    du = u - u_prev
    for i in range(1, Ly):  # the windows move by one sample: ΔH(k)[i] = ΔH(k−1)[i−1] within each part
        N[ho + i] = S[ho + i - 1]
    for j in range(L - Ly - 1):
        N[ho + Ly + 1 + j] = S[ho + Ly + j]
    if Ly > 0:
        N[ho] = dy
    N[ho + Ly] = du
    inc = 0.0
    for i in range(L):
        inc += N[po + i] * N[ho + i]
    w0 = Q[q0 + 8]
    eo = y - y_hat
    if wrap:
        eo = _wrap(eo)
    yn = y_hat + inc + To * (0.0 + f_hat) + To * (2.0 * w0) * eo
    if wrap:
        yn = _wrap(yn)
    N[so], N[so + 1], N[so + 2], N[so + 3] = y, u, dhat, yn
    N[so + 4] = f_hat + _clip(To * (w0 * w0) * eo, -Q[q0 + 9], Q[q0 + 9])
    return u, du


@nb.njit(cache=False)
def _rate(Q, q0, S, N, o, y, y_ref):
    """Incremental PID with the fin limits (as NumpyAutopilot.rate_loop) at state offset ``o``,
    on the low-passed measurement when the Q flag says so."""
    if Q[q0 + 11] != 0.0:
        lp = Q[q0 + 10]
        y = y if S[o + 6] != 0.0 else lp * S[o + 5] + (1.0 - lp) * y
        N[o + 5], N[o + 6] = y, 0.0
    e = y_ref - y
    first = S[o + 4] != 0.0
    e_prev = e if first else S[o]
    y_prev = y if first else S[o + 1]
    tf, T = Q[q0], Q[q0 + 1]
    a = tf / (tf + T)
    d = a * S[o + 2] - Q[q0 + 2] * (1.0 - a) / T * (y - y_prev)
    u_prev = S[o + 3]
    de = e - e_prev
    if Q[q0 + 9] != 0.0:
        de = de + (Q[q0 + 8] - 1.0) * (de + (y - y_prev))
    u_raw = u_prev + Q[q0 + 3] * de + Q[q0 + 4] * T * e + (d - S[o + 2])
    u = _clip(_clip(u_raw, u_prev - Q[q0 + 5], u_prev + Q[q0 + 5]), Q[q0 + 6], Q[q0 + 7])
    N[o], N[o + 1], N[o + 2], N[o + 3], N[o + 4] = e, y, d, u, 0.0
    return u


@nb.njit(cache=False)
def _geom(G, i, n, e, d):
    """(along, cross-track, vertical error) of (n, e, d) on segment ``i`` (G row: a_n a_e a_d dn de
    dd L pi gamma c s L2)."""
    xn, xe = n - G[i, 0], e - G[i, 1]
    along = xn * G[i, 9] + xe * G[i, 10]
    return along, -xn * G[i, 10] + xe * G[i, 9], d - (G[i, 2] + (along / G[i, 6]) * G[i, 5])


@nb.njit(cache=False)
def _seed(
    P, Q, PHI1, RHO, SCALE, G, INNER, S, N, cn, ce, wamp, wom, wkn, wph, ch, sh, w0, w1, K, L, Ly, n_sub, f64, rec
):
    """K steps of one seed, in place on its state vector ``S``."""
    work = np.empty((7, 15))
    fl = np.empty(6)
    xs = np.empty(15)
    cmd = np.empty(3)
    z = np.empty(12)
    sig = np.empty(12)
    for i in range(12):
        sig[i] = Q[(Q_sig_pos, Q_sig_pos, Q_sig_depth, Q_sig_att, Q_sig_att, Q_sig_att, Q_sig_vel, Q_sig_vel, Q_sig_vel,
                    Q_sig_rate, Q_sig_rate, Q_sig_rate)[i]]
    CW = 2 * L + 5
    o_h, o_p = S_CH0, S_CH0 + CW
    o_yr = S_CH0 + 2 * CW
    o_pr = o_yr + 7
    o_acc = o_pr + 7
    o_misc = o_acc + 20  # fin_tv, energy, corner_max, k_done, dived, status, k_fail, gk
    last = G.shape[0] - 1
    T = Q[Q_sample_time]
    Kn = Q[Q_nav_gain]
    for k in range(K):
        N[:] = S
        VN.fluid_at(k * Q[Q_wave_T], S[0], S[1], S[2], cn, ce, 0.0, wamp, wom, wkn, wph, ch, sh, fl)
        for i in range(12):
            z[i] = normal(w0, w1, k, i, 12, f64)
            xs[i] = S[i] + sig[i] * z[i]
        m_n, m_e, m_d, m_roll, m_pitch, m_yaw = xs[0], xs[1], xs[2], xs[3], xs[4], xs[5]
        nn = S[S_NAV] + Kn * (m_n - S[S_NAV])
        ne = S[S_NAV + 1] + Kn * (m_e - S[S_NAV + 1])
        nd = S[S_NAV + 2] + Kn * (m_d - S[S_NAV + 2])
        # ALOS guidance with waypoint switching
        seg = int(S[S_SEG])
        along, _, _ = _geom(G, seg, nn, ne, nd)
        reached = along >= G[seg, 6] - Q[Q_acceptance]
        switch = reached and seg < last
        seg_new = seg + 1 if switch else seg
        done = (S[S_DONE] != 0.0) or (reached and seg == last)
        y_int = 0.0 if switch else S[S_YINT]
        _, y_e, z_e = _geom(G, seg_new, nn, ne, nd)
        D, Dv, gT = Q[Q_lookahead], Q[Q_lookahead_v], Q[Q_guid_T]
        psi_ref = _wrap(G[seg_new, 7] - y_int - math.atan(y_e / D))
        theta_ref = G[seg_new, 8] + S[S_ZINT] + math.atan(z_e / Dv)
        N[S_YINT] = _clip(
            y_int + gT * Q[Q_gamma] * D * y_e / math.sqrt(D * D + y_e * y_e), -Q[Q_crab_max], Q[Q_crab_max]
        )
        N[S_ZINT] = _clip(S[S_ZINT] + gT * Q[Q_gamma_v] * Dv * z_e / math.sqrt(Dv * Dv + z_e * z_e), -Q[Q_crab_max_v],
                          Q[Q_crab_max_v])
        theta_ref = _clip(theta_ref, -Q[Q_pitch_max], Q[Q_pitch_max])
        N[S_SEG] = seg_new
        N[S_DONE] = 1.0 if done else 0.0
        r_cmd, du_h = _channel(Q, Q_h_eta, PHI1[0], RHO[0], SCALE[0], S, N, o_h, L, Ly, _wrap(m_yaw), psi_ref, True)
        q_cmd, du_p = _channel(Q, Q_p_eta, PHI1[1], RHO[1], SCALE[1], S, N, o_p, L, Ly, m_pitch, theta_ref, False)
        rudder_cmd = _rate(Q, Q_yr_tf, S, N, o_yr, xs[11], r_cmd)
        stern_cmd = _rate(Q, Q_pr_tf, S, N, o_pr, -xs[10], -q_cmd)
        cmd[0], cmd[1], cmd[2] = rudder_cmd, stern_cmd, Q[Q_rpm]
        VN.sample_step(P, N[:15], cmd, fl, n_sub, 0, True, work)
        # dead reckoning with the measured attitude and DVL velocity
        cph, sph, cth, sth = math.cos(m_roll), math.sin(m_roll), math.cos(m_pitch), math.sin(m_pitch)
        cps, sps = math.cos(m_yaw), math.sin(m_yaw)
        m_u, m_v, m_w = xs[6], xs[7], xs[8]
        vn = cps * cth * m_u + (-sps * cph + cps * sth * sph) * m_v + (sps * sph + cps * cph * sth) * m_w
        ve = sps * cth * m_u + (cps * cph + sph * sth * sps) * m_v + (-cps * sph + sth * sps * cph) * m_w
        vd = -sth * m_u + cth * sph * m_v + cth * cph * m_w
        N[S_NAV], N[S_NAV + 1], N[S_NAV + 2] = nn + T * vn, ne + T * ve, nd + T * vd
        # path errors on the new true position: nearest point of the polyline
        n1, e1, d1 = N[0], N[1], N[2]
        best, ib, tb = np.inf, 0, 0.0
        for i in range(G.shape[0]):
            t = _clip(((n1 - G[i, 0]) * G[i, 3] + (e1 - G[i, 1]) * G[i, 4]) / G[i, 11], 0.0, 1.0)
            hn, he = n1 - (G[i, 0] + t * G[i, 3]), e1 - (G[i, 1] + t * G[i, 4])
            h2 = hn * hn + he * he
            if h2 < best:
                best, ib, tb = h2, i, t
        dz = d1 - (G[ib, 2] + tb * G[ib, 5])
        hdist = math.sqrt(best + 1e-12)
        dist = math.sqrt(best + dz * dz + 1e-12)
        e_psi = _wrap(psi_ref - N[5])
        e_th = theta_ref - N[4]
        old_done = S[S_DONE] != 0.0
        flag = AN.LEFT_CORRIDOR if (dist > Q[Q_corridor] and not old_done) else AN.OK
        if d1 > Q[Q_max_depth]:
            flag = AN.LEFT_DEPTH
        dived = (S[o_misc + 4] != 0.0) or (d1 > Q[Q_dive_depth])
        if dived and d1 < Q[Q_surface_depth]:
            flag = AN.SURFACED
        active = not old_done
        for j in range(4):
            if j == 0:
                err, du = hdist, rudder_cmd - S[o_yr + 3]
            elif j == 1:
                err, du = dz, stern_cmd - S[o_pr + 3]
            elif j == 2:
                err, du = e_psi, du_h
            else:
                err, du = e_th, du_p
            e0 = err if active else 0.0
            ae = abs(e0)
            a0 = o_acc + 5 * j
            N[a0] = S[a0] + (1.0 if active else 0.0)
            N[a0 + 1] = S[a0 + 1] + e0 * e0
            N[a0 + 2] = S[a0 + 2] + ae
            N[a0 + 3] = max(S[a0 + 3], ae)
            N[a0 + 4] = S[a0 + 4] + abs(du if active else 0.0)
        fin = abs(N[12] - S[12]) + abs(N[13] - S[13])
        power = 2.0 * math.pi * P[VN.I_rho] * P[VN.I_prop_diameter] ** 5 * P[VN.I_kq0] * abs(N[14] / 60.0) ** 3
        near = False
        if INNER.shape[0] > 0:
            md = np.inf
            for i in range(INNER.shape[0]):
                md = min(md, (INNER[i, 0] - n1) ** 2 + (INNER[i, 1] - e1) ** 2)
            near = md < Q[Q_corner_r2]
        if active:
            N[o_misc] = S[o_misc] + fin
            N[o_misc + 1] = S[o_misc + 1] + power * T
            if near:
                N[o_misc + 2] = max(S[o_misc + 2], hdist)
        if S[o_misc + 3] == NEVER and done:
            N[o_misc + 3] = k
        N[o_misc + 4] = 1.0 if dived else 0.0
        # guard: non-finite commands, then non-finite state, then the monitor flag; freeze
        fin_u = math.isfinite(r_cmd) and math.isfinite(q_cmd) and math.isfinite(rudder_cmd) and math.isfinite(stern_cmd)
        fin_y = True
        for i in range(12):
            fin_y = fin_y and math.isfinite(N[i])
        code = (AN.OK if fin_y else AN.NONFINITE_OUTPUT) if fin_u else AN.NONFINITE_INPUT
        status, k_fail, gk = S[o_misc + 5], S[o_misc + 6], S[o_misc + 7]
        was_ok = status == AN.OK
        if was_ok:
            status = code
        failed = status != AN.OK
        if was_ok and failed:
            k_fail = gk + 1
        newly = was_ok and status == AN.OK and flag != AN.OK
        if newly:
            status, k_fail = flag, gk + 1
        if rec.shape[1] == K:
            for i in range(12):
                rec[i, k] = N[i]
            rec[12, k], rec[13, k], rec[14, k], rec[15, k] = psi_ref, theta_ref, r_cmd, q_cmd
            rec[16, k], rec[17, k], rec[18, k], rec[19, k], rec[20, k] = rudder_cmd, stern_cmd, hdist, dz, flag
        if not (failed or newly):
            S[:] = N
        S[o_misc + 5], S[o_misc + 6], S[o_misc + 7] = status, k_fail, gk + 1


@nb.njit(cache=False, parallel=True)
def run_seeds(P, Q, PHI1, RHO, SCALE, G, INNER, S, cur, wamp, wom, wkn, wph, whead, w0, w1, K, Ly, n_sub, f64, REC):
    """K steps of every seed (rows of ``S``, in place), ``prange`` over the seeds. ``REC``
    (B, 21, K) receives the recorded signals (:data:`REC_NAMES`) when its last axis is K."""
    L = PHI1.shape[1]
    for b in nb.prange(S.shape[0]):
        N = np.empty(S.shape[1])
        _seed(P, Q, PHI1, RHO, SCALE, G, INNER, S[b], N, cur[b, 0], cur[b, 1], wamp[b], wom[b], wkn[b], wph[b],
              math.cos(whead[b]), math.sin(whead[b]), w0[b], w1[b], K, L, Ly, n_sub, f64, REC[b])


# ----------------------------------------------------------------------------- driver
def sensor_streams(loop: Any, params: Any, keys: Any) -> tuple[np.ndarray, np.ndarray]:
    """The (w0, w1) words (B,) of each seed's sensor-noise stream, as the JAX loop derives them."""
    import jax

    def words(p, k):
        st = loop.init(p, k)
        while hasattr(st, "loop"):  # below the Guard and Metrics wrappers
            st = st.loop
        return st["ocean"].sensors

    s = jax.device_get(jax.jit(jax.vmap(words, in_axes=(None, 0)))(params, keys))
    return np.asarray(s.w0).astype(np.uint64), np.asarray(s.w1).astype(np.uint64)


class NumbaAutopilot:
    """The guarded IESO-FFDL-MFAC autopilot loop, one seed per thread (numba ``prange``).

    Args: as :class:`autopilot_numpy.NumpyAutopilot` (the JAX loop's params as NumPy, the FFDL
    windows, the vehicle model: ``n_strips`` must be ``None`` and ``actuators`` ``"exact"``, the
    model choices of the JAX loop, docs/vehicle.md).
    """

    def __init__(self, params: dict, *, Ly: int = 1, Lu: int = 1, n_sub: int = 1, n_strips: int | None = None,
                 actuators: str = "exact", corner_radius: float = 30.0):
        if n_strips is not None or actuators != "exact":
            raise ValueError(
                f"the numba port runs the closed-form cross-flow and exact lags, got n_strips={n_strips!r}, "
                f"actuators={actuators!r}"
            )
        self.ref = AN.NumpyAutopilot(params, Ly=Ly, Lu=Lu, n_sub=n_sub, n_strips=n_strips, actuators=actuators,
                                     corner_radius=corner_radius)  # its tables and its metrics
        self.Ly, self.L, self.n_sub = Ly, Ly + Lu, n_sub
        p, r = params, self.ref
        self.P = VN.vehicle_vector(p["vehicle"])
        g, sens, saf = p["guidance"], p["ocean"].sensors, p["safety"]
        q = dict(
            nav_gain=p["navigation"].gain,
            acceptance=g.acceptance,
            lookahead=g.lookahead,
            lookahead_v=g.lookahead_v,
            guid_T=g.T,
            gamma=g.gamma,
            gamma_v=g.gamma_v,
            crab_max=g.crab_max,
            crab_max_v=g.crab_max_v,
            pitch_max=g.pitch_max,
            sig_pos=sens.sigma_position,
            sig_depth=sens.sigma_depth,
            sig_att=sens.sigma_attitude,
            sig_vel=sens.sigma_velocity,
            sig_rate=sens.sigma_rate,
            rpm=p["sea"].rpm,
            corridor=saf.corridor,
            max_depth=saf.max_depth,
            dive_depth=saf.dive_depth,
            surface_depth=saf.surface_depth,
            wave_T=p["ocean"].waves.sample_time,
            corner_r2=r.corner_r2,
            sample_time=p["vehicle"].sample_time,
        )
        for c, name in (("h", "heading"), ("p", "pitch")):
            cp, op = p[name].controller, p[name].observer
            q.update({f"{c}_eta": cp.pg.eta, f"{c}_mu": cp.pg.mu, f"{c}_eps": cp.pg.eps, f"{c}_lam": cp.lam,
                      f"{c}_du_max": cp.limits.du_max, f"{c}_u_min": cp.limits.u_min, f"{c}_u_max": cp.limits.u_max,
                      f"{c}_To": op.T, f"{c}_omega0": op.omega0, f"{c}_xi": op.xi})
        for c, name in (("yr", "yaw_rate"), ("pr", "pitch_rate")):
            pp = p[name]
            tau, T_lp, pp = AN.low_pass(pp)
            q.update(
                {
                    f"{c}_lp": float(tau is not None),
                    f"{c}_lp_a": 0.0 if tau is None else float(tau) / (float(tau) + float(T_lp)),
                }
            )
            b = getattr(pp, "b", None)
            q.update({f"{c}_b": 1.0 if b is None else b, f"{c}_has_b": float(b is not None)})
            q.update({f"{c}_tf": pp.tf, f"{c}_T": pp.T, f"{c}_kd": pp.kd, f"{c}_kp": pp.kp, f"{c}_ki": pp.ki,
                      f"{c}_du_max": pp.limits.du_max, f"{c}_u_min": pp.limits.u_min, f"{c}_u_max": pp.limits.u_max})
        self.Q = np.array([float(q[n]) for n in QN])
        self.PHI1 = np.stack([np.asarray(p[n].controller.pg.phi1, np.float64) for n in ("heading", "pitch")])
        self.RHO = np.stack([np.asarray(p[n].controller.rho, np.float64) for n in ("heading", "pitch")])
        self.SCALE = np.stack([np.asarray(getattr(p[n].controller.pg, "scale", ()) or np.ones(self.L), np.float64)
                               for n in ("heading", "pitch")])
        self.G = np.stack([r.seg_a[:, 0], r.seg_a[:, 1], r.seg_a[:, 2], r.seg_dn, r.seg_de, r.seg_dd, r.seg_L, r.seg_pi,
                           r.seg_gamma, r.seg_c, r.seg_s, r.seg_L2[:, 0]], axis=1).astype(np.float64)
        self.INNER = np.ascontiguousarray(np.asarray(r.inner, np.float64)[:, :2]).reshape(-1, 2)
        self.names = state_layout(self.L)

    def run(self, ocean: AN.OceanRealisation, streams: tuple[np.ndarray, np.ndarray], K: int, *, f64: bool = True,
            record: bool = False) -> dict[str, Any]:
        """K steps of every seed: ``metrics``, ``status``, ``k_fail`` (B,), the ``final`` state
        dict and, with ``record``, the :data:`REC_NAMES` signals as (B, K) arrays."""
        init = self.ref.init(ocean)  # the start-up state of every seed, by the NumPy port's rules
        B = ocean.heading.shape[0]
        S = np.stack([np.asarray(init[n], np.float64) for n in self.names], axis=1)
        S = np.ascontiguousarray(S)
        cur = np.stack([self.ref.cur_n, self.ref.cur_e], 1).astype(np.float64)
        f = lambda a: np.ascontiguousarray(np.asarray(a, np.float64).T)  # noqa: E731  (N, B) -> (B, N)
        REC = np.zeros((B, len(REC_NAMES), K if record else 0))
        run_seeds(
            self.P,
            self.Q,
            self.PHI1,
            self.RHO,
            self.SCALE,
            self.G,
            self.INNER,
            S,
            cur,
            f(ocean.amplitude),
            f(ocean.omega),
            f(ocean.wavenumber),
            f(ocean.phase),
            np.asarray(ocean.heading, np.float64),
            streams[0],
            streams[1],
            K,
            self.Ly,
            self.n_sub,
            f64,
            REC,
        )
        s = {n: S[:, i] for i, n in enumerate(self.names)}
        for n in ("seg", "status", "k_fail", "gk", "k_done"):
            s[n] = s[n].astype(np.int32)
        for n in ("done", "dived", "yr_first", "pr_first", "yr_lp_first", "pr_lp_first"):
            s[n] = s[n] != 0.0
        done = s["k_done"] != AN.NEVER
        incomplete = (s["status"] == AN.OK) & ~done
        out = {"final": s, "metrics": self.ref.metrics(s),
               "status": np.where(incomplete, AN.NOT_COMPLETED, s["status"]).astype(np.int32),
               "k_fail": np.where(incomplete, s["gk"], s["k_fail"]).astype(np.int32)}
        if record:
            out["trajectory"] = {n: REC[:, i] for i, n in enumerate(REC_NAMES)}
            out["trajectory"]["flag"] = out["trajectory"]["flag"].astype(np.int32)
        return out
