"""Replicated tuning (``mfacjax tune --replicates R --starts N``) and the fixed-gain verdict of a
tuning result: time to target of a trace, its quantiles with runs that never reached it, the
replicates' seeds, the flag on an η at its floor, the CLI's new keys and ``--replot``."""

from __future__ import annotations

import json
import math

import jax
import numpy as np
import pytest

from mfacjax import tuning
from mfacjax.tuning import adaptation as A
from mfacjax.tuning import replicates as RP


# ----------------------------------------------------------------------------- the statistics
def test_time_to_target_of_a_synthetic_trace():
    w = [0.0, 1.0, 2.5, 4.0, 6.0]
    # reference 1.0, target 0.5: threshold 1.5 (exact in binary); best so far 5, 3, 3, 1.5, 1.2
    c = [5.0, 3.0, 4.0, 1.5, 1.2]
    assert RP.threshold(1.0, 0.5) == 1.5
    assert RP.time_to_target(w, c, 1.0, 0.5) == 4.0  # a tie with the threshold counts as reached
    assert RP.time_to_target(w, c, 1.0, 0.2) == 6.0  # 1.2 only at the last sample
    assert RP.time_to_target(w, c, 1.0, 0.1) is None  # never within 10 %
    assert RP.time_to_target(w, c, 5.0, 0.0) == 0.0  # the start is the reference
    # the best so far, not the current point: the rise at 2.5 s does not undo 1.0 s
    assert RP.time_to_target(w, c, 2.0, 0.5) == 1.0
    # a non-finite cost never counts, nor lowers the best so far
    assert RP.time_to_target([0.0, 1.0, 2.0], [math.nan, math.inf, 1.0], 1.0) == 2.0
    assert RP.time_to_target([], [], 1.0) is None
    with pytest.raises(ValueError, match="non-decreasing"):
        RP.time_to_target([1.0, 0.0], [1.0, 1.0], 1.0)
    # a negative reference: the threshold lies above it by target * |reference|
    assert RP.threshold(-2.0, 0.5) == -1.0


def test_quantiles_count_runs_that_never_reached_the_target_as_infinite():
    q = RP.quantiles([1.0, None, 3.0, 2.0])  # sorted 1, 2, 3, inf; positions 0.75, 1.5, 2.25
    assert (q.q25, q.median, q.q75, q.reached, q.runs) == (1.75, 2.5, None, 3, 4)
    q = RP.quantiles([4.0, 2.0, None])  # 2, 4, inf: the median on an order statistic, q75 halfway to inf
    assert (q.q25, q.median, q.q75) == (3.0, 4.0, None)
    assert RP.quantiles([None, None]) == RP.Quantiles(None, None, None, 0, 2)
    q = RP.quantiles([5.0, 5.0, None, 5.0, 5.0])  # ties: 5, 5, 5, 5, inf; q75 at position 3 exactly
    assert (q.q25, q.median, q.q75) == (5.0, 5.0, 5.0)
    assert q.as_json()["reached_text"] == "4/5"
    assert RP.quantiles([5.0, 5.0, None, 5.0]).q75 is None  # position 2.25: a quarter of the way to inf
    with pytest.raises(ValueError, match="NaN"):
        RP.quantiles([math.nan])


def test_spread_and_the_grid_of_best_so_far_traces():
    s = RP.spread([1.0, 2.0, 3.0, 4.0, 5.0])  # t(0.975, 4) s / sqrt(5) = 1.9632
    assert (s.mean, s.min, s.max, s.n) == (3.0, 1.0, 5.0, 5)
    assert s.std == pytest.approx(1.5811, abs=1e-4) and s.ci95 == pytest.approx((1.0368, 4.9632), abs=1e-4)
    assert RP.spread([2.0]).ci95 == (2.0, 2.0) and RP.spread([2.0]).std is None
    traces = [([0.0, 1.0, 2.0], [4.0, 5.0, 1.0]), ([0.5, 3.0], [2.0, 3.0])]
    g = RP.on_grid(traces, [0.0, 0.5, 1.5, 2.0, 4.0])
    np.testing.assert_array_equal(g[0], [4.0, 4.0, 4.0, 1.0, 1.0])  # held at the final value after the run
    np.testing.assert_array_equal(g[1], [np.nan, 2.0, 2.0, 2.0, 2.0])  # NaN before its first sample
    med, lo, hi = RP.band(g)
    np.testing.assert_array_equal(med, [4.0, 3.0, 3.0, 1.5, 1.5])
    assert lo[1] == 2.5 and hi[1] == 3.5


# ----------------------------------------------------------------------------- seeds and starts
def _data(*key_sets) -> set:
    """The keys' raw words as a set of tuples (one per key)."""
    rows = np.concatenate([np.asarray(jax.random.key_data(k)).reshape(np.shape(k)[0], -1) for k in key_sets])
    return {tuple(int(v) for v in row) for row in rows}


def test_replicates_train_on_disjoint_seeds_and_share_the_validation_and_heldout_sets(monkeypatch):
    from mfacjax.studies import tune as T
    from mfacjax.tuning import search as S

    sc = T.problem("benchmark", horizon=20)
    gains = T.default_paths(sc)
    cfg = S.SearchConfig(budget_s=None, max_iters=3, seeds=8, validation_seeds=16, seed=3)
    eng = T.engine(sc, gains, cfg)
    seen = []
    monkeypatch.setattr(T.S, "run_methods", lambda e, methods, report=None: seen.append(e) or {})
    runs = T._runs(sc, gains, cfg, ("random",), eng, {}, replicates=3, starts=2, anneal=None, report=None)
    assert [(r, s) for r, s, _, _ in runs] == [(r, s) for r in range(3) for s in range(3)]
    assert runs[0][2] is eng and len(seen) == 8
    engines = {(r, s): e for r, s, e, _ in runs}
    # one validation set for every run (their validation costs compare) and the compiled functions shared
    assert all(e.validation_keys is eng.validation_keys and e._compiled is eng._compiled for e in engines.values())
    # replicate r's base seed drives its training keys, restart design and search draws
    assert (
        [engines[(r, 0)].config.seed for r in range(3)]
        == [RP.replicate_seed(3, r) for r in range(3)]
        == [3, 10010, 20017]
    )
    assert len({e.config.seed for e in engines.values()}) == 3
    train = {r: _data(*[engines[(r, 0)].keys(t) for t in range(3)]) for r in range(3)}
    assert all(len(train[r]) == 3 * 8 for r in range(3))
    assert not (train[0] & train[1]) and not (train[0] & train[2]) and not (train[1] & train[2])
    test, hard = _data(tuning.heldout_keys(3, 32, 1)), _data(tuning.heldout_keys(3, 32, 2))
    val = _data(eng.validation_keys)
    for r in range(3):
        assert not (train[r] & (test | hard | val))
    assert not (val & (test | hard))
    # start 0: the design rule's (the scenario's gains); starts 1, 2: the same box draws in every replicate
    np.testing.assert_array_equal(engines[(2, 0)].z0, eng.z0)
    box = RP.poor_starts(eng.z0, 2, 3)
    assert np.all(np.abs(box - eng.z0) <= RP.START_WIDTH) and not np.allclose(box[0], box[1])
    for s in (1, 2):
        np.testing.assert_allclose(engines[(0, s)].z0, engines[(2, s)].z0)
        got, want = engines[(0, s)].gains_of(engines[(0, s)].z0), eng.gains_of(box[s - 1])
        assert got == pytest.approx(want, rel=1e-5)


# ----------------------------------------------------------------------------- fixed-gain
def _benchmark(**gains):
    from mfacjax.controllers import ffdl
    from mfacjax.environment import Environment
    from mfacjax.loops import siso
    from mfacjax.plants import PaperBenchmark

    c = ffdl(2, 2)
    loop = siso(PaperBenchmark(), c, None, Environment())
    return loop, loop.params(c.params(**{"lam": 1.0, "rho": 0.6, "mu": 1.0, "eta": 0.5, **gains}))


def test_an_eta_at_its_floor_is_flagged_fixed_gain():
    _, p = _benchmark(eta=1e-6)  # η ∈ (0, 1]: within 1e-3 of the open lower bound
    v = A.check(p)
    assert v.fixed and len(v.why) == 1 and "controller.pg.eta" in v.why[0] and "lower bound" in v.why[0]
    assert v.as_json()["fixed_gain"] is True and v.label == " (fixed-gain)"
    _, p = _benchmark(eta=0.5, mu=1e-9)  # μ at its floor: the largest PG step, not fixed-gain
    assert not A.check(p).fixed and A.check(p).why == ()
    # the Python API: TuningResult.fixed_gain of the tuned params
    _, p = _benchmark(eta=1e-6)
    res = tuning.tune(lambda q: (q.controller.lam - 2.0) ** 2, p, ["controller.lam"], steps=2)
    assert res.fixed_gain.fixed and "eta" in res.fixed_gain.why[0]
    _, p = _benchmark()
    assert not tuning.tune(lambda q: (q.controller.lam - 2.0) ** 2, p, ["controller.lam"], steps=2).fixed_gain.fixed


def test_a_pg_that_does_not_move_in_the_closed_loop_is_flagged_and_a_pid_by_design():
    from mfacjax.studies import tune as T

    sc = T.problem("benchmark", horizon=200)
    keys = tuning.heldout_keys(0, 4, 1)
    frozen = tuning.with_gains(sc.params, {"controller.pg.mu": 1e6})  # μ ≫ ‖ΔH‖²: the PG update vanishes
    v = A.check(frozen, loop=sc.loss.loop, keys=keys, xs=sc.xs, perturbation=sc.loss.perturbation)
    assert v.fixed and v.pg_motion < 1e-3 and "PG motion" in v.why[0] and "4 seeds" in v.why[0]
    lively = tuning.with_gains(sc.params, {"controller.pg.mu": 1e-3})
    v = A.check(lively, loop=sc.loss.loop, keys=keys, xs=sc.xs, perturbation=sc.loss.perturbation)
    assert not v.fixed and v.pg_motion > 0.02
    from mfacjax.controllers import PID

    pid = PID()
    assert A.check(pid.params()).fixed and "no PG estimator" in A.check(pid.params()).why[0]


# ----------------------------------------------------------------------------- the CLI
@pytest.mark.slow
def test_tune_replicates_and_starts_write_the_new_keys_and_replot(tmp_path):
    """``--replicates 2 --starts 1`` with a tiny budget (~1 min on the loaded 2-core machine, most of it
    compilation)."""
    from mfacjax.cli import main

    out = tmp_path / "r"
    assert (
        main(
            [
                "tune",
                "--scenario",
                "benchmark",
                "--method",
                "random,cmaes",
                "--replicates",
                "2",
                "--starts",
                "1",
                "--iterations",
                "2",
                "--seeds",
                "4",
                "--validation-seeds",
                "8",
                "--test-seeds",
                "16",
                "--horizon",
                "100",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    data = json.loads((out / "tune.json").read_text())
    ttt = data["time_to_target"]
    assert (ttt["replicates"], ttt["starts"], ttt["runs_per_method"], ttt["target"]) == (2, 2, 4, 0.02)
    finals = [q["validation_cost"] for e in data["methods"].values() for q in e["replicates"]]
    assert ttt["reference_cost"] == min(finals) and ttt["threshold"] == pytest.approx(1.02 * min(finals))
    for m, e in data["methods"].items():
        assert [(q["replicate"], q["start"]) for q in e["replicates"]] == [(0, 0), (0, 1), (1, 0), (1, 1)]
        first = e["replicates"][0]  # the method's own entry is run (0, 0): the former keys stay
        assert first["heldout_cost"] == e["heldout_cost"] and first["validation_cost"] == e["validation_cost"]
        assert {"gains", "heldout_ci95", "harsh_cost", "trace", "paired_vs_initial_ci95"} <= set(e)
        for q in e["replicates"]:
            assert {
                "heldout_cost",
                "wall_s",
                "trace",
                "start_gains",
                "seed",
                "time_to_target_s",
                "fixed_gain",
                "why",
            } <= set(q)
            assert all(len(pt) == 2 for pt in q["trace"]) and q["trace"][-1][1] == q["validation_cost"]
        assert set(e["time_to_target_s"]) >= {"median", "q25", "q75", "reached", "runs", "by_start"}
        assert set(e["heldout_over_replicates"]) == {"mean", "std", "min", "max", "ci95", "n"}
        assert isinstance(e["fixed_gain"], bool) and isinstance(e["why"], list) and "on_bound" in e
    seeds = {q["seed"] for q in data["methods"]["random"]["replicates"]}
    assert seeds == {0, RP.REPLICATE_STRIDE}
    # the run that set the reference reached the target
    ref = ttt["reference_run"]
    run = [
        q
        for q in data["methods"][ref["method"]]["replicates"]
        if (q["replicate"], q["start"]) == (ref["replicate"], ref["start"])
    ]
    assert run[0]["time_to_target_s"] is not None
    (out / "tune_wallclock.png").unlink()
    assert main(["tune", "--replot", str(out)]) == 0
    assert (out / "tune_wallclock.png").stat().st_size > 0
