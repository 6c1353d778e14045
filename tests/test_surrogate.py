"""The training surrogates (mfacjax.smooth, Limits.softness, mfacjax.tuning.surrogate): exact at
the final temperature, a gradient where the hard limit has none, the schedule, the API."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import tuning
from mfacjax.controllers import ffdl, limits
from mfacjax.controllers.mimo import MIMOMFAC
from mfacjax.loops import siso
from mfacjax.plants import PaperBenchmark
from mfacjax.references import paper_reference
from mfacjax.sim import SaveAt, seed_keys, simulate
from mfacjax.smooth import soft_clip
from mfacjax.studies.settings import set_value
from mfacjax.tuning import MonteCarloLoss, Objective, surrogate
from mfacjax.tuning.objectives import Barrier

INF = math.inf


# ----------------------------------------------------------------------------- soft_clip
def test_soft_clip_is_the_exact_clip_at_zero_and_with_infinite_limits():
    x = jnp.linspace(-3.0, 3.0, 61)
    for lo, hi in ((-1.0, 2.0), (-INF, INF), (-INF, 0.5), (-0.5, INF)):
        np.testing.assert_array_equal(np.asarray(soft_clip(x, lo, hi, 0.0)), np.asarray(jnp.clip(x, lo, hi)))
    # an infinite side is exact whatever the softness (no finite width to soften over)
    for lo, hi in ((-INF, INF), (-INF, 0.5), (-0.5, INF)):
        np.testing.assert_array_equal(np.asarray(soft_clip(x, lo, hi, 0.3)), np.asarray(jnp.clip(x, lo, hi)))


def test_soft_clip_stays_inside_is_increasing_and_within_s_log2():
    x = jnp.linspace(-4.0, 5.0, 2001, dtype=jnp.float64) if jax.config.jax_enable_x64 else jnp.linspace(-4.0, 5.0, 2001)
    lo, hi, tau = -1.0, 2.0, 0.2
    y = np.asarray(soft_clip(x, lo, hi, tau))
    s = tau * (hi - lo) / 2
    assert np.all(y > lo) and np.all(y < hi)
    assert np.all(np.diff(y) > 0)
    dev = np.abs(y - np.clip(np.asarray(x), lo, hi))
    assert dev.max() <= s * math.log(2) * (1 + 1e-5) and dev.max() >= 0.9 * s * math.log(2)
    # far inside the limits it is the identity up to exp(-d/s)
    mid = np.abs(np.asarray(x) - 0.5) < 0.1
    assert dev[mid].max() < 2 * s * math.exp(-1.4 / s)


def test_soft_clip_gradients_are_finite_on_both_branches_and_nonzero_when_saturated():
    def f(x, lo, hi, tau):
        return soft_clip(x, lo, hi, tau)

    g = jax.grad(f, argnums=(0, 1, 2, 3))
    for args in ((3.0, -1.0, 1.0, 0.0), (3.0, -INF, INF, 0.0), (3.0, -INF, INF, 0.5), (0.0, -1.0, 1.0, 0.0),
                 (3.0, -1.0, INF, 0.5), (3.0, -1.0, 1.0, 0.5)):
        assert all(np.isfinite(float(v)) for v in g(*args)), args
    assert float(g(3.0, -1.0, 1.0, 0.0)[0]) == 0.0          # the hard clip: no gradient when saturated
    assert float(g(3.0, -1.0, 1.0, 0.1)[0]) > 0.0           # the surrogate: one


# ----------------------------------------------------------------------------- Limits.softness
def test_limits_softness_is_validated_set_by_path_and_never_a_gain():
    with pytest.raises(ValueError, match="softness"):
        limits(-1.0, 1.0, 0.1, softness=-0.1, dtype=jnp.float32)
    with pytest.raises(ValueError, match="softness"):
        limits(-1.0, 1.0, 0.1, softness=INF, dtype=jnp.float32)
    c = ffdl(2, 2)
    loop = siso(PaperBenchmark(), c)
    p = loop.params(c.params(u_max=1.0))
    assert float(p.controller.limits.softness) == 0.0
    assert not any("softness" in tuning.path_name(q) for q in tuning.tunable_paths(p))
    assert "softness" not in " ".join(tuning.gain_paths(p).names)
    with pytest.raises(ValueError, match="no declared range"):
        tuning.unconstrain(p, ["controller.limits.softness"])
    q = set_value(p, "controller.limits.softness", 0.1)   # the --set path: allowed, a traced leaf
    assert float(q.controller.limits.softness) == pytest.approx(0.1)


def test_with_softness_reaches_every_limits_of_any_tree():
    c = ffdl(2, 2)
    lp = siso(PaperBenchmark(), c).params(c.params(u_max=1.0))
    m = MIMOMFAC(m=2)
    tree = {"a": lp, "b": [lp.controller, (m.params(dtype=jnp.float32),)], "c": 3.0}
    out = surrogate.with_softness(tree, 0.25)
    leaves = surrogate.softness_leaves(out)
    assert len(leaves) == 3 and all(np.all(np.asarray(v) == 0.25) for v in leaves)
    assert np.shape(leaves[2]) == (2,)                     # the MIMO controller's per-channel limits
    assert out["c"] == 3.0 and jax.tree.structure(out) == jax.tree.structure(tree)
    # traced tau
    f = jax.jit(lambda t: surrogate.softness_leaves(surrogate.with_softness(tree, t))[0])
    assert float(f(0.5)) == 0.5


# ----------------------------------------------------------------------------- schedule
@pytest.mark.parametrize("kind", ["geometric", "linear"])
def test_anneal_starts_at_start_and_ends_exactly_at_zero(kind):
    a = surrogate.Anneal(0.3, kind, final_fraction=0.25, end_ratio=0.01)
    taus = np.asarray(jax.vmap(lambda s: a(s, 100))(jnp.arange(100)))
    assert taus[0] == pytest.approx(0.3)
    assert np.all(np.diff(taus[:75]) < 0) and np.all(taus[:75] > 0)
    assert np.all(taus[75:] == 0.0)                         # the last quarter: the exact loop
    if kind == "geometric":
        assert taus[74] == pytest.approx(0.3 * 0.01 ** (74 / 75), rel=1e-5)
    for bad in (dict(start=-1.0), dict(kind="cosine"), dict(final_fraction=1.5), dict(end_ratio=0.0)):
        with pytest.raises(ValueError, match=next(iter(bad))):
            surrogate.Anneal(**{"start": 0.3, **bad})


# ----------------------------------------------------------------------------- loops
def _saturated_siso(du_max: float = 1e-4):
    # a rate limit far below what the law asks for: u(k) = u(k−1) ± du_max at every step after the first
    c = ffdl(2, 2)
    loop = siso(PaperBenchmark(), c, y_bound=1e3)
    p = loop.params(c.params(lam=1.0, rho=0.6, mu=1.0, eta=1.0, du_max=du_max))
    xs = loop.inputs(jnp.asarray(paper_reference(120)))
    return loop, p, xs


@pytest.mark.slow  # 13-40 s, one Lv.2 or tuner compile: `make test-slow` (default run under 10 min, 2 cores)
def test_siso_surrogate_is_exact_at_final_temperature_and_has_a_gradient_where_the_clip_has_none():
    loop, p, xs = _saturated_siso()
    keys = seed_keys(0, 2)
    loss = MonteCarloLoss(loop, Objective((("ise", 1.0),)))
    run = jax.jit(lambda pp: simulate(loop, pp, keys, xs, save=SaveAt(fn=lambda o: o.du)))
    exact = run(p)
    at0 = run(surrogate.training_params(p, 0.0))
    np.testing.assert_array_equal(np.asarray(at0.trajectory), np.asarray(exact.trajectory))
    # tolerance of a near-final temperature: 1e-3 relative on the cost
    J = jax.jit(lambda pp: loss(pp, keys, xs))
    J0 = float(J(p))
    assert float(J(surrogate.training_params(p, 1e-4))) == pytest.approx(J0, rel=1e-3)
    du = np.asarray(exact.trajectory)
    assert np.all(np.isclose(np.abs(du[:, 1:]), 1e-4))     # the input sits on its rate limit

    def cost(lam, tau):
        return loss(surrogate.with_softness(tuning.set(p, "controller.lam", lam), tau), keys, xs)

    g = jax.jit(jax.grad(cost))
    g_exact, g_soft = float(g(p.controller.lam, 0.0)), float(g(p.controller.lam, 0.3))
    assert g_exact == 0.0 or abs(g_exact) < 1e-12 * abs(g_soft)
    assert np.isfinite(g_soft) and abs(g_soft) > 0.0


@pytest.mark.slow  # ~10–30 s: one compilation of the autopilot
def test_lv2_surrogate_is_exact_at_final_temperature_short_horizon():
    from mfacjax.studies.tune import problem

    sc = problem("lv2", horizon=120)
    keys = tuning.train_keys(0, 0, 2)
    f = jax.jit(lambda pp: sc.loss.per_seed(pp, keys, sc.xs))
    exact = np.asarray(f(sc.params))
    np.testing.assert_array_equal(np.asarray(f(surrogate.training_params(sc.params, 0.0))), exact)
    np.testing.assert_allclose(np.asarray(f(surrogate.training_params(sc.params, 1e-4))), exact, rtol=1e-3)
    hot = np.asarray(f(surrogate.training_params(sc.params, 0.3)))
    assert np.all(np.abs(hot - exact) > 1e-3 * np.abs(exact))   # the temperature does act on the loop
    # the schedule's last step is the exact loop
    a = surrogate.Anneal(0.3, "geometric", final_fraction=0.2)
    np.testing.assert_array_equal(np.asarray(f(surrogate.training_params(sc.params, a(9, 10)))), exact)


def test_corridor_is_relaxed_while_hot_and_the_barrier_is_smooth():
    from mfacjax.loops.autopilot import SafetyParams

    saf = SafetyParams(*(jnp.asarray(v) for v in (-0.5, 60.0, 50.0, 1.0)))
    p = {"safety": saf, "x": 1}
    assert float(surrogate.relax_corridor(p, 0.1)["safety"].corridor) == INF
    assert float(surrogate.relax_corridor(p, 0.0)["safety"].corridor) == 50.0
    obj = surrogate.training_objective(Objective((("ise", 1.0),), fail_cost=2.0), p, width=5.0)
    (b,) = obj.barriers
    assert (b.metric, b.limit, b.width, b.weight) == ("cross_track_max_abs_e", 50.0, 5.0, 0.4)
    m = {"ise": jnp.asarray([1.0, 1.0, 1.0]), "cross_track_max_abs_e": jnp.asarray([10.0, 50.0, 70.0])}
    c = np.asarray(obj.raw(m))
    np.testing.assert_allclose(
        c - 1.0,
        [0.4 * 5 * math.log1p(math.exp(-8.0)), 0.4 * 5 * math.log(2), 0.4 * 5 * math.log1p(math.exp(4.0))],
        rtol=1e-5,
    )
    gm = jax.grad(lambda v: jnp.sum(obj.raw({**m, "cross_track_max_abs_e": v})))(m["cross_track_max_abs_e"])
    assert np.all(np.asarray(gm) > 0) and float(gm[2]) == pytest.approx(0.4 / (1 + math.exp(-4.0)), rel=1e-5)
    # a loop without a corridor: the objective and params unchanged
    base = Objective()
    assert surrogate.training_objective(base, {"x": 1}) is base and surrogate.relax_corridor({"x": 1}, 1.0) == {"x": 1}
    with pytest.raises(ValueError, match="width"):
        Barrier("m", 1.0, 0.0)
