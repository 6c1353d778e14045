"""tuning/: the reparameterization round-trips and respects the constructors' intervals, and an
optax loop through the batched closed loop lowers a Monte Carlo cost."""

import jax.numpy as jnp
import numpy as np
import optax
import pytest

from mfacjax import ClosedLoop, Environment, PaperBenchmark, ffdl, ieso, paper_reference, seed_keys
from tuning import constrain, monte_carlo_cost, tune, unconstrain


def _loop(observer=None):
    c = ffdl(2, 2)
    env = Environment("sine", noise=True)
    loop = ClosedLoop(PaperBenchmark(), c, observer, env)
    p = loop.params(
        c.params(lam=2.0, rho=0.4, mu=1.5, eta=0.5),
        observer=None if observer is None else observer.params(omega0=0.5, gamma=0.3),
        env=env.params(noise_std=1e-4, amplitude=0.05, period=60.0),
    )
    return loop, p


def test_round_trip_and_intervals():
    loop, p = _loop(ieso())
    names = ("lam", "rho", "mu", "eta", "omega0", "gamma")
    z = unconstrain(p, names)
    back = constrain(z, p)
    np.testing.assert_allclose(float(back.controller.lam), 2.0, rtol=1e-9)
    np.testing.assert_allclose(np.asarray(back.controller.rho), 0.4, rtol=1e-9)
    np.testing.assert_allclose(float(back.controller.pg.mu), 1.5, rtol=1e-9)
    np.testing.assert_allclose(float(back.controller.pg.eta), 0.5, rtol=1e-9)
    np.testing.assert_allclose(float(back.observer.omega0), 0.5, rtol=1e-9)
    np.testing.assert_allclose(float(back.observer.gamma), 0.3, rtol=1e-9)
    # Extreme unconstrained values still give valid configurations.
    for big in (-30.0, 30.0):
        q = constrain({n: jnp.full_like(v, big) for n, v in z.items()}, p)
        assert float(q.controller.lam) >= 0.0 and 0.0 <= float(q.controller.pg.eta) <= 1.0
        assert np.all((np.asarray(q.controller.rho) >= 0) & (np.asarray(q.controller.rho) <= 1))
        assert 0.0 <= float(q.observer.omega0 * q.observer.T) <= 2.0


def test_bad_names():
    loop, p = _loop()
    with pytest.raises(ValueError, match="gain names"):
        unconstrain(p, ("kappa",))
    with pytest.raises(ValueError, match="observer"):
        unconstrain(p, ("omega0",))


def test_tuning_lowers_monte_carlo_cost():
    loop, p = _loop()
    y_ref = jnp.asarray(paper_reference(150))
    cost = monte_carlo_cost(loop, seed_keys(0, 4), y_ref)
    res = tune(cost, p, ("lam", "rho", "mu", "eta"), optimizer=optax.adam(0.1), steps=15)
    assert res.history.shape == (16,)
    assert np.all(np.isfinite(res.history))
    assert res.history[-1] < 0.9 * res.history[0], res.history
    # The tuned gains pass the constructor's validation.
    c = res.params.controller
    ffdl(2, 2).params(lam=float(c.lam), rho=np.asarray(c.rho), mu=float(c.pg.mu), eta=float(c.pg.eta))
