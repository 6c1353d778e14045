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

from collections.abc import Sequence
from typing import Any

import jax

from mfacjax import constraints as _constraints
from mfacjax.tuning import paths as _paths
from mfacjax.tuning.bounds import BoundWarning
from mfacjax.tuning.gradients import DEFAULT_MODE, GRAD_MODES, value_and_grad
from mfacjax.tuning.objectives import MonteCarloLoss, Objective, Perturbation, cvar, parse_risk
from mfacjax.tuning.optimize import (
    SHARED, TuningResult, constrain, gains_of, gradient_step, monte_carlo_cost, project, tune, unconstrain, warn_on_bounds,
)
from mfacjax.tuning.paths import GainPaths, as_path, close_matches, constraint, gain_paths, get, path_name, tunable_paths
from mfacjax.tuning.search import (
    METHODS, Engine, MethodResult, SearchConfig, SearchResult, parse_methods, random_search, run_methods, start_design,
)
from mfacjax.tuning.train import TrainConfig, TrainResult, evaluate, heldout_keys, train, train_keys, with_gains



def set(tree: Any, path: str | Sequence[Any], value: Any) -> Any:  # noqa: A001 - mirrors get
    """A copy of ``tree`` with the subtree at ``path`` replaced by ``value``, checked as the params
    constructors check: ``ValueError`` naming the path and its declared range when a concrete value
    lies outside it (the params node holding the field is validated again, so a range that depends on
    another field, e.g. the ESO's ``ω0 < 2/T``, is checked too), ``ValueError`` naming the path (with
    close matches) for an unknown path, ``TypeError`` for a value that is not numbers or arrays.
    Traced values (under ``jit``/``grad``) are not checked, as everywhere (:mod:`mfacjax._validate`)."""
    p = _paths.as_path(path)
    get(tree, p)  # an unknown path: ValueError naming it (paths.set would raise a bare KeyError)
    for kp, x in jax.tree_util.tree_flatten_with_path(value)[0]:
        if isinstance(x, (str, bytes)) or not (hasattr(x, "dtype") or isinstance(x, (bool, int, float))):
            raise TypeError(f"tuning.set: the value for {_paths.path_name(p)!r}{jax.tree_util.keystr(kp)} must be numbers or "
                            f"arrays, got {type(x).__name__} {x!r:.60}")
    value = _like(tree, p, value)
    new = _paths.set(tree, p, value)
    # the deepest params node on the path that holds a named field of it, validated with its prefix
    node, parent, prefix = new, None, ""
    for i, key in enumerate(p):
        if hasattr(node, "_fields") and isinstance(key, str):
            parent, prefix = node, _paths.path_name(p[:i]) + "." if i else ""
        node = _paths._child(node, key)
    if parent is not None:
        _constraints.validate(parent, prefix)
    if hasattr(node, "_fields"):  # a whole params node was set: its own fields too
        _constraints.validate(node, _paths.path_name(p) + ".")
    return new


def _like(tree: Any, path: tuple, value: Any) -> Any:
    """``value`` with the structure, shapes and dtypes of the subtree it replaces: each leaf cast to
    the old leaf's dtype (as :func:`with_gains` does; a Python float would be weakly typed and
    recompile, a float64 array in a float32 tree fails deep in JAX); ``ValueError`` naming the path
    for another tree structure or leaf shape. A subtree without leaves (``None``) takes any value."""
    import jax.numpy as jnp
    import numpy as np

    old = get(tree, path)
    old_leaves, old_def = jax.tree.flatten(old)
    if not old_leaves:
        return value
    new_leaves, new_def = jax.tree.flatten(value)
    name = _paths.path_name(path)
    if new_def != old_def and not (len(old_leaves) == len(new_leaves) == 1):  # one leaf for one: the old structure
        raise ValueError(f"tuning.set: the value for {name!r} must have the structure of the subtree it replaces "
                         f"({old_def}), got {new_def}")
    out = []
    for i, (o, v) in enumerate(zip(old_leaves, new_leaves)):
        if np.shape(v) != np.shape(o):
            where = name if len(old_leaves) == 1 else f"{name}[{i}]"
            raise ValueError(f"tuning.set: the value for {where!r} must have shape {tuple(np.shape(o))} (that of the "
                             f"leaf it replaces), got shape {tuple(np.shape(v))}")
        out.append(jnp.asarray(v).astype(o.dtype) if hasattr(o, "dtype") else v)
    return jax.tree.unflatten(old_def, out)


__all__ = [
    "BoundWarning", "GainPaths", "close_matches", "gain_paths", "project", "warn_on_bounds",
    "DEFAULT_MODE", "GRAD_MODES", "MonteCarloLoss", "Objective", "Perturbation", "SHARED", "SearchResult", "TrainConfig", "gradient_step",
    "TrainResult", "TuningResult", "as_path", "constrain", "constraint", "cvar", "evaluate", "gains_of", "get",
    "heldout_keys", "monte_carlo_cost", "parse_risk", "path_name", "random_search", "set", "train", "train_keys",
    "tunable_paths", "tune", "unconstrain", "value_and_grad", "with_gains",
    "METHODS", "Engine", "MethodResult", "SearchConfig", "parse_methods", "run_methods", "start_design",
]
