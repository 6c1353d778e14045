"""The claims' fair tuning (mfacjax.studies.claims.fair): one budget for every method, read back
from the tuner's planned budget; what each method spent recorded with its flags."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from mfacjax.studies import claims as CL
from mfacjax.studies.claims import fair


def test_every_method_shares_one_budget_and_the_gradient_its_cap_as_a_total():
    sizes = CL.Sizes(budget=32, budget_s=10.0)
    for n in (1, 2, 3, 5, 8, 32):
        cfg = fair.search_config(sizes, 0, iterations=n)
        assert cfg.budget_s is None and cfg.max_iters == n  # the iterations, not the clock, are the budget
        assert cfg.restarts == min(fair.RESTARTS, n)
    cfg = fair.search_config(sizes, 0)
    assert (cfg.budget_s, cfg.max_iters, cfg.restarts) == (10.0, 32, 4)


def test_the_gradient_spends_at_most_the_iterations_of_the_others_and_the_row_says_so():
    """On a toy cost: budgeted in 5 iterations, the gradient's 4 restarts run 2 + 1 + 1 + 1 steps;
    its row reads the cap and the split from the tuner's result."""
    from mfacjax.controllers import ffdl
    from mfacjax.environment import Environment
    from mfacjax.loops import siso
    from mfacjax.plants import PaperBenchmark
    from mfacjax.tuning import search as S

    c = ffdl(2, 2)
    p = siso(PaperBenchmark(), c, None, Environment()).params(c.params(lam=1.0, rho=0.6, mu=1.0, eta=0.5))
    cfg = fair.search_config(CL.Sizes(train=1, validation=1), 0, iterations=5)
    eng = S.Engine(lambda params, keys, xs, checkpoint=False: (params.controller.lam - 2.0) ** 2, p, lambda K: None, 10,
                   ["controller.lam"], cfg)
    row = fair.method_row(S.gradient(eng))
    assert row.iterations == 5 == row.iteration_cap == row.budget_iterations and row.stopped == "max_iters"
    assert [s["max_iters"] for s in row.planned["segments"]] == [2, 1, 1, 1]
    assert not row.budget_overrun and row.budget_s is None
    assert float(row.gains["controller.lam"]) != pytest.approx(1.0)  # it moved


def _result(iterations, wall_s, budget_s=10.0, max_iters=32):
    planned = {"budget_s": budget_s, "max_iters": max_iters, "candidates_per_iteration": 9, "seeds_per_iteration": 32,
               "segments": []}
    return SimpleNamespace(
        gains={},
        validation_cost=1.0,
        iterations=iterations,
        rollouts=9 * 32 * iterations,
        wall_s=wall_s,
        compile_s=1.0,
        stopped="budget",
        planned=planned,
    )


def test_what_each_method_spent_is_recorded_with_its_flags():
    over = fair.method_row(_result(1, 56.0))
    fine = fair.method_row(_result(5, 14.0))
    assert over.budget_overrun and over.untuned_beyond_one_batch and over.iterations == 1
    assert over.budget_s == 10.0 and over.iteration_cap == 32 and over.planned["candidates_per_iteration"] == 9
    assert over.budget_iterations is None
    assert not fine.budget_overrun and not fine.untuned_beyond_one_batch
    w = fair.warnings_of({"random": over, "cmaes": fine})
    assert any("random overran its wall-clock budget: 56.0 s for 10 s" in x for x in w)
    assert any(x.startswith("random untuned beyond one batch") for x in w)
    assert fair.warnings_of({"random": over, "cmaes": over})[-1].startswith("untuned beyond one batch: every method")
    by_iter = fair.method_row(_result(3, 500.0, budget_s=None, max_iters=3))
    assert by_iter.budget_iterations == 3 and by_iter.budget_s is None and not by_iter.budget_overrun
    assert fair.warnings_of({"random": by_iter}) == []
    # the claim's record repeats them in its notes
    o = CL.Outcome(CL.SPECS[0], np.zeros(4), np.ones(4), tuning={"M": fair.StatedOnly("r", warnings=tuple(w))})
    assert [n for n in o.record().notes if n.startswith("tuning of M: ")] == [f"tuning of M: {x}" for x in w]
    assert f"C1a: tuning of M: {w[0]}" in CL.table(
        {"claims": [o.record()], "verdict_rule": "r"}
    )  # and the printed table


def test_sizes_methods_come_from_the_method_table():
    from mfacjax.tuning.search import DEFAULT_METHODS

    assert CL.Sizes().methods == DEFAULT_METHODS
    with pytest.raises(ValueError, match="sizes.methods must name methods of"):
        CL.Sizes(methods=("gradient", "newton"))
