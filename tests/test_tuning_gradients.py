"""Gradients of the tuning loss: forward and reverse mode against central differences, and
against each other (float64, short horizon)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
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
    fd = np.array([(float(f(flat.at[i].add(h))) - float(f(flat.at[i].add(-h)))) / (2 * h) for i in range(flat.shape[0])])
    np.testing.assert_allclose(np.asarray(gr), fd, rtol=1e-4, atol=1e-10)
    np.testing.assert_allclose(np.asarray(gf), fd, rtol=1e-4, atol=1e-10)


def test_unknown_grad_mode_is_named():
    import pytest

    with pytest.raises(ValueError, match="grad_mode"):
        tuning.value_and_grad(lambda z: z, "backward")
