"""``mfacjax tune``: results written, tuned gains load back into reproduce and demo, options checked."""

from __future__ import annotations

import json

import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.cli import main


@pytest.mark.slow
def test_tune_writes_results_that_load_back(tmp_path, capsys):
    """End to end (~20 s, most of it compilation): slow, so that the default run stays within budget."""
    out = tmp_path / "t"
    rc = main(["tune", "--scenario", "benchmark", "--steps", "2", "--seeds", "4", "--test-seeds", "4", "--horizon", "60",
               "--checkpoint-every", "1", "--out", str(out)])
    assert rc == 0
    data = json.loads((out / "tune.json").read_text())
    for key in ("initial", "tuned", "random_search"):
        assert set(data[key]) >= {"gains", "heldout_cost", "train_cost", "harsh_cost"}
        assert np.isfinite(data[key]["heldout_cost"])
    assert data["config"]["gains"] == ["controller.lam", "controller.rho.*", "controller.pg.mu", "controller.pg.eta"]
    assert len(data["history"]["loss"]) == 2 and data["history"]["traces"] == 1
    assert data["random_search"]["candidates"] == data["budget"]["forward_equivalents"] >= 2
    assert "versions" in data["config"] and "command" in data["config"]
    for name in ("tune.npz", "tune_loss.png", "tune_gains.png", "tune_closed_loop.png", "gains.json"):
        assert (out / name).exists(), name
    from mfacjax.studies import GainsFile

    # gains.json: the best method's gains by dotted path, for the scenario and controller tuned
    g = GainsFile.read(out / "gains.json")
    best = data[data["best"]]["gains"]
    assert (g.scenario, g.controller) == ("benchmark", "ffdl")
    assert dict(g.gains)["controller.lam"] == pytest.approx(best["controller.lam"])
    assert dict(g.gains)["controller.rho.*"] == pytest.approx(best["controller.rho.*"])
    # ... and loads back into reproduce (a scenario of the same family): the recorded gains are these
    rep = tmp_path / "rep"
    assert main(["reproduce", "scenario1", "--seeds", "1", "--steps", "60", "--no-plot", "--gains", str(out / "gains.json"),
                 "--out", str(rep)]) == 0
    ffdl = json.loads((rep / "scenario1.json").read_text())["schemes"]["ffdl"]["controller"]
    assert ffdl["lambda"] == pytest.approx(best["controller.lam"], rel=1e-6)
    assert ffdl["rho"] == pytest.approx([best["controller.rho.*"]] * 6, rel=1e-6)
    # the run is complete: its checkpoint is removed, so there is nothing to --resume
    assert not (out / "tune_checkpoint.npz").exists()
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main(["tune", "--scenario", "benchmark", "--steps", "2", "--seeds", "4", "--test-seeds", "4", "--horizon", "60",
              "--checkpoint-every", "1", "--out", str(out), "--resume"])
    assert "--resume: no checkpoint" in capsys.readouterr().err
    assert json.loads((out / "tune.json").read_text())["tuned"]["gains"] == data["tuned"]["gains"]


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


@pytest.mark.parametrize("argv, message", [
    (["--paths", "controller.lambda"], "--paths: unknown gain path 'controller.lambda'"),
    (["--risk", "cvar:1.5"], "alpha"),
    (["--lr", "0"], "--lr must be a finite number > 0"),
    (["--steps", "0"], "--steps must be an integer >= 1"),
    (["--truncate", "0"], "--truncate must be an integer >= 1"),
    (["--scenario", "lv2", "--robust"], "--robust: scenario 'lv2' declares no robust training distribution"),
])
def test_bad_options_are_named(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit):
        main(["tune", "--scenario", "benchmark", "--out", str(tmp_path), *argv])
    assert message in capsys.readouterr().err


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
