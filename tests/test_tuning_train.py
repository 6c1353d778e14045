"""The tuning loop: one compilation, held-out improvement, kill and resume, random search,
configuration errors."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import tuning
from mfacjax.controllers import ffdl
from mfacjax.environment import Environment
from mfacjax.loops import siso
from mfacjax.plants import PaperBenchmark
from mfacjax.references import paper_reference
from mfacjax.tuning import MonteCarloLoss, Objective, Perturbation, TrainConfig

GAINS = ["controller.lam", "controller.rho.*", "controller.pg.mu", "controller.pg.eta"]


def _problem(K=200):
    c = ffdl(2, 2)
    env = Environment("sine", noise=True)
    loop = siso(PaperBenchmark(), c, None, env)
    p = loop.params(c.params(lam=1.0, rho=0.6, mu=1.0, eta=1.0), env=env.params(noise_std=1e-4, amplitude=0.05, period=60.0))
    xs = loop.inputs(jnp.asarray(paper_reference(K)))
    loss = MonteCarloLoss(loop, Objective((("ise", 1.0), ("effort", 0.01))), Perturbation((("plant.a_bias", 0.05),)))
    return loss, p, xs


def test_short_run_lowers_the_heldout_cost_and_compiles_once():
    loss, p, xs = _problem()
    cfg = TrainConfig(steps=12, learning_rate=0.3, seeds=8, seed=3)
    res = tuning.train(loss, p, xs, GAINS, cfg)
    assert res.traces == 1 and res.steps_done == 12          # one trace for 12 updates
    assert res.loss.shape == (12,) and res.grad_norm.shape == (12,) and res.gains["controller.lam"].shape == (13,)
    test = tuning.heldout_keys(3, 32)
    before = tuning.evaluate(loss, p, xs, test)["cost"]
    after = tuning.evaluate(loss, res.params, xs, test)["cost"]
    assert after < 0.75 * before, (before, after)            # measured: 0.63x (fixed keys)


def test_forward_mode_run_compiles_once_and_equals_reverse_mode():
    loss, p, xs = _problem(K=100)
    cfg = TrainConfig(steps=3, learning_rate=0.3, seeds=4, grad_mode="forward")
    f = tuning.train(loss, p, xs, GAINS, cfg)
    r = tuning.train(loss, p, xs, GAINS, TrainConfig(steps=3, learning_rate=0.3, seeds=4, grad_mode="reverse"))
    assert f.traces == 1
    for n in GAINS:
        np.testing.assert_allclose(f.gains[n], r.gains[n], rtol=1e-7)


def test_killed_run_resumes_to_bit_identical_gains(tmp_path):
    loss, p, xs = _problem(K=100)
    cfg = TrainConfig(steps=6, learning_rate=0.3, seeds=4, checkpoint_every=2)
    full = tuning.train(loss, p, xs, GAINS, cfg)

    class Killed(Exception):
        pass

    def kill(step, record):
        if step == 3:
            raise Killed

    ck = tmp_path / "ck.npz"
    with pytest.raises(Killed):
        tuning.train(loss, p, xs, GAINS, cfg, checkpoint_path=ck, callback=kill)
    resumed = tuning.train(loss, p, xs, GAINS, cfg, checkpoint_path=ck, resume=True)
    assert resumed.steps_done == 6
    for n in GAINS:
        assert np.array_equal(np.asarray(full.z[n]), np.asarray(resumed.z[n])), n
        assert np.array_equal(full.gains[n], resumed.gains[n]), n
    assert np.array_equal(full.loss, resumed.loss)
    # a different configuration refuses the checkpoint
    with pytest.raises(ValueError, match="different configuration"):
        tuning.train(loss, p, xs, GAINS, TrainConfig(steps=6, learning_rate=0.1, seeds=4, checkpoint_every=2),
                     checkpoint_path=ck, resume=True)


def test_random_search_keeps_the_initial_candidate_and_improves():
    loss, p, xs = _problem(K=100)
    rs = tuning.random_search(loss, p, xs, GAINS, budget=10, seeds=4, batch=4)
    assert rs.costs.shape == (10,)
    keys = tuning.train_keys(0, 0, 4, fresh=False)
    p0 = tuning.constrain(tuning.unconstrain(p, GAINS), p)  # the initial gains as the search sees them
    assert rs.costs[0] == pytest.approx(float(loss(p0, keys, xs)), rel=1e-10)
    assert rs.best_so_far[-1] == rs.costs.min() <= rs.costs[0]
    assert rs.gains["controller.lam"][0] == pytest.approx(1.0, rel=1e-6)


def test_with_gains_loads_back_and_checks_ranges():
    loss, p, xs = _problem(K=100)
    q = tuning.with_gains(p, {"controller.lam": 0.5, "controller.rho.*": 0.9})
    assert float(q.controller.lam) == 0.5 and all(float(r) == 0.9 for r in q.controller.rho)
    with pytest.raises(ValueError, match="rho"):
        tuning.with_gains(p, {"controller.rho": 1.5})


def test_bad_configuration_raises_naming_the_parameter():
    loss, p, xs = _problem(K=100)
    with pytest.raises(ValueError, match="unknown parameter path 'controller.lambda'"):
        tuning.train(loss, p, xs, ["controller.lambda"], TrainConfig(steps=1, seeds=2))
    for lr in (0.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="learning_rate"):
            TrainConfig(learning_rate=lr)
    with pytest.raises(ValueError, match="steps"):
        TrainConfig(steps=0)
    with pytest.raises(ValueError, match="alpha"):
        Objective(risk="cvar:1.0")
    with pytest.raises(ValueError, match="budget"):
        tuning.random_search(loss, p, xs, GAINS, budget=0, seeds=2)
    with pytest.raises(ValueError, match="grad_mode"):
        TrainConfig(grad_mode="adjoint")
    with pytest.raises(ValueError, match="resume: no checkpoint"):
        tuning.train(loss, p, xs, GAINS, TrainConfig(steps=1, seeds=2), resume=True)
