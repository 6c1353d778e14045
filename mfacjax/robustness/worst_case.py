"""Worst-case search: the bounded disturbance that maximises a loop's tracking cost.

Two searches share one result type (:class:`WorstCase`) and one comparison (the worst of as many
random draws as the same budget buys): :func:`search` over a per-step input disturbance of
bounded energy (below), and :func:`search_parameters` over a box of scalar scenario parameters
(e.g. the AUV's current speed and direction), each addressed by path in the params tree.

For fixed gains, the search solves

    max_{d_u}  J(d_u) = metric( rollout(loop, params, key, xs with d_u) )
    s.t.       ‖d_u‖₂² = Σ_{k=0}^{K−1} d_u(k)² ≤ E                                       (1)

over the per-step input disturbance ``d_u(0…K−1)`` [units of u] that the loop adds to the plant's
input (``u_plant(k) = u(k) + d_u(k)``, :class:`mfacjax.loops.SISOInputs`), by projected gradient
ascent: from a random point of the sphere ``‖d_u‖₂ = √E``, ``steps`` Adam steps (optax) on
``−J``, each followed by the projection onto the ℓ2 ball ``d ← d · min(1, √E / ‖d‖₂)``; the
result is the best iterate. A run the guard flags (status ≠ 0) has cost ``+inf``: leaving the
stated bound is worse than any finite tracking error.

The comparison is the worst of ``N`` random disturbances of the same energy, uniform on the
sphere ``‖d_u‖₂ = √E`` (``d = √E · z / ‖z‖``, ``z ~ N(0, I_K)``), at an equal budget: a gradient
step is counted as its measured cost in forward rollouts, ``N = round(steps · t_grad / t_fwd)``
(both timed here, jitted, best of 5), unless ``n_random`` is given. Both use the same run key
(common random numbers when the loop draws noise).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mfacjax._timing import time_call
from mfacjax._validate import check_int, check_interval, check_order
from mfacjax.base import STATUS_NAMES, Status
from mfacjax.sim.montecarlo import fold_range
from mfacjax.sim.rollout import METRICS_ONLY, run


@dataclasses.dataclass(frozen=True)
class WorstCase:
    """Result of :func:`search` (host NumPy values).

    disturbance:  the worst ``d_u(0…K−1)`` found, shape (K,), ``‖d_u‖₂² ≤ energy``.
    cost:         its cost ``J`` (``inf`` if the run failed; ``status`` says why).
    status:       the loop's status code for it (0: valid).
    history:      ``J`` at each ascent iterate, shape (steps,).
    nominal_cost: ``J(0)``, the undisturbed loop.
    random_costs: ``J`` of the ``N`` random disturbances on the sphere, shape (N,).
    random_worst_disturbance: the worst of them, shape (K,).
    energy:       the bound ``E`` [units of u² · steps].
    budget:       ``steps``, measured ``t_forward_s``, ``t_grad_s``, ``grad_over_forward``,
                  ``forward_equivalents`` of the ascent and ``n_random``.
    config:       ``metric``, ``learning_rate``, ``seed``, ``K`` (and, of
                  :func:`search_parameters`, ``parameters``: {path: [lo, hi]}).
    random_draws: :func:`search_parameters` only: every random draw, shape (N, n).
    iterates:     :func:`search_parameters` only: the ascent's iterates, shape (steps, n).
    """

    disturbance: np.ndarray
    cost: float
    status: int
    history: np.ndarray
    nominal_cost: float
    random_costs: np.ndarray
    random_worst_disturbance: np.ndarray
    energy: float
    budget: dict
    config: dict
    random_draws: np.ndarray | None = None
    iterates: np.ndarray | None = None

    @property
    def random_worst(self) -> float:
        return float(np.max(self.random_costs))


def _cost_fn(loop: Any, params: Any, key: Any, xs: Any, metric: str, checkpoint: bool):
    def cost(d):
        r = run(loop, params, key, xs._replace(d_u=d), METRICS_ONLY, checkpoint, 1)
        value = r.metrics[metric]
        return jnp.where(r.status == Status.OK, value, jnp.asarray(jnp.inf, value.dtype)), r.status

    return cost


def _sphere(key: Any, n: int, K: int, radius: float, dtype) -> jax.Array:
    z = jax.random.normal(key, (n, K), dtype)
    return jnp.asarray(radius, dtype) * z / jnp.linalg.norm(z, axis=1, keepdims=True)


def _ascend(value_and_grad, project, optimizer, x0, opt0, best0, steps: int):
    """``steps`` projected Adam steps of ascent on ``J`` from ``x0`` (one jitted scan), the best
    iterate kept: ``(best x, best J, J of each iterate, the iterates)``. ``best0`` is the cost
    to beat (``-inf``, or that of the start when it is already known). A non-finite gradient (a
    failed run) gives no direction and must not poison the iterate."""

    def it(carry, _):
        x, opt, best_x, best = carry
        value, g = value_and_grad(x)
        better = value > best
        best_x, best = jnp.where(better, x, best_x), jnp.where(better, value, best)
        g = jnp.where(jnp.isfinite(g), g, jnp.zeros_like(g))
        with jax.numpy_dtype_promotion("standard"):
            upd, opt = optimizer.update(-g, opt, x)  # ascent: descend on −J
            x_next = project(optax.apply_updates(x, upd))
        return (x_next, opt, best_x, best), (value, x)

    @jax.jit
    def scan(x0, opt0, best0):
        (_, _, best_x, best), (hist, its) = jax.lax.scan(it, (x0, opt0, x0, best0), None, length=steps)
        return best_x, best, hist, its

    return scan(x0, opt0, best0)


def search(
    loop: Any,
    params: Any,
    xs: Any,
    *,
    energy: float,
    key: Any = None,
    metric: str = "rmse",
    steps: int = 40,
    learning_rate: float | None = None,
    n_random: int | None = None,
    seed: int = 0,
    checkpoint: bool = True,
) -> WorstCase:
    """Worst input disturbance of energy ≤ ``energy`` for ``loop`` with ``params`` (eq. (1) of
    the module docstring), and the worst of as many random ones as the same budget buys.

    Args:
      loop: a loop whose per-step inputs have a ``d_u`` field (:class:`mfacjax.loops.SISOInputs`;
        e.g. ``siso(...)``) and that reports ``metric`` (``Metrics``) and a status (``Guard``).
      params: its parameters (fixed gains).
      xs: its per-step inputs, shape (K,) per leaf (``loop.inputs(y_ref)``); ``d_u`` is replaced.
      energy: the bound ``E > 0`` on ``Σ_k d_u(k)²``.
      key: the run's typed key (default ``jax.random.key(seed)``), shared by every evaluation.
      metric: the cost, a metric name of the loop (``"rmse"``, ``"iae"``, ``"ise"``, ``"max_abs"`` …).
      steps: ascent steps (gradient evaluations), ≥ 1.
      learning_rate: Adam step [units of u]; default ``0.1 · √E / √K`` (a tenth of the RMS
        amplitude the bound allows).
      n_random: random draws of the comparison; default: the equal budget ``round(steps · t_grad / t_fwd)``.
      seed: seeds the start point (``fold_in(key(seed), 0)``) and the random draws (``fold_in(…, 1)``).
      checkpoint: ``jax.checkpoint`` the step in the gradient (on XLA:CPU the faster gradient).
    """
    check_interval("energy", energy, 0.0, math.inf)
    check_int("steps", steps, 1)
    check_int("seed", seed, 0)
    if n_random is not None:
        check_int("n_random", n_random, 1)
    if not hasattr(xs, "_replace") or "d_u" not in getattr(xs, "_fields", ()):
        raise ValueError(
            "xs must be the loop's per-step inputs with a d_u field (e.g. SISOInputs from loop.inputs(y_ref))"
        )
    K = int(xs.k.shape[0]) if hasattr(xs, "k") else int(jax.tree.leaves(xs)[0].shape[0])
    dt = jnp.asarray(xs.y_ref_next).dtype if hasattr(xs, "y_ref_next") else jnp.float32
    radius = math.sqrt(float(energy))
    lr = 0.1 * radius / math.sqrt(K) if learning_rate is None else float(learning_rate)
    check_interval("learning_rate", lr, 0.0, math.inf)
    base = jax.random.key(seed)
    key = base if key is None else key
    cost = _cost_fn(loop, params, key, xs, metric, checkpoint)
    if metric not in jax.eval_shape(
        lambda d: run(loop, params, key, xs._replace(d_u=d), METRICS_ONLY, False, 1).metrics, jnp.zeros((K,), dt)
    ):
        raise ValueError(f"metric {metric!r} is not reported by this loop")

    fwd = jax.jit(lambda d: cost(d)[0])
    status_of = jax.jit(lambda d: cost(d)[1])
    val_grad = jax.jit(jax.value_and_grad(lambda d: cost(d)[0]))
    d0 = _sphere(jax.random.fold_in(base, 0), 1, K, radius, dt)[0]
    t_fwd = time_call(fwd, d0, repeats=5, reduce=min)
    t_grad = time_call(val_grad, d0, repeats=5, reduce=min)
    ratio = t_grad / t_fwd
    optimizer = optax.adam(lr)
    with jax.numpy_dtype_promotion("standard"):
        opt0 = optimizer.init(d0)

    def project(d):
        n = jnp.linalg.norm(d)
        return d * jnp.minimum(jnp.ones((), dt), jnp.asarray(radius, dt) / jnp.maximum(n, jnp.asarray(1e-30, dt)))

    best_d, best, hist, _ = _ascend(jax.value_and_grad(lambda d: cost(d)[0]), project, optimizer, d0, opt0,
                                    jnp.asarray(-jnp.inf, dt), steps)
    n = max(1, round(steps * ratio)) if n_random is None else n_random
    draws = _sphere(jax.random.fold_in(base, 1), n, K, radius, dt)
    batched = jax.jit(jax.vmap(lambda d: cost(d)[0]))
    random_costs = np.concatenate([np.asarray(batched(draws[i : i + 1024])) for i in range(0, n, 1024)])
    status = int(status_of(best_d))
    nominal = float(fwd(jnp.zeros((K,), dt)))
    return WorstCase(
        disturbance=np.asarray(best_d), cost=float(best), status=status, history=np.asarray(hist), nominal_cost=nominal,
        random_costs=random_costs, random_worst_disturbance=np.asarray(draws[int(np.argmax(random_costs))]),
        energy=float(energy),
        budget={"steps": steps, "t_forward_s": t_fwd, "t_grad_s": t_grad, "grad_over_forward": ratio,
                "forward_equivalents": steps * ratio, "n_random": n},
        config={"metric": metric, "learning_rate": lr, "seed": seed, "K": K, "checkpoint": checkpoint},
    )


def search_parameters(
    loop: Any,
    params: Any,
    xs: Any,
    *,
    bounds: dict[str, tuple[float, float]],
    key: Any = None,
    metric: str = "rmse",
    steps: int = 20,
    starts: int = 8,
    learning_rate: float = 0.05,
    n_random: int | None = None,
    seed: int = 0,
    grad_mode: str = "forward",
) -> WorstCase:
    """Worst scenario parameters in a box, by projected gradient ascent from the best of
    ``starts`` random points, against the worst of as many random points as the same budget buys.

    The problem is ``max_θ J(θ)`` s.t. ``lo ≤ θ ≤ hi``, ``θ`` the scalar leaves of ``params`` at
    the paths of ``bounds`` (e.g. ``{"ocean.current.speed": (0, 0.4), "sea.current_direction":
    (0, 2π)}`` in the AUV autopilot), ``J`` the loop's ``metric`` with the run key ``key`` fixed
    (common random numbers: the same waves and sensor noise for every θ); a run the guard flags
    costs ``+inf``. The search works on ``s = (θ − lo) / (hi − lo) ∈ [0, 1]ⁿ``: ``starts`` uniform
    points, then ``steps`` Adam steps (optax, ``learning_rate`` in units of the box) on ``−J`` from
    the best of them, each followed by clipping to the box; the result is the best point seen.
    Gradients in ``grad_mode`` (``"forward"``: one tangent per parameter, the cheaper for a few
    parameters; ``"reverse"``).

    Budget, in forward rollouts: ``starts + steps · t_grad / t_fwd`` (both timed here, jitted);
    the random comparison draws that many uniform points (``n_random`` overrides), its first
    ``starts`` being the ascent's starts — so the ascent can only lose by spending its gradient
    budget worse than random draws would.
    """
    from mfacjax.tuning import gradients
    from mfacjax.tuning import paths as P

    check_int("steps", steps, 1)
    check_int("starts", starts, 1)
    check_int("seed", seed, 0)
    check_interval("learning_rate", learning_rate, 0.0, math.inf)
    gradients.check_mode(grad_mode)
    if n_random is not None:
        check_int("n_random", n_random, 1)
    if not bounds:
        raise ValueError("bounds must name at least one parameter path")
    paths = [P.as_path(p) for p in bounds]
    lo_hi = []
    for name, (lo, hi) in bounds.items():
        leaf = P.get(params, P.as_path(name))
        if getattr(leaf, "shape", None) != ():
            raise ValueError(
                f"bounds path {name!r} must be a scalar parameter, got shape {getattr(leaf, 'shape', None)}"
            )
        check_order(f"{name} lower bound", lo, f"{name} upper bound", hi)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"bounds of {name!r} must be finite with lo < hi, got ({lo}, {hi})")
        lo_hi.append((float(lo), float(hi)))
    dt = jnp.result_type(*(P.get(params, p) for p in paths))
    lo = jnp.asarray([a for a, _ in lo_hi], dt)
    width = jnp.asarray([b - a for a, b in lo_hi], dt)
    n = len(paths)
    base = jax.random.key(seed)
    key = base if key is None else key

    def theta(s):
        return lo + width * s

    def cost_and_status(s):
        p = params
        th = theta(s)
        for i, path in enumerate(paths):
            p = P.set(p, path, th[i].astype(P.get(params, path).dtype))
        r = run(loop, p, key, xs, METRICS_ONLY, False, 1)
        if metric not in r.metrics:
            raise ValueError(f"metric {metric!r} is not reported by this loop (it reports {sorted(r.metrics)})")
        value = r.metrics[metric]
        return jnp.where(r.status == Status.OK, value, jnp.asarray(jnp.inf, value.dtype)), r.status

    def cost(s):
        return cost_and_status(s)[0]

    fwd = jax.jit(cost)
    status_of = jax.jit(lambda s: cost_and_status(s)[1])
    vg = jax.jit(gradients.value_and_grad(cost, grad_mode))
    batched = jax.jit(jax.vmap(cost))
    s_mid = jnp.full((n,), 0.5, dt)
    t_fwd = time_call(fwd, s_mid, repeats=3, reduce=min)
    t_grad = time_call(vg, s_mid, repeats=3, reduce=min)
    ratio = t_grad / t_fwd
    n_rand = max(starts, starts + round(steps * ratio)) if n_random is None else max(n_random, starts)
    # draw i from its own key: the first draws (the starts) do not depend on how many follow
    draws = jax.vmap(lambda k: jax.random.uniform(k, (n,), dt))(fold_range(jax.random.fold_in(base, 1), n_rand))

    def evaluate(ss):
        return np.concatenate([np.asarray(batched(ss[i : i + 256])) for i in range(0, ss.shape[0], 256)])

    random_costs = evaluate(draws)
    start_costs = random_costs[:starts]
    i0 = (
        int(np.argmax(np.where(np.isfinite(start_costs), start_costs, -np.inf)))
        if np.isfinite(start_costs).any()
        else 0
    )
    optimizer = optax.adam(learning_rate)
    s0 = draws[i0]
    with jax.numpy_dtype_promotion("standard"):
        opt0 = optimizer.init(s0)

    best_s, best, hist, its = _ascend(vg, lambda s: jnp.clip(s, 0.0, 1.0).astype(dt), optimizer, s0, opt0,
                                      jnp.asarray(start_costs[i0], dt), steps)
    status = int(status_of(best_s))
    r0 = run(loop, params, key, xs, METRICS_ONLY, False, 1)  # the parameters as given
    nominal = float(r0.metrics[metric]) if int(r0.status) == Status.OK else math.inf
    th_best = np.asarray(theta(best_s))
    names = {P.path_name(p): [a, b] for p, (a, b) in zip(paths, lo_hi)}
    return WorstCase(
        disturbance=th_best,
        cost=float(best),
        status=status,
        history=np.asarray(hist),
        nominal_cost=nominal,
        random_costs=random_costs,
        random_worst_disturbance=np.asarray(theta(draws[int(np.argmax(random_costs))])),
        energy=float("nan"),
        budget={
            "steps": steps,
            "starts": starts,
            "t_forward_s": t_fwd,
            "t_grad_s": t_grad,
            "grad_over_forward": ratio,
            "forward_equivalents": starts + steps * ratio,
            "n_random": n_rand,
            "grad_mode": grad_mode,
        },
        config={
            "metric": metric,
            "learning_rate": learning_rate,
            "seed": seed,
            "K": int(jax.tree.leaves(xs)[0].shape[0]),
            "parameters": names,
        },
        random_draws=np.asarray(jax.vmap(theta)(draws)),
        iterates=np.asarray(jax.vmap(theta)(its)),
    )


def report(result: WorstCase, *, disturbance: bool = True) -> dict:
    """JSON-ready summary of a :class:`WorstCase` (non-finite numbers as ``None``)."""
    from mfacjax._io import jsonable

    parametric = "parameters" in result.config
    worst = {"cost": result.cost, "status": STATUS_NAMES.get(result.status, str(result.status))}
    if parametric:
        names = list(result.config["parameters"])
        worst["parameters"] = dict(zip(names, map(float, result.disturbance)))
    else:
        worst["energy"] = float(np.sum(result.disturbance.astype(np.float64) ** 2))
    out = {
        "metric": result.config["metric"],
        "energy_bound": None if parametric else result.energy,
        "worst_case": worst,
        "random": {
            "n": int(result.random_costs.size),
            "worst": result.random_worst,
            "mean": float(np.mean(result.random_costs[np.isfinite(result.random_costs)]))
            if np.isfinite(result.random_costs).any()
            else None,
            "failed": int(np.sum(~np.isfinite(result.random_costs))),
        },
        "nominal_cost": result.nominal_cost,
        "ratio_worst_case_over_random_worst": result.cost / result.random_worst if result.random_worst > 0 else None,
        "budget": result.budget,
        "config": result.config,
    }
    fin = result.history[np.isfinite(result.history)]
    out["worst_case"]["worst_finite_along_ascent"] = float(fin.max()) if fin.size else None
    if parametric:
        out["random"]["worst_parameters"] = dict(zip(names, map(float, result.random_worst_disturbance)))
    if disturbance:
        out["history"] = result.history
        if not parametric:
            out["disturbance"] = result.disturbance
    return jsonable(out)


def plot(
    result: WorstCase, *, T: float = 1.0, u_label: str = "u", window: tuple[int, int] | None = None, path: Any = None
):
    """The input-disturbance worst case (:func:`mfacjax.figures.worst_case.disturbance`)."""
    from mfacjax.figures.worst_case import disturbance

    return disturbance(result, T=T, u_label=u_label, window=window, path=path)


def plot_parameters(result: WorstCase, *, labels: dict[str, str] | None = None, path: Any = None):
    """The parameter-box worst case (:func:`mfacjax.figures.worst_case.parameters`)."""
    from mfacjax.figures.worst_case import parameters

    return parameters(result, labels=labels, path=path)
