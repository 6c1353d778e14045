"""Gradients of the tuning loss: forward and reverse mode against central differences, and
against each other (float64, short horizon)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

from mfacjax import tuning
from mfacjax.controllers import ffdl
from mfacjax.environment import Environment
from mfacjax.loops import siso
from mfacjax.observers import ieso
from mfacjax.plants import PaperBenchmark
from mfacjax.references import paper_reference
from mfacjax.tuning import MonteCarloLoss, Objective, Perturbation

GAINS = ["controller.lam", "controller.rho.*", "controller.pg.mu", "controller.pg.eta", "observer.omega0"]


def _problem():
    c = ffdl(2, 2)
    env = Environment("sine", noise=True)
    loop = siso(PaperBenchmark(), c, ieso(), env)
    p = loop.params(c.params(lam=1.0, rho=0.6, mu=1.0, eta=0.5), observer=ieso().params(omega0=0.3, gamma=0.0),
                    env=env.params(noise_std=1e-3, amplitude=0.05, period=60.0))
    xs = loop.inputs(jnp.asarray(paper_reference(80)))
    loss = MonteCarloLoss(loop, Objective((("ise", 1.0), ("effort", 0.01)), risk="cvar:0.5"),
                          Perturbation((("plant.a_bias", 0.05),)))
    keys = tuning.train_keys(0, 0, 4)
    z = tuning.unconstrain(p, GAINS)
    return loss, p, xs, keys, z


def test_forward_and_reverse_gradients_match_central_differences_and_each_other():
    loss, p, xs, keys, z = _problem()
    f_fwd = lambda zz: loss(tuning.constrain(zz, p), keys, xs)  # noqa: E731
    f_rev = lambda zz: loss(tuning.constrain(zz, p), keys, xs, checkpoint=True)  # noqa: E731
    v_f, g_f = jax.jit(tuning.value_and_grad(f_fwd, "forward"))(z)
    v_r, g_r = jax.jit(tuning.value_and_grad(f_rev, "reverse"))(z)
    gf, _ = ravel_pytree(g_f)
    gr, unravel = ravel_pytree(g_r)
    flat, _ = ravel_pytree(z)
    assert float(v_f) == float(v_r)
    assert np.all(np.abs(np.asarray(gr)) > 0)
    np.testing.assert_allclose(np.asarray(gf), np.asarray(gr), rtol=1e-8, atol=1e-14)
    h = 1e-5
    f = jax.jit(lambda v: f_fwd(unravel(v)))
    fd = np.array(
        [(float(f(flat.at[i].add(h))) - float(f(flat.at[i].add(-h)))) / (2 * h) for i in range(flat.shape[0])]
    )
    np.testing.assert_allclose(np.asarray(gr), fd, rtol=1e-4, atol=1e-10)
    np.testing.assert_allclose(np.asarray(gf), fd, rtol=1e-4, atol=1e-10)


def test_unknown_grad_mode_is_named():
    import pytest

    with pytest.raises(ValueError, match="grad_mode"):
        tuning.value_and_grad(lambda z: z, "backward")


# ----------------------------------------------------------------------------- truncated horizons
def _truncation_problem(K: int = 60):
    from mfacjax.sim import METRICS_ONLY, seed_keys, simulate

    c = ffdl(2, 2)
    loop = siso(PaperBenchmark(), c)
    p0 = loop.params(c.params(lam=1.0, rho=0.6, mu=1.0, eta=0.5))
    xs = loop.inputs(jnp.asarray(paper_reference(K)))
    key = seed_keys(0, 1)

    def with_lam(lam):
        return p0._replace(controller=p0.controller._replace(lam=lam))

    def J(lp, lam):
        return simulate(lp, with_lam(lam), key, xs, save=METRICS_ONLY).metrics["ise"][0]

    return loop, p0, xs, key, with_lam, J


@pytest.mark.slow  # ~10–35 s: the default run stays near 10 min on 2 cores
def test_truncated_gradient_equals_the_sum_of_windowed_derivatives():
    """every = 1: ∂J/∂λ = Σ_k ∂e_k²/∂λ with the state x(k) held fixed — computed here from the
    inner SISOLoop's own steps; every = 20 differs from both that and the full gradient; every ≥ K
    is the full gradient; the loss value never changes; forward mode gives the same."""
    from mfacjax.loops import TruncateGradient, truncate_gradients
    from mfacjax.loops.wrappers import Guard, Metrics

    loop, p0, xs, key, with_lam, J = _truncation_problem()
    lam = jnp.asarray(1.0)
    full = jax.grad(lambda l: J(loop, l))(lam)
    cut1 = truncate_gradients(loop, 1)
    assert isinstance(cut1, Guard) and isinstance(cut1.loop, Metrics) and isinstance(cut1.loop.loop, TruncateGradient)
    g1 = jax.grad(lambda l: J(cut1, l))(lam)
    inner = loop.loop.loop  # the SISOLoop
    x0 = inner.init(with_lam(lam), key[0])

    def body(x, inp):
        x1, out = inner.step(with_lam(lam), x, inp)
        return x1, x

    _, states = jax.lax.scan(body, x0, xs)

    def e2(l, x, inp):
        return inner.step(with_lam(l), x, inp)[1].e ** 2

    ref = jnp.sum(jax.vmap(jax.grad(e2), in_axes=(None, 0, 0))(lam, states, xs))
    np.testing.assert_allclose(float(g1), float(ref), rtol=1e-10)
    g20 = jax.grad(lambda l: J(truncate_gradients(loop, 20), l))(lam)
    g_long = jax.grad(lambda l: J(truncate_gradients(loop, 60), l))(lam)
    assert float(g_long) == float(full)
    assert len({float(g1), float(g20), float(full)}) == 3  # each cut changes the derivative
    for every in (1, 20):
        assert float(J(truncate_gradients(loop, every), lam)) == float(J(loop, lam))
    # forward mode reaches the same truncated derivative
    gf = jax.jacfwd(lambda l: J(truncate_gradients(loop, 20), l))(lam)
    np.testing.assert_allclose(float(gf), float(g20), rtol=1e-10)


def test_truncation_is_refused_where_it_would_cut_the_cost():
    import pytest

    from mfacjax.loops import truncate_gradients

    loop, *_ = _truncation_problem(10)
    bare = loop.loop.loop  # the SISO loop below its Guard and Metrics wrappers: no Metrics to cut below
    assert type(bare).__name__ == "SISOLoop"
    with pytest.raises(ValueError, match="accumulates its cost in its own state"):
        truncate_gradients(bare, 10)
    with pytest.raises(ValueError, match="every must be an integer >= 1"):
        truncate_gradients(loop, 0)
    with pytest.raises(ValueError, match="accumulates"):
        MonteCarloLoss(bare, truncate=5)


def test_local_wave_jacobian_keeps_the_value_and_the_first_derivatives():
    """The wave field differentiated through its 3-direction local Jacobian: same value (to the
    bit), same forward- and reverse-mode derivative w.r.t. the position, on the Lv.2 ocean."""
    from mfacjax.ocean.waves import Waves
    from mfacjax.scenarios.lv2_controllers import build_autopilot
    from mfacjax.tuning.gradients import local_wave_jacobian

    guarded_loop = build_autopilot("ieso_ffdl")
    loop = guarded_loop.loop.loop
    ocean = local_wave_jacobian(guarded_loop).loop.loop.ocean
    assert type(ocean) is not type(loop.ocean)
    plain = siso(PaperBenchmark(), ffdl(1, 1))
    assert local_wave_jacobian(plain) == plain              # no ocean: unchanged
    p = loop.ocean.params(dtype=jnp.float64)
    s = loop.ocean.init(p, jax.random.key(3)).waves
    w_fast = ocean._parts()[1]
    w_ref = Waves(loop.ocean.n_waves, loop.ocean.spectrum, loop.ocean.wave_bands)

    def f(w, x):
        return jnp.stack(w.kinematics(p.waves, s, 12.3, x[0] ** 2, 2.0 * x[1], 0.5 + x[0] * x[1]))

    x = jnp.asarray([3.0, -1.5])
    both = jax.jit(lambda v: (f(w_fast, v), f(w_ref, v), jax.jacfwd(lambda u: f(w_fast, u))(v),
                              jax.jacrev(lambda u: f(w_fast, u))(v), jax.jacfwd(lambda u: f(w_ref, u))(v)))
    v_fast, v_ref, j_fwd, j_rev, j_ref = map(np.asarray, both(x))
    np.testing.assert_array_equal(v_fast, v_ref)
    assert np.abs(j_ref).max() > 0
    np.testing.assert_allclose(j_fwd, j_ref, rtol=1e-10, atol=1e-14 * np.abs(j_ref).max())
    np.testing.assert_allclose(j_rev, j_ref, rtol=1e-10, atol=1e-14 * np.abs(j_ref).max())
