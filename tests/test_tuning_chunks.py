"""Tuning runs for any number of seeds and gains: the seed chunks are chosen (even chunks under
the forward-mode cap) or padded, and padded seeds change neither the loss nor its gradient."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

from mfacjax import tuning
from mfacjax.controllers import ffdl
from mfacjax.environment import Environment
from mfacjax.loops import siso
from mfacjax.plants import PaperBenchmark
from mfacjax.references import paper_reference
from mfacjax.tuning import MonteCarloLoss, Objective, Perturbation, TrainConfig
from mfacjax.tuning.gradients import forward_chunk, seed_chunk
from mfacjax.tuning.objectives import pad_keys

L = 6  # FFDL(3, 3): ρ has 6 elements, so up to 3 + 6 = 9 scalar gains; more come from the plant
GAINS = (["controller.lam", "controller.pg.mu", "controller.pg.eta"] + [f"controller.rho.{i}" for i in range(L)]
         + ["env.amplitude", "plant.a_bias", "plant.a_amp", "env.noise_std", "controller.pg.eps", "env.period"])


def _problem(K: int = 4, chunk_size: int | None = None, c=None):
    c = ffdl(3, 3) if c is None else c
    env = Environment("sine", noise=True)
    loop = siso(PaperBenchmark(), c, None, env)
    p = loop.params(c.params(lam=1.0, rho=0.6, mu=1.0, eta=0.8),
                    env=env.params(noise_std=1e-2, amplitude=0.05, period=60.0))
    xs = loop.inputs(jnp.asarray(paper_reference(K)))
    loss = MonteCarloLoss(loop, Objective((("ise", 1.0), ("effort", 0.01))), Perturbation((("plant.a_bias", 0.05),)),
                          chunk_size=chunk_size)
    return loss, p, xs


def test_even_chunks_cover_every_seed_count_under_the_cap():
    for cap in range(1, 70):
        for seeds in range(1, 300):
            c = seed_chunk(seeds, cap)
            n = math.ceil(seeds / cap)               # the fewest chunks the cap allows
            assert 1 <= c <= min(cap, seeds)
            assert math.ceil(seeds / c) == n          # no extra chunk
            assert n * c - seeds < n                  # fewer padded seeds than chunks
    assert seed_chunk(50, 32) == 25 and seed_chunk(32, forward_chunk(5)) == 16  # the reported failures


def test_pad_keys_repeats_the_last_key_only_when_needed():
    keys = tuning.train_keys(0, 0, 10)
    assert pad_keys(keys, None) is keys and pad_keys(keys, 5) is keys and pad_keys(keys, 16) is keys
    padded = pad_keys(keys, 4)
    assert padded.shape == (12,)
    data = jax.random.key_data
    assert np.array_equal(np.asarray(data(padded[:10])), np.asarray(data(keys)))
    assert np.array_equal(np.asarray(data(padded[10:])), np.asarray(data(keys[jnp.asarray([9, 9])])))


# all slow (8-18 s each): the padding's mask stays in the default run (test_train_runs_for_any_gain_and_seed_count_...)
@pytest.mark.parametrize("chunk", [pytest.param(c, marks=pytest.mark.slow) for c in (4, 3, 7)])
def test_padded_loss_and_gradient_equal_the_unpadded_ones(chunk):
    """10 seeds in chunks of 3, 4 or 7 (padded to 12, 12, 14) against one unpadded batch, value and
    gradient, forward and reverse mode; CVaR reduction so that a stray padded seed would show."""
    gains = GAINS[:4]
    keys = tuning.train_keys(1, 0, 10)
    ref_loss, p, xs = _problem(c=ffdl(1, 1))  # the smallest law: this test compiles four gradients
    ref_loss = MonteCarloLoss(
        ref_loss.loop, Objective(ref_loss.objective.terms, risk="cvar:0.7"), ref_loss.perturbation
    )
    pad_loss = MonteCarloLoss(ref_loss.loop, ref_loss.objective, ref_loss.perturbation, chunk_size=chunk)
    z = tuning.unconstrain(p, gains)
    assert np.unique(np.asarray(ref_loss.per_seed(p, keys, xs))).size == 10  # every seed differs
    for mode in ("forward", "reverse"):
        def f(loss):
            return jax.jit(
                tuning.value_and_grad(
                    lambda zz: loss(tuning.constrain(zz, p), keys, xs, checkpoint=mode == "reverse"), mode
                )
            )

        v_ref, g_ref = f(ref_loss)(z)
        v_pad, g_pad = f(pad_loss)(z)
        np.testing.assert_allclose(float(v_pad), float(v_ref), rtol=1e-6)
        np.testing.assert_allclose(
            np.asarray(ravel_pytree(g_pad)[0]), np.asarray(ravel_pytree(g_ref)[0]), rtol=1e-5, atol=1e-9
        )


# The gain counts that failed with 32 seeds (5, 6, 7, 9-14 gains: chunks of 25, 21, 18, 14, ...)
# and the seed counts that failed with 4 gains (50: chunk 32), plus 1 seed and a prime.
# The two cases run by default, the rest of the grid with -m slow.
# the default run keeps one case (padding of gains and seeds both); the rest run in make test-slow
GRID = [(5, 32)] + [
    pytest.param(n, s, marks=pytest.mark.slow)
    for n, s in [(4, 50), (6, 32), (7, 32), (9, 32), (14, 32), (7, 37), (3, 1)]
]


@pytest.mark.parametrize("n_gains,seeds", GRID)
def test_train_runs_for_any_gain_and_seed_count_and_masks_the_padding(n_gains, seeds):
    loss, p, xs = _problem()
    gains = GAINS[:n_gains]
    cfg = TrainConfig(steps=1, seeds=seeds, learning_rate=0.05, grad_mode="forward")
    res = tuning.train(loss, p, xs, gains, cfg)
    assert res.steps_done == 1 and np.isfinite(res.loss[0]) and np.isfinite(res.grad_norm[0])
    # the step-0 loss is the unchunked, unpadded loss of the same seeds
    keys = tuning.train_keys(cfg.seed, 0, seeds)
    np.testing.assert_allclose(res.loss[0], float(loss(p, keys, xs)), rtol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["forward", "reverse"])
def test_train_with_a_user_chunk_size_that_does_not_divide_the_seeds(mode):
    loss, p, xs = _problem(chunk_size=7)
    cfg = TrainConfig(steps=1, seeds=10, grad_mode=mode)
    res = tuning.train(loss, p, xs, GAINS[:5], cfg)
    ref = tuning.train(_problem()[0], p, xs, GAINS[:5], cfg)
    np.testing.assert_allclose(res.loss, ref.loss, rtol=1e-6)
    np.testing.assert_allclose(res.grad_norm, ref.grad_norm, rtol=1e-5)
    for n in GAINS[:5]:
        np.testing.assert_allclose(res.gains[n], ref.gains[n], rtol=1e-6)


@pytest.mark.slow
def test_tune_and_evaluate_with_any_seed_count():
    loss, p, xs = _problem(chunk_size=32)
    keys = tuning.train_keys(0, 0, 50)
    res = tuning.tune(lambda q: loss(q, keys, xs), p, GAINS[:4], steps=1)
    assert np.all(np.isfinite(res.history))
    ev = tuning.evaluate(loss, p, xs, keys)
    assert ev["seeds"] == 50 and len(ev["per_seed"]) == 50
