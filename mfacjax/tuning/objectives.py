"""Tuning objectives: a per-seed cost from the loop's metrics, a risk measure over seeds, a
smooth penalty for failed seeds, and Monte Carlo losses over (optionally perturbed) plants.

Per seed ``i`` (``m`` the loop's streaming metrics, :mod:`mfacjax.metrics`, over its valid samples)

    c_i = Σ_t w_t · m_t,i                                  (e.g. ISE + w·effort, cross-track ISE + w·fin activity)

    J_i = c_i                                               if seed i is valid (status 0, c_i finite)
    J_i = P · [1 + (1 − r_i) + log(1 + c_i / P)]            if it failed,  r_i = min(k_fail,i, K) / K

``P > 0`` (``fail_cost``, units of the cost) is chosen above the cost of a typical valid seed, so
a failed seed always costs more than ``P`` and a valid one usually less. The penalty is finite
(a failed run's metrics cover its valid samples only; a run with none counts ``c_i = 0``), it
grows the earlier the run failed (``1 − r_i``: how far it got), and its gradient
``∂J_i/∂θ = (∂c_i/∂θ) / (1 + c_i/P)`` is the gradient of the error *up to the failure* at a
fixed number of samples — it points towards slower growth of the error, i.e. away from the
divergence (``k_fail`` itself is an integer and carries no gradient; without the ``1 − r_i``
level a run that fails sooner would look cheaper).

Reduced over the ``B`` training seeds by the mean or by :func:`cvar` (upper tail, level α).

For training only, ``c_i`` may carry smooth **barriers** (:class:`Barrier`): a metric ``m`` above
a limit ``L`` costs ``β · w · softplus((m − L)/w)`` (width ``w``, weight ``β``): the smooth
stand-in of a guard whose status (leaving the AUV's corridor) would make the cost piecewise
constant; :mod:`mfacjax.tuning.surrogate` builds it with the guard relaxed. Held-out evaluation
uses an objective without barriers.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
from jax import Array

from mfacjax.sim import SaveAt, simulate
from mfacjax.tuning import paths as P

RISKS = ("mean", "cvar")


@dataclasses.dataclass(frozen=True)
class Barrier:
    """Smooth penalty ``weight · width · softplus((m − limit)/width)`` of a per-seed metric ``m``
    above ``limit`` [units of m] (≈ ``weight · (m − limit)`` beyond it, ``weight · width · log 2``
    at it, exponentially small below). ``width > 0`` [units of m]; ``weight ≥ 0`` [cost per unit
    of m]."""

    metric: str
    limit: float
    width: float
    weight: float = 1.0

    def __post_init__(self) -> None:
        for name, v, ok in (("limit", self.limit, math.isfinite(self.limit)), ("width", self.width, self.width > 0),
                            ("weight", self.weight, self.weight >= 0)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and ok):
                raise ValueError(
                    f"Barrier {name} must be a finite "
                    f"number{' > 0' if name == 'width' else ' >= 0' if name == 'weight' else ''}, got {v!r}"
                )

    def __call__(self, m: Array) -> Array:
        w = jnp.asarray(self.width, m.dtype)
        return jnp.asarray(self.weight * self.width, m.dtype) * jax.nn.softplus(
            (m - jnp.asarray(self.limit, m.dtype)) / w
        )


def cvar(values: Array, alpha: float) -> Array:
    """Conditional value at risk of ``values`` (shape (B,)), traced and differentiable: the mean
    of the ``m = ceil((1 − α) B)`` largest values.

    The same definition as :func:`mfacjax.sim.summary.cvar` (host NumPy, for summaries), here on
    traced arrays so that a loss can use it (``jnp.sort`` has a gradient: it flows to the ``m``
    worst seeds). For ``(1 − α) B`` an integer it is the Rockafellar–Uryasev CVaR of the empirical
    distribution, ``min_t t + E[(J − t)_+] / (1 − α)``.
    """
    _check_alpha(alpha)
    B = values.shape[0]
    m = max(1, int(math.ceil((1.0 - alpha) * B - 1e-12)))
    return jnp.mean(jnp.sort(values)[B - m:])


def _check_alpha(alpha: float) -> None:
    if not (isinstance(alpha, (int, float)) and 0.0 < float(alpha) < 1.0):
        raise ValueError(f"alpha (CVaR level) must lie in (0, 1), got {alpha!r}")


def parse_risk(text: str) -> tuple[str, float | None]:
    """``"mean"`` or ``"cvar:0.9"`` → ``(kind, alpha)``; ``ValueError`` naming ``risk`` otherwise."""
    if text == "mean":
        return "mean", None
    kind, _, a = text.partition(":")
    if kind != "cvar" or not a:
        raise ValueError(f"risk must be 'mean' or 'cvar:ALPHA' with ALPHA in (0, 1), got {text!r}")
    try:
        alpha = float(a)
    except ValueError:
        raise ValueError(f"risk must be 'mean' or 'cvar:ALPHA' with ALPHA in (0, 1), got {text!r}") from None
    _check_alpha(alpha)
    return "cvar", alpha


@dataclasses.dataclass(frozen=True)
class Objective:
    """What a seed costs and how seeds are combined (static; see the module docstring).

    Attributes:
      terms: ``((metric, weight), …)``: ``c_i = Σ weight · metric_i`` over the loop's metrics
        (e.g. ``(("ise", 1.0), ("effort", 1e-3))``; units: those of the metrics).
      risk: ``"mean"`` or ``"cvar:α"`` (α ∈ (0, 1)): the reduction over seeds.
      fail_cost: ``P > 0``, the penalty scale of a failed seed [units of the cost].
      ok_status: status codes that count as valid (default ``(0,)``; a study on a horizon shorter
        than the mission adds ``Status.NOT_COMPLETED``).
      barriers: smooth penalties added to ``c_i`` (:class:`Barrier`; training only, see the
        module docstring); default none.
    """

    terms: tuple[tuple[str, float], ...] = (("ise", 1.0),)
    risk: str = "mean"
    fail_cost: float = 1.0
    ok_status: tuple[int, ...] = (0,)
    barriers: tuple[Barrier, ...] = ()

    def __post_init__(self) -> None:
        if not self.terms:
            raise ValueError("terms must name at least one (metric, weight)")
        for name, w in self.terms:
            if not (isinstance(w, (int, float)) and math.isfinite(w) and w >= 0):
                raise ValueError(f"weight of metric {name!r} must be a finite number >= 0, got {w!r}")
        parse_risk(self.risk)
        if not all(isinstance(b, Barrier) for b in self.barriers):
            raise ValueError(f"barriers must be a tuple of mfacjax.tuning.objectives.Barrier, got {self.barriers!r}")
        object.__setattr__(self, "barriers", tuple(self.barriers))
        if not (math.isfinite(self.fail_cost) and self.fail_cost > 0):
            raise ValueError(f"fail_cost must be a finite number > 0, got {self.fail_cost!r}")

    def raw(self, metrics: dict[str, Array]) -> Array:
        """``c_i``: the weighted metrics per seed plus the barriers (NaN where a metric is NaN)."""
        missing = [n for n, _ in self.terms if n not in metrics] + [
            b.metric for b in self.barriers if b.metric not in metrics
        ]
        if missing:
            raise ValueError(f"objective metric(s) {missing} not among the loop's metrics {sorted(metrics)}")
        c = None
        for name, w in self.terms:
            v = metrics[name] * jnp.asarray(w, metrics[name].dtype)
            c = v if c is None else c + v
        for b in self.barriers:
            c = c + b(metrics[b.metric])
        return c

    def per_seed(self, metrics: dict[str, Array], status: Array, k_fail: Array, K: int) -> Array:
        """``J_i`` (shape (B,)) of the module docstring."""
        c = self.raw(metrics)
        finite = jnp.isfinite(c)
        # double where: a NaN c must not reach log1p, nor the gradient
        c0 = jnp.where(finite, c, jnp.zeros_like(c))
        ok = finite & functools.reduce(jnp.logical_or, [status == s for s in self.ok_status])
        P_ = jnp.asarray(self.fail_cost, c.dtype)
        r = jnp.minimum(k_fail, K).astype(c.dtype) / K
        fail = P_ * (1.0 + (1.0 - r) + jnp.log1p(jnp.maximum(c0, 0.0) / P_))
        return jnp.where(ok, c0, fail)

    def reduce(self, J: Array) -> Array:
        kind, alpha = parse_risk(self.risk)
        return jnp.mean(J) if kind == "mean" else cvar(J, alpha)


@dataclasses.dataclass(frozen=True)
class Perturbation:
    """Per-seed perturbed plants: each listed parameter ``x`` (a path in the params tree) becomes
    ``x · exp(σ ξ_i)``, ``ξ_i ~ N(0, 1)`` drawn from ``fold_in(key_i, 0x7E57)`` (seed ``i``'s key),
    relative standard deviation ``σ`` per path. The drawn values are traced: a new ``σ`` or
    nominal value never recompiles. Needs a params tree of NamedTuples (the SISO loops).
    """

    paths: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        for name, s in self.paths:
            if not (math.isfinite(s) and s >= 0):
                raise ValueError(f"relative std of {name!r} must be a finite number >= 0, got {s!r}")

    def apply(self, params: Any, keys: Array) -> tuple[Any, Any]:
        """``(params with the perturbed leaves batched (B,), params_axis for simulate)``."""
        axis = jax.tree.map(lambda _: None, params)
        for j, (name, sigma) in enumerate(self.paths):
            path = P.as_path(name)
            nominal = P.get(params, path)
            dt = jax.tree.leaves(nominal)[0].dtype
            xi = jax.vmap(lambda k: jax.random.normal(jax.random.fold_in(jax.random.fold_in(k, 0x7E57), j), (), dt))(
                keys
            )
            params = P.set(params, path, jax.tree.map(lambda x: x * jnp.exp(jnp.asarray(sigma, dt) * xi), nominal))
            axis = P.set(axis, path, jax.tree.map(lambda _: 0, nominal))
        return params, axis


@dataclasses.dataclass(frozen=True)
class MonteCarloLoss:
    """``loss(params, keys)``: the :class:`Objective` of one batched closed-loop run per key.

    Attributes (static): the ``loop``, its inputs ``xs`` are passed at call time; ``objective``;
    ``perturbation`` of the plant per seed (``None``: the nominal plant); ``chunk_size`` of
    :func:`mfacjax.sim.simulate` (any number of keys: a remainder is padded, see :meth:`run`); ``truncate``: cut the
    state's derivatives every that many steps (:func:`mfacjax.loops.truncate_gradients`; ``None``: full-horizon
    gradients). The loss value does not depend on ``truncate``, only its gradient.
    """

    loop: Any
    objective: Objective = Objective()
    perturbation: Perturbation | None = None
    chunk_size: int | None = None
    truncate: int | None = None

    def __post_init__(self) -> None:
        if self.truncate is not None:
            from mfacjax.loops.wrappers import truncate_gradients

            object.__setattr__(self, "_loop", truncate_gradients(self.loop, self.truncate))
        else:
            object.__setattr__(self, "_loop", self.loop)

    def run(self, params: Any, keys: Array, xs: Any, *, checkpoint: bool = False):
        """The batched run of one seed per key (metrics only). With a ``chunk_size`` that does not
        divide the ``B`` keys, the batch is padded to the next multiple with copies of the last
        key and the padded runs are dropped before anything reads them: the loss and its
        gradient are those of the ``B`` seeds."""
        B = keys.shape[0]
        run_keys = pad_keys(keys, self.chunk_size)
        axis = None
        if self.perturbation is not None and self.perturbation.paths:
            params, axis = self.perturbation.apply(params, run_keys)
        r = simulate(self._loop, params, run_keys, xs, save=SaveAt(steps=False), checkpoint=checkpoint,
                     chunk_size=self.chunk_size, params_axis=axis)
        return r if run_keys.shape[0] == B else jax.tree.map(lambda x: x[:B], r)

    def per_seed(self, params: Any, keys: Array, xs: Any, *, checkpoint: bool = False) -> Array:
        from mfacjax.sim.rollout import horizon

        r = self.run(params, keys, xs, checkpoint=checkpoint)
        return self.objective.per_seed(r.metrics, r.status, r.k_fail, horizon(xs))

    def __call__(self, params: Any, keys: Array, xs: Any, *, checkpoint: bool = False) -> Array:
        return self.objective.reduce(self.per_seed(params, keys, xs, checkpoint=checkpoint))


def pad_keys(keys: Array, chunk_size: int | None) -> Array:
    """``keys`` (B,) padded to a multiple of ``chunk_size`` with copies of the last key (unchanged
    when ``chunk_size`` is ``None``, at least ``B`` or a divisor of it)."""
    B = keys.shape[0]
    if chunk_size is None or chunk_size >= B or B % chunk_size == 0:
        return keys
    return keys[jnp.minimum(jnp.arange(-(-B // chunk_size) * chunk_size), B - 1)]


def terms_from(spec: Sequence[tuple[str, float]]) -> tuple[tuple[str, float], ...]:
    """``terms`` as a hashable tuple of ``(str, float)``."""
    return tuple((str(n), float(w)) for n, w in spec)
