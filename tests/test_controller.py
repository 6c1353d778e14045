"""MFAC control law (docs/equations.md §3, paper 3.3–3.5), actuator limits, windows and start-up
(docs/equations.md §6)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.controllers import MFAC, MFACInputs, MFACState, cfdl, ffdl, pfdl
from mfacjax.environment import Environment
from mfacjax.plants import PaperBenchmark
from mfacjax.loops import siso
from mfacjax.sim import rollout, seed_keys, simulate

from helpers import assert_trees_equal




# ----------------------------------------------------------------------------- plain-Python reference
def hand_step(Ly, Lu, g, phi_prev, dH_prev, y_prev, u_prev, dhat_prev, y, y_ref_next, dhat):
    """docs/equations.md §2 then §3 with 1-based indices exactly as written there, in plain Python floats.

    ``g`` holds lam, rho (list of L), mu, eta, eps, phi1 (list), u_min, u_max, du_max.
    ``dH_prev = [Δy(k−1) … Δy(k−Ly), Δu(k−1) … Δu(k−Lu)]``.
    """
    L = Ly + Lu
    p = Ly  # 0-based pivot
    dy = y - y_prev
    # §2 projection
    h2 = sum(x * x for x in dH_prev)
    inn = dy - sum(a * b for a, b in zip(phi_prev, dH_prev)) - dhat_prev
    phi = [a + g["eta"] * b * inn / (g["mu"] + h2) for a, b in zip(phi_prev, dH_prev)]
    norm = math.sqrt(sum(x * x for x in phi))
    sgn = lambda x: int(x > 0) - int(x < 0)
    if norm <= g["eps"] or math.sqrt(h2) <= g["eps"] or sgn(phi[p]) != sgn(g["phi1"][p]):
        phi = list(g["phi1"])

    # past increments by their time index
    def Dy(j):  # Δy(k − j), j ≥ 0
        return dy if j == 0 else dH_prev[j - 1]

    def Du(j):  # Δu(k − j), j ≥ 1
        return dH_prev[Ly + j - 1]

    rho = g["rho"]
    # §3, i = 1..Ly: ρ_i φ_i Δy(k−i+1);  i = Ly+2..L: ρ_i φ_i Δu(k+Ly−i+1)   (1-based i)
    s_y = sum(rho[i - 1] * phi[i - 1] * Dy(i - 1) for i in range(1, Ly + 1))
    s_u = sum(rho[i - 1] * phi[i - 1] * Du(i - Ly - 1) for i in range(Ly + 2, L + 1))
    php = phi[p]
    u_raw = u_prev + php * (rho[p] * (y_ref_next - y - dhat) - s_y - s_u) / (g["lam"] + php * php)
    u = min(max(u_raw, u_prev - g["du_max"]), u_prev + g["du_max"])
    u = min(max(u, g["u_min"]), g["u_max"])
    du = u - u_prev
    dH = [Dy(j) for j in range(Ly)] + [du] + [Du(j) for j in range(1, Lu)]
    return phi, u_raw, u, dH


def _gains(ctrl, **kw):
    g = dict(lam=1.0, rho=0.6, mu=1.0, eta=1.0, eps=1e-5, u_min=-math.inf, u_max=math.inf, du_max=math.inf)
    g.update(kw)
    if np.ndim(g["rho"]) == 0:
        g["rho"] = [g["rho"]] * ctrl.L
    if "phi1" not in g:
        g["phi1"] = [0.0] * ctrl.pivot + [g.pop("phi_p1", 1.0)] + [0.0] * (ctrl.L - ctrl.pivot - 1)
    params = ctrl.params(
        lam=g["lam"], rho=jnp.asarray(g["rho"]), mu=g["mu"], eta=g["eta"], eps=g["eps"], phi1=jnp.asarray(g["phi1"]),
        u_min=g["u_min"], u_max=g["u_max"], du_max=g["du_max"],
    )
    return g, params


def _state(phi, dH, y_prev, u_prev, dhat_prev):
    f = lambda v: jnp.asarray(v, float)
    return MFACState(
        phi=tuple(map(f, phi)), dH=tuple(map(f, dH)), y_prev=f(y_prev), u_prev=f(u_prev), dhat_prev=f(dhat_prev)
    )


# ----------------------------------------------------------------------------- control law by hand
def test_cfdl_three_steps_by_hand():
    """Hou's CFDL law u(k) = u(k−1) + ρ φ̂ (y*(k+1) − y(k)) / (λ + φ̂²), three steps from start-up."""
    ctrl = cfdl()
    params = ctrl.params(lam=2.0, rho=0.5, mu=1.0, eta=1.0, phi_p1=1.5)
    state = ctrl.init(params)
    # Step 0: ΔH(−1) = 0 → φ̂(0) = φ̂(1) = 1.5; u(0) = 0 + 1.5·0.5·(0.4 − 0)/(2 + 2.25) = 0.3/4.25
    state, out = ctrl.step(params, state, MFACInputs(jnp.array(0.0), jnp.array(0.4), jnp.array(0.0)))
    u0 = 0.3 / 4.25
    assert float(out.phi[0]) == 1.5
    assert abs(float(out.u) - u0) < 1e-16
    np.testing.assert_allclose(out.dH, [u0], rtol=0, atol=1e-16)
    # Step 1: y(1) = 0.1, Δy(1) = 0.1, ΔH(0) = [u0]:
    #   φ̂(1) = 1.5 + u0 (0.1 − 1.5 u0)/(1 + u0²);  u(1) = u0 + φ̂ 0.5 (0.5 − 0.1)/(2 + φ̂²)
    state, out = ctrl.step(params, state, MFACInputs(jnp.array(0.1), jnp.array(0.5), jnp.array(0.0)))
    ph1 = 1.5 + u0 * (0.1 - 1.5 * u0) / (1 + u0 * u0)
    u1 = u0 + ph1 * 0.5 * 0.4 / (2 + ph1 * ph1)
    np.testing.assert_allclose([float(out.phi[0]), float(out.u)], [ph1, u1], rtol=0, atol=1e-15)
    # ≈ [1.5 − 0.000413, 0.070588 + 0.299917/4.248761]
    np.testing.assert_allclose([ph1, u1], [1.4995868337694533, 0.14117761179850774], rtol=1e-14)
    # Step 2: y(2) = 0.35
    state, out = ctrl.step(params, state, MFACInputs(jnp.array(0.35), jnp.array(0.45), jnp.array(0.0)))
    du1 = u1 - u0
    ph2 = ph1 + du1 * (0.25 - ph1 * du1) / (1 + du1 * du1)
    u2 = u1 + ph2 * 0.5 * (0.45 - 0.35) / (2 + ph2 * ph2)
    np.testing.assert_allclose([float(out.phi[0]), float(out.u)], [ph2, u2], rtol=0, atol=1e-15)


def test_ffdl22_law_with_correction_sums_by_hand():
    """FFDL(2, 2), one step from a non-trivial history: both correction sums are non-zero.

    φ̂(k−1) = [0.3, −0.2, 0.8, 0.15], ΔH(k−1) = [Δy(k−1), Δy(k−2), Δu(k−1), Δu(k−2)]
    = [0.1, −0.05, 0.2, −0.1], y(k−1) = 0.4, u(k−1) = 0.25, d̂(k−1) = 0.02;
    y(k) = 0.45, y*(k+1) = 0.6, d̂(k) = 0.03; λ = 0.5, μ = 1, η = 0.5, ρ = [0.9, 0.8, 0.7, 0.6].
    """
    ctrl = ffdl(2, 2)
    params = ctrl.params(lam=0.5, rho=jnp.array([0.9, 0.8, 0.7, 0.6]), mu=1.0, eta=0.5, phi_p1=1.0)
    state = _state([0.3, -0.2, 0.8, 0.15], [0.1, -0.05, 0.2, -0.1], 0.4, 0.25, 0.02)
    new, out = ctrl.step(params, state, MFACInputs(jnp.array(0.45), jnp.array(0.6), jnp.array(0.03)))

    # §2: Δy = 0.05, ‖ΔH‖² = 0.0625, φ̂ᵀΔH = 0.03 + 0.01 + 0.16 − 0.015 = 0.185,
    #     innovation = 0.05 − 0.185 − 0.02 = −0.155, gain = 0.5·(−0.155)/1.0625
    g = 0.5 * (-0.155) / 1.0625
    phi = [0.3 + 0.1 * g, -0.2 - 0.05 * g, 0.8 + 0.2 * g, 0.15 - 0.1 * g]
    np.testing.assert_allclose(out.phi, phi, rtol=0, atol=1e-15)
    # §3: Δy-sum  ρ1 φ1 Δy(k) + ρ2 φ2 Δy(k−1)  = 0.9 φ1 · 0.05 + 0.8 φ2 · 0.1
    #     Δu-sum  ρ4 φ4 Δu(k−1)                 = 0.6 φ4 · 0.2
    s_y = 0.9 * phi[0] * 0.05 + 0.8 * phi[1] * 0.1
    s_u = 0.6 * phi[3] * 0.2
    u = 0.25 + phi[2] * (0.7 * (0.6 - 0.45 - 0.03) - s_y - s_u) / (0.5 + phi[2] ** 2)
    assert abs(float(out.u) - u) < 1e-15
    assert abs(u - 0.29758101298664474) < 1e-14
    assert float(out.u_raw) == float(out.u)  # no limits
    # ΔH(k) = [Δy(k), Δy(k−1), Δu(k), Δu(k−1)]
    np.testing.assert_allclose(out.dH, [0.05, 0.1, u - 0.25, 0.2], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(new.dH_vec, out.dH)
    np.testing.assert_allclose([new.y_prev, new.u_prev, new.dhat_prev], [0.45, u, 0.03], rtol=0, atol=1e-15)
    # the sums matter: dropping them would change u by more than 1e-3
    u_no_sums = 0.25 + phi[2] * 0.7 * 0.12 / (0.5 + phi[2] ** 2)
    assert abs(u_no_sums - u) > 1e-3


@pytest.mark.parametrize("Ly,Lu", [(0, 1), (0, 3), (1, 1), (2, 2), (2, 3), (3, 2)])
def test_law_matches_reference_over_random_histories(Ly, Lu):
    """Several steps of MFAC.step against the 1-based plain-Python transcription of docs/equations.md §2–3."""
    ctrl = MFAC(Ly, Lu)
    rng = np.random.default_rng(10 * Ly + Lu)
    L = Ly + Lu
    rho = [float(v) for v in rng.uniform(0.3, 1.0, L)]
    phi1 = [float(v) for v in rng.uniform(-0.3, 0.3, L)]
    phi1[Ly] = 0.9
    g, params = _gains(ctrl, lam=0.7, rho=rho, mu=0.8, eta=0.6, phi1=phi1)
    phi_prev = [float(v) for v in rng.uniform(0.1, 0.5, L)]
    phi_prev[Ly] = 1.1
    dH_prev = [float(v) for v in rng.normal(0, 0.2, L)]
    y_prev, u_prev, dhat_prev = 0.2, -0.1, 0.01
    state = _state(phi_prev, dH_prev, y_prev, u_prev, dhat_prev)
    for step in range(4):
        y, yr, dh = (float(v) for v in rng.normal(0, 0.3, 3))
        dh *= 0.1
        state, out = ctrl.step(params, state, MFACInputs(jnp.array(y), jnp.array(yr), jnp.array(dh)))
        phi_h, uraw_h, u_h, dH_h = hand_step(Ly, Lu, g, phi_prev, dH_prev, y_prev, u_prev, dhat_prev, y, yr, dh)
        np.testing.assert_allclose(out.phi, phi_h, rtol=0, atol=1e-13)
        np.testing.assert_allclose(out.dH, dH_h, rtol=0, atol=1e-13)
        assert abs(float(out.u) - u_h) < 1e-13
        phi_prev, dH_prev, y_prev, u_prev, dhat_prev = phi_h, dH_h, y, u_h, dh


# ----------------------------------------------------------------------------- limits
def test_rate_limit_and_estimator_sees_applied_du():
    """|u(k) − u(k−1)| ≤ du_max; ΔH(k) holds the applied Δu, and φ̂(k+1) is computed from it."""
    ctrl = cfdl()
    g, params = _gains(ctrl, lam=0.1, rho=1.0, mu=1.0, eta=1.0, du_max=0.05)
    state = ctrl.init(params)
    # u_raw(0) = 1·1·(2 − 0)/(0.1 + 1) = 1.818..., far above the rate limit
    state, out = ctrl.step(params, state, MFACInputs(jnp.array(0.0), jnp.array(2.0), jnp.array(0.0)))
    assert abs(float(out.u_raw) - 2.0 / 1.1) < 1e-15
    assert float(out.u) == 0.05
    assert float(out.dH[0]) == 0.05
    assert float(state.u_prev) == 0.05
    # next step: PG update with the applied Δu(0) = 0.05 (not the raw 1.818)
    state, out = ctrl.step(params, state, MFACInputs(jnp.array(0.06), jnp.array(2.0), jnp.array(0.0)))
    phi_applied = 1.0 + 1.0 * 0.05 * (0.06 - 1.0 * 0.05) / (1.0 + 0.05**2)
    phi_raw = 1.0 + (2.0 / 1.1) * (0.06 - 2.0 / 1.1) / (1.0 + (2.0 / 1.1) ** 2)
    assert abs(float(out.phi[0]) - phi_applied) < 1e-15
    assert abs(phi_applied - phi_raw) > 0.1
    assert abs(float(out.u) - 0.10) < 1e-15  # rate limited again: 0.05 + 0.05
    assert abs(float(out.dH[0]) - 0.05) < 1e-15


def test_saturation_and_estimator_sees_applied_du():
    ctrl = ffdl(1, 2)
    g, params = _gains(ctrl, lam=0.1, rho=1.0, mu=1.0, eta=1.0, u_min=-0.3, u_max=0.2)
    state = ctrl.init(params)
    state, out = ctrl.step(params, state, MFACInputs(jnp.array(0.0), jnp.array(2.0), jnp.array(0.0)))
    assert float(out.u_raw) > 0.2
    assert float(out.u) == 0.2
    np.testing.assert_array_equal(out.dH, [0.0, 0.2, 0.0])  # [Δy(0), Δu(0) applied, Δu(−1)]
    # negative side
    state, out = ctrl.step(params, state, MFACInputs(jnp.array(0.1), jnp.array(-5.0), jnp.array(0.0)))
    phi_h, uraw_h, u_h, dH_h = hand_step(1, 2, g, [0.0, 1.0, 0.0], [0.0, 0.2, 0.0], 0.0, 0.2, 0.0, 0.1, -5.0, 0.0)
    assert uraw_h < -0.3 and u_h == -0.3
    assert float(out.u) == -0.3
    np.testing.assert_allclose(out.phi, phi_h, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out.dH, [0.1, -0.5, 0.2], rtol=0, atol=1e-15)


def test_rate_limit_then_saturation_combined():
    ctrl = cfdl()
    _, params = _gains(ctrl, lam=0.1, rho=1.0, du_max=0.3, u_min=-1.0, u_max=0.2)
    state = ctrl.init(params)
    _, out = ctrl.step(params, state, MFACInputs(jnp.array(0.0), jnp.array(2.0), jnp.array(0.0)))
    assert float(out.u) == 0.2  # rate limit alone would allow 0.3
    _, params = _gains(ctrl, lam=0.1, rho=1.0, du_max=0.1, u_min=-1.0, u_max=0.2)
    _, out = ctrl.step(params, ctrl.init(params), MFACInputs(jnp.array(0.0), jnp.array(2.0), jnp.array(0.0)))
    assert float(out.u) == 0.1  # saturation alone would allow 0.2


def test_limits_hold_over_closed_loop_rollout(paper_ref):
    """On the benchmark, every recorded u(k) respects both limits, and the PG data ΔH hold the applied Δu."""
    ctrl = pfdl(2)
    loop = siso(PaperBenchmark(), ctrl)
    p = loop.params(ctrl.params(lam=0.3, du_max=0.01, u_min=-0.06, u_max=0.06))
    r = rollout(loop, p, jax.random.key(0), loop.inputs(jnp.asarray(paper_ref(200))))
    u = np.asarray(r.trajectory.u)
    du = np.diff(np.concatenate([[0.0], u]))
    assert np.all(np.abs(du) <= 0.01 + 1e-15)
    assert np.all((u >= -0.06) & (u <= 0.06))
    assert np.sum(np.abs(np.abs(du) - 0.01) < 1e-15) >= 5  # the rate limit is active
    assert np.sum(np.abs(np.abs(u) - 0.06) < 1e-15) >= 5  # and so is the saturation
    # final controller state ΔH(K−1) = [Δu(K−1), Δu(K−2)] of the applied input
    np.testing.assert_allclose(r.final.loop.loop.controller.dH_vec, [du[-1], du[-2]], rtol=0, atol=1e-15)


# ----------------------------------------------------------------------------- windows
def test_ffdl_0_1_is_cfdl_and_ffdl_0_L_is_pfdl(paper_ref):
    """ffdl(0, 1) ≡ cfdl() and ffdl(0, L) ≡ pfdl(L): bit-identical noisy rollouts."""
    assert ffdl(0, 1) == cfdl() and ffdl(0, 1).name == "CFDL"
    assert ffdl(0, 3) == pfdl(3) and pfdl(3).name == "PFDL(Lu=3)"
    y_ref = jnp.asarray(paper_ref(150))
    keys = seed_keys(3, 2)

    def run(ctrl):
        loop = siso(PaperBenchmark(), ctrl, env=Environment(noise=True))
        p = loop.params(ctrl.params(lam=0.8, rho=0.7), env=loop.env.params(noise_std=1e-3))
        return simulate(loop, p, keys, loop.inputs(y_ref))

    for a, b in [(run(ffdl(0, 1)), run(cfdl())), (run(ffdl(0, 3)), run(pfdl(3))), (run(pfdl(1)), run(cfdl()))]:
        assert_trees_equal(a, b)
        assert float(jnp.std(a.trajectory.y)) > 0.1  # a real trajectory, not zeros


# ----------------------------------------------------------------------------- start-up (docs/equations.md §6)
def test_startup_convention_on_benchmark(paper_ref):
    """y(0) = 0, φ̂(0) = φ̂(1) by reset (ΔH(−1) = 0), step k uses y*(k+1), records y(0…K), u(0…K−1)."""
    K = 5
    ctrl = ffdl(1, 2)
    loop = siso(PaperBenchmark(), ctrl)
    phi1 = jnp.array([0.3, 0.9, -0.2])
    p = loop.params(ctrl.params(lam=1.5, rho=jnp.array([0.5, 0.6, 0.7]), phi1=phi1))
    y_ref = jnp.asarray(paper_ref(K)).at[0].set(123.0)  # y*(0) must never be used
    r = rollout(loop, p, jax.random.key(0), loop.inputs(y_ref))
    assert r.trajectory.y.shape == (K,) and r.trajectory.u.shape == (K,) and r.trajectory.phi.shape == (K, 3)
    assert r.trajectory.y_next.shape == (K,)  # y(1…K): with y(0…K−1) the record y(0…K)
    np.testing.assert_array_equal(r.trajectory.y_next[:-1], r.trajectory.y[1:])
    assert float(r.trajectory.y[0]) == 0.0
    np.testing.assert_array_equal(r.trajectory.phi[0], phi1)
    # u(0) = φ̂_p(1) ρ_p (y*(1) − y(0)) / (λ + φ̂_p(1)²); y*(1) = 0.5 sin(0) = 0 → u(0) = 0
    assert float(r.trajectory.u[0]) == 0.0
    # u(1): Δy(1) = y(1) = 0, ΔH(0) = [0, 0, 0] → reset again, φ̂(1) = φ̂(1); y*(2) = 0.5 sin(1/20)
    np.testing.assert_array_equal(r.trajectory.phi[1], phi1)
    u1 = 0.9 * 0.6 * 0.5 * math.sin(1 / 20) / (1.5 + 0.81)
    assert abs(float(r.trajectory.u[1]) - u1) < 1e-15
    # plant: y(2) = y(1)/(1 + y(1)²) + u(1)² + a(1) u(1), a(1) = 1 + sin(2π/1500)
    y2 = u1 * u1 + (1 + math.sin(2 * math.pi / 1500)) * u1
    assert abs(float(r.trajectory.y[2]) - y2) < 1e-15
    # the full record y(0…K) ends with y(K) = the plant's output after step K−1
    y_full = np.asarray(loop.y_record(r.trajectory))
    a = 1 + np.sin(2 * np.pi * np.arange(K) / 1500)
    u = np.asarray(r.trajectory.u)
    np.testing.assert_allclose(y_full[1:], y_full[:-1] / (1 + y_full[:-1] ** 2) + u**2 + a * u, rtol=0, atol=1e-15)


def test_startup_first_input_uses_y_ref_1():
    """With y*(1) ≠ 0, u(0) = φ̂_p(1) ρ y*(1) / (λ + φ̂_p(1)²), and y(1) = u(0)² + a(0) u(0)."""
    ctrl = cfdl()
    loop = siso(PaperBenchmark(), ctrl)
    p = loop.params(ctrl.params(lam=1.0, rho=0.6, phi_p1=2.0))
    y_ref = jnp.array([9.0, 0.5, 0.5])
    r = rollout(loop, p, jax.random.key(0), loop.inputs(y_ref))
    u0 = 2.0 * 0.6 * 0.5 / (1.0 + 4.0)
    assert abs(float(r.trajectory.u[0]) - u0) < 1e-16
    assert abs(float(r.trajectory.y[1]) - (u0 * u0 + u0)) < 1e-16
    assert float(r.trajectory.phi[0, 0]) == 2.0


# ----------------------------------------------------------------------------- angles
def test_wrap_angle_wraps_error_and_delta_y():
    """Heading loop: y* − y and Δy are wrapped to (−π, π] before the law."""
    ctrl = cfdl(wrap_angle=True)
    params = ctrl.params(lam=1.0, rho=1.0, mu=1.0, eta=1.0)
    state = _state([1.0], [0.1], 3.1, 0.0, 0.0)
    _, out = ctrl.step(params, state, MFACInputs(jnp.array(-3.1), jnp.array(3.0), jnp.array(0.0)))
    dy = -3.1 - 3.1 + 2 * math.pi       # wrapped −6.2 → 0.0832
    err = 3.0 + 3.1 - 2 * math.pi       # wrapped 6.1 → −0.1832
    phi = 1.0 + 0.1 * (dy - 0.1) / (1.0 + 0.01)
    u = phi * err / (1.0 + phi * phi)
    assert abs(float(out.phi[0]) - phi) < 1e-14
    assert abs(float(out.u) - u) < 1e-14
    assert abs(float(out.dH[0]) - u) < 1e-14


# ------------------------------------------------------------------ PID with setpoint weight b (docs/equations.md §3.2)
def _closed_loop_u(ctrl, p, K=200, wrap=False):
    """``u(0…K−1)`` of ``ctrl`` on the integrator ``y(k+1) = y(k) + 0.1 u(k) + 0.002`` tracking a
    sum of sines (y(0) = 0)."""
    from mfacjax.controllers.base import ControllerInputs

    k = jnp.arange(K, dtype=jnp.float64)
    ref = 0.5 * jnp.sin(k / 15.0) + 0.2 * jnp.cos(k / 7.0)

    def body(c, r):
        s, y = c
        s, o = ctrl.step(p, s, ControllerInputs(y, r, jnp.zeros(())))
        return (s, y + 0.1 * o.u + 0.002), o.u

    return np.asarray(jax.lax.scan(body, (ctrl.init(p), jnp.zeros(())), ref)[1])


def test_pid_setpoint_weight_one_is_todays_pid_bit_for_bit():
    from mfacjax.controllers import PID

    for wrap in (False, True):
        pid = PID(wrap_angle=wrap)
        base = pid.params(kp=0.8, ki=0.3, kd=0.05, T=0.1, tf=0.2, u_min=-2.0, u_max=2.0)
        assert base.b is None
        one = pid.params(kp=0.8, ki=0.3, kd=0.05, T=0.1, tf=0.2, u_min=-2.0, u_max=2.0, b=1.0)
        a, b = _closed_loop_u(pid, base), _closed_loop_u(pid, one)
        assert np.array_equal(a, b)
        half = _closed_loop_u(pid, pid.params(kp=0.8, ki=0.3, kd=0.05, T=0.1, tf=0.2, u_min=-2.0, u_max=2.0, b=0.5))
        assert np.max(np.abs(half - a)) > 1e-3  # b acts


def test_pid_setpoint_weight_zero_is_the_frozen_ffdl11_law():
    """b = 0, ``K_p = φ_2 ρ_1 φ_1/(λ + φ_2²)``, ``K_i T = φ_2 ρ_2/(λ + φ_2²)`` is FFDL(1, 1)-MFAC with
    its PG frozen at φ = (φ_1, φ_2) (μ huge: the projection step is ~1e-30)."""
    from mfacjax.controllers import PID

    phi, lam, rho, T = (0.9, 0.1), 0.2, (0.7, 0.4), 0.1
    den = lam + phi[1] ** 2
    mfac = ffdl(1, 1)
    pm = mfac.params(lam=lam, rho=rho, mu=1e30, eta=1.0, eps=1e-300, phi1=jnp.asarray(phi))
    pid = PID()
    pp = pid.params(kp=phi[1] * rho[0] * phi[0] / den, ki=phi[1] * rho[1] / den / T, T=T, b=0.0)
    np.testing.assert_allclose(_closed_loop_u(pid, pp), _closed_loop_u(mfac, pm), rtol=1e-10, atol=1e-12)


def test_pid_setpoint_weight_validated():
    from mfacjax.controllers import PID

    with pytest.raises(ValueError, match=r"b must lie in \[0, 1\]"):
        PID().params(b=1.5)


# ------------------------------------------------------------------ PID under a rate limit (issue 31: the P kick)
def _pid_u(pid, p, ref, plant=None):
    """``u(0…K−1)`` of ``pid`` tracking ``ref`` (K,) on ``y(k+1) = plant(y, u)`` (default: y held at 0)."""
    from mfacjax.controllers.base import ControllerInputs

    plant = plant or (lambda y, u: y)

    def body(c, r):
        s, y = c
        s, o = pid.step(p, s, ControllerInputs(y, r, jnp.zeros(())))
        return (s, plant(y, o.u)), o.u

    return np.asarray(jax.lax.scan(body, (pid.init(p), jnp.zeros((), jnp.float64)), jnp.asarray(ref, jnp.float64))[1])


def test_pid_positional_form_keeps_the_proportional_kick_through_a_rate_limit():
    """P only, y held at 0, a unit reference step at k = 5, K_p = 2, Δu_max = 0.25: the
    positional form ramps u to K_p = 2 at Δu_max per sample and holds it; the velocity form
    moves u by Δu_max once and loses the rest of the kick (it stays at 0.25)."""
    from mfacjax.controllers import PID

    ref = np.where(np.arange(30) >= 5, 1.0, 0.0)
    kw = dict(kp=2.0, ki=0.0, T=0.1, du_max=0.25, dtype=jnp.float64)
    k = np.arange(30)
    want = np.clip(0.25 * (k - 4), 0.0, 2.0)
    np.testing.assert_allclose(_pid_u(PID(form="positional"), PID().params(**kw), ref), want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(_pid_u(PID(), PID().params(**kw), ref), np.where(k >= 5, 0.25, 0.0), rtol=0, atol=1e-12)


def test_pid_positional_form_is_the_positional_law_followed_at_the_rate_limit():
    """On the integrator y(k+1) = y(k) + 0.1 u(k), the positional form's input is, step by step,
    u(k) = u(k−1) + clip(u_c(k) − u(k−1), ±Δu_max) with u_c(k) = K_p e(k) + K_i T Σ_{j≤k} e(j)
    (no saturation bound), computed here independently; without a rate limit both forms agree
    bit for bit (saturation included)."""
    from mfacjax.controllers import PID

    K, kp, ki, T, dmax = 120, 1.5, 0.4, 0.1, 0.05
    ref = np.where(np.arange(K) >= 3, 1.0, 0.0) + 0.3 * np.sin(np.arange(K) / 9.0)
    plant = lambda y, u: y + 0.1 * u  # noqa: E731
    got = _pid_u(PID(form="positional"), PID().params(kp=kp, ki=ki, T=T, du_max=dmax, dtype=jnp.float64), ref, plant)
    y, u, s, want = 0.0, 0.0, 0.0, []
    for k in range(K):
        e = ref[k] - y
        s += ki * T * e
        u_c = kp * e + s - (kp * (ref[0] - 0.0))  # the velocity law's start-up: no proportional kick at k = 0
        u = u + np.clip(u_c - u, -dmax, dmax)
        want.append(u)
        y = y + 0.1 * u
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    for lim in (dict(), dict(u_min=-0.3, u_max=0.6)):
        p = PID().params(kp=kp, ki=ki, kd=0.05, T=T, tf=0.2, dtype=jnp.float64, **lim)
        assert np.array_equal(_pid_u(PID(form="positional"), p, ref, plant), _pid_u(PID(), p, ref, plant))


def test_pid_form_validated():
    from mfacjax.controllers import PID

    with pytest.raises(ValueError, match="form must be one of"):
        PID(form="ideal")
