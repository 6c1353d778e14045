"""The fair comparison of the claims study: every compared controller is tuned by the same budget
on the same training keys, the candidate is chosen on the validation keys, and only the
held-out keys measure an effect (:mod:`mfacjax.studies.claims.core`).

The tuning problem is the scenario's own (:func:`mfacjax.studies.tune.problem`: its objective,
failed-seed penalty, per-seed plant spread and tuning horizon), the gains its default paths for
that controller (:func:`mfacjax.studies.tune.default_paths`). Candidates: the stated gains and the
result of each search method with ``budget`` forward rollouts of the training seeds; the one
with the lowest validation cost is kept (the stated gains when no search beats them).
"""

from __future__ import annotations

import time
from typing import Any

from mfacjax import tuning
from mfacjax.studies.claims.core import SeedSets
from mfacjax.studies.settings import Overrides


def _searches(prob: Any, paths: tuple[str, ...], budget: int, seeds: SeedSets) -> dict[str, tuple[Any, str]]:
    """``{method: (params, how)}`` of every search method the tuner offers at this budget."""
    rs = tuning.random_search(prob.training, prob.params, prob.xs, list(paths), budget=budget, seeds=seeds.sizes.train,
                              seed=seeds.seed)
    return {"random": (rs.params, f"random search, {budget} candidates (candidate 0: the stated gains)")}


def fair_gains(scenario: Any, controller: str, seeds: SeedSets, *, paths: tuple[str, ...] | None = None,
               horizon: int | None = None, overrides: Overrides = Overrides()) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(gains, record)``: the gains (dotted path → value) chosen for ``controller`` of
    ``scenario`` by the protocol above, and the record of every candidate's training and
    validation cost."""
    from mfacjax.studies.tune import default_paths, problem

    t0 = time.perf_counter()
    h = horizon if horizon is not None else seeds.sizes.tune_horizon
    prob = problem(scenario, controller=controller, horizon=h, overrides=overrides)
    paths = tuple(paths or default_paths(prob))
    names = list(paths)
    cands: dict[str, tuple[Any, str]] = {"stated": (prob.params, "the controller's stated gains")}
    cands.update(_searches(prob, paths, seeds.sizes.budget, seeds))
    train, val = seeds.train(), seeds.validation()
    rows = {}
    for method, (p, how) in cands.items():
        rows[method] = {"how": how, "gains": tuning.gains_of(p, names),
                        "train_cost": tuning.evaluate(prob.training, p, prob.xs, train)["cost"],
                        "validation_cost": tuning.evaluate(prob.loss, p, prob.xs, val)["cost"]}
    best = min(rows, key=lambda m: rows[m]["validation_cost"])
    record = {"controller": controller, "scenario": prob.name, "paths": list(paths), "budget_rollouts": seeds.sizes.budget,
              "train_seeds": seeds.sizes.train, "validation_seeds": seeds.sizes.validation, "horizon_steps": int(prob.description["steps"]),
              "objective": dict(prob.description["objective_terms"]), "candidates": rows, "chosen": best,
              "rule": "the candidate with the lowest validation cost", "wall_s": time.perf_counter() - t0}
    return rows[best]["gains"], record


def apply_gains(params: Any, gains: dict[str, Any]) -> Any:
    """``params`` with the chosen ``gains`` (as :func:`fair_gains` returns them) set."""
    return tuning.with_gains(params, gains)
