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


def test_signed_cross_track_on_an_arc_is_positive_inside_a_starboard_turn():
    from mfacjax.guidance.paths import Path, path_projection

    path = Path(((0.0, 0.0, 0.0), (100.0, 0.0, 0.0), (100.0, 100.0, 0.0)), turn_radius_m=50.0)  # north, then east
    g = path.geometry(F32)
    c, u = np.array([50.0, 50.0]), np.array([1.0, -1.0]) / math.sqrt(2.0)  # centre; towards the arc's middle
    n, e = (jnp.asarray([c[i] + 45.0 * u[i], c[i] + 55.0 * u[i]], F32) for i in range(2))
    s = jax.vmap(lambda a, b: path_projection(g, a, b, jnp.zeros((), F32))[3])(n, e)
    assert np.allclose(signed_cross_track(g, n, e, s), [5.0, -5.0], atol=1e-3)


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
    from mfacjax.learning.ilc import Design

    il = GuidanceILC()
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


def test_gain_schedule_does_not_accumulate_a_non_repeatable_error():
    """Errors that are new every trial (no repeatable part): the constant gain accumulates them
    (RMS ≈ √(1 + α/(2 − α)) of not learning), the 1/j schedule averages them (≈ √(1 + 1/j))."""
    from mfacjax.learning.ilc import Design

    K, trials = 1200, 20
    h = _lifted(K, ell_true=0)
    d = Design(jnp.int32(0), jnp.asarray(0.9 / 25.0), jnp.asarray(0.5), jnp.asarray(25.0), jnp.asarray(True))
    rng = np.random.default_rng(1)
    noise = [np.convolve(rng.normal(size=K), np.ones(200) / 200, mode="same") for _ in range(trials)]
    il = GuidanceILC()

    def run(decay):
        psi, out = jnp.zeros(K), []
        for j, n in enumerate(noise):
            e = n + np.convolve(np.asarray(psi), h)[:K]
            out.append(np.sqrt(np.mean(e**2)) / np.sqrt(np.mean(n**2)))
            psi = il.learn(psi, jnp.asarray(e), d, 51, -float(j + 1) ** -decay)
        return np.array(out)

    const, avg = run(0.0)[10:].mean(), run(1.0)[10:].mean()
    assert const > 1.2 and avg < 1.1, (const, avg)


def test_learner_names_and_options():
    from mfacjax.scenarios import get
    from mfacjax.studies.lv2 import run_lv2

    with pytest.raises(ValueError, match="learning must be one of"):
        learner("sgd", None)
    with pytest.raises(ValueError, match="learning must be one of"):  # refused before anything runs
        run_lv2(get("lv2"), seeds=1, trials=1, steps=100, learning="sgd")
    assert isinstance(learner("mfailc", None, keep_current=False), MFAILC)
    with pytest.raises(ValueError, match="alpha"):
        ChannelDesign(alpha=0.0)
    with pytest.raises(ValueError, match="odd"):
        ChannelDesign(q=50)


# ----------------------------------------------------------------------------- mission length (slow)
def _mission(controller, lrn, trials, seeds=8):
    """Per-trial cross-track RMSE (seeds, trials) and the final learner state of ``lrn`` on the
    feasible Lv.2 path (legs joined by 50 m arcs), inner loops by the rule, float32."""
    from mfacjax.guidance import LV2_WAYPOINTS
    from mfacjax.guidance.paths import Path
    from mfacjax.scenarios.lv2_controllers import build_autopilot
    from mfacjax.sim import METRICS_ONLY, run_trials, seed_keys

    loop = build_autopilot(controller, rate_loops="rule")
    params = loop.params(Path(LV2_WAYPOINTS, turn_radius_m=50.0), dtype=F32)
    tr = run_trials(loop, params, seed_keys(0, seeds), loop.inputs(4200, dtype=F32), trials, learner=lrn, save=METRICS_ONLY)
    assert np.all(np.asarray(tr.status) == 0), np.asarray(tr.status)
    return np.asarray(tr.metrics["cross_track_rmse"]), tr.learned


def _falls_to_half(x):
    m = x.mean(axis=0)
    assert np.all(np.diff(m) <= 0.0) and m[-1] <= 0.5 * m[0], m


#: the design rule's settings per controller (Q width, α): the pilot's Q widths
RULE = {"pid": ChannelDesign(q=51, alpha=0.35), "ieso_ffdl": ChannelDesign(q=101, alpha=0.5)}


@pytest.mark.slow  # 1.5-2 min per controller at load 14 on 2 cores (8 seeds x 6 trials of 420 s, mostly compilation)
@pytest.mark.parametrize("controller", ["pid", "ieso_ffdl"])
def test_ilc_halves_the_cross_track_error_within_six_trials(controller):
    """The mean per-trial cross-track RMSE (8 seeds) falls monotonically over 6 trials to <= 0.5x
    trial 1, with the design from trial 1's data (the design rule) that passed its check."""
    x, st = _mission(controller, GuidanceILC(heading=RULE[controller]), 6)
    assert np.all(np.asarray(st.learned.heading.ok)), st.learned.heading
    _falls_to_half(x)


@pytest.mark.slow  # ~4 min at load 14: 20 trials, with and without learning
def test_ilc_does_not_grow_when_the_current_is_redrawn_every_trial():
    """A new current direction every trial (the same draws with and without learning: same keys):
    the ILC with the 1/j gain schedule stays at or below trial 1 over trials 11-20 and at no trial
    is more than 2 % above trials without learning (the constant-gain law accumulates the
    non-repeatable error instead: docs/learning.md §5)."""
    from mfacjax.learning import NoLearning

    x, _ = _mission("pid", GuidanceILC(heading=ChannelDesign(q=51, alpha=0.5), decay=1.0, keep_current=False), 20)
    x0, _ = _mission("pid", NoLearning(keep_current=False), 20)
    m, m0 = x.mean(axis=0), x0.mean(axis=0)
    assert m[10:].mean() <= m[0] and np.all(m <= 1.02 * m0), (m, m0)


@pytest.mark.slow  # ~4 min at load 14 (two compilations)
def test_a_mismatched_design_is_refused_before_it_runs_and_would_have_diverged():
    """ℓ = 0 and L = 0.2 rad/m (α ≈ 5): the check on trial 1's data fails, so trial 2 runs without
    learning (refused); run anyway, the same design makes the error grow."""
    bad = ChannelDesign(q=51, lead=0, gain=0.2)
    x, st = _mission("pid", GuidanceILC(heading=bad), 3, seeds=2)
    d = st.learned.heading
    assert not np.any(np.asarray(d.ok)) and np.all(np.asarray(d.margin) > 1.0), d
    assert np.allclose(np.asarray(st.learned.psi_ff), 0.0)
    xb, _ = _mission("pid", GuidanceILC(heading=bad, refuse=False), 3, seeds=2)
    assert np.all(xb[:, -1] > xb[:, 0]), xb
