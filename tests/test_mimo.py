"""MIMO MFAC (docs/equations.md §10; Hou & Jin 2013, ch. 4–5): hand-computed steps, every reset
trigger, an independent NumPy oracle on the coupled 2 × 2 plant, m = 1 against the SISO block,
gradients against central differences, validation by name, vmap."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.controllers import MFAC, MFACInputs
from mfacjax.controllers.mimo import MIMOInputs, MIMOMFAC, MIMOState, mimo_cfdl, mimo_ffdl, mimo_pfdl
from mfacjax.plants.mimo import HouCoupled2x2, MIMOPlantInputs, mimo_reference
from oracles import mimo_numpy as oracle

PLANT = HouCoupled2x2()


# ----------------------------------------------------------------------------- local closed loop
def run_loop(ctrl: MIMOMFAC, cp, pp, y_ref, d=None, dhat=None):
    """Plant + controller in a local ``lax.scan`` (no project drivers). y_ref: (K+1, m) = y*(0…K).

    Returns y (K+1, m) = y(0…K), u (K, m), u_raw (K, m), Phi (K, m, mL).
    """
    K = y_ref.shape[0] - 1
    m = ctrl.m
    d = jnp.zeros((K, m)) if d is None else d
    dhat = jnp.zeros((K, m)) if dhat is None else dhat

    def body(carry, x):
        ps, cs = carry
        k, r_next, d_k, dh_k = x
        y = PLANT.output(pp, ps)
        cs, out = ctrl.step(cp, cs, MIMOInputs(y, r_next, dh_k))
        ps, y_next = PLANT.step(pp, ps, MIMOPlantInputs(out.u, k, d_k))
        return (ps, cs), (y_next, out.u, out.u_raw, out.Phi)

    ps0 = PLANT.init(pp)
    (_, _), (y, u, u_raw, Phi) = jax.lax.scan(
        body, (ps0, ctrl.init(cp)), (jnp.arange(K), jnp.asarray(y_ref[1:]), d, dhat)
    )
    return jnp.concatenate([PLANT.output(pp, ps0)[None], y]), u, u_raw, Phi


run_loop_jit = jax.jit(run_loop, static_argnums=0)


def params_from(ctrl: MIMOMFAC, g: dict):
    return ctrl.params(
        g["lam"], g["rho"], g["mu"], g["eta"], g["b1"], g["b2"], g["alpha"], jnp.asarray(g["Phi1"]),
        u_min=jnp.asarray(g["u_min"]), u_max=jnp.asarray(g["u_max"]), du_max=jnp.asarray(g["du_max"]),
    )


# ----------------------------------------------------------------------------- hand-computed steps
# m = 2, CFDL, λ = 1, ρ = 1/2, μ = 1, η = 1, b1 = 1/5, b2 = 1, α = 3/2 (αb2 = 3/2;
# b1(2α+1)(m−1) = 4/5 < b2), Φ̂(1) = [[5/4, 1/8], [−1/8, 5/4]] (binary fractions: exact in floats).
P1 = [[1.25, 0.125], [-0.125, 1.25]]
HAND = dict(lam=1.0, rho=0.5, mu=1.0, eta=1.0, b1=0.2, b2=1.0, alpha=1.5)


def test_hand_two_steps_cfdl():
    ctrl = mimo_cfdl(2)
    p = ctrl.params(Phi1=jnp.asarray(P1), **HAND)
    s = ctrl.init(p)
    # Step 0: y(0) = 0, y*(1) = [1, 2], y(−1) = 0, ΔH(−1) = 0 → the projection term is 0 and the
    # reset compares Φ̂(1) with itself: Φ̂(0) = Φ̂(1).
    # ‖Φ̂‖_F² = 2·25/16 + 2·1/64 = 101/32;  λ + ‖Φ̂‖_F² = 133/32.
    # ρ e = [1/2, 1];  Φ̂ᵀ ρ e = [5/4·1/2 − 1/8·1, 1/8·1/2 + 5/4·1] = [1/2, 21/16].
    # u(0) = [1/2, 21/16] · 32/133 = [16/133, 42/133].
    s, o = ctrl.step(p, s, MIMOInputs(jnp.zeros(2), jnp.array([1.0, 2.0]), jnp.zeros(2)))
    np.testing.assert_allclose(o.Phi, P1, rtol=0, atol=0)
    np.testing.assert_allclose(o.u, [16 / 133, 42 / 133], rtol=1e-15)
    np.testing.assert_allclose(o.dH, [16 / 133, 42 / 133], rtol=1e-15)  # ΔH(0) = Δu(0)
    # Step 1: y(1) = [1/4, 1/2] → Δy(1) = [1/4, 1/2]; ΔH(0) = [16, 42]/133.
    # ‖ΔH‖² = (256 + 1764)/17689 = 2020/17689;  μ + ‖ΔH‖² = 19709/17689.
    # Φ̂ΔH = [(20 + 21/4)/133, (−2 + 105/2)/133] = [101/532, 101/266].
    # innovation = Δy − Φ̂ΔH = [8/133, 16/133].
    # correction = innovation ΔHᵀ / (μ + ‖ΔH‖²) = [8, 16]ᵀ[16, 42] / 19709 = [[128, 336], [256, 672]] / 19709.
    # Φ̂(1) = [[5/4 + 128/19709, 1/8 + 336/19709], [−1/8 + 256/19709, 5/4 + 672/19709]]: within every bound
    # (diagonals in [1, 3/2], |off-diagonals| < 1/5, signs kept) → no reset.
    s, o = ctrl.step(p, s, MIMOInputs(jnp.array([0.25, 0.5]), jnp.array([1.5, 2.5]), jnp.zeros(2)))
    Phi_1 = np.array([[1.25 + 128 / 19709, 0.125 + 336 / 19709], [-0.125 + 256 / 19709, 1.25 + 672 / 19709]])
    np.testing.assert_allclose(o.Phi, Phi_1, rtol=1e-14)
    # Law: e = y*(2) − y(1) = [5/4, 2]; ρe = [5/8, 1];
    # Φ̂ᵀρe = [φ11·5/8 + φ21, φ12·5/8 + φ22] = [424641/630688, 1731713/1261376];
    # ‖Φ̂‖_F² = 40527587341/12430229792, λ + ‖Φ̂‖_F² = 52957817133/12430229792;
    # u(1) = u(0) + Φ̂ᵀρe / (λ + ‖Φ̂‖_F²) = [653478417835/2347796559563, 1283970104419/2012397051054].
    lam_fro = 1 + (Phi_1**2).sum()
    assert lam_fro == pytest.approx(52957817133 / 12430229792, rel=1e-15)
    np.testing.assert_allclose(
        o.u, [653478417835 / 2347796559563, 1283970104419 / 2012397051054], rtol=1e-14
    )
    np.testing.assert_allclose(o.dH, o.u - np.array([16 / 133, 42 / 133]), rtol=1e-14)


def test_hand_ffdl_law_alignment():
    """FFDL (Ly, Lu) = (1, 2), m = 2, with Δy(k) chosen so that the innovation is exactly 0
    (Φ̂(k) = Φ̂(k−1)): checks which increment each block of Φ̂ multiplies in the law."""
    ctrl = mimo_ffdl(1, 2, m=2)
    # Blocks: Φ_1 (multiplies Δy(k)), Φ_2 = pivot (Δu(k)), Φ_3 (Δu(k−1)).
    F1 = np.array([[0.5, 0.0], [0.0, 0.25]])
    Fp = np.array([[1.0, 0.0], [0.0, 1.0]])
    F3 = np.array([[0.0, 0.5], [0.25, 0.0]])
    Phi = np.concatenate([F1, Fp, F3], axis=1)
    p = ctrl.params(lam=1.0, rho=[1.0, 0.5, 0.25], mu=1.0, eta=1.0, b1=0.1, b2=0.9, alpha=1.5, Phi1=jnp.asarray(Phi))
    # ΔH(k−1) = [Δy(k−1); Δu(k−1); Δu(k−2)] = [[1, 0]; [2, 1]; [0, 4]]  (Δu(k−2) must not enter the law).
    dH_prev = np.array([1.0, 0.0, 2.0, 1.0, 0.0, 4.0])
    # Φ̂(k−1)ΔH(k−1) = F1[1,0] + Fp[2,1] + F3[0,4] = [0.5, 0] + [2, 1] + [2, 0] = [4.5, 1].
    y_prev = np.array([1.0, 1.0])
    y = y_prev + np.array([4.5, 1.0])  # Δy(k) = [4.5, 1] → innovation 0
    state = MIMOState(Phi=jnp.asarray(Phi), dH=jnp.asarray(dH_prev), y_prev=jnp.asarray(y_prev),
                      u_prev=jnp.array([3.0, -1.0]), dhat_prev=jnp.zeros(2))
    y_ref_next = np.array([10.0, 3.0])
    _, o = ctrl.step(p, state, MIMOInputs(jnp.asarray(y), jnp.asarray(y_ref_next), jnp.zeros(2)))
    np.testing.assert_array_equal(o.Phi, Phi)
    # e = y* − y = [10 − 5.5, 3 − 2] = [4.5, 1];  ρ_p e = 0.5 e = [2.25, 0.5].
    # ρ_1 Φ_1 Δy(k) = 1·[0.5·4.5, 0.25·1] = [2.25, 0.25].
    # ρ_3 Φ_3 Δu(k−1) = 0.25·F3·[2, 1] = 0.25·[0.5, 0.5] = [0.125, 0.125].
    # vec = [2.25 − 2.25 − 0.125, 0.5 − 0.25 − 0.125] = [−0.125, 0.125];  Φ_pᵀ vec = vec.
    # λ + ‖Φ_p‖_F² = 3 → Δu(k) = [−1/24, 1/24];  u(k) = [3 − 1/24, −1 + 1/24].
    np.testing.assert_allclose(o.u, [3 - 1 / 24, -1 + 1 / 24], rtol=1e-15)
    # ΔH(k) = [Δy(k); Δu(k); Δu(k−1)].
    np.testing.assert_allclose(o.dH, [4.5, 1.0, -1 / 24, 1 / 24, 2.0, 1.0], rtol=0, atol=1e-15)


# Reset triggers. State: Φ̂(k−1) = Φ̂(1) = P1, ΔH(k−1) = Δu(k−1) = [1, 0] → ‖ΔH‖² = 1, μ + 1 = 2, so
# Φ̂(k) = P1 + [innov; 0]-columns: column 0 moves by innov/2, column 1 is unchanged, with
# innov = Δy(k) − P1[:, 0]. Each case moves one element across one bound and the other element of
# column 0 to a valid new value (so a whole-matrix reset would be caught).
#                      Δy(k)            raw (φ11, φ21)       expected (φ11, φ21)
RESET_CASES = {
    # |φ11| < b2 = 1: φ11 = 5/4 + (1/4 − 5/4)/2 = 3/4 → 5/4; φ21 = −1/8 + (0 + 1/8)/2 = −1/16 kept.
    "diag_below_b2": ([0.25, 0.0], (0.75, -0.0625), (1.25, -0.0625)),
    # |φ11| > αb2 = 3/2: φ11 = 5/4 + (9/4 − 5/4)/2 = 7/4 → 5/4.
    "diag_above_alpha_b2": ([2.25, 0.0], (1.75, -0.0625), (1.25, -0.0625)),
    # sign flip, |φ11| in bounds: φ11 = 5/4 + (−15/4 − 5/4)/2 = −5/4 → 5/4.
    "diag_sign_flip": ([-3.75, 0.0], (-1.25, -0.0625), (1.25, -0.0625)),
    # |φ21| > b1 = 1/5: φ21 = −1/8 + (−5/8 + 1/8)/2 = −3/8 → −1/8; φ11 = 5/4 + (3/2 − 5/4)/2 = 11/8 kept.
    "offdiag_above_b1": ([1.5, -0.625], (1.375, -0.375), (1.375, -0.125)),
    # sign flip, |φ21| ≤ b1: φ21 = −1/8 + (3/8 + 1/8)/2 = 1/8 → −1/8.
    "offdiag_sign_flip": ([1.5, 0.375], (1.375, 0.125), (1.375, -0.125)),
    # nothing fires: both new values kept.
    "none": ([1.5, 0.0], (1.375, -0.0625), (1.375, -0.0625)),
}


@pytest.mark.parametrize("case", list(RESET_CASES))
def test_reset_triggers(case):
    dy, raw, expected = RESET_CASES[case]
    ctrl = mimo_cfdl(2)
    p = ctrl.params(Phi1=jnp.asarray(P1), **HAND)
    state = MIMOState(Phi=jnp.asarray(P1), dH=jnp.array([1.0, 0.0]), y_prev=jnp.zeros(2),
                      u_prev=jnp.array([1.0, 0.0]), dhat_prev=jnp.zeros(2))
    _, o = ctrl.step(p, state, MIMOInputs(jnp.asarray(dy), jnp.zeros(2), jnp.zeros(2)))
    # the raw projection (reset bypassed) is the hand value
    raw_phi = P1[0][0] + (dy[0] - P1[0][0]) / 2, P1[1][0] + (dy[1] - P1[1][0]) / 2
    assert raw_phi == raw
    want = np.array([[expected[0], P1[0][1]], [expected[1], P1[1][1]]])
    np.testing.assert_array_equal(o.Phi, want)


def test_reset_leaves_non_pivot_blocks():
    """Only the pivot block is reset: an FFDL Δy-block element that changes sign is kept."""
    ctrl = mimo_ffdl(1, 1, m=2)
    Phi1 = np.array([[0.25, 0.0, 1.25, 0.125], [0.0, 0.25, -0.125, 1.25]])
    p = ctrl.params(Phi1=jnp.asarray(Phi1), **HAND)
    # ΔH(k−1) = [Δy(k−1); Δu(k−1)] = [1, 0, 0, 0], ‖ΔH‖² = 1: column 0 (block Φ_1) moves by innov/2.
    # Δy(k) = [−0.75, 0]: innov = [−1, 0] → φ_1,11 = 0.25 − 0.5 = −0.25 (sign flip, not reset).
    state = MIMOState(Phi=jnp.asarray(Phi1), dH=jnp.array([1.0, 0.0, 0.0, 0.0]), y_prev=jnp.zeros(2),
                      u_prev=jnp.zeros(2), dhat_prev=jnp.zeros(2))
    _, o = ctrl.step(p, state, MIMOInputs(jnp.array([-0.75, 0.0]), jnp.zeros(2), jnp.zeros(2)))
    want = Phi1.copy()
    want[0, 0] = -0.25
    np.testing.assert_array_equal(o.Phi, want)


# ----------------------------------------------------------------------------- NumPy oracle
SCHEMES = {"cfdl": (0, 1), "pfdl": (0, 2), "ffdl": (1, 2)}


@pytest.mark.parametrize("scheme", list(SCHEMES) + ["ffdl_limits_dhat"])
def test_matches_numpy_oracle(scheme):
    Ly, Lu = SCHEMES.get(scheme, (1, 1))
    K = 300
    g = oracle.source_gains(Ly, Lu)
    g.update(b1=0.2, b2=1.4, alpha=1.3)  # tighter than the source's, so that resets fire in 300 steps
    r = mimo_reference(K)
    d = dhat = None
    if scheme == "ffdl_limits_dhat":
        g.update(u_min=[-3.0, -2.5], u_max=[3.5, 3.0], du_max=[0.6, 0.8], mu=2.0, lam=0.05, eta=0.8)
        k = np.arange(K)
        d = np.stack([0.05 * np.sin(k / 7.0), -0.04 * np.cos(k / 11.0)], axis=-1)
        dhat = 0.5 * d
    ctrl = MIMOMFAC(2, Ly, Lu)
    y, u, u_raw, Phi = run_loop_jit(
        ctrl, params_from(ctrl, g), PLANT.params(), r,
        None if d is None else jnp.asarray(d), None if dhat is None else jnp.asarray(dhat),
    )
    ref = oracle.closed_loop(g, Ly, Lu, r, d=d, dhat=dhat)
    np.testing.assert_allclose(y, ref["y"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(u, ref["u"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(u_raw, ref["u_raw"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(Phi, ref["Phi"], rtol=0, atol=1e-12)
    # the run exercises what it claims: tracking works, resets fire, limits bind
    assert np.sqrt(np.mean((ref["y"][100:] - r[100:]) ** 2)) < 1.0
    assert ref["resets"].sum() > 0, "no reset fired"
    if scheme == "ffdl_limits_dhat":
        assert np.any(np.abs(u_raw - u) > 1e-6)
        assert np.all(np.abs(np.diff(np.asarray(u), axis=0)) <= np.array([0.6, 0.8]) + 1e-12)


def test_plant_and_reference_match_oracle():
    K = 40
    r = mimo_reference(K)
    np.testing.assert_allclose(r, oracle.reference(K), rtol=0, atol=1e-15)
    pp = PLANT.params()
    s = PLANT.init(pp)
    rng = np.random.default_rng(0)
    yk, ykm1, ukm1 = [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]
    for k in range(K):
        u = rng.normal(size=2) * 2
        dk = rng.normal(size=2) * 0.1
        s, y_next = PLANT.step(pp, s, MIMOPlantInputs(jnp.asarray(u), k, jnp.asarray(dk)))
        want = oracle.coupled_plant_step(yk, ykm1, list(u), ukm1, list(dk))
        np.testing.assert_allclose(y_next, want, rtol=0, atol=1e-13)
        np.testing.assert_array_equal(PLANT.output(pp, s), y_next)
        ykm1, yk, ukm1 = yk, want, list(u)


# ----------------------------------------------------------------------------- m = 1 vs SISO
@pytest.mark.parametrize("windows", [(0, 1), (0, 3), (2, 2)])
def test_m1_equals_siso_when_no_reset(windows):
    """m = 1 gives the SISO scheme (same estimator with d̂, same law, limits, alignment) when no
    reset fires in either: here |φ̂_p| stays inside [b2, αb2] = [0.05, 5] with its sign, ‖φ̂‖ > ε
    and ‖ΔH(k−1)‖ > ε for k ≥ 1. At k = 0 the SISO rule fires on ‖ΔH(−1)‖ = 0 ≤ ε and sets
    φ̂(0) = φ̂(1), a no-op since φ̂(−1) = φ̂(1); the MIMO rule does not test ‖ΔH‖."""
    Ly, Lu = windows
    L = Ly + Lu
    K = 200
    phi1 = np.zeros(L)
    phi1[Ly] = 0.8
    phi1[0] = 0.1 if Ly > 0 else phi1[0]
    rho = np.linspace(0.9, 0.5, L)
    lim = dict(u_min=-1.0, u_max=1.0, du_max=0.15)
    siso = MFAC(Ly, Lu)
    sp = siso.params(lam=0.5, rho=rho, mu=0.5, eta=0.7, eps=1e-10, phi1=jnp.asarray(phi1), **lim)
    mimo = MIMOMFAC(1, Ly, Lu)
    mp = mimo.params(
        lam=0.5, rho=rho, mu=0.5, eta=0.7, b1=1.0, b2=0.05, alpha=100.0, Phi1=jnp.asarray(phi1[None]), **lim
    )
    k = np.arange(K)
    r_next = jnp.asarray(0.8 * np.sin(k / 15.0) + 0.3 * np.sign(np.sin(k / 40.0)))
    dhat = jnp.asarray(0.02 * np.cos(k / 9.0))

    def plant(y, u, kk):  # a SISO test plant, y(k+1) = 0.6 y/(1 + y²) + u + 0.2 sin(u) + 0.01 k/K
        return 0.6 * y / (1 + y * y) + u + 0.2 * jnp.sin(u) + 0.01 * kk.astype(y.dtype) / K

    @jax.jit
    def both():
        def body(c, x):
            ys, ss, ym, ms = c
            kk, rn, dh = x
            ss, os_ = siso.step(sp, ss, MFACInputs(ys, rn, dh))
            ms, om = mimo.step(mp, ms, MIMOInputs(ym[None], rn[None], dh[None]))
            return (plant(ys, os_.u, kk), ss, plant(ym, om.u[0], kk), ms), (
                os_.u,
                os_.u_raw,
                os_.phi,
                os_.dH,
                om.u[0],
                om.u_raw[0],
                om.Phi[0],
                om.dH,
            )

        z = jnp.zeros(())
        return jax.lax.scan(body, (z, siso.init(sp), z, mimo.init(mp)), (jnp.arange(K), r_next, dhat))[1]

    su, sraw, sphi, sdH, mu_, mraw, mphi, mdH = both()
    np.testing.assert_allclose(mu_, su, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mraw, sraw, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mphi, sphi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mdH, sdH, rtol=0, atol=1e-12)
    # no reset fired (after the k = 0 no-op): conditions of both rules hold along the run
    piv = np.asarray(sphi)[:, Ly]
    assert np.all((piv > 0.05) & (piv < 5.0))
    assert np.all(np.linalg.norm(np.asarray(sdH)[:-1], axis=1) > 1e-10)
    assert np.any(np.abs(np.asarray(sraw) - np.asarray(su)) > 1e-9), "limits should bind in this case"
    assert np.std(np.asarray(sphi)[:, Ly]) > 1e-3, "the estimate should move"


# ----------------------------------------------------------------------------- gradients
@pytest.mark.parametrize("windows", [(0, 1), (1, 1)])
def test_grad_matches_central_differences(windows):
    Ly, Lu = windows
    ctrl = MIMOMFAC(2, Ly, Lu)
    K = 120
    r = jnp.asarray(mimo_reference(K))
    pp = PLANT.params()
    base = ctrl.params(lam=0.3, rho=0.5, eta=0.5)

    def cost(lam, rho, eta):
        p = base._replace(lam=lam, rho=rho, eta=eta)
        y = run_loop(ctrl, p, pp, r)[0]
        return jnp.mean((y[1:] - r[1:]) ** 2)

    cost_j = jax.jit(cost)
    args = (base.lam, base.rho, base.eta)
    grads = jax.jit(jax.grad(cost, argnums=(0, 1, 2)))(*args)
    h = 1e-6
    for i, (a, g) in enumerate(zip(args, grads)):
        flat = np.asarray(a).reshape(-1)
        for j in range(flat.size):
            e = np.zeros_like(flat)
            e[j] = h
            plus = [*args]
            minus = [*args]
            plus[i] = jnp.asarray((flat + e).reshape(np.shape(a)))
            minus[i] = jnp.asarray((flat - e).reshape(np.shape(a)))
            fd = (cost_j(*plus) - cost_j(*minus)) / (2 * h)
            gj = np.asarray(g).reshape(-1)[j]
            assert abs(float(gj)) > 1e-6
            assert float(gj) == pytest.approx(float(fd), rel=1e-5, abs=1e-8), (i, j)


# ----------------------------------------------------------------------------- vmap
def test_vmap_over_gains():
    ctrl = mimo_pfdl(2)
    K = 100
    r = jnp.asarray(mimo_reference(K))
    pp = PLANT.params()
    lams = jnp.array([0.01, 0.1, 1.0])
    ps = [ctrl.params(lam=float(v)) for v in lams]
    batched = jax.tree.map(lambda *xs: jnp.stack(xs), *ps)
    yb = jax.jit(jax.vmap(lambda p: run_loop(ctrl, p, pp, r)[0]))(batched)
    assert yb.shape == (3, K + 1, 2)
    for i, p in enumerate(ps):
        np.testing.assert_allclose(yb[i], run_loop_jit(ctrl, p, pp, r)[0], rtol=0, atol=1e-12)
    assert not np.allclose(yb[0], yb[2])


# ----------------------------------------------------------------------------- validation
BAD = [
    ("lambda", (0, 1), dict(lam=0.0)),
    ("rho", (0, 1), dict(rho=1.5)),
    ("rho", (0, 2), dict(rho=[0.5, 0.5, 0.5])),
    ("mu", (0, 1), dict(mu=0.0)),
    ("eta", (0, 1), dict(eta=1.5)),
    ("b1", (0, 1), dict(b1=0.0)),
    ("b1", (0, 1), dict(b1=-0.1)),
    ("b2", (0, 1), dict(b2=-1.0)),
    ("alpha", (0, 1), dict(alpha=0.9)),
    ("b2", (0, 1), dict(b1=0.4, b2=1.3, alpha=1.5)),  # 1.3 ≤ 0.4·4·1 = 1.6: dominance violated
    ("Phi1", (0, 1), dict(Phi1=np.ones((2, 4)))),  # CFDL: non-square
    ("Phi1", (0, 2), dict(Phi1=np.eye(2))),  # PFDL(2) needs (2, 4)
    ("Phi1", (0, 1), dict(Phi1=np.array([[0.0, 0.1], [0.1, 1.5]]))),  # zero pivot diagonal
    ("Phi1", (0, 1), dict(Phi1=np.array([[1.0, 0.1], [0.1, 1.5]]))),  # diagonal below b2
    ("Phi1", (0, 1), dict(Phi1=np.array([[1.5, 0.5], [0.1, 1.5]]))),  # off-diagonal above b1
    ("Phi_p1", (1, 1), dict(Phi_p1=np.eye(3))),
    ("u_min", (0, 1), dict(u_min=[0.0, 1.0], u_max=[1.0, 1.0])),
    ("u_max", (0, 1), dict(u_max=[1.0, 2.0, 3.0])),
    ("du_max", (0, 1), dict(du_max=-1.0)),
]


@pytest.mark.parametrize("name,windows,kwargs", BAD, ids=[f"{n}-{i}" for i, (n, _, _) in enumerate(BAD)])
def test_bad_config_raises_naming_parameter(name, windows, kwargs):
    ctrl = MIMOMFAC(2, *windows)
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        ctrl.params(**kwargs)


def test_defaults_valid_and_static_config_checked():
    for Ly, Lu in SCHEMES.values():
        p = MIMOMFAC(2, Ly, Lu).params()
        assert p.Phi1.shape == (2, 2 * (Ly + Lu)) and p.rho.dtype == jnp.float64
        assert not any(getattr(x, "weak_type", False) for x in jax.tree.leaves(p))
    MIMOMFAC(1).params(b1=1.0, b2=0.5, alpha=3.0, Phi_p1=[[1.0]])  # m = 1: dominance is b2 > 0
    for bad in (dict(m=0), dict(Lu=0), dict(Ly=-1)):
        with pytest.raises(ValueError, match=list(bad)[0]):
            MIMOMFAC(**bad)
    # traced values skip the concrete checks (usable under jit/grad)
    jax.jit(lambda lam: MIMOMFAC(2).params(lam=lam).lam)(0.5)
    assert math.isinf(float(MIMOMFAC(2).params().limits.u_max[0]))
