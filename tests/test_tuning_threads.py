"""The tuner's candidate batches on every host thread (mfacjax.tuning.search.Engine.parts):
a batch split into slices, one compiled call per thread, gives the numbers of the whole batch."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.controllers import ffdl
from mfacjax.environment import Environment
from mfacjax.loops import siso
from mfacjax.plants import PaperBenchmark
from mfacjax.references import paper_reference
from mfacjax.sim import montecarlo
from mfacjax.tuning import MonteCarloLoss, Objective
from mfacjax.tuning import search as S

GAINS = ["controller.lam", "controller.rho.*", "controller.pg.mu", "controller.pg.eta"]


@pytest.fixture
def workers():
    before = montecarlo.host_workers()
    yield montecarlo.host_workers
    montecarlo.host_workers(before)


def _engine():
    c = ffdl(2, 2)
    env = Environment("none", noise=True)
    loop = siso(PaperBenchmark(), c, None, env)
    p = loop.params(c.params(lam=1.0, rho=0.6, mu=1.0, eta=0.5), env=env.params(noise_std=0.01))
    loss = MonteCarloLoss(loop, Objective((("ise", 1.0),)))
    cfg = S.SearchConfig(seeds=4, validation_seeds=4, restarts=1, budget_s=None, max_iters=1, shortlist=3)
    eng = S.Engine(loss, p, lambda K: loop.inputs(paper_reference(K)), 60, GAINS, cfg)
    eng.min_runs_per_thread = 1  # split even these small batches (the rule would keep them on one thread)
    return eng


def test_small_batches_stay_on_one_thread_by_simulates_rule(workers):
    """A thread only where it gets ``MIN_CHUNKS_PER_THREAD`` seed chunks (512 float32 runs on two)."""
    workers(2)
    eng = _engine()
    eng.min_runs_per_thread = None
    chunk = 512 // np.dtype(eng.dtype).itemsize  # simulate's seed chunk: a 512-byte buffer
    need = 2 * 2 * chunk  # two threads of MIN_CHUNKS_PER_THREAD = 2 chunks
    assert eng.parts(10, need // 10 - 1) == (1, 10)
    assert eng.parts(10, -(-need // 10)) == (2, 5)
    assert eng.parts(3, 10**6) == (2, 2)
    workers(1)
    assert eng.parts(10, 10**6) == (1, 10)


@pytest.mark.parametrize("n", [5, 6])
def test_a_batch_on_two_threads_equals_the_batch_on_one(workers, n):
    rng = np.random.default_rng(0)
    eng = _engine()
    Z = eng.z0[None, :] + 0.3 * rng.standard_normal((n, eng.d))
    keys = eng.keys(0)
    workers(1)
    assert eng.parts(n) == (1, n)
    one, _ = eng.batch(n, 60)
    line_one, _ = eng.line_batch(n, 60)
    c1, (l1, z1) = one(Z, keys), line_one(Z, keys)
    workers(2)
    assert eng.parts(n) == (2, -(-n // 2))
    two, _ = eng.batch(n, 60)
    line_two, _ = eng.line_batch(n, 60)
    c2, (l2, z2) = two(Z, keys), line_two(Z, keys)
    assert c1.shape == c2.shape == (n,) and np.all(np.isfinite(c1))
    assert len(set(np.round(c1, 12))) == n  # distinct candidates: a mix-up of rows would show
    np.testing.assert_array_equal(c1, c2)
    np.testing.assert_array_equal(l1, l2)
    np.testing.assert_array_equal(z1, z2)
    # the slices are in order: the candidates reversed give the costs reversed
    np.testing.assert_array_equal(two(Z[::-1], keys), c1[::-1])


def test_the_validator_on_two_threads_equals_one(workers):
    eng = _engine()
    Z = eng.z0[None, :] + 0.2 * np.arange(1, 6)[:, None]
    workers(1)
    v1 = eng.validator()[0](Z)
    eng2 = _engine()
    workers(2)
    v2 = eng2.validator()[0](Z)
    np.testing.assert_array_equal(v1, v2)


@pytest.mark.parametrize("mode", ["forward", "reverse"])
def test_the_gradient_on_two_threads_equals_one(workers, mode):
    """Per-seed costs and gradients by slices of seeds, one per thread, joined then reduced: the
    value, gradient and per-seed contributions of the one-program call (also for 2B keys, the
    seed-doubling of a noisy step): bit-equal in reverse mode, to rounding in forward mode
    (measured ≤ 1.3e-17 absolute on entries of 1e-2 in float64: the tangents of a smaller batch
    are vectorised otherwise)."""
    z = None
    out = {}
    for w in (1, 2):
        workers(w)
        eng = _engine()
        f, _ = eng.gradient_fn(60, mode)
        z = eng.z0 if z is None else z
        keys2 = S.train_keys(eng.config.seed, 3, 2 * eng.config.seeds)
        zj = jnp.asarray(z, eng.dtype)
        out[w] = [np.asarray(a) for a in f(zj, eng.keys(0), eng.params, eng.xs(60))]
        out[w] += [np.asarray(a) for a in f(zj, keys2, eng.params, eng.xs(60))]
    d = _engine().d
    assert out[1][1].shape == (d,) and np.all(np.isfinite(out[1][1])) and np.any(out[1][1] != 0)
    assert out[1][5].shape == (8, d)
    for a, b in zip(out[1], out[2]):
        if mode == "reverse":  # seed by seed: bit-equal
            np.testing.assert_array_equal(a, b)
        else:  # the tangents of a batch of B/2 seeds are vectorised otherwise: equal to rounding
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12 * np.max(np.abs(b)))
