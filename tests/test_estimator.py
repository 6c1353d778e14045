"""PG estimator: projection update and reset rule (docs/equations.md §2, paper 3.1–3.2), checked by hand."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.estimators import pg_params, projection_update, stack, unstack


def _pu(p, phi, dH, dy, dhat, pivot):
    """Vector form of the estimator (its native layout is tuples of scalars)."""
    return stack(projection_update(p, unstack(jnp.asarray(phi)), unstack(jnp.asarray(dH)), dy, dhat, pivot))


def _hand_projection(phi, dH, dy, dhat, eta, mu):
    """docs/equations.md §2 in plain Python, element by element (no reset)."""
    h2 = sum(x * x for x in dH)
    inner = sum(a * b for a, b in zip(phi, dH))
    gain = eta * (dy - inner - dhat) / (mu + h2)
    return [a + gain * b for a, b in zip(phi, dH)]


def test_projection_two_steps_by_hand():
    """FFDL(1, 2) (L = 3, pivot index 1), two chained updates with d̂ ≠ 0; no reset fires."""
    p = pg_params(eta=0.7, mu=0.5, eps=1e-5, phi1=[0.0, 1.0, 0.0], pivot=1)

    # Step 1, by hand:
    #   ‖ΔH‖² = 0.09 + 0.04 + 0.01 = 0.14,  φ̂ᵀΔH = 0.06 − 0.10 − 0.01 = −0.05
    #   innovation = 0.05 − (−0.05) − 0.01 = 0.09,  gain = 0.7 · 0.09 / (0.5 + 0.14) = 0.0984375
    #   φ̂ = [0.2 + 0.3 g, 0.5 − 0.2 g, −0.1 + 0.1 g]
    phi0 = jnp.array([0.2, 0.5, -0.1])
    phi1 = _pu(p, phi0, jnp.array([0.3, -0.2, 0.1]), jnp.array(0.05), jnp.array(0.01), pivot=1)
    np.testing.assert_allclose(phi1, [0.22953125, 0.4803125, -0.09015625], rtol=0, atol=1e-15)

    # Step 2, by hand:
    #   ‖ΔH‖² = 0.01 + 0.16 + 0.04 = 0.21
    #   φ̂ᵀΔH = −0.022953125 + 0.192125 − 0.01803125 = 0.151140625
    #   innovation = 0.12 − 0.151140625 − (−0.02) = −0.011140625
    #   gain = 0.7 · (−0.011140625) / 0.71 = −0.010983714788732...
    phi2 = _pu(p, phi1, jnp.array([-0.1, 0.4, 0.2]), jnp.array(0.12), jnp.array(-0.02), pivot=1)
    g = 0.7 * (-0.011140625) / 0.71
    expected = [0.22953125 - 0.1 * g, 0.4803125 + 0.4 * g, -0.09015625 + 0.2 * g]
    np.testing.assert_allclose(phi2, expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(phi2, [0.230629621478873, 0.475919014084507, -0.092352992957746], atol=1e-14)


def test_projection_cfdl_three_steps_by_hand():
    """CFDL (L = 1): φ̂(k) = φ̂(k−1) + η Δu (Δy − φ̂ Δu) / (μ + Δu²), three steps."""
    eta, mu = 0.5, 2.0
    p = pg_params(eta=eta, mu=mu, eps=1e-5, phi1=[1.0], pivot=0)
    data = [(0.4, 0.3), (-0.2, -0.1), (0.1, 0.05)]  # (Δu(k−1), Δy(k))
    phi, phi_hand = jnp.array([1.0]), 1.0
    for du, dy in data:
        phi = _pu(p, phi, jnp.array([du]), jnp.array(dy), jnp.array(0.0), pivot=0)
        phi_hand = phi_hand + eta * du * (dy - phi_hand * du) / (mu + du * du)
        np.testing.assert_allclose(phi, [phi_hand], rtol=0, atol=1e-15)
    # step 1 written out: 1 + 0.5·0.4·(0.3 − 0.4)/(2.16) = 0.990740740...
    assert abs(1.0 + 0.5 * 0.4 * (0.3 - 0.4) / 2.16 - 0.9907407407407407) < 1e-15


def test_projection_batched_matches_single():
    """Leading batch axes (shapes (..., L)) give the same result as one call per element."""
    p = pg_params(eta=0.9, mu=0.3, eps=1e-5, phi1=[0.1, 0.7], pivot=1)
    rng = np.random.default_rng(0)
    phi = jnp.asarray(rng.uniform(0.2, 1.0, (5, 2)))
    dH = jnp.asarray(rng.normal(size=(5, 2)))
    dy = jnp.asarray(rng.normal(size=(5,)) * 0.1)
    dhat = jnp.asarray(rng.normal(size=(5,)) * 0.01)
    batched = _pu(p, phi, dH, dy, dhat, pivot=1)
    for i in range(5):
        single = _pu(p, phi[i], dH[i], dy[i], dhat[i], pivot=1)
        np.testing.assert_allclose(batched[i], single, rtol=0, atol=1e-15)
        hand = _hand_projection(
            list(map(float, phi[i])), list(map(float, dH[i])), float(dy[i]), float(dhat[i]), 0.9, 0.3
        )
        if hand[1] > 0 and sum(x * x for x in hand) > 1e-10:
            np.testing.assert_allclose(single, hand, rtol=0, atol=1e-14)
        else:
            np.testing.assert_array_equal(single, [0.1, 0.7])


# ----------------------------------------------------------------------------- reset rule
# PFDL(2) layout (pivot index 0), φ̂(1) = [0.5, 0.2]. Each case fires exactly one trigger, and a
# twin case with a different ε (or sign of φ̂_p(1)) shows the same inputs without the reset.

PHI1 = [0.5, 0.2]


def _params(eps, phi1=PHI1):
    return pg_params(eta=1.0, mu=1.0, eps=eps, phi1=phi1, pivot=0)


def test_reset_trigger_small_phi_norm():
    """‖φ̂(k)‖ ≤ ε alone: φ̂ stays at [1e-6, 1e-6] (innovation 0), ‖ΔH‖ = √2, sign kept."""
    phi_prev = jnp.array([1e-6, 1e-6])
    dH = jnp.array([1.0, 1.0])
    dy = jnp.array(2e-6)  # = φ̂ᵀΔH, so the innovation is exactly 0 and φ̂(k) = φ̂(k−1)
    zero = jnp.array(0.0)
    # ‖φ̂(k)‖ = 1.414e-6 ≤ ε = 1e-5 → reset to φ̂(1)
    out = _pu(_params(1e-5), phi_prev, dH, dy, zero, pivot=0)
    np.testing.assert_array_equal(out, PHI1)
    # same data, ε = 1e-7 < ‖φ̂(k)‖ (and < ‖ΔH‖, sign unchanged): no reset
    out = _pu(_params(1e-7), phi_prev, dH, dy, zero, pivot=0)
    np.testing.assert_allclose(out, [1e-6, 1e-6], rtol=1e-12, atol=0)


def test_reset_trigger_small_delta_H():
    """‖ΔH(k−1)‖ ≤ ε alone: φ̂ is far from 0 with the right sign, but ΔH = [3e-6, 4e-6]."""
    phi_prev = jnp.array([0.9, -0.4])
    dH = jnp.array([3e-6, 4e-6])  # ‖ΔH‖ = 5e-6
    dy = jnp.array(0.01)
    zero = jnp.array(0.0)
    out = _pu(_params(1e-5), phi_prev, dH, dy, zero, pivot=0)
    np.testing.assert_array_equal(out, PHI1)
    # ε = 1e-6 < ‖ΔH‖: the (tiny) projection step is taken instead
    out = _pu(_params(1e-6), phi_prev, dH, dy, zero, pivot=0)
    hand = _hand_projection([0.9, -0.4], [3e-6, 4e-6], 0.01, 0.0, 1.0, 1.0)
    np.testing.assert_allclose(out, hand, rtol=0, atol=1e-15)
    assert float(out[0]) != 0.9  # the step did change φ̂


def test_reset_trigger_pivot_sign_flip():
    """sign(φ̂_p(k)) ≠ sign(φ̂_p(1)) alone: ‖φ̂‖ and ‖ΔH‖ are O(1)."""
    phi_prev = jnp.array([0.1, 0.2])
    dH = jnp.array([1.0, 0.0])
    dy = jnp.array(-1.0)
    zero = jnp.array(0.0)
    # by hand: innovation = −1 − 0.1 = −1.1, gain = −1.1 / 2 = −0.55 → φ̂ = [−0.45, 0.2]
    hand = [0.1 - 0.55, 0.2]
    out = _pu(_params(1e-5), phi_prev, dH, dy, zero, pivot=0)
    np.testing.assert_array_equal(out, PHI1)  # pivot −0.45 < 0 but φ̂_p(1) = 0.5 > 0 → reset
    # same update with a negative φ̂_p(1): the signs agree, no reset
    out = _pu(_params(1e-5, phi1=[-0.5, 0.2]), phi_prev, dH, dy, zero, pivot=0)
    np.testing.assert_allclose(out, hand, rtol=0, atol=1e-15)
    # the sign test looks at the pivot only: a sign flip of a non-pivot element does not reset
    out = _pu(_params(1e-5), jnp.array([0.6, 0.1]), jnp.array([0.0, 1.0]), jnp.array(-1.0), zero, pivot=0)
    np.testing.assert_allclose(out, [0.6, 0.1 - 0.55], rtol=0, atol=1e-15)


def test_reset_pivot_exactly_zero():
    """φ̂_p(k) = 0 has sign 0 ≠ sign(φ̂_p(1)): reset (the control law would divide by λ only)."""
    # by hand: φ̂ᵀΔH = 0.5, innovation = −0.5 − 0.5 = −1, gain = −1/(1 + 1) = −0.5,
    # φ̂ = [0.5, 0.3] − 0.5·[1, 0] = [0, 0.3]: the pivot lands exactly on 0
    out = _pu(_params(1e-5), jnp.array([0.5, 0.3]), jnp.array([1.0, 0.0]), jnp.array(-0.5), jnp.array(0.0), pivot=0)
    np.testing.assert_array_equal(out, PHI1)


def test_no_trigger():
    """None of the three triggers: the projection result is returned unchanged."""
    phi_prev = jnp.array([0.8, 0.1])
    dH = jnp.array([0.2, -0.1])
    out = _pu(_params(1e-5), phi_prev, dH, jnp.array(0.3), jnp.array(0.05), pivot=0)
    # by hand: ‖ΔH‖² = 0.05, φ̂ᵀΔH = 0.16 − 0.01 = 0.15, innovation = 0.3 − 0.15 − 0.05 = 0.1,
    # gain = 0.1 / 1.05 → φ̂ = [0.8 + 0.2 g, 0.1 − 0.1 g]
    g = 0.1 / 1.05
    np.testing.assert_allclose(out, [0.8 + 0.2 * g, 0.1 - 0.1 * g], rtol=0, atol=1e-15)
    assert not np.allclose(out, PHI1)


def test_startup_reset_from_zero_delta_H():
    """docs/equations.md §6: ΔH(−1) = 0, so φ̂(0) = φ̂(1) whatever φ̂(−1) and Δy(0) are."""
    out = _pu(_params(1e-5), jnp.array([-3.0, 7.0]), jnp.zeros(2), jnp.array(0.4), jnp.array(0.0), pivot=0)
    np.testing.assert_array_equal(out, PHI1)


def test_reset_rule_has_finite_gradient_at_zero_delta_H():
    """The start-up reset (ΔH = 0) must not produce NaN gradients w.r.t. the gains."""

    def f(eta, mu):
        p = pg_params(eta=eta, mu=mu, eps=1e-5, phi1=jnp.array([0.5, 0.2]), pivot=0)
        return jnp.sum(_pu(p, jnp.array([0.3, 0.1]), jnp.zeros(2), jnp.array(0.1), jnp.array(0.0), pivot=0))

    g = jax.grad(f, argnums=(0, 1))(0.5, 1.0)
    assert all(np.isfinite(float(x)) for x in g)
    # and on a non-reset step the gradient w.r.t. η equals ΔH·innovation/(μ+‖ΔH‖²) summed
    def f2(eta):
        p = pg_params(eta=eta, mu=1.0, eps=1e-5, phi1=jnp.array([0.5, 0.2]), pivot=0)
        return jnp.sum(_pu(p, jnp.array([0.8, 0.1]), jnp.array([0.2, -0.1]), jnp.array(0.3), jnp.array(0.05), pivot=0))

    assert abs(float(jax.grad(f2)(0.5)) - (0.2 - 0.1) * 0.1 / 1.05) < 1e-15


@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_pg_params_rejects_bad_mu(bad):
    with pytest.raises(ValueError, match="mu"):
        pg_params(eta=1.0, mu=bad, eps=1e-5, phi1=[1.0], pivot=0)


# ------------------------------------------------------------------------ nominal scales of ΔH (docs/equations.md §2.1)
def test_scales_of_one_are_bit_identical_to_the_paper_estimator():
    """``scale = (1, …, 1)`` runs the normalised code path and must give the paper's estimator
    bit for bit (and ``()``, the default, is that estimator: no leaf is added)."""
    rng = np.random.default_rng(3)
    raw = pg_params(eta=0.7, mu=0.4, eps=1e-5, phi1=[0.3, 1.0, 0.2], pivot=1)
    ones = pg_params(eta=0.7, mu=0.4, eps=1e-5, phi1=[0.3, 1.0, 0.2], pivot=1, scale=1.0)
    assert raw.scale == () and len(ones.scale) == 3
    for _ in range(20):
        phi, dH = rng.normal(size=3), rng.normal(size=3) * 0.3
        dy, dhat = rng.normal(), 0.1 * rng.normal()
        a, b = _pu(raw, phi, dH, dy, dhat, 1), _pu(ones, phi, dH, dy, dhat, 1)
        assert np.array_equal(np.asarray(a), np.asarray(b))


def test_scaled_estimator_is_the_projection_on_normalised_increments():
    """With scales ``s`` the update equals the paper's projection run on ``h = ΔH/s`` for the
    normalised PG ``φ̃ = φ̂ s`` (output scale 1), mapped back (docs/equations.md §2.1)."""
    s = np.array([0.05, 0.035])
    p = pg_params(eta=0.5, mu=1.0, eps=1e-5, phi1=[1.0, 0.1], pivot=1, scale=s)
    phi, dH, dy, dhat = np.array([0.9, 0.12]), np.array([0.004, -0.002]), 0.003, 1e-4
    got = np.asarray(_pu(p, phi, dH, dy, dhat, 1), float)
    tilde = _hand_projection(list(phi * s), list(dH / s), dy, dhat, 0.5, 1.0)
    np.testing.assert_allclose(got, np.asarray(tilde) / s, rtol=1e-5)
    # the raw estimator with μ = 1 barely moves on such increments; the scaled one moves
    raw = np.asarray(_pu(pg_params(eta=0.5, mu=1.0, eps=1e-5, phi1=[1.0, 0.1], pivot=1), phi, dH, dy, dhat, 1), float)
    assert np.max(np.abs(raw - phi) / np.abs(phi)) < 1e-4 < np.max(np.abs(got - phi) / np.abs(phi))


def test_scale_validated():
    with pytest.raises(ValueError, match="scale"):
        pg_params(eta=1.0, mu=1.0, eps=1e-5, phi1=[1.0, 0.1], pivot=1, scale=[1.0, 0.0])
    with pytest.raises(ValueError, match="scale must be a scalar or have length L = 2"):
        pg_params(eta=1.0, mu=1.0, eps=1e-5, phi1=[1.0, 0.1], pivot=1, scale=[1.0, 1.0, 1.0])


# ----------------------------------------------------------------------------- the hold rule (excitation_reset=False)
def _pu_rule(p, phi, dH, dy, dhat, pivot, excitation_reset):
    return stack(projection_update(p, unstack(jnp.asarray(phi)), unstack(jnp.asarray(dH)), dy, dhat, pivot,
                                   excitation_reset=excitation_reset))


def test_hold_rule_is_continuous_across_the_excitation_threshold():
    """The Lv.2 heading case (docs/tuning.md, "Jumps in the Lv.2 cost"): scaled FFDL(1, 1), the
    rate command on its limit (Δu(k−1) = 0) and a measured Δy(k−1) swept across ε s_y = 5e-7 rad.
    The paper's rule jumps to φ̂(1) below it; without the excitation test φ̂ moves by round-off."""
    p = pg_params(eta=0.005, mu=1.0, eps=1e-5, phi1=[1.0, 0.1], pivot=1, scale=[0.05, 0.0349])
    phi = jnp.array([0.9043, 0.1639])
    dys = np.linspace(0.0, 1e-6, 41)  # the threshold |Δy| = 5e-7 lies inside
    paper = np.stack([np.asarray(_pu_rule(p, phi, jnp.array([d, 0.0]), jnp.array(0.0034), jnp.array(3e-4), 1, True))
                      for d in dys])
    hold = np.stack([np.asarray(_pu_rule(p, phi, jnp.array([d, 0.0]), jnp.array(0.0034), jnp.array(3e-4), 1, False))
                     for d in dys])
    assert np.abs(np.diff(paper, axis=0)).max() > 0.05  # the paper's rule: a jump of φ̂_p by 0.064
    np.testing.assert_array_equal(paper[0], [1.0, 0.1])
    assert np.abs(np.diff(hold, axis=0)).max() < 1e-6  # the hold rule: continuous in Δy(k−1)
    np.testing.assert_allclose(hold, np.broadcast_to(np.asarray(phi), hold.shape), atol=1e-6)
    # above the threshold both rules take the same projection step
    np.testing.assert_array_equal(paper[dys > 5.5e-7], hold[dys > 5.5e-7])


def test_hold_rule_keeps_the_estimate_tests():
    """Without the excitation test the other two still reset: ‖φ̂(k)‖ ≤ ε and a pivot sign flip;
    at ΔH(k−1) = 0 the estimate holds (the start-up φ̂(0) = φ̂(−1) = φ̂(1) of MFAC.init)."""
    zero = jnp.array(0.0)
    out = _pu_rule(_params(1e-5), jnp.array([1e-6, 1e-6]), jnp.array([1.0, 1.0]), jnp.array(2e-6), zero, 0, False)
    np.testing.assert_array_equal(out, PHI1)
    out = _pu_rule(_params(1e-5), jnp.array([0.1, 0.2]), jnp.array([1.0, 0.0]), jnp.array(-1.0), zero, 0, False)
    np.testing.assert_array_equal(out, PHI1)
    out = _pu_rule(_params(1e-5), jnp.array([3.0, 7.0]), jnp.zeros(2), jnp.array(0.4), zero, 0, False)
    np.testing.assert_array_equal(out, [3.0, 7.0])


def test_lv2_rows_use_the_hold_rule_and_the_paper_default_is_kept():
    from mfacjax.controllers import MFAC, cfdl, ffdl, pfdl
    from mfacjax.scenarios.lv2_controllers import CONTROLLER_TABLE, autopilot

    assert (
        MFAC().excitation_reset and cfdl().excitation_reset and ffdl(1, 1).excitation_reset and pfdl(2).excitation_reset
    )
    n = 0
    for row in CONTROLLER_TABLE:
        ap = autopilot(row.name)
        for ch in (ap.heading, ap.pitch):
            if isinstance(ch.controller, MFAC):
                assert ch.controller.excitation_reset is False, row.name
                n += 1
    assert n >= 16
