"""benchmarks/own_plant_scenario.py: the tank of docs/own_plant.md as a ``mfacjax tune`` scenario
(the time-to-target runs of docs/tuning.md) is the page's problem: its five gains, 300 steps,
ISE, and the page's held-out cost of the shipped gains (4.149, float32, 256 seeds of base seed 0)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def test_the_tank_scenario_is_the_problem_of_docs_own_plant():
    from mfacjax import scenarios, tuning
    from mfacjax.studies import tune as T

    sc = scenarios.get("benchmarks.own_plant_scenario:tank")
    p = T.problem(sc)
    assert p.steps == 300 and p.controller == "ieso_ffdl"
    assert p.gains == ("controller.lam", "controller.rho.*", "controller.pg.mu", "controller.pg.eta", "observer.omega0")
    assert p.loss.objective.terms == (("ise", 1.0),) and p.loss.perturbation is None
    assert tuning.evaluate(p.loss, p.params, p.xs, tuning.heldout_keys(0, 256))["cost"] == pytest.approx(
        4.149, abs=5e-4
    )
    h = tuning.evaluate(p.harsh_loss, p.harsh_params, p.xs, tuning.heldout_keys(0, 16, 2))
    assert np.isfinite(h["cost"]) and h["cost"] > 0
