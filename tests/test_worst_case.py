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


@pytest.mark.slow  # ~10–35 s: the default run stays near 10 min on 2 cores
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
    again = simulate(
        loop, p, jax.random.key(3)[None], loop.inputs(y_ref, d_u=jnp.asarray(r.disturbance)), save=METRICS_ONLY
    )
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


# ----------------------------------------------------------------------------- parameters in a box
def _sine_bench():
    from mfacjax import Environment

    c = ffdl(3, 3)
    env = Environment("sine")
    loop = siso(PaperBenchmark(), c, env=env)
    p = loop.params(c.params(lam=1.0, rho=0.6, mu=1.0, eta=1.0, dtype=jnp.float64),
                    env=env.params(amplitude=0.02, period=100.0, dtype=jnp.float64))
    return loop, p, loop.inputs(jnp.asarray(paper_reference(K), jnp.float64))


@pytest.mark.slow  # 8-18 s, one compile: `make test-slow` (default run under 10 min, 2 cores)
def test_search_parameters_climbs_to_the_worst_edge_of_a_box():
    """Output sine disturbance d = A sin(2πk/P), P = 100: the RMSE grows with A (checked on a grid),
    so on A ∈ [0, 0.1] the worst case is A = 0.1. From one random start far below it (A ≈ 0.04,
    seed 1) the ascent must climb there; its reported cost is the cost of its reported point."""
    loop, p, xs = _sine_bench()
    bounds = {"env.amplitude": (0.0, 0.1)}
    r = worst_case.search_parameters(loop, p, xs, bounds=bounds, steps=15, starts=1, learning_rate=0.1, seed=1)
    assert r.random_draws[0, 0] < 0.05  # the start: the climb is the search's doing
    (A,) = r.disturbance
    assert A == pytest.approx(0.1, rel=0.01), r.disturbance
    assert r.status == 0 and r.cost > r.random_costs[0] and r.cost > r.nominal_cost  # nominal A = 0.02
    assert r.budget["n_random"] == 1 + round(15 * r.budget["grad_over_forward"])
    assert r.random_draws.shape == (r.budget["n_random"], 1) and r.iterates.shape == (15, 1)
    assert np.all((r.random_draws >= 0.0) & (r.random_draws <= 0.1))
    pp = p._replace(env=p.env._replace(amplitude=jnp.asarray(A)))
    again = simulate(loop, pp, jax.random.key(1)[None], xs, save=METRICS_ONLY)
    assert float(again.metrics["rmse"][0]) == pytest.approx(r.cost, rel=1e-9)
    grid = [float(simulate(loop, p._replace(env=p.env._replace(amplitude=jnp.asarray(a))), jax.random.key(1)[None], xs,
                           save=METRICS_ONLY).metrics["rmse"][0]) for a in (0.0, 0.05, 0.1)]
    assert grid[0] < grid[1] < grid[2]
    rep = worst_case.report(r)
    assert set(rep["worst_case"]["parameters"]) == set(bounds) and rep["energy_bound"] is None


def test_search_parameters_in_two_dimensions_reports_the_random_comparison():
    """A, P ∈ [0, 0.1] × [8, 200]: the cost has several maxima along P (the fast sines near P = 8
    are the worst, measured 0.077 against 0.022 near P = 120), and the ascent climbs the one its
    start lies on — so at equal budget random draws can win in two dimensions; the result reports
    both (what the CLI prints), and the figure draws the box."""
    loop, p, xs = _sine_bench()
    bounds = {"env.amplitude": (0.0, 0.1), "env.period": (8.0, 200.0)}
    r = worst_case.search_parameters(loop, p, xs, bounds=bounds, steps=6, starts=2, learning_rate=0.1, seed=2)
    assert r.cost >= np.max(r.random_costs[:2])  # never below its own starts
    assert np.all((r.random_draws >= [0.0, 8.0]) & (r.random_draws <= [0.1, 200.0]))
    rep = worst_case.report(r)
    assert rep["random"]["worst"] == pytest.approx(float(np.max(r.random_costs)))
    assert set(rep["random"]["worst_parameters"]) == set(bounds)
    fig = worst_case.plot_parameters(r)
    assert len(fig.axes) == 3  # two panels and the colour bar


def test_search_parameters_arguments_are_checked():
    loop, p, xs = _sine_bench()
    with pytest.raises(ValueError, match="unknown parameter path 'env.bogus'"):
        worst_case.search_parameters(loop, p, xs, bounds={"env.bogus": (0.0, 1.0)})
    with pytest.raises(ValueError, match="env.amplitude lower bound must be <"):
        worst_case.search_parameters(loop, p, xs, bounds={"env.amplitude": (0.1, 0.0)})
    with pytest.raises(ValueError, match="must be a scalar parameter"):
        worst_case.search_parameters(loop, p, xs, bounds={"controller.rho": (0.1, 0.9)})
    with pytest.raises(ValueError, match="at least one"):
        worst_case.search_parameters(loop, p, xs, bounds={})
    with pytest.raises(ValueError, match="starts must be an integer >= 1"):
        worst_case.search_parameters(loop, p, xs, bounds={"env.amplitude": (0.0, 0.1)}, starts=0)
    with pytest.raises(ValueError, match="grad_mode"):
        worst_case.search_parameters(loop, p, xs, bounds={"env.amplitude": (0.0, 0.1)}, grad_mode="sideways")
