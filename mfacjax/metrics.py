"""Tracking metrics, computed either inside the scan (streaming) or from trajectories.

One accumulator serves both: :func:`accumulate` reduces its samples over the last axis, so a loop
step feeds it one sample at a time (nothing of size ``K`` is stored) and :func:`from_trajectory`
feeds it whole recorded trajectories. ``e = y* − y`` [units of y], ``Δu`` [units of u], ``T``
sample period [s].

Definitions (docs/equations.md §6), over the ``n`` valid samples ``e(1…n)``:

    rmse = sqrt(Σe²/n),  iae = T Σ|e|,  ise = T Σe²,  max_abs_e = max|e|,  effort = Σ|Δu|

``effort`` is the **total variation of the applied input**, ``Σ|Δu(k)|`` [units of u] — how much
the actuator moves — and not the input energy ``Σu²`` that "control effort" often means
elsewhere (a constant non-zero ``u`` has ``effort = 0``). The key keeps its name so that the JSON
files, objectives (``("effort", w)``) and tables written so far stay readable; every label says
what it is (:data:`METRIC_LABELS`).

A run with no valid sample (invalid from its first step) has no metric: every value is NaN (and
the run's status says why) — never a plausible 0.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array

METRIC_NAMES = ("rmse", "iae", "ise", "max_abs_e", "effort")
METRIC_DEFINITIONS = {
    "rmse": "sqrt(sum(e^2)/n) over the valid samples e(1..n), e = y* - y [units of y]",
    "iae": "T * sum(|e|) [units of y * s]",
    "ise": "T * sum(e^2) [units of y^2 * s]",
    "max_abs_e": "max(|e|) [units of y]",
    "effort": "total variation of the applied input, sum(|du|), du(k) = u(k) - u(k-1) [units of u]; not the energy "
              "sum(u^2)",
}
#: Short axis/table labels of the metrics (``effort`` named for what it is).
METRIC_LABELS = {
    "rmse": "RMSE",
    "iae": "IAE",
    "ise": "ISE",
    "max_abs_e": "max |e|",
    "effort": "input total variation Σ|Δu|",
}


class Accumulator(NamedTuple):
    """Streaming sums: sample count ``n``, ``Σe²``, ``Σ|e|``, ``max|e|``, ``Σ|Δu|`` (the input's
    total variation, reported as ``effort``) (shape () each)."""

    n: Array
    sum_e2: Array
    sum_abs_e: Array
    max_abs_e: Array
    sum_abs_du: Array


def init(dtype=None) -> Accumulator:
    """Empty accumulator."""
    z = jnp.zeros((), dtype=dtype)
    return Accumulator(z, z, z, z, z)


def accumulate(acc: Accumulator, e: Array, du: Array, valid: Array | bool = True) -> Accumulator:
    """Add samples ``e``, ``du`` where ``valid`` is true: one sample per accumulator (shapes equal
    to the accumulator's, inside the scan) or a trajectory (one more, last axis, reduced)."""
    e, du = jnp.asarray(e), jnp.asarray(du)
    reduce = e.ndim > jnp.ndim(acc.n)
    valid = jnp.broadcast_to(jnp.asarray(valid), e.shape)
    # Masked samples are replaced by 0 *before* squaring so that non-finite values never reach
    # the sums (nor their gradients).
    e0 = jnp.where(valid, e, 0.0)
    ae = jnp.abs(e0)
    adu = jnp.abs(jnp.where(valid, du, 0.0))
    s = (lambda x: jnp.sum(x, axis=-1)) if reduce else (lambda x: x)
    mx = (lambda x: jnp.max(x, axis=-1)) if reduce else (lambda x: x)
    return Accumulator(
        n=acc.n + s(valid.astype(acc.n.dtype)),
        sum_e2=acc.sum_e2 + s(e0 * e0),
        sum_abs_e=acc.sum_abs_e + s(ae),
        max_abs_e=jnp.maximum(acc.max_abs_e, mx(ae)),
        sum_abs_du=acc.sum_abs_du + s(adu),
    )


def summarize(acc: Accumulator, T: float | Array = 1.0) -> dict[str, Array]:
    """Metrics of an accumulator (definitions in the module docstring); NaN where ``n = 0``."""
    has = acc.n > 0
    n = jnp.maximum(acc.n, 1.0)
    nan = jnp.full_like(acc.n, jnp.nan)
    raw = {
        "rmse": jnp.sqrt(acc.sum_e2 / n),
        "iae": T * acc.sum_abs_e,
        "ise": T * acc.sum_e2,
        "max_abs_e": acc.max_abs_e,
        "effort": acc.sum_abs_du,
    }
    return {k: jnp.where(has, v, nan) for k, v in raw.items()}


def from_trajectory(e: Array, du: Array, valid: Array | None = None, T: float | Array = 1.0) -> dict[str, Array]:
    """Metrics of recorded trajectories ``e``, ``du`` of shape (..., K)."""
    e = jnp.asarray(e)
    if valid is None:
        valid = jnp.ones(e.shape, bool)
    acc = init(e.dtype)
    acc = Accumulator(*(jnp.broadcast_to(a, e.shape[:-1]) for a in acc))
    return summarize(accumulate(acc, e, du, valid), T)


def sliding_variance(e: Array, window: int) -> Array:
    """Variance of ``e`` over a sliding window of ``window`` samples along the last axis.

    Shape (..., K − window + 1); element ``i`` covers samples ``i … i + window − 1``
    (figures 3c/4c of the paper: dispersion of the tracking error).
    """
    if window < 1 or window > e.shape[-1]:
        raise ValueError(f"window must lie in [1, {e.shape[-1]}], got {window}")
    # Gather the windows explicitly and use the two-pass variance: a running-sum formula
    # (E[e²] − E[e]²) loses all digits in float32 once the error has settled.
    idx = jnp.arange(e.shape[-1] - window + 1)[:, None] + jnp.arange(window)[None, :]
    return jnp.var(e[..., idx], axis=-1)


# ----------------------------------------------------------------------------- adaptation and observer diagnostics
#: Below this PG motion a controller's gains did not adapt over the run (see :func:`fixed_gain`).
FIXED_GAIN_THRESHOLD = 0.02
#: The label every table prints beside a controller whose PG did not move.
FIXED_GAIN_LABEL = "fixed-gain"


def pg_deviation(phi: Array, phi1: Array) -> Array:
    """Relative PG deviation of one sample (dimensionless),

        δ(k) = max_i |φ̂_i(k) − φ̂_i(1)| / |φ̂_i(1)|      over the elements with φ̂_i(1) ≠ 0

    (shapes (..., L) → (...); 0 for ``L = 0``, i.e. a controller without data model).

    The running maximum of it over a run is the run's ``pg_motion`` (the one definition: the
    loops stream it through :func:`mfacjax.loops.wrappers.pg_metrics`)."""
    phi = jnp.asarray(phi)
    phi1 = jnp.broadcast_to(jnp.asarray(phi1, phi.dtype), phi.shape)
    if phi.shape[-1] == 0:
        return jnp.zeros(phi.shape[:-1], phi.dtype)
    nz = phi1 != 0
    rel = jnp.abs(phi - phi1) / jnp.where(nz, jnp.abs(phi1), 1.0)
    return jnp.max(jnp.where(nz, rel, 0.0), axis=-1)


#: A PG whose magnitude grew or shrank by more than this factor from ``|φ̂(1)|`` has *drifted*
#: (``pg_drift > DRIFT_FACTOR``; :func:`drifted`).
DRIFT_FACTOR = 1000.0
#: The streamed PG diagnostics of every loop with a PG estimator (and of a PID: 0 and 1): the
#: running maxima over the valid (active) samples of :func:`pg_deviation` and :func:`pg_growth`.
PG_METRIC_NAMES = ("pg_motion", "pg_drift")
PG_METRIC_DEFINITIONS = {
    "pg_motion": "max_k max_i |phi_i(k) - phi_i(1)| / |phi_i(1)| over the elements with phi_i(1) != 0 and the loop's "
                 "PG estimators (0 without PG) [dimensionless]; < 0.02: fixed-gain",
    "pg_drift": "max_k max(|phi(k)|_inf / |phi(1)|_inf, |phi(1)|_inf / |phi(k)|_inf), |x|_inf = max_i |x_i|, over the "
                "loop's PG estimators (1 without PG) [dimensionless]; > 1000: drifted",
}


def pg_growth(phi: Array, phi1: Array) -> Array:
    """Growth factor of the PG magnitude of one sample against the start,

        g(k) = max(‖φ̂(k)‖_∞ / ‖φ̂(1)‖_∞, ‖φ̂(1)‖_∞ / ‖φ̂(k)‖_∞),   ‖x‖_∞ = max_i |x_i|

    (dimensionless, ≥ 1; shapes (..., L) → (...); 1 for ``L = 0``, a controller without data
    model; ``inf`` where ``φ̂(k) = 0`` or ``φ̂(1) = 0``, NaN where either is NaN). The running maximum of it over a run is
    the run's ``pg_drift``; beyond :data:`DRIFT_FACTOR` the PG has *drifted* (up or down).
    A MIMO PPJM Φ̂ (m, mL) is passed flattened (the norm over all its elements)."""
    phi = jnp.asarray(phi)
    phi1 = jnp.broadcast_to(jnp.asarray(phi1, phi.dtype), phi.shape)
    if phi.shape[-1] == 0:
        return jnp.ones(phi.shape[:-1], phi.dtype)
    m = jnp.max(jnp.abs(phi), axis=-1)
    m1 = jnp.max(jnp.abs(phi1), axis=-1)
    ok = (m > 0) & (m1 > 0)
    # the safe-where form: a zero magnitude gives inf without a NaN in any derivative
    ms, m1s = jnp.where(ok, m, 1.0), jnp.where(ok, m1, 1.0)
    bad = jnp.where(jnp.isnan(m) | jnp.isnan(m1), jnp.nan, jnp.inf).astype(phi.dtype)
    return jnp.where(ok, jnp.maximum(ms / m1s, m1s / ms), bad)


def drifted(pg_drift: float | Array, factor: float = DRIFT_FACTOR) -> Array:
    """Whether each run's PG drifted: ``pg_drift > factor`` (×1000 by default) — its magnitude
    moved more than that factor up or down from ``‖φ̂(1)‖_∞`` (NaN: not drifted)."""
    return np.asarray(pg_drift, np.float64) > factor


def pg_line(pg_motion: Any, pg_drift: Any, threshold: float = FIXED_GAIN_THRESHOLD,
            factor: float = DRIFT_FACTOR) -> str:
    """The one-line PG diagnostic of a batch from its per-run ``pg_motion`` and ``pg_drift``
    (any shapes, NaN runs ignored; host-side): ``"PG: fixed-gain (moved < 2 %)"`` when the
    largest motion over the runs is below ``threshold`` (:func:`fixed_gain`), else ``"PG: moved
    up to X %"`` (``"… X×|φ̂_i(1)|"`` from 1000 %); then ``"; drifted beyond ×1000 in n/N
    seeds (worst ×W)"`` when any run :func:`drifted`, else ``"; no drift beyond ×1000 (worst
    ×W)"`` (left out when the magnitude never moved, ``W = 1``)."""
    mo = np.asarray(pg_motion, np.float64).reshape(-1)
    dr = np.asarray(pg_drift, np.float64).reshape(-1)
    mo, fin = mo[np.isfinite(mo)], dr[~np.isnan(dr)]
    if not mo.size and not fin.size:
        return "PG: no valid sample"
    top = float(np.max(mo)) if mo.size else math.nan
    if mo.size and fixed_gain(top, threshold):
        s = f"PG: {FIXED_GAIN_LABEL} (moved < {100 * threshold:g} %)"
    else:
        s = f"PG: moved up to {100 * top:.3g} %" if top < 10 else f"PG: moved up to {top:.3g}×|φ̂_i(1)|"
    if fin.size:
        worst = float(np.max(fin))
        n = int(np.sum(drifted(fin, factor)))
        if n:
            s += f"; drifted beyond ×{factor:g} in {n}/{dr.size} seeds (worst ×{worst:.3g})"
        elif worst > 1.0:
            s += f"; no drift beyond ×{factor:g} (worst ×{worst:.3g})"
    return s


def fixed_gain(pg_motion: float | Array, threshold: float = FIXED_GAIN_THRESHOLD) -> bool:
    """Whether a controller is *fixed-gain*: its PG moved less than ``threshold`` (relative, 2 %
    by default) over the run, ``pg_motion = max_k max_i |φ̂_i(k) − φ̂_i(1)| / |φ̂_i(1)|``.

    A NaN ``pg_motion`` (no valid sample) is not labelled. A controller without data model has
    ``pg_motion = 0`` and is fixed-gain by construction."""
    x = float(pg_motion)
    return bool(x < threshold)


def gain_label(pg_motion: float | Array, threshold: float = FIXED_GAIN_THRESHOLD) -> str:
    """:data:`FIXED_GAIN_LABEL` when :func:`fixed_gain`, else ``""`` (for a table's column)."""
    return FIXED_GAIN_LABEL if fixed_gain(pg_motion, threshold) else ""


def observer_score(d_hat: Array, r: Array, valid: Array | None = None) -> dict[str, Array]:
    """Score of a disturbance estimate ``d̂(k)`` against the true data-model residual ``r(k)``
    (same units, shapes (..., K), reduced over the last axis, over the ``valid`` samples):

        corr = Σ(d̂ − d̂̄)(r − r̄) / sqrt(Σ(d̂ − d̂̄)² Σ(r − r̄)²)      (Pearson, 1 for d̂ = r)
        rel_error = ‖d̂ − r‖ / ‖r‖                                 (0 for d̂ = r, 1 for d̂ = 0)

    An estimate that is only noise has ``corr ≈ 0`` and ``rel_error ≥ 1``. NaN when a signal is
    constant (no correlation defined) or ``r = 0``."""
    d_hat, r = jnp.asarray(d_hat), jnp.asarray(r)
    w = jnp.ones(r.shape, r.dtype) if valid is None else jnp.broadcast_to(jnp.asarray(valid), r.shape).astype(r.dtype)
    n = jnp.sum(w, axis=-1, keepdims=True)
    dc = (d_hat - jnp.sum(w * d_hat, axis=-1, keepdims=True) / n) * w
    rc = (r - jnp.sum(w * r, axis=-1, keepdims=True) / n) * w
    corr = jnp.sum(dc * rc, axis=-1) / jnp.sqrt(jnp.sum(dc * dc, axis=-1) * jnp.sum(rc * rc, axis=-1))
    rel = jnp.sqrt(jnp.sum(w * (d_hat - r) ** 2, axis=-1) / jnp.sum(w * r * r, axis=-1))
    return {"corr": corr, "rel_error": rel}


# ----------------------------------------------------------------------------- settling after events (host-side, NumPy)
def settling_times(err: Any, t: Any, events: Any, band: float, active: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """Settling time of ``|err|`` into the band ``±band`` after each event (NumPy, on recorded runs).

    ``err`` (..., K) any unit, ``t`` (K,) sample times [s] (uniform spacing ``T``), ``events``
    (..., E) event times [s], increasing along the last axis (NaN: not reached — every later one
    too), ``active`` (..., K) bool: the samples that count (default all). Event ``e`` owns the
    active samples ``t_e ≤ t(k) < t_{e+1}`` up to the next event (the last event's interval ends at
    the end of the active samples, ``t_end`` = the last active sample's time + ``T``). With ``k*``
    the last sample of that interval with ``|err(k*)| > band``,

        τ_e = t(k*) + T − t_e      (the time from the event until the error last enters the band),

    ``τ_e = 0`` when no sample of the interval is outside, and ``τ_e = t_{e+1} − t_e`` (the whole
    interval) when its last sample is still outside: the error never settled before the next
    event (``settled`` false). Returns ``(tau (..., E) [s], settled (..., E) bool)``; ``tau`` is NaN
    where the event was not reached or its interval holds no active sample. NaN errors count as
    inside the band (a failed run's frozen tail is the caller's to mask with ``active``)."""
    err = np.asarray(err, float)
    t = np.broadcast_to(np.asarray(t, float), err.shape)
    ev = np.asarray(events, float)
    if ev.shape[:-1] != err.shape[:-1]:
        ev = np.broadcast_to(ev, err.shape[:-1] + ev.shape[-1:])
    if not band > 0:
        raise ValueError(f"band must be > 0, got {band}")
    act = np.ones(err.shape, bool) if active is None else np.broadcast_to(np.asarray(active, bool), err.shape)
    T = float(t[(0,) * (t.ndim - 1) + (1,)] - t[(0,) * t.ndim]) if err.shape[-1] > 1 else 1.0
    end = np.max(np.where(act, t + T, -np.inf), axis=-1)
    nxt = np.concatenate([ev[..., 1:], end[..., None]], axis=-1)
    nxt = np.where(np.isnan(nxt), end[..., None], nxt)
    out = np.abs(err) > band
    tau = np.full(ev.shape, np.nan)
    settled = np.ones(ev.shape, bool)
    for e in range(ev.shape[-1]):
        t0, t1 = ev[..., e, None], nxt[..., e, None]
        inside = act & (t >= t0) & (t < t1)
        last_in = np.max(np.where(inside, t, -np.inf), axis=-1)
        last_out = np.max(np.where(inside & out, t, -np.inf), axis=-1)
        any_out = np.isfinite(last_out)
        never = any_out & (last_out >= last_in)
        val = np.where(never, t1[..., 0] - t0[..., 0], np.where(any_out, last_out + T - t0[..., 0], 0.0))
        ok = np.isfinite(t0[..., 0]) & np.isfinite(last_in)
        tau[..., e] = np.where(ok, val, np.nan)
        settled[..., e] = ~never
    return tau, settled


def steady_state(x: Any, active: Any, last: float = 0.2) -> np.ndarray:
    """The mean of ``x`` (..., K, L) over the last ``last`` fraction (0 < last ≤ 1) of each run's
    active samples (``active`` (..., K) bool): (..., L). NaN where a run has no active sample."""
    if not 0 < last <= 1:
        raise ValueError(f"last must be in (0, 1], got {last}")
    x = np.asarray(x, float)
    act = np.asarray(active, bool)
    n = np.sum(act, axis=-1, keepdims=True)
    rank = np.cumsum(act, axis=-1)
    use = act & (rank > n - np.maximum(np.ceil(last * n), 1))
    w = use[..., None].astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sum(np.where(use[..., None], x, 0.0), axis=-2) / np.sum(w, axis=-2)


def pg_convergence_time(
    phi: Any, t: Any, active: Any, *, rel: float = 0.1, last: float = 0.2
) -> tuple[np.ndarray, np.ndarray]:
    """The time [s] the PG estimate ``φ̂`` (..., K, L) takes to converge: with ``φ̂_ss`` its mean over
    the last ``last`` fraction of the active samples (:func:`steady_state`), the settling time
    (:func:`settling_times`, one event at the first active sample) of the relative deviation

        δ(k) = ‖φ̂(k) − φ̂_ss‖ / ‖φ̂_ss‖        (Euclidean norms over the L elements)

    into the band ``δ < rel`` (10 % by default) — the norm, not each element, so that an element
    whose steady state is near 0 does not make the ratio meaningless. Returns ``(time (...,),
    settled (...,))``; the whole active interval with ``settled`` false when ``δ`` is still above
    ``rel`` at the end; NaN where ``φ̂_ss = 0``. Meaningful only for a PG that moved (see
    :func:`fixed_gain`): a fixed φ̂ has ``δ = 0``."""
    phi = np.asarray(phi, float)
    act = np.asarray(active, bool)
    ss = steady_state(phi, act, last)[..., None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        dev = np.linalg.norm(phi - ss, axis=-1) / np.linalg.norm(ss, axis=-1)
    t = np.broadcast_to(np.asarray(t, float), act.shape)
    start = np.min(np.where(act, t, np.inf), axis=-1)
    start = np.where(np.isfinite(start), start, np.nan)
    tau, settled = settling_times(dev, t, start[..., None], rel, act)
    zero = np.linalg.norm(ss[..., 0, :], axis=-1) == 0
    return np.where(zero, np.nan, tau[..., 0]), settled[..., 0] & ~zero


# ----------------------------------------------------------------------------- step-response metrics (host-side, NumPy)
#: The step-response metrics :func:`step_response` returns, in order.
STEP_METRIC_NAMES = ("overshoot", "rise_time", "settling_time", "steady_state_error")
STEP_METRIC_DEFINITIONS = {
    "overshoot": "max over t >= t0 of (y - y1)/(y1 - y0), in % of the step size, 0 if y never passes y1 [%]",
    "rise_time": ("time from t0 until y first reaches y0 + 0.9 (y1 - y0) minus the time it first reaches "
                  "y0 + 0.1 (y1 - y0) [s]"),
    "settling_time": "time from t0 until |y - y1| last leaves the band (band * |y1 - y0|) [s]",
    "steady_state_error": "y1 - mean(y) over the last `last` fraction of the samples after t0 [units of y]",
}


class StepMetrics(NamedTuple):
    """Step-response metrics per run (each shape ``(...)``, the batch shape of the response);
    definitions in :data:`STEP_METRIC_DEFINITIONS`. NaN where undefined (the response never
    reached the 10 % / 90 % levels, no valid sample after the step)."""

    overshoot: np.ndarray
    rise_time: np.ndarray
    settling_time: np.ndarray
    steady_state_error: np.ndarray

    def as_dict(self) -> dict[str, np.ndarray]:
        return dict(zip(self._fields, self))


def step_response(y: Any, t: Any, *, t0: float, y0: float, y1: float, band: float = 0.02,
                  last: float = 0.2, active: Any = None) -> StepMetrics:
    """Overshoot, rise and settling time and steady-state error of responses ``y`` (..., K)
    sampled at ``t`` (K,) [s] to a reference step ``y0 → y1`` at time ``t0`` [s].

    With the step size ``s = y1 − y0`` and only the samples ``t(k) ≥ t0`` (and ``active``,
    (..., K) bool, default all: a failed run's samples after ``k_fail`` are the caller's to
    mask) counted:

        overshoot          = 100 · max(0, max_k (y(k) − y1) / s)                      [%]
        rise_time          = t(first k: (y − y0)/s ≥ 0.9) − t(first k: (y − y0)/s ≥ 0.1)   [s]
        settling_time      = t(last k: |y(k) − y1| > band·|s|) + T − t0 (0 if never outside) [s]
        steady_state_error = y1 − mean(y over the last ``last`` fraction of the samples)   [units of y]

    (``T`` the sample period, from ``t``). A response that never reaches a level has a NaN rise
    time; one still outside the band at its last sample settles at ``t_end − t0`` (the whole
    interval: read it with the steady-state error). ``band`` is a fraction of ``|s|`` in (0, 1);
    ``s`` must be non-zero.
    """
    if not 0.0 < band < 1.0:
        raise ValueError(f"band must be a fraction of the step size in (0, 1), got {band!r}")
    if not 0.0 < last <= 1.0:
        raise ValueError(f"last must be in (0, 1], got {last!r}")
    s = float(y1) - float(y0)
    if s == 0.0 or not np.isfinite(s):
        raise ValueError(f"the step y0 -> y1 must have a finite non-zero size, got y0={y0!r}, y1={y1!r}")
    y = np.asarray(y, float)
    t = np.asarray(t, float).reshape(-1)
    if y.shape[-1] != t.size:
        raise ValueError(f"t has {t.size} samples, y {y.shape[-1]} (shape {y.shape})")
    T = float(t[1] - t[0]) if t.size > 1 else 1.0
    after = np.broadcast_to(t >= t0, y.shape)
    given = np.ones(y.shape, bool) if active is None else np.broadcast_to(np.asarray(active, bool), y.shape)
    act = after & np.isfinite(y) & given
    n = act.sum(axis=-1)
    frac = np.where(act, (y - y0) / s, np.nan)
    with np.errstate(invalid="ignore"):
        over = np.nanmax(np.where(act, frac, -np.inf), axis=-1) - 1.0
    overshoot = np.where(n > 0, 100.0 * np.maximum(over, 0.0), np.nan)
    tt = np.broadcast_to(t, y.shape)

    def first_time(level: float) -> np.ndarray:
        hit = act & (frac >= level)
        return np.where(hit.any(axis=-1), np.min(np.where(hit, tt, np.inf), axis=-1), np.nan)

    rise = first_time(0.9) - first_time(0.1)
    outside = act & (np.abs(y - y1) > band * abs(s))
    last_out = np.max(np.where(outside, tt, -np.inf), axis=-1)
    settling = np.where(n > 0, np.where(np.isfinite(last_out), last_out + T - t0, 0.0), np.nan)
    rank = np.cumsum(act, axis=-1)
    tail = act & (rank > n[..., None] - np.maximum(np.ceil(last * n[..., None]), 1))
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_tail = np.sum(np.where(tail, y, 0.0), axis=-1) / np.sum(tail, axis=-1)
    sse = np.where(n > 0, float(y1) - mean_tail, np.nan)
    return StepMetrics(overshoot, rise, settling, sse)
