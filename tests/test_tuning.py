"""mfacjax.tuning: gains by path, declared ranges, an optax loop that compiles once."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from mfacjax import constraints as C
from mfacjax import tuning
from mfacjax.controllers import ffdl
from mfacjax.environment import Environment
from mfacjax.loops import siso
from mfacjax.observers import ieso
from mfacjax.plants import PaperBenchmark
from mfacjax.references import paper_reference
from mfacjax.sim import seed_keys

PATHS = [("controller", "lam"), ("controller", "rho"), ("controller", "pg", "mu"), ("controller", "pg", "eta"),
         ("observer", "omega0"), ("observer", "gamma")]


def _loop():
    c = ffdl(1, 1)
    loop = siso(PaperBenchmark(), c, ieso(), Environment(noise=True))
    p = loop.params(c.params(lam=2.0, rho=0.3), observer=ieso().params(omega0=0.4), env=loop.env.params(noise_std=1e-3))
    return loop, p


def test_round_trip_and_ranges():
    _, p = _loop()
    z = tuning.unconstrain(p, PATHS)
    q = tuning.constrain(z, p)
    for path in PATHS:
        a, b = jax.tree.leaves(tuning.get(p, path)), jax.tree.leaves(tuning.get(q, path))
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-5, atol=2e-6)  # closed bounds: just inside
    # Any unconstrained value maps inside the declared interval.
    big = {k: jax.tree.map(lambda x: x + 40.0, v) for k, v in z.items()}
    small = {k: jax.tree.map(lambda x: x - 40.0, v) for k, v in z.items()}
    for zz in (big, small):
        r = tuning.constrain(zz, p)
        assert float(r.controller.lam) > 0 and float(r.controller.pg.mu) > 0
        assert all(0 < float(x) <= 1 for x in r.controller.rho) and 0 < float(r.controller.pg.eta) <= 1
        assert 0 < float(r.observer.omega0) < 2.0 / float(r.observer.T)
        assert 0 <= float(r.observer.gamma) <= 1


def test_declared_ranges_come_from_the_params_types():
    _, p = _loop()
    assert tuning.constraint(p, ("observer", "omega0")).describe() == "(0, 2)"
    assert tuning.constraint(p, ("controller", "rho", 0)).describe() == "(0, 1]"
    assert tuning.constraint(p, ("observer", "gamma")).describe() == "[0, 1]"
    assert set(tuning.tunable_paths(p)) >= set(PATHS)


def test_tune_lowers_the_cost_and_compiles_once():
    loop, p = _loop()
    keys = seed_keys(0, 8)
    xs = loop.inputs(jnp.asarray(paper_reference(200)))
    traces = []
    base = tuning.monte_carlo_cost(loop, keys, xs, "rmse")

    def cost(q):
        traces.append(1)
        return base(q)

    res = tuning.tune(cost, p, PATHS[:4], optimizer=optax.adam(0.1), steps=8)
    assert len(traces) == 2
    assert res.history.shape == (9,) and np.all(np.isfinite(res.history))
    assert res.history[-1] < 0.9 * res.history[0]
    assert res.gains["controller.rho"].shape == (9, 2)


def test_monte_carlo_cost_has_no_zero_gradient_failure_term():
    """Failed seeds contribute their pre-failure error (a gradient), not a constant count."""
    c = ffdl(1, 1)
    loop = siso(PaperBenchmark(), c, y_bound=0.45)
    xs = loop.inputs(jnp.asarray(paper_reference(150)))
    cost = tuning.monte_carlo_cost(loop, seed_keys(0, 2), xs, "ise")
    p = loop.params(c.params())
    v, g = jax.value_and_grad(cost)(p)
    assert math.isfinite(float(v)) and float(g.controller.lam) != 0.0


@pytest.mark.parametrize("bad", [("controller", "lambda"), ("observer", "omega"), ("plant", 3)])
def test_unknown_path_is_named(bad):
    _, p = _loop()
    with pytest.raises(ValueError, match="unknown parameter path"):
        tuning.unconstrain(p, [bad])


# ----------------------------------------------------------------------------- closed bounds
def _benchmark_params():
    """A real benchmark params tree: FFDL(3,3) with its defaults (η = 1, on its closed bound)."""
    c = ffdl(3, 3)
    loop = siso(PaperBenchmark(), c, None, Environment("sine", noise=True))
    p = loop.params(c.params(), env=loop.env.params(noise_std=1e-4, amplitude=0.05, period=60.0))
    return loop, p


def _eta(q):
    return q.controller.pg.eta


def test_a_gain_on_its_closed_bound_moves_inward_when_the_cost_asks():
    """Acceptance: a cost minimal at η = 0.5, started from the default η = 1 (closed bound of
    (0, 1]), moves η below 0.9 within 50 steps, through tune and through train (both modes)."""
    loop, p = _benchmark_params()
    assert float(_eta(p)) == 1.0
    res = tuning.tune(lambda q: (_eta(q) - 0.5) ** 2, p, ["controller.pg.eta"], steps=50)
    assert res.gains["controller.pg.eta"].min() < 0.9 and abs(res.gains["controller.pg.eta"][-1] - 0.5) < 0.1
    xs = loop.inputs(jnp.asarray(paper_reference(5)))

    def loss(q, keys, x, checkpoint=False):
        return (_eta(q) - 0.5) ** 2

    for mode in ("forward", "reverse"):
        tr = tuning.train(loss, p, xs, ["controller.pg.eta"], tuning.TrainConfig(steps=50, grad_mode=mode))
        assert tr.gains["controller.pg.eta"][-1] < 0.9, mode


def test_a_gain_pushed_outward_stays_on_its_closed_bound_and_warns():
    _, p = _benchmark_params()
    with pytest.warns(tuning.BoundWarning, match=r"'controller\.pg\.eta' ended at 1, on its closed upper bound 1 \(declared range \(0, 1\]\)"):
        res = tuning.tune(lambda q: -_eta(q), p, ["controller.pg.eta"], steps=20)
    assert np.all(res.gains["controller.pg.eta"] == 1.0)  # stays put (projected onto the bound)
    assert len(res.on_bound) == 1 and "controller.pg.eta" in res.on_bound[0]
    back = tuning.with_gains(p, {"controller.pg.eta": 0.7})
    with pytest.warns(tuning.BoundWarning, match="controller.pg.eta"):
        res = tuning.tune(lambda q: -_eta(q), back, ["controller.pg.eta"], steps=50)
    assert res.gains["controller.pg.eta"][-1] == 1.0  # returns to the bound
    loop, _ = _benchmark_params()
    with pytest.warns(tuning.BoundWarning, match=r"'controller\.pg\.eta' ended at 1"):
        tr = tuning.train(lambda q, keys, x, checkpoint=False: -_eta(q), p, loop.inputs(jnp.zeros(3)), "controller.pg.eta",
                          tuning.TrainConfig(steps=5))
    assert np.all(tr.gains["controller.pg.eta"] == 1.0)
    assert len(tr.on_bound) == 1 and "closed upper bound 1" in tr.on_bound[0]


def test_no_bound_warning_inside_the_range():
    _, p = _benchmark_params()
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", tuning.BoundWarning)
        tuning.tune(lambda q: (_eta(q) - 0.5) ** 2 + (q.controller.lam - 2.0) ** 2, p, ["controller.pg.eta", "controller.lam"], steps=30)


@pytest.mark.parametrize("interval", [
    C.Interval(0.0, 1.0, True, False), C.Interval(0.0, 1.0, False, True), C.Interval(-1.0, 3.0, False, False),
    C.Interval(0.5, math.inf, lo_open=False), C.Interval(-math.inf, 2.0, hi_open=False),
])
def test_closed_bound_maps_reach_the_bound_with_a_nonzero_slope(interval):
    from mfacjax.tuning import bounds

    lo, hi = interval.lo, interval.hi
    inside = [v for v in (-0.5, 0.0, 0.3, 0.5, 0.9, 1.0, 2.0, 2.9, 10.0)
              if (v > lo or (v == lo and not interval.lo_open)) and (v < hi or (v == hi and not interval.hi_open))]
    x = jnp.asarray(inside, jnp.float64)
    np.testing.assert_allclose(np.asarray(bounds.forward(interval, bounds.inverse(interval, x))), inside, rtol=1e-9, atol=1e-12)
    # every real maps inside; the canonical z of the closed bound has a non-zero derivative
    zs = jnp.linspace(-30.0, 30.0, 601, dtype=jnp.float64)
    xs = np.asarray(bounds.forward(interval, zs))
    assert np.all(xs >= lo) and np.all(xs <= hi)
    for b, closed in ((lo, not interval.lo_open), (hi, not interval.hi_open)):
        if closed and math.isfinite(b):
            z_b = bounds.inverse(interval, jnp.asarray(b, jnp.float64))
            assert float(bounds.forward(interval, z_b)) == b
            assert float(jax.grad(lambda z: bounds.forward(interval, z))(z_b)) != 0.0
            assert float(bounds.forward(interval, bounds.project(interval, z_b - 0.3))) == b or float(
                bounds.forward(interval, bounds.project(interval, z_b + 0.3))) == b  # a step across stops on it


def test_open_intervals_keep_the_declared_map():
    from mfacjax.tuning import bounds

    for c in (C.positive(), C.Interval(0.0, 2.0)):
        z = jnp.linspace(-5.0, 5.0, 11)
        assert np.array_equal(np.asarray(bounds.forward(c, z)), np.asarray(c.forward(z)))
        assert np.array_equal(np.asarray(bounds.project(c, z)), np.asarray(z))


def test_on_bound_reports_open_bounds_relative_to_the_width_or_the_start():
    from mfacjax.tuning import bounds

    assert bounds.on_bound(C.Interval(0.0, 2.0), np.float32(1.9995)) == [(0, "upper", False, 2.0)]
    assert bounds.on_bound(C.Interval(0.0, 2.0), np.float32(1.99)) == []
    assert bounds.on_bound(C.positive(), 5e-4, x0=1.0) == [(0, "lower", False, 0.0)]
    assert bounds.on_bound(C.positive(), 1e-5, x0=1e-5) == []  # a small gain that stayed where it was
    assert bounds.on_bound(C.unit(), np.asarray([0.3, 1.0], np.float32)) == [(1, "upper", True, 1.0)]


# ----------------------------------------------------------------------------- paths
def test_gain_paths_table_lists_dotted_paths_ranges_and_values_but_no_sample_period():
    loop, p = _loop()
    table = tuning.gain_paths(p)
    rows = {r.path: r for r in table}
    assert rows["controller.pg.mu"].range == "(0, inf)" and rows["controller.pg.eta"].range == "(0, 1]"
    assert rows["controller.rho"].value == pytest.approx([0.3, 0.3]) and rows["controller.lam"].value == 2.0
    assert "observer.T" not in rows and "observer.omega0" in rows
    text = repr(table)
    assert "controller.pg.mu" in text and "(0, 1]" in text and len(text) < 3000
    assert text.splitlines()[1].split()[:3] == ["path", "range", "value"]
    assert "<table>" in table._repr_html_() and "<code>observer.omega0</code>" in table._repr_html_()
    assert table.names == [tuning.path_name(q) for q in tuning.tunable_paths(p)]


def test_sample_periods_are_not_tunable():
    from mfacjax.controllers import PID

    _, p = _loop()
    assert all(q[-1] != "T" for q in tuning.tunable_paths(p))
    with pytest.raises(ValueError, match="'observer.T' is a sample period"):
        tuning.unconstrain(p, ["observer.T"])
    c = PID()
    assert "T" not in [q[-1] for q in tuning.tunable_paths(siso(PaperBenchmark(), c).params(c.params()))]


def test_dotted_strings_are_paths_everywhere_and_unknown_ones_list_close_matches():
    _, p = _loop()
    assert tuning.get(p, "controller.pg.mu") is tuning.get(p, ("controller", "pg", "mu"))
    assert tuning.constraint(p, "controller.rho.0").describe() == "(0, 1]"
    assert float(tuning.set(p, "controller.lam", jnp.float32(3.0)).controller.lam) == 3.0
    z1, z2 = tuning.unconstrain(p, ["controller.pg.mu"]), tuning.unconstrain(p, [("controller", "pg", "mu")])
    assert z1.keys() == z2.keys() and float(z1["controller.pg.mu"]) == float(z2["controller.pg.mu"])
    with pytest.raises(ValueError, match=r"unknown parameter path 'controller\.mu'.*did you mean 'controller\.pg\.mu'"):
        tuning.unconstrain(p, ["controller.mu"])
    with pytest.raises(ValueError, match=r"did you mean 'observer\.omega0'"):
        tuning.get(p, "observer.omega")


def test_a_single_dotted_string_is_one_gain_and_an_unset_limit_is_refused():
    _, p = _loop()
    assert list(tuning.unconstrain(p, "controller.pg.mu")) == ["controller.pg.mu"]
    with pytest.raises(ValueError, match="'controller.limits.du_max' has a non-finite value"):
        tuning.unconstrain(p, ["controller.limits.du_max"])
