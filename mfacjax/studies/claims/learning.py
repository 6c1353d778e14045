"""Experiment E-A, claim C3: the IESO-MFAC learns from repeated iterations.

The Lv.2 mission repeated ``J`` trials per held-out key (the current's direction kept per key over
the trials, waves and noise new in each); the IESO-FFDL autopilot with its trial-to-trial
learning. Effect: the paired per-key difference of the cross-track RMSE between the last trial
and the first, ``e_J − e_1`` (negative: it learned). The per-trial curves of every arm are
drawn with their 95 % t-intervals.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mfacjax import stats
from mfacjax.scenarios import Scenario
from mfacjax.studies.claims.auv import metric_of, mission, tuned
from mfacjax.studies.claims.core import ClaimSpec, Outcome, SeedSets

EXPERIMENT = "E-A learning: Lv.2 mission repeated J trials per key, current direction kept per key, waves and noise new"
C3 = ClaimSpec("C3", "IESO-MFAC learns from repeated iterations (the tracking error falls over the trials)", EXPERIMENT,
               "held-out cross-track RMSE [m], last trial - first trial of IESO-FFDL with its iteration learning, paired per seed",
               "negative")
METRIC = "cross_track_rmse_m"


def run(sc: Scenario, seeds: SeedSets, *, tune: bool = True, cache: dict | None = None,
        arms: tuple[tuple[str, str, Any], ...] | None = None) -> list[Outcome]:
    """C3 on ``sc``; ``arms``: ``(name, controller, learner or None)`` — the first arm is the claim's
    (default: IESO-FFDL with the loop's own learner)."""
    cache = {} if cache is None else cache
    J = seeds.sizes.trials
    held = seeds.held_out()
    arms = arms or (("ieso_ffdl/ieso", "ieso_ffdl", None),)
    arrays: dict[str, np.ndarray] = {}
    rec, tuning = {}, {}
    first = None
    for name, ctrl, learner in arms:
        gains, trec = tuned(sc, ctrl, seeds, tune, cache)
        tuning[name] = trec
        tr = mission(sc, ctrl, held, gains=gains, trials=J, learner=learner)
        per = np.stack([metric_of(tr, sc, METRIC, j)[0] for j in range(J)], axis=1)  # (B, J)
        ok = np.all(np.asarray(tr.status) == 0, axis=1)
        arrays[f"per_trial_{name}"], arrays[f"valid_{name}"] = per, ok
        curve = [stats.t_interval(per[ok, j]) for j in range(J)]
        rec[name] = {"label": f"{sc.labels[ctrl]}, learning {name.split('/')[-1]}", "failed_any_trial": int(np.sum(~ok)),
                     "per_trial_mean": [c[0] for c in curve], "per_trial_ci95": [[c[1], c[2]] for c in curve],
                     "e_last_over_e_first": float(np.nanmean(per[ok, -1]) / np.nanmean(per[ok, 0])) if ok.any() else None}
        if first is None:
            first = (per[:, -1], per[:, 0], ok)
    a, b, ok = first
    labels = {n: rec[n]["label"] for n in rec}
    return [Outcome(C3, a, b, ok, ok, arms=rec, tuning=tuning, arrays=arrays,
                    notes=[f"J = {J} trials; pairs: the keys valid in every trial"],
                    figure=lambda arr: _figure(arr, labels))]


def _figure(arrays: dict[str, np.ndarray], labels: dict[str, str]):
    from mfacjax.figures import claims as F

    return F.learning(arrays, labels, metric="cross-track RMSE [m]")
