"""``mfacjax tune``: results written, tuned gains load back into reproduce and demo, options checked."""

from __future__ import annotations

import json

import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.cli import main


@pytest.mark.slow
def test_tune_writes_results_that_load_back(tmp_path, capsys):
    """End to end (~1 min on a loaded 2-core machine, most of it compilation): slow, so that the default run stays
    within budget."""
    out = tmp_path / "t"
    rc = main(
        [
            "tune",
            "--scenario",
            "benchmark",
            "--budget",
            "2",
            "--seeds",
            "4",
            "--validation-seeds",
            "4",
            "--test-seeds",
            "8",
            "--horizon",
            "60",
            "--restarts",
            "2",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    data = json.loads((out / "tune.json").read_text())
    assert set(data["methods"]) == {"gradient", "random", "cmaes"}
    for e in (data["initial"], *data["methods"].values()):
        assert set(e) >= {"gains", "heldout_cost", "heldout_ci95", "harsh_cost", "harsh_failed"}
        lo, hi = e["heldout_ci95"]
        assert lo <= e["heldout_cost"] <= hi
    for m, e in data["methods"].items():
        assert abs(e["wall_s"] - 2.0) <= 0.2 and e["budget_s"] == 2.0, m
        assert len(e["paired_vs_initial_ci95"]) == 2 and len(e["paired_vs_best_ci95"]) == 2
        assert e["chosen_by"] and (m != "gradient" or e["chosen_by"].startswith("line search")), (m, e["chosen_by"])
    assert data["methods"][data["best"]]["paired_vs_best_ci95"] == [0.0, 0.0]
    # the validation seeds choose the winner, never the held-out ones
    assert data["best"] == min(data["methods"], key=lambda m: data["methods"][m]["validation_cost"])
    assert data["config"]["gains"] == ["controller.lam", "controller.rho.*", "controller.pg.mu", "controller.pg.eta"]
    assert "versions" in data["config"] and "command" in data["config"] and len(data["load_average"]["start"]) == 3
    for name in ("tune.npz", "tune_wallclock.png", "tune_gains.png", "tune_closed_loop.png", "gains.json"):
        assert (out / name).exists(), name
    # --replot redraws the wall-clock and closed-loop figures from tune.json alone
    for name in ("tune_wallclock.png", "tune_closed_loop.png"):
        (out / name).unlink()
    assert main(["tune", "--replot", str(out)]) == 0
    assert (out / "tune_wallclock.png").stat().st_size > 0 and (out / "tune_closed_loop.png").stat().st_size > 0
    from mfacjax.studies import GainsFile

    # gains.json: the best method's gains by dotted path, for the scenario and controller tuned
    g = GainsFile.read(out / "gains.json")
    best = data["methods"][data["best"]]["gains"]
    assert (g.scenario, g.controller) == ("benchmark", "ffdl")
    assert dict(g.gains)["controller.lam"] == pytest.approx(best["controller.lam"])
    assert dict(g.gains)["controller.rho.*"] == pytest.approx(best["controller.rho.*"])
    # ... and loads back into reproduce (a scenario of the same family): the recorded gains are these
    rep = tmp_path / "rep"
    assert (
        main(
            [
                "reproduce",
                "scenario1",
                "--seeds",
                "1",
                "--steps",
                "60",
                "--no-plot",
                "--gains",
                str(out / "gains.json"),
                "--out",
                str(rep),
            ]
        )
        == 0
    )
    ffdl = json.loads((rep / "scenario1.json").read_text())["schemes"]["ffdl"]["controller"]
    assert ffdl["lambda"] == pytest.approx(best["controller.lam"], rel=1e-6)
    assert ffdl["rho"] == pytest.approx([best["controller.rho.*"]] * 6, rel=1e-6)


@pytest.mark.slow
def test_lv2_pid_tunes_its_own_gains_and_writes_gains_json(tmp_path):
    """``tune --scenario lv2 --controller pid --steps 2``: the PID's kp, ki, kd of both loops by
    every method (~2 min: three compilations of the autopilot)."""
    out = tmp_path / "pid"
    assert (
        main(
            [
                "tune",
                "--scenario",
                "lv2",
                "--controller",
                "pid",
                "--steps",
                "2",
                "--horizon",
                "30",
                "--curriculum",
                "15",
                "--seeds",
                "2",
                "--validation-seeds",
                "2",
                "--test-seeds",
                "2",
                "--restarts",
                "2",
                "--popsize",
                "3",
                "--budget",
                "5",
                "--no-plot",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    data = json.loads((out / "tune.json").read_text())
    paths = [f"{loop}.controller.{g}" for loop in ("heading", "pitch") for g in ("kp", "ki", "kd")]
    assert data["controller"] == "pid" and data["config"]["gains"] == paths
    assert all(e["stopped"] == "max_iters" for e in data["methods"].values())
    from mfacjax.studies import GainsFile

    g = GainsFile.read(out / "gains.json")
    assert g.controller == "pid" and set(dict(g.gains)) == set(paths)


def test_lv2_tune_json_sets_the_autopilot_gains(tmp_path):
    from mfacjax import scenarios
    from mfacjax.studies import GainsFile, Overrides

    f = tmp_path / "tune.json"  # a tune.json of earlier versions is read as a gains file
    gains = {"heading.controller.lam": 0.33, "heading.controller.rho": [1.0, 0.034], "pitch.observer.omega0": 1.75}
    f.write_text(json.dumps({"scenario": "lv2", "tuned": {"controller": "ieso_ffdl", "gains": gains}}))
    ov = Overrides(gains=GainsFile.read(f))
    p = scenarios.get("lv2").build("ieso_ffdl", steps=2, dtype=jnp.float32).params
    q = ov.apply("ieso_ffdl", p)
    assert float(q["heading"].controller.lam) == pytest.approx(0.33)
    assert float(q["heading"].controller.rho[1]) == pytest.approx(0.034)
    assert float(q["pitch"].observer.omega0) == pytest.approx(1.75)
    assert ov.apply("pid", p) is p  # other variants keep their gains


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--paths", "controller.lambda"], "--paths: unknown parameter path 'controller.lambda'"),
        (["--risk", "cvar:1.5"], "alpha"),
        (["--lr", "0"], "--lr must be a finite number > 0"),
        (["--steps", "0"], "--iterations must be an integer >= 1"),  # --steps: the same flag
        (["--iterations", "0"], "--iterations must be an integer >= 1"),
        (["--truncate", "0"], "--truncate must be an integer >= 1"),
        (["--scenario", "lv2", "--robust"], "--robust: scenario 'lv2' declares no robust training distribution"),
        (
            ["--method", "gradient,adam"],
            "--method must be a comma-separated list of distinct names from gradient, random, cmaes",
        ),
        (["--budget", "0"], "--budget must be a finite number > 0"),
        (["--curriculum", "3000,1500"], "--curriculum must be increasing horizons"),
        (["--resume"], "--resume: the equal-budget methods keep no checkpoint"),
    ],
)
def test_bad_options_are_named(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit):
        main(["tune", "--scenario", "benchmark", "--out", str(tmp_path), *argv])
    assert message in capsys.readouterr().err


def test_cmaes_without_pycma_names_the_extra(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "cma", None)
    with pytest.raises(SystemExit):
        main(["tune", "--scenario", "benchmark", "--method", "cmaes", "--out", str(tmp_path)])
    assert "pip install 'mfacjax[tuning]'" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # without cmaes in the list, pycma is not needed (the parser stops at --budget)
        main(
            ["tune", "--scenario", "benchmark", "--method", "gradient,random", "--budget", "-1", "--out", str(tmp_path)]
        )
    assert "--budget must be" in capsys.readouterr().err


def test_robust_and_truncated_scenarios_change_training_only():
    """--robust widens the training distribution only (held-out loss unchanged); --truncate cuts
    the gradient, not the loss (same value at the same gains and keys)."""
    from mfacjax import tuning
    from mfacjax import scenarios
    from mfacjax.studies.tune import problem

    plain = problem("benchmark", horizon=40)
    robust = problem("benchmark", horizon=40, robust=True)
    cut = problem("benchmark", horizon=40, truncate=10)
    assert plain.training is plain.loss and robust.loss == plain.loss
    assert robust.training.perturbation.paths == scenarios.get("benchmark").tuning.robust_perturbation
    assert "training_distribution" in robust.description and "gradient_truncation" in cut.description
    keys = tuning.train_keys(0, 0, 4)
    v_plain = float(plain.loss(plain.params, keys, plain.xs))
    assert float(cut.loss(cut.params, keys, cut.xs)) == v_plain
    assert float(robust.training(robust.params, keys, robust.xs)) != v_plain
    with pytest.raises(ValueError, match="scenario 'lv2' declares no robust_perturbation"):
        problem("lv2", robust=True)


def test_replot_refuses_a_folder_without_a_run_or_a_changed_problem(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["tune", "--replot", str(tmp_path)])
    assert "no tune.json" in capsys.readouterr().err
    cfg = {
        "command": "mfacjax tune --scenario lv2 --set vehicle.jump.rudder=0.5",
        "scenario": {"settings": [], "steps": 10},
        "search": {"seed": 0},
    }
    (tmp_path / "tune.json").write_text(json.dumps({"config": cfg, "scenario": "lv2", "controller": "pid"}))
    with pytest.raises(SystemExit):  # a record without its problem cannot be rebuilt (no command line is parsed)
        main(["tune", "--replot", str(tmp_path)])
    assert "records no problem (config.problem" in capsys.readouterr().err
    cfg["problem"] = {"scenario": "lv2"}
    (tmp_path / "tune.json").write_text(json.dumps({"config": cfg, "scenario": "lv2", "controller": "pid"}))
    with pytest.raises(SystemExit):
        main(["tune", "--replot", str(tmp_path)])
    assert "not a complete tuning record" in capsys.readouterr().err


def test_confidence_interval_of_the_mean_is_student_t():
    from mfacjax.studies.tune import _ci95

    lo, hi = _ci95(np.array([1.0, 2.0, 3.0, 4.0, 5.0]))  # mean 3, s = 1.5811, t(0.975, 4) = 2.7764
    assert (lo, hi) == pytest.approx((3.0 - 1.9632, 3.0 + 1.9632), abs=1e-4)
    assert _ci95(np.array([2.0])) == [2.0, 2.0]


@pytest.mark.parametrize("argv, budget", [
    ([], (30.0, None)),  # the scenario's seconds, no cap: as before
    (["--budget", "5"], (5.0, None)),
    (["--iterations", "3"], (None, 3)),  # an iteration budget alone: no wall-clock limit
    (["--steps", "3"], (None, 3)),
    (["--budget", "5", "--iterations", "3"], (5.0, 3)),
])
def test_the_budget_options_make_the_search_config(tmp_path, monkeypatch, argv, budget):
    from mfacjax.studies import tune as T

    from mfacjax.studies.result import StudyResult

    seen = {}

    def run(prob, gains, config, methods, **kw):  # the study returns its result; the command saves it
        seen["config"] = config
        return StudyResult("tune", {})

    monkeypatch.setattr(T, "run", run)
    assert main(["tune", "--scenario", "benchmark", "--horizon", "20", "--no-plot", "--out", str(tmp_path), *argv]) == 0
    assert (seen["config"].budget_s, seen["config"].max_iters) == budget


def test_the_wallclock_figure_draws_the_best_so_far_beside_the_current_point():
    from mfacjax.figures import tuning as F

    cost = [5.0, 3.0, 4.0, 2.5, 6.0, 2.0]  # the current point rises at a restart and a curriculum switch
    e = {"trace": {"wall_s": [0.0, 1.0, 2.0, 3.0, 4.0, 5.0], "validation_cost": cost}, "heldout_cost": 2.1,
         "heldout_ci95": [2.0, 2.2], "wall_s": 5.0, "budget_s": None, "max_iters": 6}
    from mfacjax.studies.tune import _budget

    summary = {"initial": {"heldout_cost": 5.0, "heldout_ci95": [4.8, 5.2]}, "methods": {"gradient": e},
               "config": {"search": {"budget_s": None, "max_iters": 6}}}
    fig = F.wallclock(summary, budget=_budget(summary))
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    best = lines["gradient: best so far (validation cost of the sampled points)"].get_ydata()
    assert list(best) == [5.0, 3.0, 3.0, 2.5, 2.5, 2.0] and np.all(np.diff(best) <= 0)
    assert list(lines["gradient: validation cost of its current point"].get_ydata()) == cost
    assert lines["gradient: best so far (validation cost of the sampled points)"].get_alpha() in (None, 1.0)
    assert "6 iterations" in fig.axes[0].get_title()
    assert list(F.best_so_far([np.nan, 4.0, np.nan, 3.0])[1:]) == [4.0, 4.0, 3.0]


def test_the_cli_offers_every_gradient_mode():
    from mfacjax.cli import tune as cli_tune
    from mfacjax.tuning import gradients

    assert cli_tune.GRAD_MODES == gradients.GRAD_MODES


def test_method_help_names_every_method_of_the_table():
    """The --method help is written out (no JAX at parse time); it must name the table's methods."""
    from mfacjax.cli import build_parser
    from mfacjax.tuning import search as S

    p = build_parser(["tune"])
    sub = next(a for a in p._subparsers._group_actions[0].choices["tune"]._actions if a.dest == "method")
    assert sub.default is None and ", ".join(S.METHODS) in sub.help
    assert f"default: {', '.join(S.DEFAULT_METHODS)})" in sub.help


@pytest.mark.slow  # 13-40 s, one Lv.2 or tuner compile: `make test-slow` (default run under 10 min, 2 cores)
def test_replot_rebuilds_the_problem_from_the_record_with_its_settings(tmp_path):
    """A run made with --set replots (the problem is rebuilt from config.problem, no command line
    parsed): the rebuilt starting point carries the --set value; tune.json is written once."""
    from mfacjax import tree
    from mfacjax.studies import tune as T
    from mfacjax.studies.result import StudyResult

    out = tmp_path / "t"
    assert main(["tune", "--scenario", "benchmark", "--method", "random", "--iterations", "1", "--seeds", "2",
                 "--validation-seeds", "2", "--test-seeds", "4", "--horizon", "40", "--popsize", "2",
                 "--set", "controller.pg.mu=0.5", "--out", str(out)]) == 0
    saved = StudyResult.load(out)  # the folder holds tune.json and gains.json: the study's is found
    assert isinstance(saved.record, T.TuneRecord) and isinstance(saved.data, T.TuneArrays)
    spec = T.ProblemSpec.from_json(saved.summary["config"]["problem"])
    assert spec.settings == ((None, "controller.pg.mu", 0.5),) and spec.horizon == 40 and spec.scenario == "benchmark"
    assert float(tree.get(T.rebuild(spec).params, "controller.pg.mu")) == 0.5
    (out / "tune_closed_loop.png").unlink()
    assert main(["tune", "--replot", str(out)]) == 0
    assert (out / "tune_closed_loop.png").stat().st_size > 0
    assert T.table(saved.record) == T.table(saved.summary)  # the printed table from the record or the mapping
