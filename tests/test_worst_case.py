"""Worst-case search (mfacjax.robustness.worst_case) on the paper benchmark with a bounded input
disturbance: projected gradient ascent beats the worst of as many random draws of the same energy
as its budget buys; the input disturbance is a plain loop input (zero: results unchanged)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import METRICS_ONLY, PaperBenchmark, ffdl, paper_reference, seed_keys, simulate, siso
from mfacjax.robustness import worst_case

K = 150


def _bench():
    c = ffdl(3, 3)
    loop = siso(PaperBenchmark(), c)
    p = loop.params(c.params(lam=1.0, rho=0.6, mu=1.0, eta=1.0, dtype=jnp.float64))
    return loop, p, jnp.asarray(paper_reference(K), jnp.float64)


def test_zero_input_disturbance_changes_nothing():
    loop, p, y_ref = _bench()
    keys = seed_keys(0, 3)
    plain = simulate(loop, p, keys, loop.inputs(y_ref), save=METRICS_ONLY)
    zero = simulate(loop, p, keys, loop.inputs(y_ref, d_u=jnp.zeros((K,), jnp.float64)), save=METRICS_ONLY)
    bumped = simulate(loop, p, keys, loop.inputs(y_ref, d_u=jnp.full((K,), 0.05, jnp.float64)), save=METRICS_ONLY)
    for name in plain.metrics:
        np.testing.assert_array_equal(np.asarray(zero.metrics[name]), np.asarray(plain.metrics[name]), err_msg=name)
    assert not np.allclose(np.asarray(bumped.metrics["rmse"]), np.asarray(plain.metrics["rmse"]))
    with pytest.raises(ValueError, match=r"d_u must have shape \(K,\)"):
        loop.inputs(y_ref, d_u=jnp.zeros((K + 1,), jnp.float64))


def test_search_beats_random_draws_at_equal_budget():
    loop, p, y_ref = _bench()
    E = 0.5
    r = worst_case.search(loop, p, loop.inputs(y_ref), energy=E, steps=25, seed=3)
    rep = worst_case.report(r)
    # within the bound, valid, and worse than the undisturbed loop
    assert float(np.sum(r.disturbance**2)) <= E * (1 + 1e-9)
    assert r.status == 0 and np.isfinite(r.cost)
    assert r.cost > r.nominal_cost
    # equal budget: one random forward per forward-equivalent of the measured gradient cost
    assert r.budget["n_random"] == max(1, round(25 * r.budget["grad_over_forward"]))
    assert r.budget["grad_over_forward"] > 1.0
    assert r.random_costs.shape == (r.budget["n_random"],)
    # the claim: the search finds a cost above the worst of the random draws
    assert r.cost > r.random_worst, (r.cost, r.random_worst)
    assert rep["ratio_worst_case_over_random_worst"] > 1.0
    assert rep["worst_case"]["status"] == "ok" and len(rep["disturbance"]) == K
    # the reported cost is the cost of the reported disturbance
    again = simulate(loop, p, jax.random.key(3)[None], loop.inputs(y_ref, d_u=jnp.asarray(r.disturbance)), save=METRICS_ONLY)
    assert float(again.metrics["rmse"][0]) == pytest.approx(r.cost, rel=1e-9)


def test_search_arguments_are_checked():
    loop, p, y_ref = _bench()
    xs = loop.inputs(y_ref)
    with pytest.raises(ValueError, match="energy must lie in"):
        worst_case.search(loop, p, xs, energy=0.0)
    with pytest.raises(ValueError, match="steps must be an integer >= 1"):
        worst_case.search(loop, p, xs, energy=1.0, steps=0)
    with pytest.raises(ValueError, match="metric 'bogus' is not reported"):
        worst_case.search(loop, p, xs, energy=1.0, metric="bogus")
    with pytest.raises(ValueError, match="d_u field"):
        worst_case.search(loop, p, (xs.k,), energy=1.0)
