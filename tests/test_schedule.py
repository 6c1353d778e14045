"""Gain schedules (:mod:`mfacjax.loops.schedule`): interpolation, N = 1 bit for bit the constant
loop, knot gradients against finite differences, ``--schedule`` through gains.json, refusals."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import scenarios, tuning
from mfacjax.cli import main
from mfacjax.loops.schedule import Scheduled, Variable, interpolate, knot_grid, schedule, time_variable, variable_of
from mfacjax.sim import simulate
from mfacjax.studies import tune as T
from mfacjax.studies.settings import GainsFile, Overrides, write_gains


def _benchmark(K: int, dtype=jnp.float64):
    sc = scenarios.get("benchmark")
    loop, params, xs = sc.build(None, steps=K, dtype=dtype, variant=sc.tuning.variant)
    return sc, loop, params, xs


def _equal(a, b) -> bool:
    return all(bool(jnp.all(x == y)) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


# ----------------------------------------------------------------------------- interpolation
def test_interpolation_at_knots_between_and_clamped():
    vals = jnp.asarray([1.0, 3.0, 2.0, 6.0])  # knots at 0, 10, 20, 30
    at = lambda v: float(interpolate(vals, 0.0, 30.0, jnp.asarray(v, jnp.float64)))  # noqa: E731
    for x, y in zip(knot_grid(Variable("x", 0.0, 30.0), 4), [1.0, 3.0, 2.0, 6.0]):
        assert at(x) == y
    assert at(5.0) == pytest.approx(2.0)
    assert at(25.0) == pytest.approx(4.0)
    assert at(12.5) == pytest.approx(3.0 - 0.25)
    assert at(-7.0) == 1.0 and at(30.0) == 6.0 and at(99.0) == 6.0  # clamped at the ends
    # a leaf of shape (2,): each component interpolated
    two = jnp.asarray([[0.0, 10.0], [1.0, 20.0]])
    np.testing.assert_allclose(np.asarray(interpolate(two, 0.0, 1.0, jnp.asarray(0.5))), [0.5, 15.0])
    # one knot: the value itself, whatever v
    one = jnp.asarray([0.7])
    assert interpolate(one, 0.0, 1.0, jnp.asarray(123.0)) is not None
    assert float(interpolate(one, 0.0, 1.0, jnp.asarray(123.0))) == 0.7


def test_gain_paths_show_the_knots_under_the_gain_path():
    sc, loop, params, xs = _benchmark(50)
    s, p = schedule(loop, params, sc.tuning.gains, time_variable(50), 5)
    rows = {r.path: r for r in tuning.gain_paths(p)}
    assert len(rows["controller.lam"].value) == 5
    assert np.shape(tuning.get(p, "controller.lam")) == (5,)
    assert tuning.constraint(p, "controller.lam") == tuning.constraint(params, "controller.lam")
    z = tuning.unconstrain(p, ["controller.lam", "controller.rho.*"])
    assert z["controller.lam"].shape == (5,) and z["controller.rho.*"].shape == (5,)
    assert s.paths == ("controller.lam", "controller.rho", "controller.pg.mu", "controller.pg.eta")


# ----------------------------------------------------------------------------- N = 1
def test_one_knot_is_the_constant_gain_bit_for_bit_on_the_benchmark():
    sc, loop, params, xs = _benchmark(300, jnp.float32)
    keys = tuning.heldout_keys(0, 3, 1)
    r0 = simulate(loop, params, keys, xs)
    for var in (time_variable(300), Variable("y", -1.0, 1.0, "y_next", 0.0)):  # a time and an output-driven variable
        s, p = schedule(loop, params, sc.tuning.gains, var, 1)
        r1 = simulate(s, p, keys, xs)
        assert _equal(r0.trajectory, r1.trajectory)
        assert set(r0.metrics) == set(r1.metrics) and all(
            bool(jnp.all(r0.metrics[k] == r1.metrics[k])) for k in r0.metrics
        )
        assert bool(jnp.all(r0.status == r1.status)) and bool(jnp.all(r0.k_fail == r1.k_fail))


@pytest.mark.slow
def test_one_knot_is_the_constant_gain_bit_for_bit_on_the_autopilot():
    """~75 s on the loaded 2-core machine (the autopilot's compilation): slow."""
    sc = scenarios.get("lv2")
    K = 200
    loop, params, xs = sc.build("ieso_ffdl", steps=K, dtype=jnp.float32)
    keys = tuning.heldout_keys(0, 2, 1)
    r0 = simulate(loop, params, keys, xs)
    s, p = schedule(loop, params, sc.tuning.gains, variable_of(sc, "arc_length", K), 1)
    r1 = simulate(s, p, keys, xs)
    assert _equal(r0.trajectory, r1.trajectory)
    assert all(bool(jnp.all((r0.metrics[k] == r1.metrics[k]) | (jnp.isnan(r0.metrics[k]) & jnp.isnan(r1.metrics[k]))))
               for k in r0.metrics)
    assert bool(jnp.all(r0.status == r1.status))


def test_more_knots_change_the_run_only_where_the_gain_moves():
    """N = 4 knots all equal to the constant: the same run up to rounding; one knot moved: a different run."""
    sc, loop, params, xs = _benchmark(120)
    keys = tuning.heldout_keys(0, 2, 1)
    r0 = simulate(loop, params, keys, xs)
    s, p = schedule(loop, params, ("controller.lam",), time_variable(120), 4)
    r1 = simulate(s, p, keys, xs)
    np.testing.assert_allclose(np.asarray(r1.metrics["ise"]), np.asarray(r0.metrics["ise"]), rtol=1e-12)
    lam = tuning.get(p, "controller.lam")
    r2 = simulate(s, tuning.set(p, "controller.lam", lam.at[3].set(lam[3] * 3.0)), keys, xs)
    y0, y2 = np.asarray(r0.trajectory.y_next), np.asarray(r2.trajectory.y_next)
    assert np.array_equal(y2[:, :40], y0[:, :40])  # before k = 40 the gain is the first knots' (unchanged) ...
    assert not np.allclose(y2[:, 80:], y0[:, 80:])  # ... and moved after


# ----------------------------------------------------------------------------- gradients
def test_knot_gradients_are_finite_and_match_finite_differences():
    sc, loop, params, xs = _benchmark(60)
    s, p = schedule(loop, params, ("controller.lam", "controller.pg.mu"), time_variable(60), 3)
    p = tuning.set(p, "controller.lam", jnp.asarray([0.8, 1.2, 1.6]))
    keys = tuning.heldout_keys(0, 2, 1)

    @jax.jit
    def cost(q):
        return jnp.mean(simulate(s, q, keys, xs).metrics["ise"])

    g = jax.jit(jax.grad(cost))(p)
    for path in ("controller.lam", "controller.pg.mu"):
        gk = np.asarray(tuning.get(g, path))
        assert gk.shape == (3,) and np.all(np.isfinite(gk)) and np.all(gk != 0.0)
        base = tuning.get(p, path)
        for i in range(3):
            h = 1e-6 * float(base[i])
            up = float(cost(tuning.set(p, path, base.at[i].add(h))))
            dn = float(cost(tuning.set(p, path, base.at[i].add(-h))))
            assert gk[i] == pytest.approx((up - dn) / (2 * h), rel=1e-5, abs=1e-12), (path, i)


# ----------------------------------------------------------------------------- gains.json
def test_schedule_round_trips_through_gains_json(tmp_path):
    prob = T.problem("benchmark", horizon=80, dtype="float64")
    gains = T.default_paths(prob)
    sp = T.schedule_problem(prob, gains, 3, "time")
    assert isinstance(sp.loss.loop, Scheduled) and isinstance(sp.harsh_loss.loop, Scheduled)
    assert sp.schedule["knots"] == 3 and sp.description["schedule"]["variable"] == "time"
    p = tuning.set(sp.params, "controller.lam", jnp.asarray([0.5, 0.9, 1.7]))
    g = tuning.gains_of(p, gains)
    assert g["controller.lam"] == [0.5, 0.9, 1.7] and len(g["controller.rho.*"]) == 3
    f = write_gains(tmp_path / "gains.json", "benchmark", prob.controller, g, schedule=sp.schedule)
    data = json.loads(f.read_text())
    assert data["schedule"]["knots"] == 3 and data["gains"]["controller.lam"] == [0.5, 0.9, 1.7]
    gf = GainsFile.read(f)
    assert gf.schedule["variable"] == "time" and dict(gf.scheduled)["controller.lam"] == [0.5, 0.9, 1.7]
    sc = scenarios.get("benchmark")
    loop, params, xs = Overrides(gains=gf).build(
        sc, prob.controller, steps=80, dtype="float64", variant=sc.tuning.variant
    )
    assert isinstance(loop, Scheduled) and loop.record() == sp.schedule
    assert _equal(params, p)
    # read back by the tuning study (the starting point of a further run) and refused with --schedule again
    again = T.problem("benchmark", horizon=80, dtype="float64", overrides=Overrides(gains=gf))
    assert again.schedule == sp.schedule and _equal(again.params, p)
    with pytest.raises(ValueError, match="already scheduled"):
        T.schedule_problem(again, gains, 3)
    keys = tuning.heldout_keys(0, 2, 1)
    assert _equal(simulate(loop, params, keys, xs).metrics, simulate(sp.loss.loop, p, keys, xs).metrics)


def test_gains_file_with_bad_knots_is_refused(tmp_path):
    f = tmp_path / "g.json"
    rec = {"variable": "time", "knots": 3, "paths": ["controller.lam"], "variable_spec": {"range": [0.0, 79.0]}}
    f.write_text(
        json.dumps(
            {"scenario": "benchmark", "controller": "ffdl", "gains": {"controller.lam": [1.0, 2.0]}, "schedule": rec}
        )
    )
    with pytest.raises(ValueError, match="3 knots"):
        GainsFile.read(f)
    f.write_text(
        json.dumps(
            {
                "scenario": "benchmark",
                "controller": "ffdl",
                "gains": {"controller.lam": [1.0, 2.0, 3.0]},
                "schedule": {**rec, "variable": "speed"},
            }
        )
    )
    gf = GainsFile.read(f)
    with pytest.raises(ValueError, match=r"schedule variable must be one of \['time'\]"):
        Overrides(gains=gf).check(scenarios.get("benchmark"), ("ffdl",), steps=80, dtype="float64")
    f.write_text(
        json.dumps(
            {
                "scenario": "benchmark",
                "controller": "ffdl",
                "gains": {"controller.lam": [1.0, -2.0, 3.0]},
                "schedule": rec,
            }
        )
    )
    with pytest.raises(ValueError, match="controller.lam"):  # outside (0, inf)
        Overrides(gains=GainsFile.read(f)).check(scenarios.get("benchmark"), ("ffdl",), steps=80, dtype="float64")


# ----------------------------------------------------------------------------- refusals
@pytest.mark.parametrize(
    "argv, message",
    [
        (["--schedule", "0"], "--schedule must be an integer >= 1"),
        (
            ["--schedule", "2", "--schedule-var", "speed"],
            "--schedule-var must be one of ['time'] for scenario 'benchmark', got 'speed'",
        ),
        (["--schedule-var", "time"], "--schedule-var needs --schedule N"),
    ],
)
def test_bad_schedule_options_are_named(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit):
        main(["tune", "--scenario", "benchmark", "--iterations", "1", "--out", str(tmp_path), *argv])
    assert message in capsys.readouterr().err


def test_lv2_provides_its_variables_and_knot_counts_are_checked():
    sc = scenarios.get("lv2")
    names = sorted(v for v in __import__("mfacjax.loops.schedule", fromlist=["variables"]).variables(sc, 4200))
    assert names == ["arc_length", "curvature", "speed", "time"]
    with pytest.raises(ValueError, match="--schedule-var must be one of"):
        variable_of(sc, "depth", 4200)
    with pytest.raises(ValueError, match="knots must be an integer >= 1"):
        Scheduled(object(), ("a",), time_variable(10), 0)


# ----------------------------------------------------------------------------- read back by the commands
def _scheduled_gains_file(tmp_path, scenario: str, horizon: int, knots: int, variable: str, path: str, factors):
    prob = T.problem(scenario, horizon=horizon, dtype="float32")
    gains = T.default_paths(prob)
    sp = T.schedule_problem(prob, gains, knots, variable)
    p = tuning.set(sp.params, path, tuning.get(sp.params, path) * jnp.asarray(factors, jnp.float32))
    g = tuning.gains_of(p, gains)
    return write_gains(tmp_path / "gains.json", scenario, prob.controller, g, schedule=sp.schedule), g[path]


def test_reproduce_and_the_python_api_run_a_scheduled_gains_file(tmp_path):
    """``mfacjax reproduce benchmark --gains`` (the Python API ``studies.run`` with
    ``Overrides(gains=GainsFile.read(...))`` underneath) runs the tuned controller's schedule and
    records its knots; the other controllers keep their constant gains."""
    f, lam = _scheduled_gains_file(tmp_path, "benchmark", 80, 3, "time", "controller.lam", [0.5, 0.9, 1.7])
    assert main(["reproduce", "benchmark", "--gains", str(f), "--steps", "80", "--seeds", "2", "--no-plot", "--no-npz",
                 "--out", str(tmp_path / "rep")]) == 0
    d = json.loads((tmp_path / "rep" / "benchmark.json").read_text())
    ffdl = d["schemes"]["ffdl"]["controller"]
    assert ffdl["name"].startswith("FFDL") and ffdl["lambda"] == pytest.approx(lam) and len(ffdl["rho"][0]) == 3
    assert np.ndim(d["schemes"]["cfdl"]["controller"]["lambda"]) == 0  # not the file's controller: constant


@pytest.mark.slow
def test_demo_runs_a_scheduled_gains_file(tmp_path):
    """``mfacjax demo --gains`` with an arc-length schedule of the Lv.2 autopilot (~60 s on the
    loaded 2-core machine: the autopilot's compilation): slow."""
    f, lam = _scheduled_gains_file(tmp_path, "lv2", 150, 3, "arc_length", "heading.controller.lam", [1.0, 1.5, 2.0])
    assert (
        main(
            [
                "demo",
                "--gains",
                str(f),
                "--steps",
                "150",
                "--allow-short",
                "--seeds",
                "2",
                "--trials",
                "1",
                "--controllers",
                "ieso_ffdl",
                "--no-plot",
                "--out",
                str(tmp_path / "demo"),
            ]
        )
        == 0
    )
    d = json.loads((tmp_path / "demo" / "lv2.json").read_text())
    s = json.dumps(d)
    assert json.dumps(lam)[1:-1] in s  # the knots of the file are the params that ran
