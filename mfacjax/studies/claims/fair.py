"""The fair comparison of the claims study: every compared controller is tuned by the same budget
on the same training keys, the candidate is chosen on the validation keys, and only the
held-out keys measure an effect (:mod:`mfacjax.studies.claims.core`).

The tuning problem is the scenario's own (:func:`mfacjax.studies.tune.problem`: its objective,
failed-seed penalty, per-seed plant spread and tuning horizon), the gains its default paths for
that controller (:func:`mfacjax.studies.tune.default_paths`), the methods those of
:mod:`mfacjax.tuning.search` (gradient, random search, CMA-ES), each with the same wall-clock
budget and at most the same number of iterations, on the same per-iteration training keys
(common random numbers). Candidates: the stated gains and each method's choice; the one with the
lowest validation cost is kept (the stated gains when no method beats them).
"""

from __future__ import annotations

import time
from typing import Any

from mfacjax import tuning
from mfacjax.studies.claims.core import SeedSets
from mfacjax.studies.settings import Overrides


def fair_gains(scenario: Any, controller: str, seeds: SeedSets, *, paths: tuple[str, ...] | None = None,
               horizon: int | None = None, overrides: Overrides = Overrides()) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(gains, record)``: the gains (dotted path → value) chosen for ``controller`` of
    ``scenario`` by the protocol above, and the record of every candidate's validation cost."""
    from mfacjax.studies.tune import default_paths, engine, problem
    from mfacjax.tuning import search as S

    t0 = time.perf_counter()
    sz = seeds.sizes
    h = horizon if horizon is not None else sz.tune_horizon
    prob = problem(scenario, controller=controller, horizon=h, overrides=overrides)
    paths = tuple(paths or default_paths(prob))
    cfg = S.SearchConfig(budget_s=sz.budget_s, seeds=sz.train, validation_seeds=sz.validation, seed=seeds.seed,
                         max_iters=sz.budget, restarts=min(4, sz.budget))
    eng = engine(prob, paths, cfg)
    val, _ = eng.validator()
    rows: dict[str, dict[str, Any]] = {"stated": {"gains": eng.gains_of(eng.z0), "validation_cost": float(val(eng.z0[None, :])[0])}}
    for m, r in S.run_methods(eng, sz.methods).items():
        rows[m] = {"gains": r.gains, "validation_cost": float(r.validation_cost), "iterations": r.iterations,
                   "rollouts": r.rollouts, "wall_s": r.wall_s, "compile_s": r.compile_s, "stopped": r.stopped}
    best = min(rows, key=lambda m: rows[m]["validation_cost"])
    record = {"controller": controller, "scenario": prob.name, "paths": list(paths), "methods": list(sz.methods),
              "budget_s_per_method": sz.budget_s, "max_iterations_per_method": sz.budget, "train_seeds_per_iteration": sz.train,
              "validation_seeds": sz.validation, "horizon_steps": prob.steps, "objective": dict(prob.description["objective_terms"]),
              "candidates": rows, "chosen": best, "rule": "the candidate with the lowest validation cost (the stated gains included)",
              "wall_s": time.perf_counter() - t0}
    return rows[best]["gains"], record


def apply_gains(params: Any, gains: dict[str, Any]) -> Any:
    """``params`` with the chosen ``gains`` (as :func:`fair_gains` returns them) set."""
    return tuning.with_gains(params, gains)
