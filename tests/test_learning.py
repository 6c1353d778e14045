"""Learning over trials (mfacjax.learning, docs/learning.md): the operators, the identification,
the convergence check and the learning laws in seconds on synthetic plants; the mission-length
claims (the ILC on the feasible Lv.2 path for PID and IESO-FFDL, redrawn currents, a mismatched
design refused before it runs) in the slow set."""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.learning import RULE, GuidanceILC, MFAILC, learner, rule_design, signed_cross_track
from mfacjax.learning import align
from mfacjax.learning.ilc import (ChannelDesign, Design, arx, arx_response, design, frequencies, learning_plant, margin,
                                  robust_margin)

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
    assert bool(d.ok) and float(d.robust) < 1.0 and float(d.gain) == pytest.approx(0.5 / float(d.dc_gain), rel=1e-5)
    assert float(d.margin) <= float(d.robust)  # the nominal margin is the δ = 0 case
    assert float(w[-1]) == pytest.approx(math.pi, rel=1e-6)  # the supremum is over [ω_0, π], not Q's band
    # too large a gain (α = 2.5 at DC) and no lead against a lag: both refused
    assert float(margin(P, w, q, 0, 0.1)) > 1.0
    assert not bool(design(P, w, q, alpha=0.5, lead=0, gain=0.1).ok)


def test_the_check_asks_for_a_robustness_margin():
    """m_δ adds δ L|P| under |Q|: L|P(ω_0)| = 1.7 passes the nominal criterion (|1 − 1.7| = 0.7 at
    DC) but not for a plant 20 % off (0.7 + 0.2 · 1.7 > 1): refused."""
    q = 51
    P, w = _plant(q)
    d = design(P, w, q, alpha=0.5)
    assert float(robust_margin(P, w, q, d.lead, d.gain, 0.0)) == pytest.approx(float(d.margin), rel=1e-6)
    hi = design(P, w, q, alpha=0.5, lead=int(d.lead), gain=1.7 / float(d.dc_gain))
    assert float(hi.margin) < 1.0 < float(hi.robust) and not bool(hi.ok), hi
    assert bool(design(P, w, q, alpha=0.5, lead=int(d.lead), gain=1.7 / float(d.dc_gain), delta=0.1).ok)


def test_a_gain_zero_design_is_not_ok():
    q = 51
    P, w = _plant(q)
    d = design(P, w, q, alpha=0.5, gain=0.0)
    assert float(d.margin) < 1.0 and not bool(d.ok)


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


def _design(lead, gain, ok=True):
    one = jnp.asarray(1.0)
    return Design(jnp.int32(lead), jnp.asarray(gain), jnp.asarray(0.5), jnp.asarray(0.5), jnp.asarray(25.0), one, one,
                  jnp.asarray(ok))


def test_ilc_law_converges_with_a_matched_design_and_diverges_without():
    il = GuidanceILC()
    d_ok = _design(100, 0.02)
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
    K, trials = 1200, 20
    h = _lifted(K, ell_true=0)
    d = _design(0, 0.9 / 25.0)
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
    with pytest.raises(ValueError, match="guard"):
        GuidanceILC(guard=1.0)
    # the design rule's settings per controller: learner(..., controller=) takes them
    assert learner("ilc", None, controller="pid").heading == RULE["pid"] == rule_design("pid")
    assert learner("mfailc", None, controller="ieso_ffdl").design == RULE["ieso_ffdl"]
    assert learner("ilc", None, controller="cfdl").heading == ChannelDesign()
    assert learner("ilc", None, controller="pid", heading=ChannelDesign(q=11)).heading.q == 11


# ----------------------------------------------------------------------------- the learners on a synthetic path
class _Guidance(NamedTuple):
    path: Any
    lookahead: Any
    lookahead_v: Any


class _Sea(NamedTuple):
    current_direction: Any


class _Xs(NamedTuple):
    k: Any
    f_ff_heading: Any
    psi_ff: Any
    theta_ff: Any


_U, _T, _DELTA, _K = 1.5, 0.1, 25.0, 1200


def _synthetic():
    """A straight path due north (east = starboard = e_y), float32 params, and trial 1: the heading
    reference a smooth random excitation, the course its first-order lag (pole 0.9), the position
    integrated from the course: the data the ILC identifies its model from. Returns
    ``(params, xs, e_1 (K,) numpy, trial-1 Recorded)``."""
    K = _K
    params = {
        "sample_time": jnp.asarray(_T, F32),
        "guidance": _Guidance(
            jnp.asarray([[0.0, 0.0, 0.0], [2 * _U * _T * K, 0.0, 0.0]], F32),
            jnp.asarray(_DELTA, F32),
            jnp.asarray(_DELTA, F32),
        ),
        "sea": _Sea(jnp.asarray(0.0, F32)),
    }
    z = jnp.zeros((K,), F32)
    xs = _Xs(jnp.arange(K), z, z, z)
    rng = np.random.default_rng(3)
    psi_ref = 0.05 * np.convolve(rng.normal(size=K), np.ones(20) / np.sqrt(20), mode="same")
    chi = np.zeros(K)
    for k in range(1, K):
        chi[k] = 0.9 * chi[k - 1] + 0.1 * psi_ref[k - 1]
    north = np.cumsum(_U * _T * np.cos(chi))
    east = np.cumsum(_U * _T * np.sin(chi))
    return params, xs, east, _rec(north, east, psi_ref)


def _rec(north, east, psi_ref, step_ok=None):
    from mfacjax.learning.base import Recorded

    K = len(north)
    f = lambda x: jnp.asarray(x, F32)
    z = jnp.zeros((K,), F32)
    ok = jnp.ones((K,), bool) if step_ok is None else jnp.asarray(step_ok)
    return Recorded(f(north), f(north), f(east), z, z, jnp.ones((K,), bool), f(psi_ref), z, z, z, z, z, ok)


def _response(psi_ff, gain):
    """The synthetic vehicle's cross-track response to a heading feedforward, guidance closed:
    ``χ(k+1) = 0.9 χ(k) + 0.1 (gain ψ_ff(k) − e(k)/Δ)``, ``e(k+1) = e(k) + U T χ(k)`` (``gain`` = 1:
    the plant trial 1 identifies; else the feedforward acts ``gain`` times as strongly)."""
    e, chi, out = 0.0, 0.0, np.zeros(len(psi_ff))
    for k in range(len(psi_ff)):
        e, chi = e + _U * _T * chi, 0.9 * chi + 0.1 * (gain * psi_ff[k] - e / _DELTA)
        out[k] = e
    return out


@functools.lru_cache(maxsize=None)
def _update(lrn):
    """The jitted update of a learner (one compilation per configuration over the tests)."""
    return jax.jit(lrn.update)


def _run_synthetic(lrn, trials, gain=1.0):
    """``trials`` trials of the synthetic path with learner ``lrn``: e_j = e_1 + response(ψ_ff,j);
    returns (per-trial RMS of e_j, final state, the ψ_ff of every trial applied in time)."""
    params, xs, e1, rec1 = _synthetic()
    update = _update(lrn)
    st = lrn.init(params, xs)
    rms, applied = [], []
    north = np.asarray(rec1.north)
    for j in range(trials):
        _, xs_j = lrn.apply(st, params, xs)
        psi = np.asarray(xs_j.psi_ff, float)
        e = e1 + _response(psi, gain) if j else e1
        rms.append(float(np.sqrt(np.mean(e**2))))
        applied.append(psi)
        rec = rec1 if j == 0 else _rec(north, e, np.asarray(rec1.psi_ref))
        st = update(st, params, rec)
    return np.array(rms), st, applied


def test_the_synthetic_ilc_converges_when_the_model_is_right():
    """The rule's design on the identified model (fit and check pass) on the plant it identified:
    the error falls every trial, the guard never fires."""
    from mfacjax.learning import LEARNING

    r, st, _ = _run_synthetic(GuidanceILC(heading=ChannelDesign(q=51, alpha=0.5)), 5)
    d = st.learned.heading
    assert bool(d.ok) and abs(float(d.fit_dc) - 1.0) < 0.05 and float(d.fit_r2) > 0.9, d
    assert np.all(np.diff(r) < 0) and r[-1] < 0.5 * r[0], r
    assert int(st.learned.watch_heading.status) == LEARNING


def test_the_measured_error_guard_stops_a_design_the_check_let_through():
    """The check passes on trial 1's model, but the feedforward acts 5x as strongly as identified
    (L|P_true| = 2.5 at DC: diverging). Without the guard the error grows trial after trial; with
    it the channel stops at trial 3 (the second rise in a row), the profile before the rise
    (trial 1's) restored, and no later trial exceeds the guard's factor times the best trial's
    error."""
    from mfacjax.learning import DIVERGED

    des = ChannelDesign(q=51, alpha=0.5)
    free, st_free, _ = _run_synthetic(GuidanceILC(heading=des, guard=math.inf), 6, gain=5.0)
    assert bool(st_free.learned.heading.ok)  # the trial-1 check lets it through
    assert np.all(np.diff(free[:4]) > 0) and free.max() > 1.5 * free[0], free
    r, st, applied = _run_synthetic(GuidanceILC(heading=des), 6, gain=5.0)
    w = st.learned.watch_heading
    assert int(w.status) == DIVERGED, w
    assert np.allclose(r[:3], free[:3]) and r[2] > 1.05 * r[1] > 1.05**2 * r[0], (r, free)  # rose twice: stop
    assert all(np.allclose(a, applied[0]) for a in applied[3:])
    assert np.all(r[3:] <= 1.05 * r[:3].min()), r


@pytest.mark.slow  # 13-40 s, one Lv.2 or tuner compile: `make test-slow` (default run under 10 min, 2 cores)
def test_mfailc_learns_nothing_with_a_refused_design():
    """A design refused by the check (no lead against the loop's lag, L|P| = 5): ψ_ff stays 0."""
    from mfacjax.learning import REFUSED

    r, st, applied = _run_synthetic(MFAILC(design=ChannelDesign(q=51, lead=0, gain=0.2), rho=0.5), 3)
    assert not bool(st.learned.design.ok) and int(st.learned.watch.status) == REFUSED
    assert np.allclose(np.asarray(st.learned.psi_ff), 0.0) and all(np.allclose(a, 0.0) for a in applied)
    # the same learner with a design that passes does learn
    _, st_ok, _ = _run_synthetic(MFAILC(design=ChannelDesign(q=51, alpha=0.5), rho=0.5), 2)
    assert bool(st_ok.learned.design.ok) and float(jnp.max(jnp.abs(st_ok.learned.psi_ff))) > 1e-3


def test_samples_after_the_guard_fired_are_not_learned():
    """Trial 1 failed at k_fail = 600 (the guard fired in step 599): its outputs from that step on
    (recomputed from the frozen state, here a 1 km error) change neither the design nor the
    profile; on the grid the error is 0 beyond the arc length reached before the failure."""
    params, xs, e1, rec1 = _synthetic()
    il = GuidanceILC(heading=ChannelDesign(q=51, alpha=0.5))
    north, psi_ref, k_fail = np.asarray(rec1.north), np.asarray(rec1.psi_ref), 600
    ok = np.arange(_K) < k_fail - 1
    recs = [_rec(north, np.where(ok, e1, bad), psi_ref, ok) for bad in (1000.0, 0.0)]
    update = _update(il)
    out = [update(il.init(params, xs), params, r) for r in recs]
    assert bool(out[0].learned.heading.ok) and np.max(np.abs(np.asarray(out[0].learned.psi_ff))) > 1e-3
    assert np.allclose(out[0].learned.psi_ff, out[1].learned.psi_ff, atol=1e-6)
    assert np.allclose(out[0].learned.heading.gain, out[1].learned.heading.gain)
    e_grid = np.asarray(il.onto_grid(out[0], recs[0], recs[0].east))
    beyond = np.asarray(il.grid(out[0], _K, F32)) > north[k_fail - 2] + 1e-3
    assert beyond.sum() > 500 and np.all(e_grid[beyond] == 0.0) and np.max(np.abs(e_grid)) < 100.0


def test_a_trial_that_fails_after_a_valid_one_stops_the_channel():
    """Trial 2 fails (the guard fired in step 899) after a valid trial 1: the channel stops, the
    profile trial 1 ran with (zeros) restored, even though the error it did fly was lower."""
    from mfacjax.learning import DIVERGED, LEARNING

    params, xs, e1, rec1 = _synthetic()
    il = GuidanceILC(heading=ChannelDesign(q=51, alpha=0.5))
    update = _update(il)
    st = update(il.init(params, xs), params, rec1)
    assert int(st.learned.watch_heading.status) == LEARNING and np.max(np.abs(np.asarray(st.learned.psi_ff))) > 1e-3
    ok = np.arange(_K) < 899
    st2 = update(st, params, _rec(np.asarray(rec1.north), 0.5 * e1, np.asarray(rec1.psi_ref), ok))
    assert int(st2.learned.watch_heading.status) == DIVERGED and np.allclose(np.asarray(st2.learned.psi_ff), 0.0)


def test_step_ok_reads_the_guard_checks_of_the_autopilot():
    from mfacjax.learning.base import step_ok
    from mfacjax.loops.autopilot import AutopilotOutputs

    out = AutopilotOutputs(*[jnp.zeros((), F32) for _ in AutopilotOutputs._fields])._replace(flag=jnp.int32(0))
    assert bool(step_ok(out))
    assert not bool(step_ok(out._replace(flag=jnp.int32(3))))
    assert not bool(step_ok(out._replace(rudder_cmd=jnp.asarray(jnp.nan, F32))))
    assert not bool(step_ok(out._replace(north=jnp.asarray(jnp.inf, F32))))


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
    tr = run_trials(
        loop, params, seed_keys(0, seeds), loop.inputs(4200, dtype=F32), trials, learner=lrn, save=METRICS_ONLY
    )
    assert np.all(np.asarray(tr.status) == 0), np.asarray(tr.status)
    return np.asarray(tr.metrics["cross_track_rmse"]), tr.learned


def _falls_to_half(x):
    m = x.mean(axis=0)
    assert np.all(np.diff(m) <= 0.0) and m[-1] <= 0.5 * m[0], m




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

    # the measured-error guard compares repeated trials; with a current redrawn every trial ρ_j
    # measures the new draw as much as the learning, so this arm runs without it
    x, _ = _mission("pid", GuidanceILC(heading=ChannelDesign(q=51, alpha=0.5), decay=1.0, keep_current=False,
                                       guard=math.inf), 20)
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
    xb, _ = _mission("pid", GuidanceILC(heading=bad, refuse=False, guard=math.inf), 3, seeds=2)  # run anyway, unguarded
    assert np.all(xb[:, -1] > xb[:, 0]), xb


def test_arx_fit_returns_on_non_finite_samples():
    """A trial whose recorded signals hold NaN or inf (a diverged seed): its rows drop out of the
    fit, which equals the fit with those samples marked invalid (in a fresh process, with a
    timeout, so that a fit that does not return fails the test instead of hanging the run)."""
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent("""
        import jax.numpy as jnp, numpy as np
        from mfacjax.learning.ilc import arx
        k = np.arange(400)
        u = np.sin(k / 9.0) + 0.3 * np.sin(k / 2.3)
        y = np.zeros(400)
        for i in range(1, 400):
            y[i] = 0.8 * y[i - 1] + 0.2 * u[i]
        valid = np.ones(400, bool)
        yb = y.copy(); yb[200:] = np.nan; yb[150] = np.inf
        a, b = arx(jnp.asarray(u, jnp.float32), jnp.asarray(yb, jnp.float32), jnp.asarray(valid))
        v2 = valid.copy(); v2[150:] = False
        a2, b2 = arx(
            jnp.asarray(u, jnp.float32), jnp.asarray(np.nan_to_num(yb, posinf=0.0), jnp.float32), jnp.asarray(v2)
        )
        assert np.all(np.isfinite(np.asarray(a))) and np.all(np.isfinite(np.asarray(b)))
        print(
            float(np.max(np.abs(np.asarray(a) - np.asarray(a2)))), float(np.max(np.abs(np.asarray(b) - np.asarray(b2))))
        )
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    da, db = map(float, r.stdout.split())
    assert da < 1e-3 and db < 1e-3


def test_arx_fit_is_plain_array_ops_under_vmap():
    """The per-seed fit, vmapped, holds no LAPACK kernel: the batched SVD of jnp.linalg.lstsq
    deadlocked XLA:CPU's two-thread pool (two kernels, each waiting on the pool for its batch)."""
    from mfacjax.learning.ilc import arx

    u = jnp.zeros((3, 200), jnp.float32)
    jaxpr = str(jax.make_jaxpr(jax.vmap(lambda a, b, c: arx(a, b, c)))(u, u, jnp.ones((3, 200), bool)))
    import re

    assert not re.findall(r"\b(svd|lu|qr|eigh|cholesky|triangular_solve|custom_call)\[", jaxpr)
