"""numba re-implementation of the batched MFAC closed loop, for benchmarks/closed_loop.py (the NumPy one is the test
oracle ``tests/oracles/siso_numpy.py``).

It computes exactly the algorithm of ``mfacjax.loops.siso`` with an MFAC controller
(any ``(Ly, Lu)``), the paper benchmark plant, no observer and a noise-free environment:

* PG estimator, projection form with the reset rule (docs/equations.md §2, ``mfacjax.estimators``);
* control law, then rate limit and saturation (§3, ``mfacjax.controllers.mfac``);
* plant ``y(k+1) = y/(1+y²) + u² + a(k) u`` (§6); ``a(k)`` is shared by every run, so it is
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
    add(
        "def loop(lam, rho, mu, eta, eps, phi1, u_min, u_max, du_max, y_bound, y_ref_next, a_k, acc, div_out, "
        "kdiv_out, y_rec):"
    )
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
