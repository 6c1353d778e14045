"""Gradient tuning of any gains of any loop, through the batched closed loop, with optax.

The tuned gains live in an unconstrained space: each gain ``x`` at a path is ``x(z)`` of the
interval its params type declares (:mod:`mfacjax.constraints`), by the maps of
:mod:`mfacjax.tuning.bounds` (a gain on a closed bound keeps a non-zero derivative there), so every
optimizer step is a configuration the constructors accept. The cost is any differentiable
function of the params tree, e.g. :func:`monte_carlo_cost`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax import Array

from mfacjax._validate import check_int
from mfacjax.sim import SaveAt, simulate
from mfacjax.tuning import bounds as Bd
from mfacjax.tuning import paths as P
from mfacjax.tuning.gradients import value_and_grad


def _resolve(params: Any, gains: str | Sequence[Any] | Callable[[P.Path], bool]) -> list[P.Path]:
    if callable(gains):
        found = P.tunable_paths(params, gains)
        if not found:
            raise ValueError("the gains predicate selects no tunable path")
        return found
    out = [P.as_path(gains)] if isinstance(gains, str) else [P.as_path(g) for g in gains]
    if not out:
        raise ValueError("gains must name at least one path")
    for p in out:
        P.check_tunable(params, _base(p))  # exists, has a declared range, is not a sample period
        values = [x for x in jax.tree.leaves(P.get(params, _base(p))) if not isinstance(x, jax.core.Tracer)]
        if not all(np.all(np.isfinite(np.asarray(x))) for x in values):
            raise ValueError(
                f"gain path {P.path_name(p)!r} has a non-finite value ({values}): an unset limit cannot be "
                "tuned; give it a finite value first (tuning.with_gains) or leave it out of the gains"
            )
    return out


def _base(path: P.Path) -> P.Path:
    """The path without its :data:`SHARED` marker."""
    return path[:-1] if path and path[-1] == SHARED else path


#: Last element of a path whose leaves are tuned as one shared value: ``"controller.rho.*"`` is
#: one ρ for all L step factors (what a study's scalar ``rho`` means).
SHARED = "*"


def unconstrain(params: Any, gains: Sequence[Any] | Callable[[P.Path], bool]) -> dict[str, Any]:
    """The gains of ``params`` at the given paths (or selected by a predicate over paths) as
    unconstrained reals, keyed by ``"a.b.c"`` path names (inverse of :func:`constrain`). A path
    ending in :data:`SHARED` (``"controller.rho.*"``) is one value for every leaf below it."""
    z = {}
    for p in _resolve(params, gains):
        b = _base(p)
        c = P.constraint(params, b)
        if b != p:  # shared: one value, the mean of the leaves' unconstrained values
            leaves = [Bd.inverse(c, x) for x in jax.tree.leaves(P.get(params, b))]
            z[P.path_name(p)] = sum(leaves[1:], leaves[0]) / len(leaves)
        else:
            z[P.path_name(p)] = jax.tree.map(lambda x: Bd.inverse(c, x), P.get(params, p))
    return z


def constrain(z: dict[str, Any], params: Any) -> Any:
    """``params`` with the gains in ``z`` (unconstrained, keyed by path name) mapped back into
    their declared intervals; dtypes kept."""
    for name, zn in z.items():
        p = P.as_path(name)
        b = _base(p)
        c = P.constraint(params, b)
        old = P.get(params, b)
        if b != p:
            params = P.set(params, b, jax.tree.map(lambda o: Bd.forward(c, zn).astype(o.dtype), old))
        else:
            params = P.set(params, p, jax.tree.map(lambda zz, o: Bd.forward(c, zz).astype(o.dtype), zn, old))
    return params


def project(z: dict[str, Any], params: Any) -> dict[str, Any]:
    """``z`` with each gain on the canonical domain of its map (:func:`mfacjax.tuning.bounds.project`):
    a step across a closed bound stops on it. The tuning loops apply it after every update."""
    return {name: jax.tree.map(lambda zz: Bd.project(P.constraint(params, _base(P.as_path(name))), zz), zn)
            for name, zn in z.items()}


def warn_on_bounds(final: Any, start: Any, names: Sequence[str], stacklevel: int = 3) -> list[str]:
    """A :class:`~mfacjax.tuning.bounds.BoundWarning` for each gain of ``final`` (at the path
    names) that ended on a bound of its declared range; ``start``: the params it started from."""
    checks = []
    for n in names:
        b = _base(P.as_path(n))
        leaves, leaves0 = jax.tree.leaves(P.get(final, b)), jax.tree.leaves(P.get(start, b))
        if b != P.as_path(n):
            leaves, leaves0 = leaves[:1], leaves0[:1]
        checks.append((n, P.constraint(final, b), np.stack([np.asarray(x) for x in leaves]),
                       np.stack([np.asarray(x) for x in leaves0])))
    return Bd.warn_on_bounds(checks, stacklevel=stacklevel + 1)


def gains_of(params: Any, names: Sequence[str]) -> dict[str, Any]:
    """The current values at the path names (host numbers: floats or lists)."""
    out = {}
    for n in names:
        p = P.as_path(n)
        node = P.get(params, _base(p))
        v = jax.tree.leaves(node)
        if _base(p) != p:
            v = v[:1]
        if any(np.ndim(x) for x in v):  # a scheduled gain (mfacjax.loops.schedule): its knots, one list per leaf
            knots = [np.asarray(x, float).tolist() for x in v]
            out[n] = knots[0] if len(knots) == 1 and not (_base(p) == p and isinstance(node, (tuple, list))) else knots
            continue
        vals = [float(x) for x in v]
        # a window of one element (CFDL's ρ) stays a list: its path names a subtree, and a
        # gains file must address the element (…rho.0) for --gains to set it
        subtree = _base(p) == p and isinstance(node, (tuple, list))
        out[n] = vals if subtree or len(vals) != 1 else vals[0]
    return out


def monte_carlo_cost(
    loop: Any,
    keys: Array,
    xs: Any,
    metric: str = "rmse",
    *,
    checkpoint: bool = True,
    **simulate_kwargs: Any,
) -> Callable[[Any], Array]:
    """Cost ``params -> mean over seeds of metric``, the metric reduced inside the scan.

    Every seed contributes the metric over its valid samples (a run that fails at step ``k``
    contributes its error up to ``k``, which has a gradient); a seed with no valid sample at all
    contributes 0. The number of failed seeds is *not* added: it is piecewise constant in the
    gains (zero gradient) and would only make the loss jump.
    """

    def cost(params: Any) -> Array:
        r = simulate(loop, params, keys, xs, save=SaveAt(steps=False), checkpoint=checkpoint, **simulate_kwargs)
        v = r.metrics[metric]
        return jnp.mean(jnp.where(jnp.isfinite(v), v, 0.0))

    return cost


def gradient_step(optimizer: optax.GradientTransformation, objective: Callable[..., Array], mode: str = "reverse",
                  projection: Callable[[Any], Any] | None = None):
    """The one optimizer update of the tuning loops (:func:`tune`, :func:`mfacjax.tuning.train`):
    ``(z, opt_state, *args) -> (z', opt_state', objective(z, *args), ‖∇‖)`` with the gradient of
    ``objective`` in ``mode`` (:func:`mfacjax.tuning.value_and_grad`), then ``z' ←
    projection(z')`` if given (``lambda z: project(z, params)``: :func:`project`). A non-finite
    value or gradient leaves ``z`` and the optimizer state unchanged. Jit it once; new gain values never recompile."""

    def step(z, opt_state, *args):
        value, g = value_and_grad(lambda v: objective(v, *args), mode)(z)
        gnorm = optax.tree.norm(g)
        finite = jnp.isfinite(value) & jnp.isfinite(gnorm)
        g = jax.tree.map(lambda a: jnp.where(finite, a, jnp.zeros_like(a)), g)
        # optax mixes its int32 step count with floats (bias corrections): standard promotion
        # there, whatever the caller's jax_numpy_dtype_promotion (the tests run "strict").
        with jax.numpy_dtype_promotion("standard"):
            upd, new_state = optimizer.update(g, opt_state, z)
            new_z = optax.apply_updates(z, upd)
        if projection is not None:
            new_z = projection(new_z)
        keep = lambda a, b: jnp.where(finite, a, b)  # noqa: E731
        return jax.tree.map(keep, new_z, z), jax.tree.map(keep, new_state, opt_state), value, gnorm

    return step


class TuningResult(NamedTuple):
    params: Any          # tuned, constrained parameters
    history: np.ndarray  # cost before each update, then the final cost, shape (steps + 1,)
    gains: dict          # path name -> values before each update and at the end, (steps + 1, ...)
    on_bound: tuple = ()  # the BoundWarning messages: gains that ended on a bound of their range
    fixed_gain: Any = None  # mfacjax.tuning.adaptation.FixedGain: did the tuned gains switch the adaptation off?


def tune(
    cost: Callable[[Any], Array],
    params: Any,
    gains: Sequence[Any] | Callable[[P.Path], bool] = (
        ("controller", "lam"),
        ("controller", "rho"),
        ("controller", "pg", "mu"),
        ("controller", "pg", "eta"),
    ),
    *,
    optimizer: optax.GradientTransformation | None = None,
    steps: int = 50,
    closed_loop: tuple[Any, Array, Any] | None = None,
) -> TuningResult:
    """Minimize ``cost`` over the gains at ``gains`` (paths, or a predicate over paths) with
    ``optimizer`` (default Adam, learning rate 0.05).

    One jitted update per step (:func:`gradient_step`, reverse mode, projected onto the closed
    bounds: :mod:`mfacjax.tuning.bounds`); the gains are traced, so it compiles once whatever
    values it visits. A step whose cost or gradient is not finite leaves the gains unchanged (its
    cost is still recorded). A gain that ends on a bound of its range raises a
    :class:`~mfacjax.tuning.BoundWarning` naming the path and the bound.

    ``fixed_gain`` of the result (:func:`mfacjax.tuning.adaptation.check`) flags tuned gains that
    left the controller fixed-gain: η on its floor, no PG estimator, and — with ``closed_loop =
    (loop, keys, xs)``, one run of the tuned params — a PG motion below 2 %.
    """
    check_int("steps", steps, 0)
    optimizer = optax.adam(0.05) if optimizer is None else optimizer
    z = unconstrain(params, gains)
    names = list(z)
    with jax.numpy_dtype_promotion("standard"):
        opt_state = optimizer.init(z)

    update = jax.jit(
        gradient_step(optimizer, lambda zz: cost(constrain(zz, params)), "reverse", lambda zz: project(zz, params))
    )

    history, trace = [], {n: [] for n in names}
    for _ in range(steps):
        current = constrain(z, params)
        for n, v in gains_of(current, names).items():
            trace[n].append(v)
        z, opt_state, value, _ = update(z, opt_state)
        history.append(float(value))
    final = constrain(z, params)
    for n, v in gains_of(final, names).items():
        trace[n].append(v)
    history.append(float(cost(final)))
    on_bound = tuple(warn_on_bounds(final, params, names))
    from mfacjax.tuning.adaptation import check

    loop, keys, xs = closed_loop if closed_loop is not None else (None, None, None)
    return TuningResult(params=final, history=np.asarray(history), gains={n: np.asarray(v) for n, v in trace.items()},
                        on_bound=on_bound, fixed_gain=check(final, loop=loop, keys=keys, xs=xs))
