"""The accuracy budget of the AUV model (docs/vehicle.md): the default model against the reference
(RK4 at h = 0.01 s, lags integrated with the body, cross-flow integral exact; 64 equal-width wave
bands), float64.

* every manoeuvring-trial value of ``mfacjax maneuver`` (both presets) within 0.5 % of the
  reference values stored in ``benchmarks/results/accuracy_budget.json`` (written by
  ``python benchmarks/accuracy_budget.py``); the zig-zag (the most sensitive trial: its
  overshoots moved 0.9 % with the earlier 20-strip model) in the default run, all trials slow;
* the Lv.2 per-seed cross-track RMSE within 1 % of the reference on 64 seeds (slow: both run here,
  so the check does not depend on stored numbers of the autopilot);
* the budget can fail: a 4-strip cross-flow model leaves it.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))

import accuracy_budget as AB  # noqa: E402

from mfacjax.plants.auv import AUV  # noqa: E402
from mfacjax.plants.auv.vehicle import REFERENCE  # noqa: E402

STORED = json.load(open(os.path.join(ROOT, "benchmarks", "results", "accuracy_budget.json")))
REF_TRIALS = STORED["candidates"]["reference"]["trials"]


def _rel(values: dict, preset: str) -> dict:
    ref = {k: v for k, v in REF_TRIALS[preset].items() if k in values}
    assert set(ref) == set(values), "the trial produced other values than the stored reference"
    return AB.rel_errors(values, ref)


def test_stored_reference_is_the_reference_model():
    """The stored values were made with the reference configuration of the code."""
    stored = STORED["reference"]["vehicle"]
    for f in ("n_sub", "n_strips", "actuators", "munk"):
        assert stored[f] == getattr(REFERENCE, f), f
    assert STORED["trial_budget"] == AB.TRIAL_BUDGET and STORED["lv2_budget"] == AB.LV2_BUDGET


@pytest.mark.parametrize("preset", AB.PRESETS)
def test_zigzag_within_budget_of_reference(preset):
    err = _rel(AB.trial_values(preset, {}, kinds=("zigzag",)), preset)
    worst = max(err, key=err.get)
    assert err[worst] < AB.TRIAL_BUDGET, (worst, err[worst])


def test_budget_rejects_a_coarse_crossflow_model():
    """Four midpoint strips (instead of the exact integral) move the T-SEA I zig-zag overshoots by
    more than the budget: the check above can fail."""
    err = _rel(AB.trial_values("tsea1", dict(n_sub=1, n_strips=4), kinds=("zigzag",)), "tsea1")
    assert max(err.values()) > AB.TRIAL_BUDGET


@pytest.mark.slow
@pytest.mark.parametrize("preset", AB.PRESETS)
def test_every_trial_value_within_budget_of_reference(preset):
    err = _rel(AB.trial_values(preset, {}), preset)
    bad = {k: e for k, e in err.items() if not e < AB.TRIAL_BUDGET}
    assert not bad, bad


@pytest.mark.slow
def test_stored_reference_values_are_reproduced():
    """The reference model run now gives the stored reference values (REMUS 100)."""
    vals = AB.trial_values("remus100", {f: getattr(REFERENCE, f) for f in ("n_sub", "n_strips", "actuators")})
    err = _rel(vals, "remus100")
    assert max(err.values()) < 1e-9, max(err, key=err.get)


@pytest.mark.slow
def test_lv2_per_seed_cross_track_within_budget_of_reference():
    """64 seeds, whole mission, float64: the default model against the reference, both run here."""
    ref_cfg = {f: getattr(REFERENCE, f) for f in ("n_sub", "n_strips", "actuators")}
    ref_ocean = {f.name: getattr(AB.REFERENCE_OCEAN, f.name) for f in dataclasses.fields(AB.REFERENCE_OCEAN)}
    ref = AB.lv2_cross_track(ref_cfg, ref_ocean, 64)
    got = AB.lv2_cross_track({}, {}, 64)
    assert np.all(np.isfinite(ref)) and np.all(np.isfinite(got))
    err = np.abs(got - ref) / ref
    assert float(np.max(err)) < AB.LV2_BUDGET, (int(np.argmax(err)), float(np.max(err)))


def test_default_model_is_not_the_reference():
    """The default is the cheap model chosen against the budget, not the reference itself."""
    assert AUV().n_sub < REFERENCE.n_sub
