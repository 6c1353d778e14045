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


def test_each_method_spends_its_budget_within_ten_percent():
    budget = 1.5
    eng, _ = _engine(budget_s=budget, restarts=3, curriculum=(40,), shortlist=2)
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
