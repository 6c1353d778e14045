"""What every AUV trial learner shares (docs/learning.md §1): the current of each seed kept over
its trials (or redrawn every trial), the signals it records of a trial, the signed path errors
and the arc-length grid of trial 1.

A learner is a static, hashable configuration with the four methods of
:class:`mfacjax.base.Learner` (``init`` / ``apply`` / ``save`` / ``update``), so
:func:`mfacjax.sim.run_trials` runs it vmapped over seeds and jitted. Its state is a
:class:`TrialState`: the trial counter, the grid spacing ``Δs`` and the arc length ``s_j(k)`` of
the last trial (how a grid profile is read back in time), the current direction, and the
learner's own profiles and design (``learned``, a pytree).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from mfacjax.angles import wrap_pi
from mfacjax.guidance.paths import arc_coordinates, geometry_of, to_grid as _to_grid, from_grid as _from_grid


class TrialState(NamedTuple):
    """trial: int32 trials done; ds: grid spacing Δs [m] (trial 1's mean progress per sample);
    s_last: (K,) arc length ``s_j(k)`` of the last trial [m]; current: the current direction [rad]
    (NaN: drawn per trial); learned: the learner's profiles and design."""

    trial: Array
    ds: Array
    s_last: Array
    current: Array
    learned: Any


def signed_cross_track(path: Any, north: Array, east: Array, s: Array) -> Array:
    """Signed cross-track ``e_y`` [m] (positive to starboard of the path) of a position on the
    element that holds arc length ``s`` (the nearest point's, ``path_s``): on a line
    ``a → b``, ``((E − E_a) ΔN − (N − N_a) ΔE) / L``; on an arc ``σ (R − ρ)``."""
    g = geometry_of(path, jnp.result_type(north))
    e = jnp.clip(jnp.searchsorted(g.s0, s, side="right") - 1, 0, g.s0.shape[0] - 1)
    a, b = g.start[e], g.end[e]
    dn, de = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    y = ((east - a[..., 1]) * dn - (north - a[..., 0]) * de) / jnp.maximum(jnp.sqrt(dn * dn + de * de), 1e-9)
    if g.arc.shape[0]:
        row = g.arc[e]
        y_arc = jnp.vectorize(lambda r, n, x: arc_coordinates(r, n, x)[1], signature="(9),(),()->()")(row, north, east)
        y = jnp.where(row[..., 0] != 0, y_arc, y)
    return y


class Recorded(NamedTuple):
    """Per step of a trial (K,): arc length ``path_s`` [m], signed errors ``e_y``, ``e_z`` [m] (on
    the true state at k+1), ``active`` (before completion), the applied references ψ_ref, θ_ref
    [rad], the position, the current direction, the IESO's ``f̂`` and heading residual, and
    ``step_ok``: the checks of the guarded autopilot passed in this step (:func:`step_ok`)."""

    s: Array
    north: Array
    east: Array
    down: Array
    e_z: Array
    active: Array
    psi_ref: Array
    theta_ref: Array
    current: Array
    f_hat_heading: Array
    f_hat_pitch: Array
    residual_heading: Array
    step_ok: Array


def step_ok(out: Any) -> Array:
    """The failure checks of :func:`mfacjax.loops.autopilot.guarded` on one step's outputs: the
    step's monitor ``flag`` is 0 and every command and vehicle-state component is finite. The
    guard freezes a run at the first step where this is false (its ``k_fail`` is that step + 1),
    and the outputs from that step on are recomputed from the frozen state: not to be learned."""
    from mfacjax.loops.autopilot import commands, vehicle_state

    fine = jnp.asarray(out.flag) == 0
    for v in jax.tree.leaves((commands(out), vehicle_state(out))):
        fine = fine & jnp.all(jnp.isfinite(v))
    return fine


def record(out: Any, xs_psi_ff: Any = None) -> Recorded:
    """The :class:`Recorded` of one step of the autopilot's outputs."""
    return Recorded(out.path_s, out.north, out.east, out.down, out.depth_error, out.active, out.psi_ref,
                    out.theta_ref, out.current_direction, out.f_hat_heading, out.f_hat_pitch,
                    getattr(out, "residual_heading", jnp.zeros_like(out.f_hat_heading)), step_ok(out))


def usable(rec: Recorded) -> Array:
    """(K,) bool: the samples a learner may use, ``active(k) ∧ ok(0) ∧ … ∧ ok(k)`` — before the
    path's completion and before the step where the guard fired (every sample of steps
    ``k ≥ k_fail − 1`` of a failed run is out)."""
    return rec.active & (jnp.cumprod(rec.step_ok.astype(jnp.int32)) > 0)


def failed(rec: Recorded) -> Array:
    """bool: the guard fired in this trial (some step's checks failed)."""
    return ~jnp.all(rec.step_ok)


def reach(rec: Recorded) -> Array:
    """The arc length reached by the usable samples [m] (0 if none)."""
    return jnp.max(jnp.where(usable(rec), jnp.maximum(rec.s, 0.0), 0.0))


def cross_track(params: dict, rec: Recorded) -> Array:
    """``e_y(k)`` (K,) of a recorded trial on the params' path."""
    return signed_cross_track(params["guidance"].path, rec.north, rec.east, rec.s)


class Aligned:
    """Mixin of the AUV learners: ``keep_current`` (bool field of the subclass) and the grid."""

    keep_current: bool

    def start(self, params: dict, xs: Any, learned: Any) -> TrialState:
        K = xs.k.shape[0]
        dt = xs.f_ff_heading.dtype
        return TrialState(jnp.zeros((), jnp.int32), jnp.ones((), dt), jnp.zeros((K,), dt),
                          jnp.asarray(params["sea"].current_direction, dt), learned)

    def sea(self, state: TrialState, params: dict) -> dict:
        """``params`` with the seed's current (kept) or a NaN direction (redrawn from the trial's key)."""
        d = state.current if self.keep_current else jnp.full_like(state.current, jnp.nan)
        return dict(params, sea=params["sea"]._replace(current_direction=d))

    def save(self, out: Any) -> Recorded:
        return record(out)

    def advance(self, state: TrialState, rec: Recorded, learned: Any) -> TrialState:
        """The state after a trial: ``Δs`` from trial 1, this trial's ``s_j(k)``, the current it ran."""
        first = state.trial == 0
        n = jnp.maximum(jnp.sum(usable(rec)), 1)
        ds = jnp.where(first, jnp.maximum(reach(rec) / n.astype(rec.s.dtype), 1e-3), state.ds)
        return TrialState(state.trial + 1, ds, rec.s, rec.current[0], learned)

    @staticmethod
    def grid(state: TrialState, K: int, dtype: Any) -> Array:
        return jnp.arange(K, dtype=dtype) * state.ds

    def onto_grid(self, state: TrialState, rec: Recorded, x: Array) -> Array:
        """Trial samples ``x(k)`` (K,) resampled onto the grid ``s_i = i Δs`` (N = K) from the
        :func:`usable` samples only; in a failed trial the grid points beyond the arc length its
        usable samples reached are 0 (nothing is learned where the vehicle did not fly)."""
        g = self.grid(state, x.shape[-1], x.dtype)
        xg = _to_grid(rec.s, x, g, usable(rec))
        return jnp.where(failed(rec) & (g > reach(rec)), jnp.zeros((), x.dtype), xg)

    def in_time(self, state: TrialState, profile: Array) -> Array:
        """A grid profile read at the last trial's ``s_j(k)``: what the next trial applies at ``k``
        (zeros before any trial)."""
        return jnp.where(state.trial > 0, _from_grid(self.grid(state, profile.shape[-1], profile.dtype), profile,
                                                       state.s_last), jnp.zeros_like(profile))


def course_increments(rec: Recorded, T: Array) -> tuple[Array, Array, Array]:
    """``(Δψ_ref(k), Δχ(k), U(k))``: increments of the applied heading reference and of the course
    over ground of the step ``χ(k) = atan2(ΔE, ΔN)`` (wrapped), and the speed over ground [m/s]."""
    dn, de = jnp.diff(rec.north, prepend=rec.north[:1]), jnp.diff(rec.east, prepend=rec.east[:1])
    chi = jnp.arctan2(de, dn)
    U = jnp.sqrt(dn * dn + de * de) / T
    return wrap_pi(jnp.diff(rec.psi_ref, prepend=rec.psi_ref[:1])), wrap_pi(jnp.diff(chi, prepend=chi[:1])), U


# ----------------------------------------------------------------------------- the measured-error guard
#: channel status of a learner (int32): learning, refused by the check after trial 1, stopped by
#: the measured-error guard (the error of a trial rose: the previous profile restored)
LEARNING, REFUSED, DIVERGED = 0, 1, 2


class Watch(NamedTuple):
    """The measured-error guard's memory of one channel (per seed): ``e_prev`` (K,) the last
    trial's error on the grid [m], ``reach`` the arc length its usable samples reached [m],
    ``failed`` whether its run failed, ``ff_prev`` (K,) the profile it ran with [rad],
    ``ff_prev2`` (K,) the profile the trial before it ran with, ``rose`` whether its error rose
    (ρ > g), ``status`` (int32: :data:`LEARNING`, :data:`REFUSED`, :data:`DIVERGED`), ``ratio``
    the last measured ratio ρ_j (NaN before trial 2)."""

    e_prev: Array
    reach: Array
    failed: Array
    ff_prev: Array
    ff_prev2: Array
    rose: Array
    status: Array
    ratio: Array


def watch_init(K: int, dtype: Any) -> Watch:
    z, f = jnp.zeros((K,), dtype), jnp.zeros((), bool)
    return Watch(z, jnp.zeros((), dtype), f, z, z, f, jnp.int32(LEARNING), jnp.full((), jnp.nan, dtype))


def rms_ratio(grid: Array, e: Array, reach_e: Array, e_prev: Array, reach_prev: Array) -> Array:
    """``ρ = RMS_C(e) / RMS_C(e_prev)`` over the grid points ``C = {i : s_i ≤ min(reach, reach_prev)}``
    both trials flew (``inf`` where the previous RMS is 0 and this one is not)."""
    c = (grid <= jnp.minimum(reach_e, reach_prev)).astype(e.dtype)
    num, den = jnp.sum(c * e * e), jnp.sum(c * e_prev * e_prev)
    return jnp.where(den > 0, jnp.sqrt(num / jnp.where(den > 0, den, 1.0)), jnp.where(num > 0, jnp.inf, 1.0))


def guarded_update(w: Watch, *, trial: Array, ok: Array, grid: Array, e: Array, rec: Recorded, ff: Array,
                   learned: Array, factor: float) -> tuple[Array, Watch]:
    """One channel's next profile under the measured-error guard (docs/learning.md §2).

    After trial ``j`` (``trial`` = j, 1-based), with the profile ``ψ_j = ff`` it ran with, its
    error ``e`` on the grid and ``learned`` the learning law's next profile; the trial's error
    *rose* when ``ρ_j = RMS_C(e_j)/RMS_C(e_{j−1}) > g`` (``factor``, :func:`rms_ratio`). The
    channel stops when the error rose in two consecutive trials ``j − 1`` and ``j`` (a growth,
    not one noisy trial) — restoring ``ψ_{j−2}``, the profile before the rise — or when trial ``j``
    failed after a valid trial ``j − 1`` — restoring ``ψ_{j−1}``; the restored profile is kept for
    every later trial (status :data:`DIVERGED`). A channel whose check failed after trial 1
    (``ok`` false) keeps ``ff`` (status :data:`REFUSED`). Traced per seed (``jnp.where``)."""
    fail = failed(rec)
    r = reach(rec)
    rho = rms_ratio(grid, e, r, w.e_prev, w.reach)
    learning = (w.status == LEARNING) & ok
    rose = (trial >= 2) & (rho > factor)
    grew = learning & rose & w.rose
    broke = learning & (trial >= 2) & fail & ~w.failed
    nxt = jnp.where(broke, w.ff_prev, jnp.where(grew, w.ff_prev2, jnp.where(learning, learned, ff)))
    stop = grew | broke
    status = jnp.where(w.status != LEARNING, w.status,
                       jnp.where(~ok, jnp.int32(REFUSED), jnp.where(stop, jnp.int32(DIVERGED), jnp.int32(LEARNING))))
    ratio = jnp.where(trial >= 2, rho, w.ratio)
    return nxt, Watch(e, r, fail, ff, w.ff_prev, rose, status.astype(jnp.int32), ratio)
