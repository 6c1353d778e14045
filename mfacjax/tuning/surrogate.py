"""Smooth surrogates of a loop's hard limits for *training*, annealed to the exact loop
(docs/tuning.md, "Smooth surrogates for training").

Why: on the AUV mission the cost is dominated by saturated commands (the heading loop on its
rate-command limit, the fins on theirs) and by the guard's corridor status; through a hard clip
the derivative of the cost with respect to a gain is zero, and a status is piecewise constant.
While training only, this module swaps them for smooth stand-ins whose sharpness is annealed to
the exact limit; held-out and harsher evaluations always run the exact loop (``τ = 0``, the
guard as built, no barrier).

* **Limits** — every :class:`mfacjax.controllers.Limits` (rate limit and saturation of every
  controller: attitude loops' rate commands, rate loops' fins) has a traced ``softness`` τ:
  ``τ > 0`` replaces each clip by :func:`mfacjax.smooth.soft_clip`
  ``x − s·softplus((x − hi)/s) + s·softplus((lo − x)/s)``, ``s = τ (hi − lo)/2``; ``τ = 0`` is
  exactly ``jnp.clip``. :func:`with_softness` sets τ in a whole params tree.
* **Schedule** — :class:`Anneal`: τ(step) from ``start`` down (geometrically to
  ``start · end_ratio`` or linearly to 0) over the first ``1 − final_fraction`` of the steps, then
  exactly 0 for the last ``final_fraction`` of the run (the optimizer ends on the exact loop).
* **Corridor** — :func:`relax_corridor` sets the AUV guard's corridor to +inf while τ > 0 (a seed
  that strays is not stopped, so its cost stays a smooth function of the gains) and
  :func:`corridor_barrier` is the smooth penalty :class:`~mfacjax.tuning.objectives.Barrier` of
  the largest cross-track error above the corridor, ``β·w·softplus((max|e_ct| − corridor)/w)``,
  to add to the training :class:`~mfacjax.tuning.objectives.Objective`
  (:func:`training_objective`). When τ reaches 0 the corridor is the exact one again.

Use inside a training objective (``z`` the unconstrained gains, ``step`` traced)::

    from mfacjax.tuning import surrogate
    schedule = surrogate.Anneal(0.03, "geometric", final_fraction=0.2)
    train_loss = dataclasses.replace(loss, objective=surrogate.training_objective(loss.objective, params))
    def objective(z, step):
        p = surrogate.training_params(tuning.constrain(z, params), schedule(step, steps))
        return train_loss(p, tuning.train_keys(seed, step, B), xs)   # same keys for every candidate of a step

Tolerance (tests/test_surrogate.py): at the final temperature τ = 0 the surrogate loop *is* the
exact loop (equal to the last bit, cost and trajectory); at τ = 1e-4 the Lv.2 and benchmark
costs agree within 1e-3 relative.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
from jax import Array

from mfacjax.tuning.objectives import Barrier, Objective

KINDS = ("geometric", "linear")


def with_softness(params: Any, tau: Array | float) -> Any:
    """``params`` with every ``softness`` leaf (of every :class:`~mfacjax.controllers.Limits`, at
    any depth of dicts, lists, tuples and NamedTuples) set to ``tau`` (traced allowed; broadcast
    to the leaf's shape, in the leaf's dtype). A tree without one is returned unchanged."""
    if hasattr(params, "_fields"):
        kids = {f: with_softness(getattr(params, f), tau) for f in params._fields}
        if "softness" in params._fields:
            old = getattr(params, "softness")
            dt = old.dtype if hasattr(old, "dtype") else jax.dtypes.canonicalize_dtype(float)
            kids["softness"] = jnp.broadcast_to(jnp.asarray(tau, dt), jnp.shape(old))
        return type(params)(**kids)
    if isinstance(params, dict):
        return {k: with_softness(v, tau) for k, v in params.items()}
    if isinstance(params, (list, tuple)):
        return type(params)(with_softness(v, tau) for v in params)
    return params


def softness_leaves(params: Any) -> list[Array]:
    """Every ``softness`` leaf of ``params`` (in tree order)."""
    out: list[Array] = []

    def walk(node: Any) -> None:
        if hasattr(node, "_fields"):
            for f in node._fields:
                (out.append(getattr(node, f)) if f == "softness" else walk(getattr(node, f)))
        elif isinstance(node, dict):
            for v in node.values():
                walk(v)
        elif isinstance(node, (list, tuple)):
            for v in node:
                walk(v)

    walk(params)
    return out


@dataclasses.dataclass(frozen=True)
class Anneal:
    """Temperature schedule τ(step) of a run of ``steps`` optimizer steps (static).

    With ``n = (1 − final_fraction) · steps`` annealing steps and ``x = step / n``:

      geometric: τ = start · end_ratio^x   for step < n
      linear:    τ = start · (1 − x)       for step < n
      τ = 0 (exact loop)                   for step ≥ n (the last ``final_fraction`` of the run)

    Attributes: ``start`` ≥ 0 (τ at step 0; relative to each limit's half-width, see
    :mod:`mfacjax.smooth`); ``kind`` ``"geometric"`` | ``"linear"``; ``final_fraction`` ∈ [0, 1]
    (0: τ reaches 0 only after the last step; 1: exact throughout); ``end_ratio`` ∈ (0, 1]
    (geometric: τ just before the exact phase, relative to ``start``).
    """

    start: float = 0.03
    kind: str = "geometric"
    final_fraction: float = 0.2
    end_ratio: float = 0.01

    def __post_init__(self) -> None:
        if not (isinstance(self.start, (int, float)) and math.isfinite(self.start) and self.start >= 0):
            raise ValueError(f"start (initial softness) must be a finite number >= 0, got {self.start!r}")
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if not (isinstance(self.final_fraction, (int, float)) and 0.0 <= self.final_fraction <= 1.0):
            raise ValueError(f"final_fraction must lie in [0, 1], got {self.final_fraction!r}")
        if not (isinstance(self.end_ratio, (int, float)) and 0.0 < self.end_ratio <= 1.0):
            raise ValueError(f"end_ratio must lie in (0, 1], got {self.end_ratio!r}")

    def tau(self, step: Array | int, steps: int) -> Array:
        """τ at optimizer step ``step`` (traced allowed) of ``steps`` (static, ≥ 1)."""
        if not (isinstance(steps, int) and steps >= 1):
            raise ValueError(f"steps must be an int >= 1, got {steps!r}")
        n = (1.0 - self.final_fraction) * steps
        s = jnp.asarray(step, jnp.result_type(float))
        x = s / max(n, 1e-12)
        if self.kind == "geometric":
            t = self.start * jnp.power(self.end_ratio, x)
        else:
            t = self.start * (1.0 - x)
        return jnp.where(s < n, t, jnp.zeros_like(t))

    __call__ = tau


def relax_corridor(params: Any, tau: Array | float) -> Any:
    """The AUV autopilot's params (a dict with ``"safety"``) with the guard's corridor at +inf
    where ``tau > 0`` and as given where ``tau == 0`` (traced ``tau``: no recompilation). Other
    trees are returned unchanged."""
    if not (isinstance(params, dict) and "safety" in params and hasattr(params["safety"], "corridor")):
        return params
    saf = params["safety"]
    c = saf.corridor
    return {**params, "safety": saf._replace(corridor=jnp.where(jnp.asarray(tau) > 0, jnp.full_like(c, jnp.inf), c))}


def training_params(params: Any, tau: Array | float) -> Any:
    """The training surrogate at temperature ``tau``: :func:`with_softness` and
    :func:`relax_corridor`. ``tau = 0`` gives ``params`` back with softness 0: the exact loop."""
    return relax_corridor(with_softness(params, tau), tau)


def corridor_barrier(params: Any, *, width: float = 5.0, weight: float = 1.0,
                     metric: str = "cross_track_max_abs_e") -> Barrier:
    """The smooth penalty of the largest cross-track error above the guard's corridor of
    ``params`` (the AUV autopilot: ``params["safety"].corridor`` [m]; the horizontal part of the
    3-D distance the guard checks), ``weight · width · softplus((max|e_ct| − corridor)/width)``.
    ``width`` [m] > 0, ``weight`` [cost per m] ≥ 0."""
    return Barrier(metric, float(params["safety"].corridor), float(width), float(weight))


def training_objective(
    objective: Objective, params: Any, *, width: float = 5.0, weight: float | None = None
) -> Objective:
    """``objective`` with the corridor barrier of ``params`` added (:func:`corridor_barrier`;
    ``weight`` defaults to ``objective.fail_cost / width``: a seed ``width`` beyond the corridor
    costs about one failed seed's penalty scale more). A params tree without a corridor
    (the SISO loops) gives ``objective`` unchanged."""
    if not (isinstance(params, dict) and "safety" in params and hasattr(params["safety"], "corridor")):
        return objective
    w = objective.fail_cost / width if weight is None else weight
    b = corridor_barrier(params, width=width, weight=w)
    return dataclasses.replace(objective, barriers=tuple(objective.barriers) + (b,))
