"""The equal-budget tuning methods (mfacjax.tuning.search): each reaches the minimum of a
quadratic bowl in the unconstrained coordinates, each spends its wall-clock budget, the start
designs and the method list are checked."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

from mfacjax import tuning
from mfacjax.controllers import ffdl
from mfacjax.environment import Environment
from mfacjax.loops import siso
from mfacjax.plants import PaperBenchmark
from mfacjax.tuning import search as S

GAINS = ["controller.lam", "controller.rho.*", "controller.pg.mu", "controller.pg.eta"]
OFFSET = np.array([0.6, -0.4, 0.8, 0.5])  # z* − z₀: inside the design box and on the canonical domain of every map


def _bowl():
    """``(loss, params, z*)``: the cost ‖z(params) − z*‖² over the unconstrained gains, whatever the keys."""
    c = ffdl(2, 2)
    loop = siso(PaperBenchmark(), c, None, Environment())
    p = loop.params(c.params(lam=1.0, rho=0.6, mu=1.0, eta=0.5))
    z0 = np.asarray(ravel_pytree(tuning.unconstrain(p, GAINS))[0], np.float64)
    target = z0 + OFFSET

    def loss(params, keys, xs, checkpoint=False):
        z = ravel_pytree(tuning.unconstrain(params, GAINS))[0]
        return jnp.sum((z - jnp.asarray(target, z.dtype)) ** 2)

    return loss, p, z0 + OFFSET


def _engine(**kw):
    loss, p, zstar = _bowl()
    cfg = S.SearchConfig(**{"seeds": 1, "validation_seeds": 1, "restarts": 1, **kw})
    return S.Engine(loss, p, lambda K: None, 100, GAINS, cfg), zstar


def test_cmaes_and_gradient_reach_the_minimum_of_a_bowl():
    eng, zstar = _engine(budget_s=30.0, max_iters=150, sigma0=0.5, learning_rate=0.05)
    c = S.cmaes(eng)
    assert c.stopped == "max_iters" and c.iterations == 150
    np.testing.assert_allclose(ravel_pytree(tuning.unconstrain(c.params, GAINS))[0], zstar, atol=1e-3)
    assert c.validation_cost < 1e-5
    eng, zstar = _engine(budget_s=1.5, learning_rate=0.05)
    g = S.gradient(eng)  # the cosine decay over the budget settles Adam on the minimum
    np.testing.assert_allclose(ravel_pytree(tuning.unconstrain(g.params, GAINS))[0], zstar, atol=1e-2)
    r = S.random(eng)  # the baseline improves on the start, with no claim to reach the minimum
    assert r.validation_cost < float(np.sum(OFFSET ** 2))


def _fake_clock(monkeypatch, eng, seconds=lambda key: 0.05 if key[0] == "grad" else 0.2) -> list[float]:
    """A clock that advances only in the engine's compiled calls (``seconds(key)`` each): the run's
    timing is deterministic and independent of the machine's load (no wall-clock assertion)."""
    import types

    now = [0.0]
    monkeypatch.setattr(S, "time", types.SimpleNamespace(perf_counter=lambda: now[0]))
    compile_ = eng._compile

    def timed(key, fn, *args):
        c, dt = compile_(key, fn, *args)

        def f(*a):
            now[0] += seconds(key)
            return c(*a)
        return f, dt

    eng._compile = timed
    return now


def test_each_method_spends_its_budget_within_ten_percent(monkeypatch):
    """On a fake clock (a gradient 0.05 s, a training batch 0.01 s, a validation call 0.1 s) each
    method stops at its budget, overshooting by less than a call."""
    budget = 3.0
    eng, _ = _engine(budget_s=budget, restarts=3, curriculum=(40,), shortlist=2)
    _fake_clock(monkeypatch, eng, lambda key: 0.05 if key[0] == "grad" else (0.1 if key[-1] is True else 0.01))
    res = S.run_methods(eng, S.METHODS)
    for m, r in res.items():
        assert abs(r.wall_s - budget) <= 0.1 * budget, (m, r.wall_s)
        assert r.stopped == "budget" and r.iterations > 10
    # the gradient ran three restarts on the short horizon, then the full one
    assert sorted(set(res["gradient"].history["horizon"])) == [40, 100]
    assert len({s for s in res["gradient"].history["segment"] if s.startswith("restart")}) == 3


def test_start_designs_fill_the_box_from_the_initial_point():
    z0 = np.array([0.5, -1.0, 2.0])
    for kind in S.DESIGNS:
        d = S.start_design(z0, 5, 2.0, kind, seed=1)
        assert d.shape == (5, 3) and np.array_equal(d[0], z0)
        assert np.all(np.abs(d[1:] - z0) <= 2.0) and len({tuple(r) for r in d}) == 5
    with pytest.raises(ValueError, match="design"):
        S.start_design(z0, 3, 1.0, "grid")


def test_method_lists_and_configuration_are_checked():
    assert S.parse_methods("gradient, cmaes") == ("gradient", "cmaes")
    for bad in ("adam", "gradient,gradient", ""):
        with pytest.raises(ValueError, match="gradient, random, cmaes"):
            S.parse_methods(bad)
    with pytest.raises(ValueError, match="budget_s"):
        S.SearchConfig(budget_s=0.0)
    with pytest.raises(ValueError, match="curriculum"):
        S.SearchConfig(curriculum=(3000, 1500))


def test_missing_pycma_names_the_extra(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "cma", None)  # import cma raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'mfacjax\[tuning\]'"):
        S.require_cma()


def test_cmaes_stays_in_its_box_on_a_flat_cost():
    """On a flat cost CMA-ES's step size grows without bound; the box z₀ ± CMA_BOX keeps every
    incumbent where the gains' maps have not saturated to an open bound."""
    loss, p, _ = _bowl()
    cfg = S.SearchConfig(seeds=1, validation_seeds=1, budget_s=30.0, max_iters=300, sigma0=2.0)
    eng = S.Engine(lambda params, keys, xs, checkpoint=False: jnp.zeros(()), p, lambda K: None, 100, GAINS, cfg)
    r = S.cmaes(eng)
    assert np.all(np.abs(np.asarray(r.trace["z"]) - eng.z0) <= S.CMA_BOX + 1e-9)


def test_black_box_draws_beyond_a_closed_bound_reflect_inside_instead_of_clipping_onto_it():
    # rho has the range (0, 1], closed at 1: a draw z past the closed
    # bound maps by the fold to the mirror point, not onto the bound (no point mass of draws there)
    eng, _ = _engine(budget_s=1.0)

    def with_rho_z(v):
        zt = dict(eng.unravel(jnp.asarray(eng.z0, eng.dtype)))
        zt["controller.rho.*"] = jnp.full_like(zt["controller.rho.*"], v)  # rho's canonical z >= 0
        return np.asarray(ravel_pytree(zt)[0], np.float64)

    z, z0 = with_rho_z(-0.3), with_rho_z(0.3)  # -0.3 must read as +0.3, not as the bound (z = 0)
    a, b = eng.gains_of(z), eng.gains_of(z0)
    assert a["controller.rho.*"] == pytest.approx(b["controller.rho.*"], rel=1e-6)
    assert 0.0 < a["controller.rho.*"] < 1.0
    # and the batched cost sees the same gains as params_of
    f, _ = eng.batch(2, 100)
    costs = f(np.stack([z, z0]), S.train_keys(0, 0, 1))
    assert costs[0] == pytest.approx(costs[1], rel=1e-6)


# ----------------------------------------------------------------------------- the budget
def test_the_iteration_cap_is_the_total_of_the_gradients_segments():
    """max_iters counts every gradient step of the method: restarts=2, max_iters=5 → 3 + 2 steps
    (the earlier restart takes the remainder), recorded as planned; with a curriculum the first
    stage takes ⌈0.4 N⌉ of them."""
    eng, _ = _engine(budget_s=None, max_iters=5, restarts=2)
    g = S.gradient(eng)
    assert g.iterations == len(g.history["loss"]) == 5 and g.stopped == "max_iters"
    assert [g.history["segment"].count(f"restart {r}, K=100") for r in (0, 1)] == [3, 2]
    assert g.planned["max_iters"] == 5 and g.planned["budget_s"] is None
    assert [s["max_iters"] for s in g.planned["segments"]] == [3, 2]
    # per step the gradient's seeds and the line search's candidates × the same seeds (the default
    # step rule), then the validation of its shortlist
    assert g.rollouts == 5 * (1 + eng.config.line_steps + 1) * 1 + 2 * 1
    eng, _ = _engine(budget_s=30.0, max_iters=7, restarts=2, curriculum=(40,))  # both budgets: the cap binds first here
    g = S.gradient(eng)
    assert g.iterations == 7 and [g.history["horizon"].count(K) for K in (40, 100)] == [3, 4]
    assert [(s["horizon"], s["max_iters"]) for s in g.planned["segments"]] == [(40, 2), (40, 1), (100, 4)]
    assert all(s["end_s"] > 0 for s in g.planned["segments"])


def test_below_one_step_per_segment_a_restart_gets_none():
    plan = S.gradient_plan(S.SearchConfig(budget_s=None, max_iters=3, restarts=4), [100])
    assert [s.max_iters for s in plan] == [1, 1, 1, 0]
    plan = S.gradient_plan(S.SearchConfig(budget_s=None, max_iters=20, restarts=2), [1500, 3000, 4200])
    assert [(s.horizon, s.max_iters, s.restart) for s in plan] == [
        (1500, 4, 0),
        (1500, 4, 1),
        (3000, 6, None),
        (4200, 6, None),
    ]
    eng, _ = _engine(budget_s=None, max_iters=3, restarts=4)
    assert S.gradient(eng).iterations == 3


def test_an_iteration_budget_alone_runs_every_method_without_a_clock():
    eng, _ = _engine(budget_s=None, max_iters=3, popsize=4)
    for run in (S.random, S.cmaes):
        r = run(eng)
        assert r.iterations == 3 and r.stopped == "max_iters"
        assert 0 < r.rollouts - 3 * 4 * 1 <= eng.config.shortlist  # batches × candidates × seeds, then its validation
        p = r.planned
        assert (p["budget_s"], p["max_iters"], p["candidates_per_iteration"], p["seeds_per_iteration"]) == (
            None,
            3,
            4,
            1,
        )
        assert p["segments"] == [{"label": "population batches", "horizon": 100, "max_iters": 3, "end_s": None}]
    with pytest.raises(ValueError, match="budget_s and max_iters"):
        S.SearchConfig(budget_s=None, max_iters=None)
    with pytest.raises(ValueError, match="max_iters"):
        S.SearchConfig(budget_s=None, max_iters=0)


def test_the_learning_rate_decays_over_the_iterations_of_an_iteration_budget():
    eng, _ = _engine(budget_s=None, max_iters=8, learning_rate=0.2, step_rule="adam")  # Adam's schedule
    lr = S.gradient(eng).history["lr"]
    assert lr[0] == pytest.approx(0.2) and np.all(np.diff(lr) < 0)
    assert lr == pytest.approx([S._lr_of(0.2, n / 8) for n in range(8)])
    # progress: the larger fraction of the two budgets, a missing one counting 0
    assert S.progress(5.0, 10.0, 1, 4) == 0.5 and S.progress(1.0, 10.0, 3, 4) == 0.75
    assert S.progress(3.0, None, 1, 4) == 0.25 and S.progress(3.0, 10.0, 1, None) == pytest.approx(0.3)
    assert S.progress(30.0, 10.0, 0, None) == 1.0


def test_a_seconds_budget_plans_and_schedules_the_gradient_as_before(monkeypatch):
    """Under a wall-clock budget alone (the shipped protocol: --budget, no iteration cap) the
    segments, their steps and the learning rates are those of the tuner before the cap became a
    total. A fake clock advancing only in the compiled calls (a step 0.05 s, a validation call
    0.2 s) makes the run deterministic; the numbers were recorded from the earlier tuner."""
    eng, _ = _engine(budget_s=3.0, restarts=2, curriculum=(40,), step_rule="adam")  # the Adam rule, as before
    _fake_clock(monkeypatch, eng)
    g = S.gradient(eng)
    segs = g.history["segment"]
    assert [segs.count(s) for s in ("restart 0, K=40", "restart 1, K=40", "warm start, K=100")] == [10, 11, 31]
    assert [s["end_s"] for s in g.planned["segments"]] == pytest.approx([0.52, 1.04, 2.8])
    assert all(s["max_iters"] is None for s in g.planned["segments"]) and g.stopped == "budget"
    lr = g.history["lr"]
    assert lr[:3] == pytest.approx([0.3, 0.2938873, 0.2761028], abs=1e-6) and lr[-1] == pytest.approx(
        0.0153463, abs=1e-6
    )
    assert g.wall_s == pytest.approx(3.0)


@pytest.mark.parametrize("entry", S.TABLE, ids=lambda m: m.name)
def test_every_method_of_the_table_runs_and_returns_its_typed_result(entry):
    """Conformance over the method table: each entry runs on a tiny problem (a few iterations of
    the bowl) and returns a MethodResult named after it, within the iteration cap, no worse than the start."""
    if entry.requires is not None:
        entry.requires()  # an optional dependency missing fails here, naming its install hint
    eng, _ = _engine(max_iters=4, learning_rate=0.05, popsize=4)
    r = entry.run(eng)
    assert isinstance(r, S.MethodResult) and r.name == entry.name
    assert r.iterations <= 4 and r.stopped == "max_iters"
    assert np.isfinite(r.validation_cost) and r.validation_cost <= float(np.sum(OFFSET ** 2)) + 1e-6
    assert set(r.gains) == set(eng.names) and entry.color


def test_table_derives_names_defaults_and_colors():
    assert S.METHODS == tuple(m.name for m in S.TABLE) and len(set(S.METHODS)) == len(S.METHODS)
    assert S.parse_methods(None) == S.DEFAULT_METHODS == tuple(m.name for m in S.TABLE if m.default)
    assert S.COLORS == {m.name: m.color for m in S.TABLE}
    with pytest.raises(ValueError, match="method must be one of"):
        S.method("adam")
