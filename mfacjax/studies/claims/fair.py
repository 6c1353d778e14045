"""The fair comparison of the claims study: every compared controller is tuned by the same budget
on the same training keys, the candidate is chosen on the validation keys, and only the
held-out keys measure an effect (:mod:`mfacjax.studies.claims.core`).

The tuning problem is the scenario's own (:func:`mfacjax.studies.tune.problem`: its objective,
failed-seed penalty, per-seed plant spread and tuning horizon) with the claims' rule of a valid
run (:data:`~mfacjax.studies.claims.core.VALID_STATUSES`: a seed whose mission did not complete
pays the failed-seed penalty), the gains its default paths for that controller
(:func:`mfacjax.studies.tune.default_paths`), the methods those of :mod:`mfacjax.tuning.search`
(gradient, random search, CMA-ES) on the same per-iteration training keys (common random
numbers). The budget (:func:`search_config`), the same for every method:

* **wall-clock** (the benchmark): ``budget_s`` seconds per method and at most ``budget``
  iterations;
* **iterations** (the AUV, ``Sizes.auv_iterations``): that many iterations per method
  (``budget_s=None``: no wall-clock limit).

An iteration is a gradient step or a batch of the population (random search, CMA-ES: the same
population, so the same rollouts); the tuner's ``max_iters`` is a method's total, which the
gradient splits evenly over its ``min(RESTARTS, N)`` restarts (the claims' tuning has no curriculum)
(``⌈N·(r+1)/R⌉ − ⌈N·r/R⌉`` for
restart ``r``: :func:`mfacjax.tuning.search.gradient_plan`), its learning rate decaying over
each restart's iterations. What each method was given (its
``planned`` budget, from the tuner's result) and what it actually spent — iterations, seconds,
rollouts — are recorded with the flags ``budget_overrun`` (wall-clock budget: ``wall_s`` >
1.5 × ``budget_s``) and ``untuned_beyond_one_batch`` (at most one iteration); both, and an arm
whose every method ran at most one iteration, are repeated as warnings in the claim's notes.

Candidates: the stated gains and each method's choice; the one with the lowest validation cost is
kept (the stated gains when no method beats them).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from typing import Any, NamedTuple

from mfacjax import scenarios, tuning
from mfacjax.studies.claims.core import VALID_STATUSES, SeedSets, Sizes
from mfacjax.studies.settings import Overrides

#: ``wall_s`` above this multiple of ``budget_s`` is flagged ``budget_overrun``
OVERRUN = 1.5
#: the gradient's restarts (at most: one per iteration of the cap)
RESTARTS = 4
#: the candidate of the stated gains among a controller's candidates
STATED = "stated"


def search_config(sizes: Sizes, seed: int, *, iterations: int | None = None) -> Any:
    """The :class:`~mfacjax.tuning.search.SearchConfig` of every method: budgeted in
    ``iterations`` per method (no wall-clock limit) when given, else in ``sizes.budget_s``
    seconds and at most ``sizes.budget`` iterations per method."""
    from mfacjax.tuning import search as S

    total = sizes.budget if iterations is None else iterations
    return S.SearchConfig(budget_s=sizes.budget_s if iterations is None else None, seeds=sizes.train,
                          validation_seeds=sizes.validation, seed=seed, max_iters=total, restarts=min(RESTARTS, total))


class StatedRow(NamedTuple):
    """The stated gains as a candidate: ``gains`` (dotted path → value) and their ``validation_cost``
    (the scenario's objective, mean over the validation keys)."""

    gains: dict[str, Any]
    validation_cost: float


class MethodRow(NamedTuple):
    """One tuning method's candidate and what it spent: ``gains``, ``validation_cost`` (as
    :class:`StatedRow`), ``iterations`` run of ``iteration_cap``, ``rollouts`` (mission runs),
    ``wall_s`` and ``compile_s`` [s], why it ``stopped``, the tuner's ``planned`` budget; its budget
    ``budget_s`` [s] (wall-clock budget, else ``None``) or ``budget_iterations`` (iteration budget,
    else ``None``), and the flags of the module docstring."""

    gains: dict[str, Any]
    validation_cost: float
    iterations: int
    iteration_cap: int
    rollouts: int
    wall_s: float
    compile_s: float
    stopped: str
    planned: dict[str, Any]
    untuned_beyond_one_batch: bool
    budget_s: float | None
    budget_iterations: int | None
    budget_overrun: bool


class WallClockBudget(NamedTuple):
    """The benchmark's budget: ``budget_s_per_method`` seconds and at most ``max_iterations_per_method``."""

    budget_s_per_method: float
    max_iterations_per_method: int
    kind: str = "wall_clock"


class IterationBudget(NamedTuple):
    """The AUV's budget: exactly ``iterations_per_method`` iterations per method."""

    iterations_per_method: int
    kind: str = "iterations"


class TuningRecord(NamedTuple):
    """How one controller's gains were chosen (:func:`fair_gains`): every candidate (``stated`` and
    each method, :class:`StatedRow` / :class:`MethodRow`) with its validation cost, the ``chosen``
    one by ``rule``, the budget, the keys (``tuning_seed``: their root), the objective and the tuning step's
    ``warnings``."""

    controller: str
    scenario: str
    paths: tuple[str, ...]
    methods: tuple[str, ...]
    budget: WallClockBudget | IterationBudget
    train_seeds_per_iteration: int
    validation_seeds: int
    horizon_steps: int
    objective: dict[str, Any]
    valid_statuses: tuple[int, ...]
    candidates: dict[str, StatedRow | MethodRow]
    chosen: str
    untuned_beyond_one_batch: bool
    warnings: tuple[str, ...]
    wall_s: float
    rule: str = "the candidate with the lowest validation cost (the stated gains included)"
    #: the root seed of the tuning's training and validation keys (:attr:`SeedSets.tune_seed`: a draw's own)
    tuning_seed: int | None = None


class StatedOnly(NamedTuple):
    """The record of a controller run with its stated gains (``--no-tune``, or by design)."""

    rule: str
    chosen: str = "stated"
    warnings: tuple[str, ...] = ()


def method_row(r: Any) -> MethodRow:
    """The record of one method's run ``r`` (:class:`~mfacjax.tuning.search.MethodResult`): the
    budget it was planned with (``planned``, ``iteration_cap``, ``budget_s`` or
    ``budget_iterations``), what it spent and the flags of the module docstring."""
    plan = r.planned
    cap, budget_s = plan["max_iters"], plan["budget_s"]  # the tuner's own plan record
    return MethodRow(r.gains, float(r.validation_cost), int(r.iterations), cap, int(r.rollouts), float(r.wall_s),
                     float(r.compile_s), r.stopped, plan, r.iterations <= 1, budget_s,
                     cap if budget_s is None else None,
                     budget_s is not None and bool(r.wall_s > OVERRUN * budget_s))


def warnings_of(rows: Mapping[str, MethodRow]) -> list[str]:
    """What a claim must say of its tuning step (``rows``: method → :func:`method_row`)."""
    out = [f"{m} overran its wall-clock budget: {r.wall_s:.1f} s for {r.budget_s:g} s ({r.iterations} iterations)"
           for m, r in rows.items() if r.budget_overrun]
    if rows and all(r.untuned_beyond_one_batch for r in rows.values()):
        spent = ", ".join(f"{m} {r.iterations}" for m, r in rows.items())
        out.append(f"untuned beyond one batch: every method ran at most one iteration ({spent})")
    else:
        out += [
            f"{m} untuned beyond one batch ({r.iterations} iteration)"
            for m, r in rows.items()
            if r.untuned_beyond_one_batch
        ]
    return out


def with_claims_validity(scenario: Any) -> Any:
    """``scenario`` (a name or :class:`~mfacjax.scenarios.Scenario`) with its tuning's valid
    statuses set to the claims' rule (:data:`~mfacjax.studies.claims.core.VALID_STATUSES`)."""
    sc = scenarios.get(scenario)
    if sc.tuning is None or tuple(sc.tuning.ok_status) == VALID_STATUSES:
        return sc
    return dataclasses.replace(sc, tuning=dataclasses.replace(sc.tuning, ok_status=VALID_STATUSES))


def fair_gains(scenario: Any, controller: str, seeds: SeedSets, *, paths: tuple[str, ...] | None = None,
               horizon: int | None = None, iterations: int | None = None,
               overrides: Overrides = Overrides()) -> tuple[dict[str, Any], TuningRecord]:
    """``(gains, record)``: the gains (dotted path → value) chosen for ``controller`` of
    ``scenario`` by the protocol above (``iterations``: the budget in iterations per method, else
    the wall-clock budget of ``seeds.sizes``), and the record of every candidate's validation cost
    and of what each method spent."""
    from mfacjax.studies.tune import default_paths, engine, problem
    from mfacjax.tuning import search as S

    t0 = time.perf_counter()
    sz = seeds.sizes
    h = horizon if horizon is not None else sz.tune_horizon
    prob = problem(with_claims_validity(scenario), controller=controller, horizon=h, overrides=overrides)
    paths = tuple(paths or default_paths(prob))
    eng = engine(prob, paths, search_config(sz, seeds.tune_seed, iterations=iterations))
    val, _ = eng.validator()
    stated = StatedRow(eng.gains_of(eng.z0), float(val(eng.z0[None, :])[0]))
    methods = {m: method_row(r) for m, r in S.run_methods(eng, sz.methods).items()}
    rows: dict[str, StatedRow | MethodRow] = {STATED: stated, **methods}
    best = min(rows, key=lambda m: rows[m].validation_cost)
    budget = IterationBudget(iterations) if iterations is not None else WallClockBudget(sz.budget_s, sz.budget)
    objective = dict(prob.description["objective_terms"])  # the tuning problem's own description record
    record = TuningRecord(
        controller,
        prob.name,
        paths,
        tuple(sz.methods),
        budget,
        sz.train,
        sz.validation,
        prob.steps,
        objective,
        VALID_STATUSES,
        rows,
        best,
        all(r.untuned_beyond_one_batch for r in methods.values()),
        tuple(warnings_of(methods)),
        time.perf_counter() - t0,
        tuning_seed=seeds.tune_seed,
    )
    return rows[best].gains, record


def apply_gains(params: Any, gains: dict[str, Any]) -> Any:
    """``params`` with the chosen ``gains`` (as :func:`fair_gains` returns them) set."""
    return tuning.with_gains(params, gains)
