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
    for name in ("tune.npz", "tune_loss.png", "tune_gains.png", "tune_closed_loop.png", "tune_checkpoint.npz"):
        assert (out / name).exists(), name
    from mfacjax.studies import Gains

    g = Gains.from_json(out / "tune.json")
    assert g.lam == pytest.approx(data["tuned"]["gains"]["controller.lam"]) and g.rho == pytest.approx(data["tuned"]["gains"]["controller.rho.*"])
    # --resume of a finished run ends where it is, with the same gains
    assert main(["tune", "--scenario", "benchmark", "--steps", "2", "--seeds", "4", "--test-seeds", "4", "--horizon", "60",
                 "--checkpoint-every", "1", "--out", str(out), "--resume"]) == 0
    assert json.loads((out / "tune.json").read_text())["tuned"]["gains"] == data["tuned"]["gains"]


def test_lv2_tune_json_sets_the_autopilot_gains(tmp_path):
    from mfacjax.guidance import LV2_WAYPOINTS, waypoints
    from mfacjax.loops.autopilot import autopilot
    from mfacjax.tune_study import apply_gains

    f = tmp_path / "tune.json"
    gains = {"heading.controller.lam": 0.33, "heading.controller.rho": [1.0, 0.034], "pitch.observer.omega0": 1.75}
    f.write_text(json.dumps({"scenario": "lv2", "tuned": {"controller": "ieso_ffdl", "gains": gains}}))
    loop = autopilot("ieso_ffdl")
    p = loop.params(waypoints(LV2_WAYPOINTS), dtype=jnp.float32)
    q = apply_gains(p, "ieso_ffdl", f)
    assert float(q["heading"].controller.lam) == pytest.approx(0.33)
    assert float(q["heading"].controller.rho[1]) == pytest.approx(0.034)
    assert float(q["pitch"].observer.omega0) == pytest.approx(1.75)
    assert apply_gains(p, "pid", f) is p  # other variants keep their gains


@pytest.mark.parametrize("argv, message", [
    (["--gains", "controller.lambda"], "--gains: unknown gain path 'controller.lambda'"),
    (["--risk", "cvar:1.5"], "alpha"),
    (["--lr", "0"], "--lr must be a finite number > 0"),
    (["--steps", "0"], "--steps must be an integer >= 1"),
    (["--truncate", "0"], "--truncate must be an integer >= 1"),
    (["--scenario", "lv2", "--robust"], "--robust applies to the benchmark scenario only"),
    (["--scenario", "lv2", "--truncate", "50"], "--truncate applies to the benchmark scenario only"),
])
def test_bad_options_are_named(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit):
        main(["tune", "--scenario", "benchmark", "--out", str(tmp_path), *argv])
    assert message in capsys.readouterr().err


def test_robust_and_truncated_scenarios_change_training_only():
    """--robust widens the training distribution only (held-out loss unchanged); --truncate cuts
    the gradient, not the loss (same value at the same gains and keys)."""
    from mfacjax import tuning
    from mfacjax.tune_study import ROBUST_TRAINING, scenario

    plain = scenario("benchmark", horizon=40)
    robust = scenario("benchmark", horizon=40, robust=True)
    cut = scenario("benchmark", horizon=40, truncate=10)
    assert plain.training is plain.loss and robust.loss == plain.loss
    assert robust.training.perturbation.paths == ROBUST_TRAINING
    assert "training_distribution" in robust.description and "gradient_truncation" in cut.description
    keys = tuning.train_keys(0, 0, 4)
    v_plain = float(plain.loss(plain.params, keys, plain.xs))
    assert float(cut.loss(cut.params, keys, cut.xs)) == v_plain
    assert float(robust.training(robust.params, keys, robust.xs)) != v_plain
    with pytest.raises(ValueError, match="benchmark scenario only"):
        scenario("lv2", robust=True)
