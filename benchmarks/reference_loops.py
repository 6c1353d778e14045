"""NumPy and numba re-implementations of the batched MFAC closed loop, for benchmarks/closed_loop.py.

They compute exactly the algorithm of :class:`mfacjax.sim.ClosedLoop` with an MFAC controller
(any ``(Ly, Lu)``), the paper benchmark plant, no observer and a noise-free environment:

* PG estimator, projection form with the reset rule (SPEC §2, ``mfacjax.estimators``);
* control law, then rate limit and saturation (SPEC §3, ``mfacjax.controllers.mfac``);
* plant ``y(k+1) = y/(1+y²) + u² + a(k) u`` (SPEC §6); ``a(k)`` is shared by every run, so it is
  passed in as a table ``a_k`` of shape (K,), computed in the working dtype;
* divergence flag (``|y| > y_bound`` or non-finite ``y``/``u``): the state freezes at its last
  valid value, ``k_diverged`` records the first invalid step;
* streaming metrics ``[n, Σe², Σ|e|, max|e|, Σ|Δu|]`` over valid samples (``mfacjax.metrics``).

Every operation is done in the dtype of the inputs (float32 in the benchmark), in the same order
as the JAX code (sums as left folds), so results agree with JAX to rounding (XLA's ``sin`` and
possible FMA contraction are the only sources of difference).

Per-run parameters (one gain set per run, as ``simulate(..., params_axis=...)``):
``lam, mu, eta, eps, u_min, u_max, du_max`` shape (B,), ``rho, phi1`` shape (B, L).
"""

from __future__ import annotations

import numpy as np

# ----------------------------------------------------------------------------- NumPy
# Vectorized over the batch (struct of arrays: one (B,) array per element of φ̂ and ΔH), Python
# loop over time.


def numpy_loop(Ly, Lu, lam, rho, mu, eta, eps, phi1, u_min, u_max, du_max, y_bound, y_ref_next, a_k, record=False):
    """Returns ``(acc (B, 5), diverged (B,), k_diverged (B,), y (B, K+1) or None)``."""
    L, p = Ly + Lu, Ly
    dt = lam.dtype
    B = lam.shape[0]
    K = y_ref_next.shape[0]
    rho = [rho[:, i].copy() for i in range(L)]
    phi1 = [phi1[:, i].copy() for i in range(L)]
    sign_p1 = np.sign(phi1[p])
    eps2 = eps * eps
    zero = np.zeros(B, dt)
    phi = [x.copy() for x in phi1]
    dH = [zero.copy() for _ in range(L)]
    y = zero.copy()
    y_prev = zero.copy()
    u_prev = zero.copy()
    acc = [zero.copy() for _ in range(5)]
    diverged = np.zeros(B, bool)
    k_div = np.full(B, np.iinfo(np.int32).max, np.int32)
    y_rec = np.zeros((B, K + 1), dt) if record else None
    if record:
        y_rec[:, 0] = y
    for k in range(K):
        r = y_ref_next[k]
        # controller (SPEC §2, §3)
        dy = y - y_prev
        err = r - y
        h2 = dH[0] * dH[0]
        for i in range(1, L):
            h2 = h2 + dH[i] * dH[i]
        s = phi[0] * dH[0]
        for i in range(1, L):
            s = s + phi[i] * dH[i]
        innovation = dy - s  # − d̂(k−1) = 0
        gain = eta * innovation / (mu + h2)
        phn = [phi[i] + gain * dH[i] for i in range(L)]
        nrm = phn[0] * phn[0]
        for i in range(1, L):
            nrm = nrm + phn[i] * phn[i]
        reset = (nrm <= eps2) | (h2 <= eps2) | (np.sign(phn[p]) != sign_p1)
        phn = [np.where(reset, phi1[i], phn[i]) for i in range(L)]
        dy_win = [dy] + dH[: Ly - 1] if Ly > 0 else []
        du_past = dH[Ly : L - 1]
        c1 = None
        for i in range(Ly):
            t = rho[i] * phn[i] * dy_win[i]
            c1 = t if c1 is None else c1 + t
        c2 = None
        for j, i in enumerate(range(p + 1, L)):
            t = rho[i] * phn[i] * du_past[j]
            c2 = t if c2 is None else c2 + t
        c1 = zero if c1 is None else c1
        c2 = zero if c2 is None else c2
        correction = c1 + c2
        php = phn[p]
        u_raw = u_prev + php * (rho[p] * err - correction) / (lam + php * php)
        u = np.minimum(np.maximum(u_raw, u_prev - du_max), u_prev + du_max)
        u = np.minimum(np.maximum(u, u_min), u_max)
        du = u - u_prev
        dHn = dy_win + [du] + du_past
        # plant (SPEC §6)
        y_next = y / (1.0 + y * y) + u * u + a_k[k] * u
        e = r - y_next
        bad = ~np.isfinite(y_next) | (np.abs(y_next) > y_bound) | ~np.isfinite(u)
        new_div = diverged | bad
        valid = ~new_div
        e0 = np.where(valid, e, 0.0).astype(dt)
        du0 = np.where(valid, du, 0.0).astype(dt)
        ae = np.abs(e0)
        acc[0] = acc[0] + valid.astype(dt)
        acc[1] = acc[1] + e0 * e0
        acc[2] = acc[2] + ae
        acc[3] = np.maximum(acc[3], ae)
        acc[4] = acc[4] + np.abs(du0)
        k_div = np.where(bad & ~diverged, np.int32(k + 1), k_div)
        diverged = new_div
        # freeze the dynamic state of diverged runs
        keep = lambda old, nw: np.where(new_div, old, nw)  # noqa: E731
        phi = [keep(phi[i], phn[i]) for i in range(L)]
        dH = [keep(dH[i], dHn[i]) for i in range(L)]
        y_prev = keep(y_prev, y)
        u_prev = keep(u_prev, u)
        y = keep(y, y_next)
        if record:
            y_rec[:, k + 1] = y
    return np.stack(acc, axis=-1), diverged, k_div, y_rec


# ----------------------------------------------------------------------------- numba
# Generated per (Ly, Lu) so that φ̂ and ΔH live in scalar variables (registers), like the JAX
# loop whose windows are static; one compiled function loops over runs (outer) and time (inner).

_NUMBA_CACHE: dict = {}


def _numba_source(Ly: int, Lu: int, record: bool, parallel: bool = False) -> str:
    L, p = Ly + Lu, Ly
    ind = " " * 12
    lines = []
    add = lines.append

    def fold(terms):
        expr = terms[0]
        for t in terms[1:]:
            expr = f"({expr} + {t})"
        return expr

    phs = [f"ph{i}" for i in range(L)]
    hs = [f"h{i}" for i in range(L)]
    add("def loop(lam, rho, mu, eta, eps, phi1, u_min, u_max, du_max, y_bound, y_ref_next, a_k, acc, div_out, kdiv_out, y_rec):")
    add("    B = lam.shape[0]")
    add("    K = y_ref_next.shape[0]")
    add("    dt = lam.dtype")
    add("    one = lam.dtype.type(1.0)")
    add("    zero = lam.dtype.type(0.0)")
    add("    for b in numba.prange(B):" if parallel else "    for b in range(B):")
    add("        la = lam[b]; m = mu[b]; et = eta[b]; ep2 = eps[b] * eps[b]")
    add("        umin = u_min[b]; umax = u_max[b]; dmax = du_max[b]")
    for i in range(L):
        add(f"        r{i} = rho[b, {i}]; p1_{i} = phi1[b, {i}]; ph{i} = p1_{i}; h{i} = zero")
    add(f"        sp1 = _sgn(p1_{p})")
    add("        y = zero; y_prev = zero; u_prev = zero")
    add("        n = zero; s2 = zero; s1 = zero; mx = zero; eff = zero")
    add("        div = False; kd = np.int32(2147483647)")
    if record:
        add("        y_rec[b, 0] = y")
    add("        for k in range(K):")
    add(f"{ind}r = y_ref_next[k]")
    add(f"{ind}dy = y - y_prev")
    add(f"{ind}err = r - y")
    add(f"{ind}hh = {fold([f'{h} * {h}' for h in hs])}")
    add(f"{ind}inn = dy - {fold([f'{a} * {h}' for a, h in zip(phs, hs)])}")
    add(f"{ind}g = et * inn / (m + hh)")
    for i in range(L):
        add(f"{ind}q{i} = ph{i} + g * h{i}")
    add(f"{ind}nrm = {fold([f'q{i} * q{i}' for i in range(L)])}")
    add(f"{ind}if nrm <= ep2 or hh <= ep2 or _sgn(q{p}) != sp1:")
    for i in range(L):
        add(f"{ind}    q{i} = p1_{i}")
    dy_win = (["dy"] + hs[: Ly - 1]) if Ly > 0 else []
    du_past = hs[Ly : L - 1]
    c1 = fold([f"r{i} * q{i} * {dy_win[i]}" for i in range(Ly)]) if Ly > 0 else "zero"
    c2 = fold([f"r{i} * q{i} * {du_past[j]}" for j, i in enumerate(range(p + 1, L))]) if Lu > 1 else "zero"
    add(f"{ind}corr = ({c1}) + ({c2})")
    add(f"{ind}u = u_prev + q{p} * (r{p} * err - corr) / (la + q{p} * q{p})")
    add(f"{ind}u = _clip(u, u_prev - dmax, u_prev + dmax)")
    add(f"{ind}u = _clip(u, umin, umax)")
    add(f"{ind}du = u - u_prev")
    add(f"{ind}yn = y / (one + y * y) + u * u + a_k[k] * u")
    add(f"{ind}e = r - yn")
    add(f"{ind}bad = (not np.isfinite(yn)) or abs(yn) > y_bound or (not np.isfinite(u))")
    add(f"{ind}if bad and not div:")
    add(f"{ind}    kd = np.int32(k + 1)")
    add(f"{ind}div = div or bad")
    add(f"{ind}if not div:")
    add(f"{ind}    ae = abs(e)")
    add(f"{ind}    n += one; s2 += e * e; s1 += ae; eff += abs(du)")
    add(f"{ind}    if ae > mx:")
    add(f"{ind}        mx = ae")
    new_dH = dy_win + ["du"] + du_past
    add(f"{ind}    " + "; ".join(f"ph{i} = q{i}" for i in range(L)))
    add(f"{ind}    " + ", ".join(hs) + " = " + ", ".join(new_dH))
    add(f"{ind}    y_prev = y; u_prev = u; y = yn")
    if record:
        add(f"{ind}y_rec[b, k + 1] = y")
    add("        acc[b, 0] = n; acc[b, 1] = s2; acc[b, 2] = s1; acc[b, 3] = mx; acc[b, 4] = eff")
    add("        div_out[b] = div; kdiv_out[b] = kd")
    return "\n".join(lines) + "\n"


def numba_loop(Ly: int, Lu: int, record: bool = False, parallel: bool = False):
    """Compiled (``numba.njit``) loop for windows ``(Ly, Lu)``; lazily compiled on first call.

    Call as ``f(lam, rho, mu, eta, eps, phi1, u_min, u_max, du_max, y_bound, y_ref_next, a_k,
    acc, div_out, kdiv_out, y_rec)`` with output arrays ``acc (B, 5)``, ``div_out (B,) bool``,
    ``kdiv_out (B,) int32``, ``y_rec (B, K+1)`` (ignored unless ``record``).
    ``parallel=True`` runs the loop over runs as ``numba.prange`` (all cores, ``parallel=True``).
    """
    key = (Ly, Lu, record, parallel)
    if key not in _NUMBA_CACHE:
        import numba

        src = _numba_source(Ly, Lu, record, parallel)
        ns = {"np": np, "numba": numba, "_sgn": _sgn_numba(), "_clip": _clip_numba()}
        exec(compile(src, f"<numba_loop_{Ly}_{Lu}>", "exec"), ns)
        _NUMBA_CACHE[key] = numba.njit(ns["loop"], cache=False, fastmath=False, parallel=parallel)
    return _NUMBA_CACHE[key]


def _sgn_numba():
    import numba

    @numba.njit(inline="always")
    def _sgn(x):
        # jnp.sign: −1, 0, +1; NaN for NaN (and NaN != anything, so it triggers the reset)
        if x > 0:
            return 1.0
        if x < 0:
            return -1.0
        if x == 0:
            return 0.0
        return np.nan

    return _sgn


def _clip_numba():
    import numba

    @numba.njit(inline="always")
    def _clip(x, lo, hi):
        # jnp.clip = minimum(maximum(x, lo), hi), NaN propagating
        if x < lo:
            x = lo
        if x > hi:
            x = hi
        return x

    return _clip
