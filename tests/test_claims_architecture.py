"""E-C (claims C4, C5): the settling time after events on synthetic signals, the PG convergence
time, the turn events of the Lv.2 paths, the figures from the records; the experiment itself at
test size (both pairs, IESO-FFDL and PID, in M and S) in the slow set."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mfacjax.metrics import pg_convergence_time, settling_times, steady_state
from mfacjax.studies.claims import architecture as A

T = 0.1


def _t(K: int) -> np.ndarray:
    return np.arange(K) * T


def test_a_decaying_error_settles_when_it_enters_the_band():
    """e(t) = 20 exp(−t/10): |e| ≤ 5 from t* = 10 ln 4 = 13.86 s on; the sampled settling time is
    the first sample at or after t* (13.9 s)."""
    t = _t(600)
    e = 20.0 * np.exp(-t / 10.0)
    tau, settled = settling_times(e, t, np.array([0.0]), 5.0)
    assert settled.tolist() == [True]
    assert 10 * math.log(4) <= tau[0] <= 10 * math.log(4) + T + 1e-9
    assert tau[0] == pytest.approx(13.9)
    # a sign change does not matter (|e|), nor a batch axis
    tau2, _ = settling_times(np.stack([-e, e]), t, np.zeros((2, 1)), 5.0)
    assert np.allclose(tau2[:, 0], tau[0])


def test_the_last_entry_into_the_band_counts_and_each_event_owns_its_interval():
    """Outside on [0, 2) s, inside, outside again on [3, 4) s: settled at 4 s (not 2 s). A second
    event at 10 s with the error outside on [10, 11.5) s settles 1.5 s after it; the first event's
    interval ends at the second, so that later excursion is not the first event's."""
    t = _t(300)
    e = np.zeros_like(t)
    e[(t < 2.0 - 1e-9) | ((t >= 3.0 - 1e-9) & (t < 4.0 - 1e-9)) | ((t >= 10.0 - 1e-9) & (t < 11.5 - 1e-9))] = 9.0
    tau, settled = settling_times(e, t, np.array([0.0, 10.0]), 5.0)
    assert tau == pytest.approx([4.0, 1.5])
    assert settled.all()
    # an event whose interval never leaves the band settles in 0 s
    tau, _ = settling_times(e, t, np.array([0.0, 5.0, 10.0]), 5.0)
    assert tau == pytest.approx([4.0, 0.0, 1.5])


def test_never_settling_is_the_whole_interval_and_unreached_events_are_nan():
    t = _t(200)  # 20 s of samples
    e = np.full_like(t, 10.0)
    tau, settled = settling_times(e, t, np.array([0.0, 12.0]), 5.0)
    assert tau == pytest.approx([12.0, 8.0])  # to the next event, then to the end of the samples (20 s)
    assert settled.tolist() == [False, False]
    tau, settled = settling_times(e, t, np.array([0.0, np.nan]), 5.0)
    assert tau[0] == pytest.approx(20.0) and math.isnan(tau[1])


def test_only_active_samples_count():
    t = _t(200)
    e = np.zeros_like(t)
    e[150:] = 30.0  # after the mission's completion: not counted
    active = t < 15.0 - 1e-9
    tau, settled = settling_times(e, t, np.array([0.0]), 5.0, active)
    assert tau[0] == 0.0 and settled[0]
    tau, settled = settling_times(e, t, np.array([0.0]), 5.0)
    assert tau[0] == pytest.approx(20.0) and not settled[0]
    with pytest.raises(ValueError, match="band"):
        settling_times(e, t, np.array([0.0]), 0.0)


def test_pg_convergence_time_of_an_exponential_approach():
    """φ̂(t) = φ_ss (1 + exp(−t/5)) per element: |φ̂ − φ_ss|/|φ_ss| = exp(−t/5) < 0.1 from
    t = 5 ln 10 = 11.5 s; φ_ss read from the last 20 % of the run."""
    t = _t(1000)
    ss = np.array([0.8, -0.05])
    phi = ss[None, :] * (1.0 + np.exp(-t / 5.0))[:, None]
    act = np.ones(t.shape, bool)
    assert steady_state(phi[None], act[None])[0] == pytest.approx(ss, rel=1e-6)
    conv, ok = pg_convergence_time(phi[None], t, act[None])
    assert ok[0] and 5 * math.log(10) <= conv[0] <= 5 * math.log(10) + T + 1e-9
    # a PG that keeps oscillating by ±50 % never converges: the whole run
    swing = ss[None, :] * (1.0 + 0.5 * np.sin(t))[:, None]
    conv, ok = pg_convergence_time(swing[None], t, act[None])
    assert not ok[0] and conv[0] == pytest.approx(100.0)


def test_turn_events_of_the_lv2_paths():
    from mfacjax.studies.claims.auv import sharp_scenario
    from mfacjax.studies.claims.experiment import feasible_scenario

    feasible = A.turn_starts(feasible_scenario().waypoints)
    sharp = A.turn_starts(sharp_scenario().waypoints)
    assert feasible.size == sharp.size == 3  # three turns, each an arc of the feasible path, a vertex of the sharp one
    assert np.all(feasible < sharp)  # an arc starts a tangent length before its vertex
    # the event times: the first sample, then the first active sample reaching each turn
    t = np.tile(_t(100), (2, 1))
    s = np.tile(np.arange(100) * 1.0, (2, 1))
    s[1] *= 0.5
    ev = A.event_times(t, s, np.ones_like(t, bool), np.array([20.0, 60.0]), (5.0,))
    assert ev[0] == pytest.approx([0.0, 2.0, 6.0, 5.0])
    assert ev[1, :2] == pytest.approx([0.0, 4.0]) and math.isnan(ev[1, 2])  # 60 m never reached at half the speed


def test_settle_returns_the_events_in_their_own_order():
    """A jump event listed last but earlier in time than the second turn cuts that turn's interval."""
    t = np.tile(_t(300), (1, 1))
    e = np.zeros_like(t)
    e[0, (t[0] >= 20.0 - 1e-9) & (t[0] < 22.0 - 1e-9)] = math.radians(10.0)
    tau = A.settle(
        e, t, np.ones_like(t, bool), np.array([[0.0, 10.0, 25.0, 19.0]])
    )  # start, turn 1, turn 2, the jump at 19 s
    assert tau[0] == pytest.approx([0.0, 0.0, 0.0, 3.0])


def _fake_arrays(B: int = 6, K: int = 50, E: int = 4, rng=np.random.default_rng(0)) -> "A.ECArrays":
    def trace():
        return A.Trace(_t(K), rng.normal(0, 1, (B, K)), rng.normal(0, 0.05, (B, K)), np.full(B, K + 1))

    def arch():
        settle = rng.uniform(0, 10, (B, E))
        return A.ArchArrays(
            trace(),
            trace(),
            rng.uniform(0, 10, B),
            np.ones(B, bool),
            settle,
            rng.uniform(0, 100, (B, E)),
            settle.mean(axis=1),
            rng.uniform(0, 10, (B, len(A.BANDS_DEG))),
            rng.uniform(1, 3, B),
            rng.normal(0, 1, B),
            np.ones(B, bool),
            rng.normal(0, 1, (B, 4)),
            np.ones((B, 4), bool),
        )

    return A.ECArrays({p.name: A.PairArrays(arch(), arch()) for p in A.PAIRS}, np.asarray(2.0))


def test_the_figures_draw_both_pairs_from_the_records():
    from mfacjax.studies.claims import figures as F

    arr = _fake_arrays()
    pairs = {
        "ieso_ffdl": A.Pair("ieso_ffdl", M="IESO-FFDL-MFAC", S="IESO-FFDL-MFAC (S)"),
        "pid": A.Pair("pid", M="PID", S="PID (S)"),
    }
    fig = F.architecture(arr, events=["start", "turn 1", "turn 2", "turn 3"], pairs=pairs)
    titles = [ax.get_title() for ax in fig.axes]
    assert any("PID" in x for x in titles) and any("IESO" in x for x in titles)
    fig = F.jumps(arr, jumps=[j.name for j in A.JUMPS], pairs=pairs)
    assert [t.get_text() for t in fig.axes[2].get_yticklabels()] == [j.name for j in A.JUMPS]


def test_the_pid_pair_is_compared_beside_the_claims_pair():
    assert [p.name for p in A.PAIRS] == ["ieso_ffdl", "pid"]
    assert A.PAIRS[1] == A.Pair("pid", M="pid", S="pid_s") and A.PAIRS[0] == A.Pair(
        "ieso_ffdl", M="ieso_ffdl", S="ieso_ffdl_s"
    )
    assert A.ARCHS == ("M", "S") == A.Pair._fields[1:]


def _fake_runs(sc, ctrl, held, gains, s_turns):
    """What :func:`architecture.runs_of` returns (no simulation): the multi loop settles in half the time of the
    single loop at every band, a wider band settles sooner, the single loop is 0.25 m more accurate."""
    B, K, E = held.shape[0], 50, 1 + s_turns.size
    multi = ctrl in [p.M for p in A.PAIRS]
    rng = np.random.default_rng(len(ctrl))
    t = np.tile(np.arange(K) * 0.1, (B, 1))
    traj = A.Signals(t, rng.normal(size=(B, K)), rng.normal(size=(B, K)) * 0.1, np.ones((B, K)), t, np.ones((B, K)))
    out = {}
    for j in (A.NOMINAL, *A.JUMPS):
        E_j = E + (j is not A.NOMINAL)
        base = (10.0 if multi else 20.0) + rng.random((B, E_j))
        sweep = np.stack([base * 5.0 / b for b in A.BANDS_DEG])
        cross = (2.5 if multi else 2.25) + 0.01 * rng.random(B)
        out[j.name] = A.Run(cross, np.ones(B, bool), sweep[A.BANDS_DEG.index(A.BAND_DEG)], sweep, np.zeros((B, E_j)),
                            rng.random(B), rng.random(B), rng.random(B), np.ones(B, bool), traj, np.full(B, K + 1))
    return out


def test_c4_is_read_at_its_declared_band_and_the_sweep_and_accuracy_are_secondary_rows(monkeypatch):
    from mfacjax.studies import claims as CL
    from mfacjax.studies.claims.experiment import feasible_scenario

    monkeypatch.setattr(A, "runs_of", _fake_runs)
    sc = feasible_scenario()
    ctx = CL.Context(CL.SeedSets(0, CL.Sizes(held_out=12)), tune=False, lv2_factory=lambda: sc)
    by = {o.spec.id: o for o in A.run(ctx)}
    assert list(by) == ["C4", "C4-band3", "C4-band7.5", "C4-band10", "C4b", "C5"]
    assert A.C4.band.startswith("+-5 deg") and A.BAND_DEG == 5.0 and A.BANDS_DEG == (3.0, 5.0, 7.5, 10.0)
    for band in A.BANDS_DEG:  # every band: M settles in half the time of S (the fake), scaled by 5 / band
        o = by["C4" if band == A.BAND_DEG else f"C4-band{band:g}"]
        assert o.record().effect == pytest.approx(-10.0 * 5.0 / band, abs=0.5 * 5.0 / band), band
        assert o.spec.role == ("primary" if band == A.BAND_DEG else "secondary") and o.spec.delta == A.C4.delta
    c4b = by["C4b"].record()
    assert c4b.role == "secondary" and c4b.of == "C4" and c4b.effect == pytest.approx(0.25, abs=0.01)
    assert c4b.verdict == "contradicted"  # the single loop is the more accurate (beyond delta 0.05 m)


@pytest.mark.slow  # four controllers compiled, 20 short missions on 2 seeds (~1-2 min)
def test_ec_at_test_size_records_both_pairs(monkeypatch):
    from mfacjax.base import Status
    from mfacjax.studies import claims as CL
    from mfacjax.studies.claims.experiment import feasible_scenario

    # a 1700-step mission does not complete: count such runs valid here, to exercise the metrics on them
    monkeypatch.setattr(CL.core, "VALID_STATUSES", (int(Status.OK), int(Status.NOT_COMPLETED)))
    sc = feasible_scenario().replace(steps=1700)
    ctx = CL.Context(
        CL.SeedSets(0, CL.Sizes(held_out=2, learning_arms=("ieso_ffdl/ieso",))), tune=False, lv2_factory=lambda: sc
    )
    out = A.run(ctx)
    by = {o.spec.id: o.record() for o in out}
    assert list(by) == [s.id for s in A.SPECS]
    c4 = by["C4"]
    assert by["C5"].n_seeds == 2
    assert c4.n_seeds == 2 and by["C4b"].role == "secondary"
    arms = c4.arms
    assert list(arms.pairs) == ["ieso_ffdl", "pid"]
    for pair in arms.pairs.values():
        for a in ("M", "S"):
            r = getattr(pair, a)
            assert list(r.settling_s_per_event) == arms.events.names and r.stated_gains
        assert [j.name for j in A.JUMPS] == list(pair.jumps)
    pid = arms.pairs["pid"]
    assert pid.M.fixed_gain is True and pid.M.pg_convergence_s is None and pid.M.pg_convergence_note  # PID: no PG
    assert pid.pg_convergence_s_M_minus_S is None
    ec = out[0].arrays
    assert ec.pairs["pid"].M.settle.shape == (2, 4)
    m, s = ec.pairs["ieso_ffdl"]
    assert c4.effect == pytest.approx(float(np.mean(m.settling - s.settling)))


def test_the_observer_share_runs_the_same_law_without_the_observer(monkeypatch):
    """law_edit gives FFDL (no observer) the tuned IESO-FFDL's controller params in both attitude channels;
    C6-observer compares the tuned IESO-FFDL with that run (secondary, of C6)."""
    from mfacjax import tree
    from mfacjax.studies import claims as CL
    from mfacjax.studies.claims import corners
    from mfacjax.studies.claims.auv import law_edit

    sc = corners.sharp_scenario()
    gains = {"heading.controller.lam": 0.123, "pitch.controller.lam": 0.0456, "heading.observer.omega0": 2.5}
    _, bare, _ = sc.build("ffdl", steps=1, dtype="float32")
    same = law_edit(sc, "ieso_ffdl", gains)(bare)
    assert float(tree.get(same, "heading.controller.lam")) == pytest.approx(0.123)
    assert float(tree.get(same, "pitch.controller.lam")) == pytest.approx(0.0456)
    assert tree.get(same, ("heading", "observer")) is None  # still no observer

    seen = []

    def fake_run(sc_, ctrl, keys, **kw):
        seen.append((ctrl, "edit" in kw))
        B = keys.shape[0]
        v = np.full(B, {"ieso_ffdl": 11.0, "cfdl": 12.0, "ffdl": 11.5}[ctrl])
        return corners.CornerRun(v, np.ones(B, bool), np.zeros((B, 3)), np.zeros((B, 3)), np.full(B, 4))

    monkeypatch.setattr(corners, "_run", fake_run)
    ctx = CL.Context(CL.SeedSets(0, CL.Sizes(held_out=12)), tune=False)
    c6, share = (o.record() for o in corners.run(ctx))
    assert seen == [("ieso_ffdl", False), ("cfdl", False), ("ffdl", True)]
    assert (c6.id, share.id, share.role, share.of) == ("C6", "C6-observer", "secondary", "C6")
    assert c6.effect == pytest.approx(-1.0) and share.effect == pytest.approx(-0.5)
    assert share.verdict == "supported"  # the differences are exact (s = 0): beyond delta 0.25 m
