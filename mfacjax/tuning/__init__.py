"""Tuning of any gains of any loop by path (``"heading.controller.lam"`` or
``("heading", "controller", "lam")``) or predicate; ``print(tuning.gain_paths(params))`` lists
the tunable paths with their ranges and values.

Gains map to unconstrained reals by :mod:`~mfacjax.tuning.bounds` (a gain on a closed bound can
move inward); a tuned gain that ends on a bound raises a :class:`BoundWarning`.

Objectives (per-seed cost from the metrics, mean or CVaR over seeds, a smooth penalty for failed
seeds, perturbed plants): :mod:`~mfacjax.tuning.objectives`; forward- and reverse-mode gradients:
:mod:`~mfacjax.tuning.gradients`; the optimizer loop, held-out evaluation and resumable runs:
:mod:`~mfacjax.tuning.train`; gradient, random search and CMA-ES at an equal budget (wall-clock and/or iterations) with common
random numbers, restarts from a Sobol/LHS design and a horizon curriculum:
:mod:`~mfacjax.tuning.search`. Ranges come from the params types' own declarations (:mod:`mfacjax.constraints`); no name
tables. Tuning *runs* (configurations, seed sets, scripts) live in the repository's top-level
``tuning/`` folder.
"""

from mfacjax.tuning.bounds import BoundWarning
from mfacjax.tuning.gradients import DEFAULT_MODE, GRAD_MODES, value_and_grad
from mfacjax.tuning.objectives import MonteCarloLoss, Objective, Perturbation, cvar, parse_risk
from mfacjax.tuning.optimize import (
    SHARED, TuningResult, constrain, gains_of, gradient_step, monte_carlo_cost, project, tune, unconstrain, warn_on_bounds,
)
from mfacjax.tree import set_checked as set
from mfacjax.tuning.paths import GainPaths, as_path, close_matches, constraint, gain_paths, get, path_name, tunable_paths
from mfacjax.tuning.search import (
    METHODS, Engine, MethodResult, SearchConfig, SearchResult, parse_methods, random_search, run_methods, start_design,
)
from mfacjax.tuning.train import TrainConfig, TrainResult, evaluate, heldout_keys, train, train_keys, with_gains

__all__ = [
    "BoundWarning", "GainPaths", "close_matches", "gain_paths", "project", "warn_on_bounds",
    "DEFAULT_MODE", "GRAD_MODES", "MonteCarloLoss", "Objective", "Perturbation", "SHARED", "SearchResult", "TrainConfig", "gradient_step",
    "TrainResult", "TuningResult", "as_path", "constrain", "constraint", "cvar", "evaluate", "gains_of", "get",
    "heldout_keys", "monte_carlo_cost", "parse_risk", "path_name", "random_search", "set", "train", "train_keys",
    "tunable_paths", "tune", "unconstrain", "value_and_grad", "with_gains",
    "METHODS", "Engine", "MethodResult", "SearchConfig", "parse_methods", "run_methods", "start_design",
]
