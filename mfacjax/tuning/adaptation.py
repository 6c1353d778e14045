"""Did the tuned gains switch the adaptation off? The *fixed-gain* flag of a tuning result.

A data-driven controller adapts through its pseudo-gradient (PG) estimator. Tuned gains leave
it fixed-gain when

* the estimator's step factor η sits on its declared lower bound (``PGParams.constraints()``:
  η ∈ (0, 1]; "on" as :func:`mfacjax.tuning.bounds.on_bound` reads an open bound: within
  ``OPEN_BOUND_RTOL`` of the width, η ≤ 1e-3): the PG update is multiplied by η ≈ 0;
* or, over a closed-loop run, the PG moved less than 2 % (:func:`mfacjax.metrics.fixed_gain` of
  the PG motion ``max_k max_i |φ̂_i(k) − φ̂_i(1)| / |φ̂_i(1)|``, the maximum over the seeds, as the
  Lv.2 table reads it: ``mfacjax.studies.lv2``) — whatever the cause (a large μ freezes it too);
* or the controller has no PG estimator at all (a PID: fixed-gain by design, as in the Lv.2 table).

μ on *its* lower bound (μ → 0) does not freeze the PG (it removes the damping of the update,
the largest step); it is reported with every other gain on a bound by
:func:`mfacjax.tuning.warn_on_bounds` (a :class:`~mfacjax.tuning.BoundWarning`), not as fixed-gain.

The PG motion is read from the loop's streamed ``pg_motion`` metric (every loop with a PG
estimator reports one: the SISO loops, the autopilot, the MIMO loops;
:func:`mfacjax.loops.wrappers.pg_metrics`), else computed from the recorded ``phi`` outputs
against ``controller.pg.phi1`` with the same :func:`mfacjax.metrics.pg_deviation` (a loop of
its own that does not stream it), else not measured (``None``; the flag then rests on η alone).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax import tree
from mfacjax.metrics import FIXED_GAIN_LABEL, FIXED_GAIN_THRESHOLD, pg_deviation
from mfacjax.metrics import fixed_gain as _below


class FixedGain(NamedTuple):
    """The fixed-gain verdict of one set of gains: ``fixed`` and the reasons ``why`` (empty when
    it adapts); ``pg_motion``: the measured PG motion (``None``: not measured); ``has_pg``:
    whether the controller has a PG estimator."""

    fixed: bool
    why: tuple[str, ...]
    pg_motion: float | None
    has_pg: bool

    def as_json(self) -> dict:
        return {"fixed_gain": self.fixed, "why": list(self.why), "pg_motion": self.pg_motion}

    @property
    def label(self) -> str:
        """``" (fixed-gain)"`` when fixed, else ``""`` (a table's label suffix, as the Lv.2 table)."""
        return f" ({FIXED_GAIN_LABEL})" if self.fixed else ""


def pg_estimators(params: Any) -> Iterator[tuple[str, Any]]:
    """``(dotted path, PGParams)`` of every PG estimator in the params tree (outermost first)."""
    from mfacjax.estimators import PGParams

    if isinstance(params, PGParams):
        yield "", params
        return
    for p in tree.paths(params):
        node = tree.get(params, p)
        if isinstance(node, PGParams):
            yield tree.name(p), node


def eta_at_floor(params: Any) -> list[str]:
    """The reasons (one per estimator) an η lies on its declared lower bound."""
    from mfacjax.tuning.bounds import on_bound

    out = []
    for path, pg in pg_estimators(params):
        c = pg.constraints()["eta"]
        try:
            eta = float(np.asarray(jax.device_get(pg.eta), np.float64).reshape(-1)[0])
        except (TypeError, jax.errors.ConcretizationTypeError):  # traced: nothing to read now
            continue
        if any(side == "lower" for _, side, _, _ in on_bound(c, eta)):
            out.append(f"{path}.eta = {eta:.3g} on its lower bound {c.describe()}: the PG update is multiplied by ~0")
    return out


def _phi(o: Any) -> Any:
    """The recorded step output: the PG estimate (module level: a stable selector, no recompilation)."""
    return o.phi


def pg_motion(loop: Any, params: Any, keys: Any, xs: Any, perturbation: Any = None, run: Any = None) -> float | None:
    """The PG motion of a closed-loop run (max over the seeds of each seed's running maximum
    of :func:`mfacjax.metrics.pg_deviation` over its valid steps), ``None`` where the loop has no PG.

    ``run``: a finished run of these params and keys (a :class:`mfacjax.sim.Result`) whose
    streamed ``pg_motion`` is read first; otherwise one run of ``loop`` (with the plant
    ``perturbation`` of :class:`~mfacjax.tuning.Perturbation`) that keeps its metrics only when
    the loop streams ``pg_motion`` (:func:`streams_pg_motion`: the SISO loops, the autopilot),
    else records ``phi`` (a loop of its own with ``phi`` outputs)."""
    if run is not None and "pg_motion" in run.metrics:
        return _max_finite(run.metrics["pg_motion"])
    if loop is None or keys is None or xs is None or not list(pg_estimators(params)):
        return None
    from mfacjax.sim import METRICS_ONLY, SaveAt, simulate

    axis = None
    p = params
    if perturbation is not None and perturbation.paths:
        p, axis = perturbation.apply(params, keys)
    if streams_pg_motion(loop):
        r = jax.device_get(simulate(loop, p, keys, xs, save=METRICS_ONLY, params_axis=axis))
        return _max_finite(r.metrics["pg_motion"])
    c = getattr(params, "controller", None)
    pg = getattr(c, "pg", None)
    if pg is None or not len(pg.phi1):
        return None  # a loop with its PG elsewhere and no pg_motion metric: not measured
    try:
        r = jax.device_get(simulate(loop, p, keys, xs, save=SaveAt(fn=_phi), params_axis=axis))
    except AttributeError:  # the loop's outputs have no `phi`
        return None
    phi = np.asarray(r.trajectory, np.float64)  # (B, K, L)
    phi1 = np.asarray(jnp.stack(pg.phi1, axis=-1), np.float64)
    dev = np.asarray(pg_deviation(jnp.asarray(phi), jnp.asarray(phi1)), np.float64)  # (B, K)
    k = np.arange(dev.shape[-1])[None, :]
    valid = (k < np.asarray(r.k_fail).reshape(-1, 1)) & np.isfinite(dev)
    per_seed = np.where(valid, dev, -np.inf).max(axis=-1)
    per_seed = per_seed[np.isfinite(per_seed)]
    return float(np.max(per_seed)) if per_seed.size else None


def _max_finite(v: Any) -> float | None:
    """The largest finite value of a per-seed metric (``None``: none finite)."""
    v = np.asarray(v, np.float64).reshape(-1)
    v = v[np.isfinite(v)]
    return float(np.max(v)) if v.size else None


def streams_pg_motion(loop: Any) -> bool:
    """Whether ``loop`` (through its wrappers) has a :class:`~mfacjax.loops.Metrics` wrapper
    whose extra accumulators report ``pg_motion``."""
    from mfacjax.loops.wrappers import Metrics

    seen = 0
    while loop is not None and seen < 32:
        if isinstance(loop, Metrics):
            return any(getattr(x, "name", None) == "pg_motion" for x in loop.extra)
        loop = loop.__dict__.get("loop") if hasattr(loop, "__dict__") else None
        seen += 1
    return False


def check(params: Any, *, loop: Any = None, keys: Any = None, xs: Any = None, perturbation: Any = None, run: Any = None,
          threshold: float = FIXED_GAIN_THRESHOLD) -> FixedGain:
    """The :class:`FixedGain` verdict of ``params``: η on its floor, and — given a ``loop``,
    ``keys`` and ``xs`` (or a finished ``run``) — the PG motion of that closed-loop run below
    ``threshold`` (:func:`pg_motion`)."""
    has_pg = any(len(pg.phi1) for _, pg in pg_estimators(params))
    if not has_pg:
        return FixedGain(
            True, ("no PG estimator: the controller has no data model (fixed-gain by design)",), None, False
        )
    why = eta_at_floor(params)
    motion = None
    if run is not None or (loop is not None and keys is not None and xs is not None):
        motion = pg_motion(loop, params, keys, xs, perturbation, run)
    if motion is not None and math.isfinite(motion) and _below(motion, threshold):
        n = "the seeds" if keys is None else f"{int(np.shape(keys)[0])} seeds"
        why.append(
            f"PG motion {motion:.3g} < {threshold:g} (max over {n} of max_k max_i |phi_i(k) - phi_i(1)| / |phi_i(1)|, "
            "elements with phi_i(1) != 0): the PG did not move"
        )
    return FixedGain(bool(why), tuple(why), motion, True)
