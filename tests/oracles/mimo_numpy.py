"""Independent plain-NumPy reference of the MIMO MFAC closed loop (float64, explicit loops).

Written from the equations (docs/equations.md §10; Hou & Jin, *Model Free Adaptive Control*,
2013, ch. 4–5), not from the JAX code: every matrix product is an explicit loop over elements,
the window is kept as lists of past increment vectors indexed by their time lag, and the reset
rule is the element-wise test written out with ``if`` statements.

Conventions (the same as the library's start-up convention): signals before ``k = 0`` are zero,
``y(0)`` is the plant's initial output, step ``k`` receives ``y(k)``, ``y*(k+1)`` and ``d̂(k)``
and returns ``u(k)``; the plant then gives ``y(k+1)``.
"""

from __future__ import annotations

import math

import numpy as np


def sgn(x: float) -> int:
    """sign with sign(0) = 0."""
    return int(x > 0) - int(x < 0)


# ----------------------------------------------------------------------------- plant
def coupled_plant_step(y_k, y_km1, u_k, u_km1, d_k, a=0.8, b=0.16):
    """The coupled 2×2 benchmark, written out:

        y1(k+1) = −a sin(y1(k)) − b y1(k−1) + u1(k) + 1.7 u1(k−1) − 0.5 u2(k−1) + u2(k−1)/(1 + u2(k−1)²)
        y2(k+1) = −a y2(k)      − b y2(k−1) + u2(k) + 2 u2(k−1)   + 0.3 u1(k−1) + u1(k−1)/(1 + u1(k−1)²)
    """
    y1 = (
        -a * math.sin(y_k[0])
        - b * y_km1[0]
        + u_k[0]
        + 1.7 * u_km1[0]
        - 0.5 * u_km1[1]
        + u_km1[1] / (1.0 + u_km1[1] ** 2)
    )
    y2 = -a * y_k[1] - b * y_km1[1] + u_k[1] + 2.0 * u_km1[1] + 0.3 * u_km1[0] + u_km1[0] / (1.0 + u_km1[0] ** 2)
    return [y1 + d_k[0], y2 + d_k[1]]


def reference(K: int) -> np.ndarray:
    """y*(k), k = 0…K: y1* = 2 sin(k/50) + 5 cos(k/20), y2* = 5 sin(k/50) + 2 cos(k/20)."""
    out = np.zeros((K + 1, 2))
    for k in range(K + 1):
        out[k, 0] = 2.0 * math.sin(k / 50.0) + 5.0 * math.cos(k / 20.0)
        out[k, 1] = 5.0 * math.sin(k / 50.0) + 2.0 * math.cos(k / 20.0)
    return out


# ----------------------------------------------------------------------------- controller
def mfac_step(g, Ly, Lu, Phi_prev, dys, dus, y_prev, u_prev, dhat_prev, y, y_ref_next, dhat):
    """One MIMO MFAC step.

    g: dict with lam, rho (list of L), mu, eta, b1, b2, alpha, Phi1 (m × mL nested lists),
       u_min, u_max, du_max (lists of m).
    Phi_prev: Φ̂(k−1) as an m × mL list of lists.
    dys: [Δy(k−1), …, Δy(k−Ly)] (each a list of m);  dus: [Δu(k−1), …, Δu(k−Lu)].
    Returns (Phi, u_raw, u, dys_new, dus_new, number of pivot elements reset).
    """
    m = len(y)
    L = Ly + Lu
    n = m * L
    dy = [y[i] - y_prev[i] for i in range(m)]

    # ΔH(k−1) stacked: Δy(k−1), …, Δy(k−Ly), Δu(k−1), …, Δu(k−Lu)
    dH = []
    for v in dys:
        dH.extend(v)
    for v in dus:
        dH.extend(v)
    assert len(dH) == n

    # estimator
    h2 = 0.0
    for j in range(n):
        h2 += dH[j] * dH[j]
    Phi = [[0.0] * n for _ in range(m)]
    for i in range(m):
        pred = 0.0
        for j in range(n):
            pred += Phi_prev[i][j] * dH[j]
        innov = dy[i] - pred - dhat_prev[i]
        for j in range(n):
            Phi[i][j] = Phi_prev[i][j] + g["eta"] * innov * dH[j] / (g["mu"] + h2)

    # element-wise reset of the pivot block (columns Ly·m … Ly·m + m − 1)
    c0 = Ly * m
    n_reset = 0
    for i in range(m):
        for j in range(m):
            v = Phi[i][c0 + j]
            v1 = g["Phi1"][i][c0 + j]
            if i == j:
                if abs(v) < g["b2"] or abs(v) > g["alpha"] * g["b2"] or sgn(v) != sgn(v1):
                    Phi[i][c0 + j] = v1
                    n_reset += 1
            else:
                if abs(v) > g["b1"] or sgn(v) != sgn(v1):
                    Phi[i][c0 + j] = v1
                    n_reset += 1

    # law: block l (1-based) multiplies Δy(k−l+1) for l ≤ Ly, Δu(k) for l = Ly+1,
    # Δu(k+Ly−l+1) for l ≥ Ly+2.
    def block(l, i, j):
        return Phi[i][(l - 1) * m + j]

    rho = g["rho"]
    vec = [rho[Ly] * (y_ref_next[i] - y[i] - dhat[i]) for i in range(m)]
    for l in range(1, Ly + 1):
        lag = l - 1  # Δy(k − lag)
        x = dy if lag == 0 else dys[lag - 1]
        for i in range(m):
            for j in range(m):
                vec[i] -= rho[l - 1] * block(l, i, j) * x[j]
    for l in range(Ly + 2, L + 1):
        lag = l - Ly - 1  # Δu(k − lag), lag ≥ 1
        x = dus[lag - 1]
        for i in range(m):
            for j in range(m):
                vec[i] -= rho[l - 1] * block(l, i, j) * x[j]
    fro2 = 0.0
    for i in range(m):
        for j in range(m):
            fro2 += block(Ly + 1, i, j) ** 2
    u_raw = [0.0] * m
    u = [0.0] * m
    for j in range(m):
        s = 0.0
        for i in range(m):
            s += block(Ly + 1, i, j) * vec[i]  # Φ̂_pᵀ vec
        u_raw[j] = u_prev[j] + s / (g["lam"] + fro2)
        uj = min(max(u_raw[j], u_prev[j] - g["du_max"][j]), u_prev[j] + g["du_max"][j])
        u[j] = min(max(uj, g["u_min"][j]), g["u_max"][j])
    du = [u[j] - u_prev[j] for j in range(m)]
    dys_new = ([dy] + dys[:-1]) if Ly > 0 else []
    dus_new = [du] + dus[:-1]
    return Phi, u_raw, u, dys_new, dus_new, n_reset


def closed_loop(g, Ly, Lu, y_ref, d=None, dhat=None, a=0.8, b=0.16):
    """MIMO MFAC on the coupled plant for K = len(y_ref) − 1 steps.

    y_ref: (K+1, 2), y*(0…K).  d: (K, 2) plant disturbance d(k) (zeros if None).
    dhat: (K, 2) compensation input d̂(k) (zeros if None).
    Returns dict with y (K+1, 2), u (K, 2), u_raw (K, 2), Phi (K, 2, 2L), resets (K,) (number of
    pivot elements reset at each step).
    """
    m = 2
    K = len(y_ref) - 1
    d = np.zeros((K, m)) if d is None else np.asarray(d, float)
    dhat = np.zeros((K, m)) if dhat is None else np.asarray(dhat, float)
    Phi = [list(map(float, row)) for row in g["Phi1"]]
    dys = [[0.0] * m for _ in range(Ly)]
    dus = [[0.0] * m for _ in range(Lu)]
    y_prev, u_prev, dhat_prev = [0.0] * m, [0.0] * m, [0.0] * m
    y_k, y_km1, u_km1 = [0.0] * m, [0.0] * m, [0.0] * m  # plant memory, y(0) = 0
    ys, us, uraws, Phis, resets = [list(y_k)], [], [], [], []
    for k in range(K):
        Phi, u_raw, u, dys, dus, n_reset = mfac_step(
            g,
            Ly,
            Lu,
            Phi,
            dys,
            dus,
            y_prev,
            u_prev,
            dhat_prev,
            y_k,
            [float(v) for v in y_ref[k + 1]],
            [float(v) for v in dhat[k]],
        )
        y_next = coupled_plant_step(y_k, y_km1, u, u_km1, [float(v) for v in d[k]], a, b)
        y_prev, u_prev, dhat_prev = list(y_k), list(u), list(dhat[k])
        y_km1, y_k, u_km1 = list(y_k), y_next, list(u)
        ys.append(list(y_k))
        us.append(list(u))
        uraws.append(list(u_raw))
        Phis.append([list(r) for r in Phi])
        resets.append(n_reset)
    return {"y": np.array(ys), "u": np.array(us), "u_raw": np.array(uraws), "Phi": np.array(Phis),
            "resets": np.array(resets)}


def source_gains(Ly: int, Lu: int) -> dict:
    """The gains of the source's PFDL/FFDL examples, with the m × mL initial PPJM."""
    m, L = 2, Ly + Lu
    Phi1 = np.zeros((m, m * L))
    Phi1[:, Ly * m : Ly * m + m] = [[1.5, 0.1], [0.1, 1.5]]
    return {
        "lam": 0.01, "rho": [0.5] * L, "mu": 1.0, "eta": 0.5, "b1": 0.3, "b2": 1.3, "alpha": 1.5,
        "Phi1": Phi1.tolist(), "u_min": [-math.inf] * m, "u_max": [math.inf] * m, "du_max": [math.inf] * m,
    }
