"""The gradient's step rule (mfacjax.tuning.search, step_rule="line"): the batched line search
reaches the minimum of a bowl in a few steps, reverse mode with nested rematerialisation gives
forward mode's per-seed gradients on a real loop, a misaligned surrogate is refused and a
misaligned curriculum stage dropped, and the seeds per step grow where the gradient's
signal-to-noise ratio is low."""

from __future__ import annotations

import dataclasses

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
from mfacjax.tuning import MonteCarloLoss, Objective, Perturbation
from mfacjax.tuning import gradients as G
from mfacjax.tuning import search as S

GAINS = ["controller.lam", "controller.rho.*", "controller.pg.mu", "controller.pg.eta"]


def _params():
    c = ffdl(2, 2)
    loop = siso(PaperBenchmark(), c, None, Environment())
    return loop.params(c.params(lam=1.0, rho=0.6, mu=1.0, eta=0.5))


def _z0(p):
    return np.asarray(ravel_pytree(tuning.unconstrain(p, GAINS))[0], np.float64)


def _zs(params):
    return ravel_pytree(tuning.unconstrain(params, GAINS))[0]


def _bowl_loss(target):
    def loss(params, keys, xs, checkpoint=False):
        z = _zs(params)
        return jnp.sum((z - jnp.asarray(target, z.dtype)) ** 2)
    return loss


# ----------------------------------------------------------------------------- the line search
def test_the_line_search_reaches_the_minimum_of_a_bowl_three_units_away_in_three_steps():
    p = _params()
    z0 = _z0(p)
    offset = np.array([0.6, 0.4, 0.8, 0.5])  # away from the closed bounds (ρ, η ≤ 1: z ≥ 0), no projection on the way
    offset *= 3.0 / np.linalg.norm(offset)
    zstar = z0 + offset
    assert np.linalg.norm(zstar - z0) == pytest.approx(3.0)
    cfg = S.SearchConfig(seeds=1, validation_seeds=1, restarts=1, budget_s=None, max_iters=3)
    g = S.gradient(S.Engine(_bowl_loss(zstar), p, lambda K: None, 100, GAINS, cfg))
    assert g.iterations == 3 and g.planned["step_rule"] == "line" and g.chosen_by.startswith("line search")
    np.testing.assert_allclose(_zs(g.params), zstar, atol=1e-3)
    assert g.validation_cost < 1e-6
    # the first step alone covers most of the distance (Adam at lr 0.3 moves ≤ 0.3 per coordinate)
    d1 = np.linalg.norm(np.asarray(g.trace["z"][1]) - zstar)
    assert d1 < 0.5, d1
    assert g.planned["candidates_per_iteration"] == cfg.line_steps + 1
    assert g.rollouts == 3 * (1 + cfg.line_steps + 1) + 1  # gradient + candidates per step, then the validation


def test_line_choice_refines_by_the_parabola_and_keeps_the_point_when_nothing_is_lower():
    a = S.line_alphas(1.0, 8, 2.0)
    np.testing.assert_allclose(a, 2.0 ** np.arange(-5, 3))
    c = (np.concatenate([[0.0], a]) - 1.3) ** 2  # a parabola in α with its vertex at 1.3
    i, step = S.line_choice(a, c)
    assert a[i - 1] == 1.0 and step == pytest.approx(1.3)
    # the vertex midway between two evaluated lengths: a tie on the right still refines (2, 4 → 3)
    c = (np.concatenate([[0.0], a]) - 3.0) ** 2
    assert c[7] == c[8] == 1.0
    i, step = S.line_choice(a, c)
    assert a[i - 1] == 2.0 and step == pytest.approx(3.0)
    i, step = S.line_choice(a, np.concatenate([[0.0], np.ones(8)]))
    assert (i, step) == (0, 0.0)
    i, step = S.line_choice(a, np.concatenate([[5.0], np.linspace(4, 1, 8)]))  # lowest at the longest: no vertex
    assert i == 8 and step == a[-1]


# ----------------------------------------------------------------------------- reverse mode = forward mode
def _benchmark_loss(K):
    c = ffdl(2, 2)
    env = Environment("sine", noise=True)
    loop = siso(PaperBenchmark(), c, None, env)
    p = loop.params(
        c.params(lam=1.0, rho=0.6, mu=1.0, eta=0.5), env=env.params(noise_std=1e-3, amplitude=0.05, period=60.0)
    )
    xs = loop.inputs(jnp.asarray(paper_reference(K)))
    loss = MonteCarloLoss(loop, Objective((("ise", 1.0), ("effort", 0.01)), risk="cvar:0.5"),
                          Perturbation((("plant.a_bias", 0.05),)))
    return loss, p, xs


@pytest.mark.slow  # 13-40 s, one Lv.2 or tuner compile: `make test-slow` (default run under 10 min, 2 cores)
def test_reverse_mode_with_checkpointed_blocks_equals_forward_mode_per_seed():
    """K = 130 in float64: two blocks of 64 steps and a tail of 2 (time_block: no divisor of 130
    in 33…64), so the nested checkpoint of the blocks (simulate(checkpoint="blocks")) and the tail
    scan are on the path; per-seed gradients and the reduced (CVaR) gradient agree to 1e-6
    relative in float64."""
    _compare_modes(("forward", "remat"))


@pytest.mark.slow
def test_plain_reverse_mode_equals_forward_mode_per_seed_and_the_whole_batch_gradient():
    _compare_modes(("forward", "reverse", "remat"), whole_batch=True)


def _compare_modes(modes, whole_batch=False):
    loss, p, xs = _benchmark_loss(130)
    from mfacjax.sim import _xla_cpu
    assert _xla_cpu.time_block(130, xs) == 64
    keys = tuning.train_keys(0, 0, 4)
    z = tuning.unconstrain(p, GAINS)
    flat, unravel = ravel_pytree(z)
    out = {}
    for mode in modes:
        per = G.per_seed_gradients(
            lambda v, k, mode=mode: loss.per_seed(
                tuning.constrain(unravel(v), p), k, xs, checkpoint=G.CHECKPOINT_OF[mode]
            ),
            mode,
            chunk=3,
        )  # chunk 3 of 4 seeds: the padded lax.map path of reverse mode
        J, Gs = jax.jit(per)(flat, keys)
        out[mode] = (np.asarray(J), np.asarray(Gs), *map(np.asarray, G.reduced_gradient(J, Gs, loss.objective.reduce)))
    Jf, Gf, vf, gf, Cf = out["forward"]
    assert Gf.shape == (4, 4) and np.all(np.abs(Gf) > 0)
    for mode in modes[1:]:
        Jr, Gr, vr, gr, Cr = out[mode]
        np.testing.assert_allclose(Jr, Jf, rtol=1e-12)
        np.testing.assert_allclose(Gr, Gf, rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose(gr, gf, rtol=1e-6, atol=1e-12)
    # the contributions average to the gradient; the whole-batch gradient of the loss is the same
    np.testing.assert_allclose(Cf.mean(0), gf, rtol=1e-10)
    if not whole_batch:
        return
    _, g_ref = jax.jit(tuning.value_and_grad(lambda zz: loss(tuning.constrain(zz, p), keys, xs), "forward"))(z)
    np.testing.assert_allclose(gf, np.asarray(ravel_pytree(g_ref)[0]), rtol=1e-8)


def test_auto_mode_takes_forward_for_few_gains_and_reverse_beyond():
    assert G.resolve_mode("auto", 4) == "forward" and G.resolve_mode("auto", G.AUTO_FORWARD_MAX_GAINS + 1) == "reverse"
    assert G.resolve_mode("remat", 4) == "remat"
    with pytest.raises(ValueError, match="grad_mode"):
        G.resolve_mode("backward", 4)


# ----------------------------------------------------------------------------- alignment checks
def test_a_misaligned_surrogate_is_refused_and_a_misaligned_curriculum_stage_dropped():
    p = _params()
    z0 = _z0(p)
    off = np.array([0.6, -0.4, 0.8, 0.5])
    cfg = S.SearchConfig(seeds=1, validation_seeds=1, restarts=1, budget_s=None, max_iters=4)
    # the surrogate's minimum lies on the other side of the start: its gradient points away
    eng = S.Engine(_bowl_loss(z0 + off), p, lambda K: None, 100, GAINS, cfg, gradient_loss=_bowl_loss(z0 - off))
    with pytest.raises(ValueError, match=r"surrogate.*cosine -1\.000.*min_alignment = 0\.8"):
        S.gradient(eng)
    # a surrogate nearly along the exact gradient passes (cosine ≥ 0.8)
    eng = S.Engine(_bowl_loss(z0 + off), p, lambda K: None, 100, GAINS, cfg, gradient_loss=_bowl_loss(z0 + 1.1 * off))
    g = S.gradient(eng)
    assert g.planned["alignment"][0]["kept"] and g.planned["alignment"][0]["cosine"] > 0.99

    # a curriculum stage whose (short-horizon) minimum lies elsewhere is dropped, the full horizon kept
    def by_horizon(params, keys, xs, checkpoint=False):
        z = _zs(params)
        t = jnp.where(xs == 100, jnp.asarray(z0 + off, z.dtype), jnp.asarray(z0 - off, z.dtype))
        return jnp.sum((z - t) ** 2)

    cfg = dataclasses.replace(cfg, curriculum=(40,))
    g = S.gradient(S.Engine(by_horizon, p, lambda K: jnp.asarray(K), 100, GAINS, cfg))
    assert g.planned["alignment"] == [{"horizon": 40, "surrogate": False, "cosine": pytest.approx(-1.0), "kept": False}]
    assert set(g.history["horizon"]) == {100} and [s["horizon"] for s in g.planned["segments"]] == [100]
    np.testing.assert_allclose(_zs(g.params), z0 + off, atol=1e-3)
    # the Adam rule keeps its former behaviour (no check)
    g = S.gradient(
        S.Engine(by_horizon, p, lambda K: jnp.asarray(K), 100, GAINS, dataclasses.replace(cfg, step_rule="adam"))
    )
    assert sorted(set(g.history["horizon"])) == [40, 100]


# ----------------------------------------------------------------------------- the noise-aware endgame
@dataclasses.dataclass(frozen=True)
class NoisyBowl:
    """Per seed ``J_i = ‖z − z*‖² + σ ξ_i · Σ_j (z_j − z*_j)``, ``ξ_i ~ N(0, 1)`` from key ``i``:
    the mean gradient is ``2 (z − z*)``, the per-seed noise ``σ ξ_i`` on every coordinate, so
    the SNR falls as the point nears ``z*``."""

    target: tuple
    sigma: float
    objective: Objective = Objective()

    def per_seed(self, params, keys, xs, *, checkpoint=False):
        z = _zs(params)
        t = jnp.asarray(self.target, z.dtype)
        xi = jax.vmap(lambda k: jax.random.normal(k, (), z.dtype))(keys)
        return jnp.sum((z - t) ** 2) + jnp.asarray(self.sigma, z.dtype) * xi * jnp.sum(z - t)

    def __call__(self, params, keys, xs, *, checkpoint=False):
        return self.objective.reduce(self.per_seed(params, keys, xs))


def test_the_seeds_per_step_grow_where_the_gradient_is_noise_and_not_where_it_is_signal():
    p = _params()
    z0 = _z0(p)
    off = np.array([0.6, -0.4, 0.8, 0.5])
    cfg = S.SearchConfig(seeds=8, validation_seeds=8, restarts=1, budget_s=None, max_iters=5, max_seed_factor=4)
    # at the minimum: the gradient is all noise (SNR ~ 1): the seeds double each step up to 4 × 8
    g = S.gradient(S.Engine(NoisyBowl(tuple(z0), 1.0), p, lambda K: None, 100, GAINS, cfg))
    assert g.history["seeds"] == [8, 16, 32, 32, 32]
    assert all(s < cfg.snr_min for s in g.history["snr_median"][:2])
    assert g.planned["seeds_per_iteration_final"] == 32
    assert g.rollouts == sum(g.history["seeds"]) * (1 + cfg.line_steps + 1) + 8
    # far from it with little noise: SNR ≫ 2, the seeds stay at 8
    g = S.gradient(
        S.Engine(NoisyBowl(tuple(z0 + off), 1e-3), p, lambda K: None, 100, GAINS, dataclasses.replace(cfg, max_iters=2))
    )
    assert g.history["seeds"] == [8, 8] and g.history["snr_median"][0] > 100


def test_snr_is_the_mean_over_its_standard_error():
    C = np.array([[1.0, 0.0, 2.0], [3.0, 0.0, 2.0]])
    s = G.snr(C)
    assert s[0] == pytest.approx(2.0 / (np.std([1.0, 3.0], ddof=1) / np.sqrt(2)))
    assert s[1] == 0.0 and s[2] == np.inf
    assert np.isnan(G.snr(C[:1])).all()


# ----------------------------------------------------------------------------- the hand-off to CMA-ES
def test_the_handoff_stops_the_gradient_at_its_noise_floor_and_cma_es_goes_on_from_there():
    pytest.importorskip("cma")
    p = _params()
    z0 = _z0(p)
    off = np.array([0.6, -0.4, 0.8, 0.5]) * 2.0
    cfg = S.SearchConfig(seeds=8, validation_seeds=8, restarts=1, budget_s=None, max_iters=20)
    eng = S.Engine(NoisyBowl(tuple(z0 + off), 0.5), p, lambda K: None, 100, GAINS, cfg)
    h = S.handoff(eng)
    ph = h.history["phase"]
    n_g = ph.count("gradient")
    assert ph == ["gradient"] * n_g + ["cmaes"] * (len(ph) - n_g) and 1 <= n_g <= 10  # ≤ ⌈0.5 · 20⌉ steps
    assert h.iterations == 20 and h.stopped == "max_iters"
    snrs = h.history["snr_median"][:n_g]
    seg = h.planned["handoff"]["segments"][0]
    # the gradient stopped at its first step below snr_min (near z*: the noise dominates), before its
    # share of the steps, without growing its seeds
    assert seg["noise"] and seg["steps"] == n_g < 10
    assert snrs[-1] < cfg.snr_min and all(s >= cfg.snr_min for s in snrs[:-1])
    assert h.history["seeds"][:n_g] == [8] * n_g
    # CMA-ES starts at the gradient's point with sigma0 = min(sigma0, max(handoff_sigma, last step))
    last = h.planned["handoff"]["last_step"]
    assert h.planned["handoff"]["cmaes"]["sigma0"] == pytest.approx(min(cfg.sigma0, max(cfg.handoff_sigma, last)))
    labels = h.trace["label"]
    assert any(lab.startswith("cmaes ") for lab in labels) and not labels[0].startswith("cmaes")
    assert np.all(np.diff(h.trace["wall_s"]) >= 0)  # one clock over both phases
    # the choice: never worse on validation than the gradient phase alone, and near the minimum
    g = S._line_gradient(S._with(eng, dataclasses.replace(cfg, max_iters=n_g)), stop_at_noise=True)
    assert h.validation_cost <= g.validation_cost + 1e-9
    assert np.linalg.norm(_zs(h.params) - (z0 + off)) < 0.3


def test_handoff_settings_are_validated():
    for name, bad in (("handoff_share", 0.0), ("handoff_share", 1.5), ("handoff_sigma", 0.0)):
        with pytest.raises(ValueError, match=name):
            S.SearchConfig(**{name: bad})
