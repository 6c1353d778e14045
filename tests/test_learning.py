"""Learning over trials (mfacjax.learning, docs/learning.md): the operators, the identification,
the convergence check and the learning laws in seconds on synthetic plants; the mission-length
claims (the ILC on the feasible Lv.2 path for PID and IESO-FFDL, redrawn currents, a mismatched
design refused before it runs) in the slow set."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.learning import GuidanceILC, MFAILC, learner, signed_cross_track
from mfacjax.learning import align
from mfacjax.learning.ilc import ChannelDesign, arx, arx_response, design, frequencies, learning_plant, margin

F32 = jnp.float32


# ----------------------------------------------------------------------------- operators
def test_lead_shifts_and_zero_fills():
    x = jnp.arange(6.0)
    assert np.allclose(align.lead(x, 2), [2, 3, 4, 5, 0, 0])
    assert np.allclose(align.lead(x, jnp.int32(0)), x)


def test_zero_phase_average_matches_its_response():
    q, w = 11, 0.3
    k = jnp.arange(400.0)
    y = align.zero_phase_average(jnp.cos(w * k), q)
    # away from the edges a sinusoid is scaled by Q(e^{iω}) with no phase shift
    assert np.allclose(y[50:350], float(align.average_response(q, w)) * np.cos(w * np.arange(50, 350)), atol=1e-5)
    assert abs(float(align.average_response(q, align.cutoff(q))) - 2 ** -0.5) < 1e-6


def test_signed_cross_track_is_positive_to_starboard():
    # a path due north: east of it is starboard
    wp = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0]])
    y = signed_cross_track(jnp.asarray(wp), jnp.array([50.0, 50.0]), jnp.array([3.0, -2.0]), jnp.array([50.0, 50.0]))
    assert np.allclose(y, [3.0, -2.0])


# ----------------------------------------------------------------------------- identification and the check
def _second_order(u, a=(1.6, -0.64), b=(0.0, 0.04)):
    """y(k) = a1 y(k−1) + a2 y(k−2) + b0 u(k) + b1 u(k−1): a double pole at 0.8, unit DC gain."""
    y = np.zeros_like(u)
    for k in range(2, len(u)):
        y[k] = a[0] * y[k - 1] + a[1] * y[k - 2] + b[0] * u[k] + b[1] * u[k - 1]
    return y


def test_arx_recovers_a_known_model():
    u = np.random.default_rng(0).normal(size=3000)
    y = _second_order(u)
    a, b = arx(jnp.asarray(u), jnp.asarray(y), jnp.ones(3000, bool), na=2, nb=2)
    assert np.allclose(a, [1.6, -0.64], atol=1e-6) and np.allclose(b, [0.0, 0.04], atol=1e-6)


def _plant(q):
    w = frequencies(q, jnp.float64 if jax.config.jax_enable_x64 else F32)
    T_att = arx_response(jnp.array([1.6, -0.64]), jnp.array([0.0, 0.04]), w)
    return learning_plant(T_att, w, U=1.3, T=0.1, lookahead=25.0), w


def test_design_rule_passes_the_check_and_a_mismatched_design_fails_it():
    q = 51
    P, w = _plant(q)
    assert abs(float(jnp.abs(P[0])) - 25.0) < 0.1  # |P| → Δ_h at low frequency: the guidance closes the loop
    d = design(P, w, q, alpha=0.5)
    assert bool(d.ok) and float(d.margin) < 1.0 and float(d.gain) == pytest.approx(0.5 / float(d.dc_gain), rel=1e-5)
    # too large a gain (α = 2.5 at DC) and no lead against a lag: both refused
    assert float(margin(P, w, q, 0, 0.1)) > 1.0
    assert not bool(design(P, w, q, alpha=0.5, lead=0, gain=0.1).ok)


def _lifted(K, ell_true=40):
    """A causal FIR plant e = e0 − P ψ with a first-order lag of 60 samples after a delay."""
    h = np.zeros(K)
    n = np.arange(K - ell_true)
    h[ell_true:] = 25.0 * (1 - math.exp(-1 / 60.0)) * np.exp(-n / 60.0)
    return h


def _run_lifted(learn, K=1200, trials=8):
    h = _lifted(K)
    e0 = 2.0 * np.sin(np.arange(K) * 2 * math.pi / 600.0) * np.hanning(K)
    psi = jnp.zeros(K)
    rms = []
    for _ in range(trials):
        e = e0 + np.convolve(np.asarray(psi), h)[:K]
        rms.append(float(np.sqrt(np.mean(e**2))))
        psi = learn(psi, jnp.asarray(e))
    return np.array(rms)


def test_ilc_law_converges_with_a_matched_design_and_diverges_without():
    il = GuidanceILC()
    ok = ChannelDesign(q=51, lead=100, gain=0.02).make if False else None  # noqa: F841 (design below is explicit)
    from mfacjax.learning.ilc import Design

    d_ok = Design(jnp.int32(100), jnp.asarray(0.02), jnp.asarray(0.5), jnp.asarray(25.0), jnp.asarray(True))
    r = _run_lifted(lambda psi, e: il.learn(psi, e, d_ok, 51, -1.0))
    assert np.all(np.diff(r) <= 0) and r[-1] < 0.3 * r[0], r
    d_bad = d_ok._replace(lead=jnp.int32(0), gain=jnp.asarray(0.2))
    r_bad = GuidanceILC(refuse=False)
    rb = _run_lifted(lambda psi, e: r_bad.learn(psi, e, d_bad, 51, -1.0))
    assert rb[-1] > rb[0], rb
    # refused (the check failed): nothing is learned
    rr = _run_lifted(lambda psi, e: il.learn(psi, e, d_bad._replace(ok=jnp.asarray(False)), 51, -1.0))
    assert np.allclose(rr, rr[0])


def test_learner_names_and_options():
    with pytest.raises(ValueError, match="learning must be one of"):
        learner("sgd", None)
    assert isinstance(learner("mfailc", None, keep_current=False), MFAILC)
    with pytest.raises(ValueError, match="alpha"):
        ChannelDesign(alpha=0.0)
    with pytest.raises(ValueError, match="odd"):
        ChannelDesign(q=50)
