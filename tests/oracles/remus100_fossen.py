"""Independent NumPy oracle: Fossen's REMUS 100 model (MSS ``remus100.m``, 2024–2025 revision).

A plain, matrix-form re-implementation of T. I. Fossen's geometry-parameterised REMUS 100 model
(MSS toolbox ``CRAFT/AUV/models/remus100.m`` with ``spheroid.m``, ``imlay61.m``, ``Dmtrx.m``,
``forceLiftDrag.m``, ``crossFlowDrag.m``, ``gvect.m``, ``m2c.m``), written from the published
equations and coefficients, used to produce the reference values of the trials in
``tests/test_maneuvers.py`` and to check the JAX model's right-hand side pointwise. It does *not*
share code with :mod:`mfacjax.plants.auv`.

Faithful to MSS in: semi-axes scaled by 1.0096 (mass 31.9 kg with ρ = 1025 in ``spheroid``),
ρ = 1026 elsewhere, gravity at 63.45° N (9.82 m/s²), fin area 2 × 0.00665 m², CL_δ 0.5 / 0.7,
``tau(5) = −x_s Z_s`` (2024-06-23 sign fix), roll moment ``K_prop/10``, T1 = T2 = 20 s, T6 = 1 s,
ζ4 = 0.3, ζ5 = 0.8, surge damping ``· exp(−3 U_r)``, the eight zeroed Munk entries of ``C_A``,
Va = 0.944 U_r, the 2-D current ``ν_c = [V cos(β − ψ), V sin(β − ψ), 0]``. One difference: the
2-D cross-flow coefficient is Hoerner's (MSS's default ``'Hoerner'`` model and the Python Vehicle
Simulator's) rather than the Reynolds-number-dependent ``'cylinder'`` option; MSS's strip loop
``for xL = -L/2:dx:L/2`` (21 nodes of weight L/20) is kept as written.

State ``x = [u v w p q r N E D φ θ ψ]``; inputs ``ui = [δ_r, δ_s, n (rpm)]`` applied directly
(ideal actuators, saturated at 20° and 1525 rpm as in MSS).
"""

from __future__ import annotations

import math

import numpy as np

RHO = 1026.0
_MU = math.radians(63.446827)
G_MU = 9.7803253359 * (1 + 0.001931850400 * math.sin(_MU) ** 2) / math.sqrt(1 - 0.006694384442 * math.sin(_MU) ** 2)

_HOERNER_X = np.array([0.0109, 0.1766, 0.3530, 0.4519, 0.4728, 0.4929, 0.4933, 0.5585, 0.6464, 0.8336,
                       0.9880, 1.3081, 1.6392, 1.8600, 2.3129, 2.6000, 3.0088, 3.4508, 3.7379, 4.0031])
_HOERNER_Y = np.array([1.9661, 1.9657, 1.8976, 1.7872, 1.5837, 1.2786, 1.2108, 1.0836, 0.9986, 0.8796,
                       0.8284, 0.7599, 0.6914, 0.6571, 0.6307, 0.5962, 0.5868, 0.5859, 0.5599, 0.5593])


def S(a):
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def H(r):
    h = np.eye(6)
    h[0:3, 3:6] = S(r).T
    return h


def m2c(M, nu):
    M = 0.5 * (M + M.T)
    d1 = M[0:3, 0:3] @ nu[0:3] + M[0:3, 3:6] @ nu[3:6]
    d2 = M[3:6, 0:3] @ nu[0:3] + M[3:6, 3:6] @ nu[3:6]
    C = np.zeros((6, 6))
    C[0:3, 3:6] = -S(d1)
    C[3:6, 0:3] = -S(d1)
    C[3:6, 3:6] = -S(d2)
    return C


def Rzyx(phi, th, psi):
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    return np.array([[cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
                     [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
                     [-st, ct * sf, ct * cf]])


def Tzyx(phi, th):
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th)
    return np.array([[1, sf * st / ct, cf * st / ct], [0, cf, -sf], [0, sf / ct, cf / ct]])


class Remus100:
    L = 1.6
    D = 0.19

    def __init__(self, cd2d: float | None = None):
        L, D = self.L, self.D
        self.S = 0.7 * L * D
        self.a = a = 1.0096 * L / 2
        self.b = b = 1.0096 * D / 2
        self.r_bg = np.array([0, 0, 0.02])
        self.r_bb = np.zeros(3)
        self.CD_0 = 0.42 * math.pi * b**2 / self.S
        # spheroid.m (rho 1025)
        m = 4 / 3 * math.pi * 1025 * a * b**2
        Ix, Iy = 0.4 * m * b**2, 0.2 * m * (a**2 + b**2)
        self.Ig = np.diag([Ix, Iy, Iy])
        self.m = m
        self.MRB = H(self.r_bg).T @ np.diag([m, m, m, Ix, Iy, Iy]) @ H(self.r_bg)
        # imlay61.m (rho 1026)
        md = 4 / 3 * math.pi * 1026 * a * b**2
        Ixd, Iyd = 0.4 * md * b**2, 0.2 * md * (a**2 + b**2)
        e = math.sqrt(1 - (b / a) ** 2)
        lg = math.log((1 + e) / (1 - e))
        al0 = 2 * (1 - e**2) / e**3 * (0.5 * lg - e)
        be0 = 1 / e**2 - (1 - e**2) / (2 * e**3) * lg
        k1, k2 = al0 / (2 - al0), be0 / (2 - be0)
        kp = e**4 * (be0 - al0) / ((2 - e**2) * (2 * e**2 - (2 - e**2) * (be0 - al0)))
        self.MA = np.diag([md * k1, md * k2, md * k2, 0.3 * Ixd, kp * Iyd, kp * Iyd])
        self.M = self.MRB + self.MA
        self.W = self.B = m * G_MU
        # Dmtrx.m
        M = self.M
        w4 = math.sqrt(self.W * 0.02 / M[3, 3])
        w5 = math.sqrt(self.W * 0.02 / M[4, 4])
        self.D0 = np.diag([M[0, 0] / 20, M[1, 1] / 20, M[2, 2] / 20, M[3, 3] * 2 * 0.3 * w4,
                           M[4, 4] * 2 * 0.8 * w5, M[5, 5] / 1])
        self.Cd2D = float(np.interp(D / (2 * D), _HOERNER_X, _HOERNER_Y)) if cd2d is None else cd2d
        self.S_fin = 0.00665

    def xdot(self, x, ui, Vc=0.0, betaVc=0.0):
        nu = np.asarray(x[0:6], float)
        eta = np.asarray(x[6:12], float)
        dmax = math.radians(20)
        delta_r = float(np.clip(ui[0], -dmax, dmax))
        delta_s = float(np.clip(ui[1], -dmax, dmax))
        n = float(np.clip(ui[2], -1525, 1525)) / 60
        psi = eta[5]
        uc, vc = Vc * math.cos(betaVc - psi), Vc * math.sin(betaVc - psi)
        nu_c = np.array([uc, vc, 0, 0, 0, 0.0])
        Dnu_c = np.array([nu[5] * vc, -nu[5] * uc, 0, 0, 0, 0.0])
        nu_r = nu - nu_c
        alpha = math.atan2(nu_r[2], nu_r[0])
        U_r = math.sqrt(nu_r[0] ** 2 + nu_r[1] ** 2 + nu_r[2] ** 2)
        # propeller
        Dp, t_prop, Va, Jmax = 0.14, 0.1, 0.944 * U_r, 0.6632
        KT0, KQ0, KTm, KQm = 0.4566, 0.0700, 0.1798, 0.0312
        if n > 0:
            X_prop = RHO * Dp**4 * (KT0 * abs(n) * n + (KTm - KT0) / Jmax * (Va / Dp) * abs(n))
            K_prop = RHO * Dp**5 * (KQ0 * abs(n) * n + (KQm - KQ0) / Jmax * (Va / Dp) * abs(n))
        else:
            X_prop = RHO * Dp**4 * KT0 * abs(n) * n
            K_prop = RHO * Dp**5 * KQ0 * abs(n) * n
        A_r = A_s = 2 * self.S_fin
        x_r = x_s = -self.a
        # Coriolis: CRB (spheroid.m, velocity-independent form), CA = m2c(MA, nu_r) with zeros
        w_ = nu[3:6]
        CRB_CG = np.zeros((6, 6))
        CRB_CG[0:3, 0:3] = self.m * S(w_)
        CRB_CG[3:6, 3:6] = -S(self.Ig @ w_)
        CRB = H(self.r_bg).T @ CRB_CG @ H(self.r_bg)
        CA = m2c(self.MA, nu_r)
        for i, j in ((4, 2), (2, 4), (4, 0), (0, 4), (5, 0), (0, 5), (5, 1), (1, 5)):
            CA[i, j] = 0.0
        C = CRB + CA
        D = self.D0.copy()
        D[0, 0] *= math.exp(-3 * U_r)
        # forceLiftDrag.m / coeffLiftDrag.m
        b_, S_ = self.D, self.S
        AR = b_**2 / S_
        CL = math.pi * AR / (1 + math.sqrt(1 + (AR / 2) ** 2)) * alpha
        CD = self.CD_0 + CL**2 / (math.pi * 0.7 * AR)
        FD = 0.5 * RHO * U_r**2 * S_ * CD
        FL = 0.5 * RHO * U_r**2 * S_ * CL
        tau_ld = np.array([math.cos(alpha) * (-FD) - math.sin(alpha) * (-FL), 0,
                           math.sin(alpha) * (-FD) + math.cos(alpha) * (-FL), 0, 0, 0])
        # crossFlowDrag.m (rho 1025, MSS's 21-node loop)
        dx = self.L / 20
        Yh = Zh = Mh = Nh = 0.0
        for xL in np.linspace(-self.L / 2, self.L / 2, 21):
            Uh = abs(nu_r[1] + xL * nu_r[5]) * (nu_r[1] + xL * nu_r[5])
            Uv = abs(nu_r[2] + xL * nu_r[4]) * (nu_r[2] + xL * nu_r[4])
            Yh -= 0.5 * 1025 * self.D * self.Cd2D * Uh * dx
            Zh -= 0.5 * 1025 * self.D * self.Cd2D * Uv * dx
            Mh -= 0.5 * 1025 * self.D * self.Cd2D * xL * Uv * dx
            Nh -= 0.5 * 1025 * self.D * self.Cd2D * xL * Uh * dx
        tau_cf = np.array([0, Yh, Zh, 0, Mh, Nh])
        # gvect.m
        W, B, rg, rb = self.W, self.B, self.r_bg, self.r_bb
        st, ct, sf, cf = math.sin(eta[4]), math.cos(eta[4]), math.sin(eta[3]), math.cos(eta[3])
        g = np.array([(W - B) * st, -(W - B) * ct * sf, -(W - B) * ct * cf,
                      -(rg[1] * W - rb[1] * B) * ct * cf + (rg[2] * W - rb[2] * B) * ct * sf,
                      (rg[2] * W - rb[2] * B) * st + (rg[0] * W - rb[0] * B) * ct * cf,
                      -(rg[0] * W - rb[0] * B) * ct * sf - (rg[1] * W - rb[1] * B) * st])
        U_rh2 = nu_r[0] ** 2 + nu_r[1] ** 2
        U_rv2 = nu_r[0] ** 2 + nu_r[2] ** 2
        X_r = -0.5 * RHO * U_rh2 * A_r * 0.5 * delta_r**2
        X_s = -0.5 * RHO * U_rv2 * A_s * 0.7 * delta_s**2
        Y_r = -0.5 * RHO * U_rh2 * A_r * 0.5 * delta_r
        Z_s = -0.5 * RHO * U_rv2 * A_s * 0.7 * delta_s
        tau = np.array([(1 - t_prop) * X_prop + X_r + X_s, Y_r, Z_s, K_prop / 10, -x_s * Z_s, x_r * Y_r])
        nu_dot = Dnu_c + np.linalg.solve(self.M, tau + tau_ld + tau_cf - C @ nu_r - D @ nu_r - g)
        eta_dot = np.concatenate([Rzyx(*eta[3:6]) @ nu[0:3], Tzyx(eta[3], eta[4]) @ nu[3:6]])
        return np.concatenate([nu_dot, eta_dot])

    def simulate(self, ui_of_t, t_end: float, h: float = 0.02, x0=None):
        """RK4 with step ``h``; ``ui_of_t(t, x)`` gives the inputs. Returns (t, X) arrays."""
        x = np.zeros(12) if x0 is None else np.asarray(x0, float)
        n = int(round(t_end / h))
        X = np.empty((n + 1, 12))
        X[0] = x
        for k in range(n):
            t = k * h
            ui = ui_of_t(t, x)
            k1 = self.xdot(x, ui)
            k2 = self.xdot(x + 0.5 * h * k1, ui)
            k3 = self.xdot(x + 0.5 * h * k2, ui)
            k4 = self.xdot(x + h * k3, ui)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            X[k + 1] = x
        return np.arange(n + 1) * h, X


def jax_overrides(rm: "Remus100") -> dict:
    """The oracle's coefficient values as overrides of ``AUV('remus100').params`` (for a pointwise
    comparison of the two right-hand sides)."""
    D0 = rm.D0
    AR = rm.D**2 / rm.S
    return dict(mass=rm.m, buoyancy=rm.B, g=G_MU, Ix=rm.Ig[0, 0], Iy=rm.Ig[1, 1], Iz=rm.Ig[2, 2],
                added_u=rm.MA[0, 0], added_v=rm.MA[1, 1], added_w=rm.MA[2, 2], added_p=rm.MA[3, 3],
                added_q=rm.MA[4, 4], added_r=rm.MA[5, 5], damp_u=D0[0, 0], damp_v=D0[1, 1], damp_w=D0[2, 2],
                damp_p=D0[3, 3], damp_q=D0[4, 4], damp_r=D0[5, 5], cd0=rm.CD_0, hull_area=rm.S,
                cl_alpha=math.pi * AR / (1 + math.sqrt(1 + (AR / 2) ** 2)), k_induced=1 / (math.pi * 0.7 * AR),
                rudder_x=-rm.a, stern_x=-rm.a, rudder_area=2 * rm.S_fin, stern_area=2 * rm.S_fin,
                cd_crossflow=rm.Cd2D, fin_max=math.radians(20), z_g=0.02)


def trials(h: float = 0.05):
    """Reference trial values of Fossen's model (the numbers quoted in tests/test_maneuvers.py).

    Speed: 1525 rpm from rest, 120 s. Turn: 60 s straight at 1525 rpm, then δ_r for 120 s; steady
    values averaged over the last 10 s, ``D = 2U/r``. Pitch: 60 s straight, then δ_s = 5° for 90 s.
    """
    rm = Remus100()
    out = {}
    t, X = rm.simulate(lambda t, x: (0.0, 0.0, 1525.0), 120.0, h)
    out["steady_speed_mps"] = float(np.linalg.norm(X[-1, 0:3]))
    for deg in (15.0, 10.0):
        d = math.radians(deg)
        t, X = rm.simulate(lambda t, x: (d if t >= 60.0 else 0.0, 0.0, 1525.0), 180.0, h)
        last = t >= t[-1] - 10.0
        U = float(np.mean(np.linalg.norm(X[last, 0:3], axis=1)))
        r = float(np.mean(X[last, 5]))
        out[f"turning_diameter_m_{int(deg)}"] = 2 * U / r
        out[f"steady_yaw_rate_degps_{int(deg)}"] = math.degrees(r)
    d = math.radians(5.0)
    t, X = rm.simulate(lambda t, x: (0.0, d if t >= 60.0 else 0.0, 1525.0), 150.0, h)
    last = t >= t[-1] - 10.0
    out["steady_pitch_deg"] = math.degrees(float(np.mean(X[last, 10])))
    Xl = X[last]
    zdot = [float((Rzyx(*xx[9:12]) @ xx[0:3])[2]) for xx in Xl]
    out["steady_depth_rate_mps"] = float(np.mean(zdot))
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(trials(), indent=2))
