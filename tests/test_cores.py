"""Every core of the host by default (issue 10, item 0): a concrete ``simulate`` call splits a
large batch over host threads, and every run's result is bit-identical to the single-program call
(float32, the layout the benchmarks measure; noise and per-run parameters included)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import METRICS_ONLY, Environment, PaperBenchmark, SaveAt, ffdl, paper_reference, seed_keys, simulate, siso
from mfacjax.loops import SISOParams
from mfacjax.sim import montecarlo

K = 60


@pytest.fixture
def two_workers():
    before = montecarlo.host_workers()
    montecarlo.host_workers(2)
    yield
    montecarlo.host_workers(before)


def _loop(B):
    c = ffdl(3, 3)
    loop = siso(PaperBenchmark(), c, env=Environment("random_walk", noise=True))
    cp = c.params(lam=1.0, rho=0.6, dtype=jnp.float32)
    p = loop.params(cp, env=loop.env.params(noise_std=1e-3, walk_std=1e-3, dtype=jnp.float32))
    # per-run gains (a sweep): the batched-parameter path is split with the keys
    lam = jnp.linspace(0.5, 2.0, B, dtype=jnp.float32)
    p = p._replace(controller=jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), cp)._replace(lam=lam))
    return loop, p, loop.inputs(jnp.asarray(paper_reference(K), jnp.float32))


def _equal(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        if jnp.issubdtype(x.dtype, jax.dtypes.prng_key):
            x, y = jax.random.key_data(x), jax.random.key_data(y)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.parametrize("B, save", [(2 * 2 * 128 + 37, METRICS_ONLY), (2 * 2 * 128, SaveAt(fn=lambda o: o.y))])
def test_threads_match_single_program(two_workers, B, save):
    loop, p, xs = _loop(B)
    axes = SISOParams(plant=None, controller=0, observer=None, env=None)
    keys = seed_keys(4, B)
    assert montecarlo._host_parts(keys, p, xs, None) == 2
    threaded = simulate(loop, p, keys, xs, save=save, params_axis=axes)
    montecarlo.host_workers(1)
    assert montecarlo._host_parts(keys, p, xs, None) == 1
    single = simulate(loop, p, keys, xs, save=save, params_axis=axes)
    assert threaded.status.shape == (B,)
    _equal(threaded, single)


def test_small_and_traced_calls_stay_one_program(two_workers):
    loop, p, xs = _loop(512)
    # fewer than MIN_CHUNKS_PER_THREAD chunks (of 128 runs in float32) per thread: one program
    assert montecarlo._host_parts(seed_keys(0, 500), p, xs, None) == 1
    keys = seed_keys(0, 512)
    assert montecarlo._host_parts(keys, p, xs, None) == 2
    axes = SISOParams(plant=None, controller=0, observer=None, env=None)
    seen = []

    def cost(lam_scale):
        q = p._replace(controller=p.controller._replace(lam=p.controller.lam * lam_scale))
        seen.append(montecarlo._host_parts(keys, q, xs, None))
        return simulate(loop, q, keys, xs, save=METRICS_ONLY, params_axis=axes).valid_mean("rmse")

    # a traced call (grad, jit) is part of the caller's program: one program, no threads
    g = jax.grad(cost)(jnp.float32(1.0))
    assert seen == [1] and np.isfinite(float(g))


def test_explicit_chunk_size_is_still_checked(two_workers):
    loop, p, xs = _loop(8)
    keys = seed_keys(0, 1050)
    with pytest.raises(ValueError, match=r"multiple of chunk_size \(100\)"):
        simulate(
            loop,
            p._replace(controller=jax.tree.map(lambda x: x[0], p.controller)),
            keys,
            xs,
            save=METRICS_ONLY,
            chunk_size=100,
        )


def test_host_workers_is_checked():
    with pytest.raises(ValueError, match="host_workers must be an integer >= 1"):
        montecarlo.host_workers(0)
