"""Unconstrained reparameterization of the gains and an optax loop over it."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax import Array

from mfacjax.sim import ClosedLoop, LoopParams, simulate

# name -> (getter, setter, bijection kind). Kinds: "positive" (0, inf), "unit" (0, 1),
# "bandwidth" (0, 2/T) — the open intervals the constructors accept.
GAINS = ("lam", "rho", "mu", "eta", "omega0", "gamma")
_KIND = {"lam": "positive", "mu": "positive", "rho": "unit", "eta": "unit", "omega0": "bandwidth", "gamma": "unit"}


def _get(p: LoopParams, name: str) -> Array:
    c = p.controller
    return {
        "lam": lambda: c.lam,
        "rho": lambda: c.rho,
        "mu": lambda: c.pg.mu,
        "eta": lambda: c.pg.eta,
        "omega0": lambda: p.observer.omega0,
        "gamma": lambda: p.observer.gamma,
    }[name]()


def _set(p: LoopParams, name: str, v: Array) -> LoopParams:
    c = p.controller
    if name == "lam":
        return p._replace(controller=c._replace(lam=v))
    if name == "rho":
        return p._replace(controller=c._replace(rho=v))
    if name in ("mu", "eta"):
        return p._replace(controller=c._replace(pg=c.pg._replace(**{name: v})))
    return p._replace(observer=p.observer._replace(**{name: v}))


def _check(p: LoopParams, names: Sequence[str]) -> None:
    for n in names:
        if n not in _KIND:
            raise ValueError(f"gain names must be among {GAINS}, got {n!r}")
        if n in ("omega0", "gamma") and p.observer is None:
            raise ValueError(f"gain {n!r} needs a loop with an observer")


def unconstrain(p: LoopParams, names: Sequence[str]) -> dict[str, Array]:
    """The tuned gains of ``p`` mapped to unconstrained reals (inverse of :func:`constrain`)."""
    _check(p, names)
    z = {}
    for n in names:
        v = _get(p, n)
        kind = _KIND[n]
        if kind == "positive":
            z[n] = v + jnp.log(-jnp.expm1(-v))  # softplus⁻¹
        else:
            scale = 2.0 / p.observer.T if kind == "bandwidth" else 1.0
            # ρ = η = 1 are allowed but sit at the sigmoid's limit: start just inside.
            s = jnp.clip(v / scale, 1e-6, 1.0 - 1e-6)
            z[n] = jnp.log(s) - jnp.log1p(-s)
    return z


def constrain(z: dict[str, Array], p: LoopParams) -> LoopParams:
    """``p`` with the gains in ``z`` (unconstrained) mapped back into their allowed intervals."""
    for n, zn in z.items():
        kind = _KIND[n]
        if kind == "positive":
            v = jax.nn.softplus(zn)
        elif kind == "unit":
            v = jax.nn.sigmoid(zn)
        else:
            v = (2.0 / p.observer.T) * jax.nn.sigmoid(zn)
        p = _set(p, n, v.astype(_get(p, n).dtype))
    return p


def monte_carlo_cost(
    loop: ClosedLoop, keys: Array, y_ref: Array, metric: str = "rmse", *, checkpoint: bool = True, **simulate_kwargs
) -> Callable[[LoopParams], Array]:
    """Mean of ``metric`` over the seeds ``keys`` (metrics reduced inside the scan).

    Diverged seeds are excluded from nothing: their metrics cover the samples before divergence,
    so add a penalty on ``diverged`` if a tuner should be pushed away from that region.
    """

    def cost(p: LoopParams) -> Array:
        r = simulate(loop, p, keys, y_ref, record="metrics", checkpoint=checkpoint, **simulate_kwargs)
        return jnp.mean(r.metrics[metric]) + jnp.mean(r.diverged.astype(r.metrics[metric].dtype))

    return cost


class TuningResult(NamedTuple):
    params: LoopParams   # tuned, constrained parameters
    history: np.ndarray  # cost before each update, then the final cost, shape (steps + 1,)


def tune(
    cost: Callable[[LoopParams], Array],
    params: LoopParams,
    names: Sequence[str] = ("lam", "rho", "mu", "eta"),
    *,
    optimizer: optax.GradientTransformation | None = None,
    steps: int = 50,
) -> TuningResult:
    """Minimize ``cost`` over the gains ``names`` with ``optimizer`` (default Adam, lr 0.05).

    One jitted ``value_and_grad`` step per iteration; the gains' values are traced, so the loop
    compiles once whatever values it visits.
    """
    if steps < 0:
        raise ValueError(f"steps must be an integer >= 0, got {steps}")
    optimizer = optax.adam(0.05) if optimizer is None else optimizer
    z = unconstrain(params, names)
    opt_state = optimizer.init(z)

    @jax.jit
    def update(z, opt_state):
        value, g = jax.value_and_grad(lambda zz: cost(constrain(zz, params)))(z)
        upd, opt_state = optimizer.update(g, opt_state, z)
        return optax.apply_updates(z, upd), opt_state, value

    history = []
    for _ in range(steps):
        z, opt_state, value = update(z, opt_state)
        history.append(float(value))
    final = constrain(z, params)
    history.append(float(cost(final)))
    return TuningResult(params=final, history=np.asarray(history))
