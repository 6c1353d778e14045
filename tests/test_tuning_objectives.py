"""mfacjax.tuning objectives: CVaR, the failed-seed penalty, configuration errors."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import tuning
from mfacjax.controllers import ffdl
from mfacjax.loops import siso
from mfacjax.plants import PaperBenchmark
from mfacjax.references import paper_reference
from mfacjax.sim import seed_keys
from mfacjax.sim.result import NEVER
from mfacjax.sim.summary import cvar as host_cvar
from mfacjax.tuning import MonteCarloLoss, Objective


def test_cvar_of_known_samples_is_its_definition():
    v = jnp.arange(1.0, 11.0)  # 1 … 10
    assert float(tuning.cvar(v, 0.9)) == 10.0           # ceil(0.1 · 10) = 1 worst
    assert float(tuning.cvar(v, 0.8)) == 9.5            # mean(9, 10)
    assert float(tuning.cvar(v, 0.75)) == 9.0           # ceil(2.5) = 3: mean(8, 9, 10)
    assert float(tuning.cvar(v[::-1], 0.5)) == 8.0      # order does not matter: mean(6 … 10)
    rng = np.random.default_rng(0)
    for alpha in (0.5, 0.9, 0.95, 0.99):
        x = rng.standard_normal(37)
        assert float(tuning.cvar(jnp.asarray(x), alpha)) == pytest.approx(host_cvar(x, alpha), rel=1e-12)
    # the gradient goes to the worst seeds, 1/m each
    g = jax.grad(lambda x: tuning.cvar(x, 0.8))(jnp.asarray([3.0, 1.0, 4.0, 2.0, 0.0]))
    np.testing.assert_allclose(np.asarray(g), [0.0, 0.0, 1.0, 0.0, 0.0])
    g = jax.grad(lambda x: tuning.cvar(x, 0.6))(jnp.asarray([3.0, 1.0, 4.0, 2.0, 0.0]))
    np.testing.assert_allclose(np.asarray(g), [0.5, 0.0, 0.5, 0.0, 0.0])


def test_failed_seed_penalty_is_finite_with_the_documented_value():
    obj = Objective((("ise", 1.0), ("effort", 0.5)), fail_cost=2.0)
    m = {"ise": jnp.asarray([0.1, 3.0, jnp.nan]), "effort": jnp.asarray([1.0, 2.0, jnp.nan])}
    status = jnp.asarray([0, 3, 3], jnp.int32)
    k_fail = jnp.asarray([NEVER, 25, 1], jnp.int32)
    J = obj.per_seed(m, status, k_fail, 100)
    np.testing.assert_allclose(
        np.asarray(J), [0.6, 2.0 * (1 + 0.75 + math.log1p(4.0 / 2.0)), 2.0 * (1 + 0.99)], rtol=1e-12
    )
    g = jax.grad(lambda mm: jnp.sum(obj.per_seed(mm, status, k_fail, 100)))(m)
    assert all(np.all(np.isfinite(np.asarray(x))) for x in g.values())
    assert float(g["ise"][1]) == pytest.approx(1.0 / (1.0 + 4.0 / 2.0))  # useful, damped gradient
    # a valid seed with a non-finite metric is a failure, not a NaN
    J2 = obj.per_seed({"ise": jnp.asarray([jnp.inf]), "effort": jnp.asarray([0.0])}, jnp.asarray([0], jnp.int32),
                      jnp.asarray([NEVER], jnp.int32), 100)
    assert np.isfinite(float(J2[0])) and float(J2[0]) >= 2.0


def _diverging():
    # beyond k ≈ 1125 the benchmark's input gain a(k) vanishes and changes sign: every run fails
    c = ffdl(1, 1)
    loop = siso(PaperBenchmark(), c, y_bound=5.0)
    xs = loop.inputs(jnp.asarray(paper_reference(1500)))
    return loop, loop.params(c.params(lam=1.0)), xs


@pytest.mark.slow  # 8-18 s, one compile: `make test-slow` (default run under 10 min, 2 cores)
def test_a_diverged_seed_gives_a_finite_loss_and_a_gradient_away_from_divergence():
    loop, p, xs = _diverging()
    loss = MonteCarloLoss(loop, Objective((("ise", 1.0),), fail_cost=1.0))
    keys = seed_keys(0, 1)
    gains = ["controller.lam", "controller.rho"]
    z = tuning.unconstrain(p, gains)
    f = lambda zz: loss(tuning.constrain(zz, p), keys, xs)  # noqa: E731
    v, g = jax.value_and_grad(f)(z)
    r0 = loss.run(p, keys, xs)
    assert int(r0.status[0]) != 0 and math.isfinite(float(v)) and float(v) > 1.0   # failed, penalized, finite
    gn = float(optax_norm(g))
    assert math.isfinite(gn) and gn > 0.0
    # a step along -gradient makes the run last longer (the failure moves later)
    step = jax.tree.map(lambda a, b: a - 0.5 * b / gn, z, g)
    r1 = loss.run(tuning.constrain(step, p), keys, xs)
    assert int(r1.k_fail[0]) > int(r0.k_fail[0])


def optax_norm(tree):
    return jnp.sqrt(sum(jnp.sum(x * x) for x in jax.tree.leaves(tree)))


@pytest.mark.parametrize("risk", ["cvar:0", "cvar:1", "cvar:1.5", "cvar:-0.1", "median", "cvar:"])
def test_bad_risk_names_alpha_or_risk(risk):
    with pytest.raises(ValueError, match="alpha|risk"):
        Objective(risk=risk)


def test_bad_objective_configuration_is_named():
    with pytest.raises(ValueError, match="alpha"):
        tuning.cvar(jnp.ones(3), 1.0)
    with pytest.raises(ValueError, match="fail_cost"):
        Objective(fail_cost=0.0)
    with pytest.raises(ValueError, match="weight of metric 'ise'"):
        Objective((("ise", -1.0),))
    with pytest.raises(ValueError, match="not among the loop's metrics"):
        Objective((("cross_track_ise", 1.0),)).raw({"ise": jnp.ones(2)})
