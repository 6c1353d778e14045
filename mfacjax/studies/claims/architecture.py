"""Experiment E-C, claims C4 and C5: the multi closed loop M (attitude controller → rate command
→ rate PI → fins) against the single loop S (attitude controller → fins), each tuned by the same
budget on the feasible Lv.2 path. Two pairs (:data:`PAIRS`): IESO-FFDL in M and S (the claims'),
and PID in M and S beside it in ``arms.pid``.

* C4 (converges faster): the **settling time** of the heading error after each event — the
  mission's start and the start of every turn (the first sample whose arc length ``path_s``
  reaches the turn: an arc of the feasible path, or a vertex where the course changes) —
  :func:`mfacjax.metrics.settling_times` with the band ±5°: the time from the event until
  the error last enters the band before the next event (the whole interval when it never
  does). The error is the sampled ``|heading error|`` itself: a limit cycle that keeps crossing
  5° has not settled. Per key the mean over the events; M minus S, paired (negative: M settles
  faster).
  Beside it in ``arms``: each event's settling time, the former proxy (the time with
  ``|heading error| > 5°`` after the first 20 s) and, for a PG that adapts, the time ``φ̂``
  of the heading controller takes to stay within 10 % of its steady state,
  ``‖φ̂ − φ̂_ss‖ < 0.1 ‖φ̂_ss‖`` with ``φ̂_ss`` its mean over the last 20 % of the mission
  (:func:`mfacjax.metrics.pg_convergence_time`). A
  controller whose PG moved less than 2 % (``pg_motion``, median over the keys) is labelled
  *fixed-gain* and gets no PG convergence time.
* C5 (less sensitive to parameter jumps): the change a jump causes on the same key,
  ``Δm = m(jump) − m(no jump)`` of the cross-track RMSE, M minus S, paired (negative: M less
  sensitive). The claim's jump: rudder lift slope × 0.7 from t = 150 s; the other jumps (rudder
  × 0.5, inertia and added mass × 1.3, shaft 1500 → 1100 rpm) are recorded beside it with their
  own paired intervals, and the settling time after the jump (the jump an event of its own).

The settling band is a free parameter (docs/claims.md, the verdict rule): the settling time is measured over the sweep
:data:`BANDS_DEG` (±3, 5, 7.5, 10°); the verdict of C4 uses the band declared before the run,
±5° (:data:`BAND_DEG`), and the other bands are secondary rows (``C4-band3``, ``C4-band7.5``,
``C4-band10``). C4b (secondary, accuracy): the nominal cross-track RMSE M − S [m], claimed
negative (M more accurate).

δ (declared before the run, docs/claims.md): 2 % of the single loop's mean of the run of
docs/claims.md — settling (S 75.5 s) 1.5 s, at every band; C5's ``Δm_S`` (1.04 m) 0.02 m; C4b
0.05 m (2 % of a cross-track RMSE of about 2.5 m).
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from mfacjax import stats
from mfacjax.metrics import FIXED_GAIN_LABEL, FIXED_GAIN_THRESHOLD, pg_convergence_time, settling_times
from mfacjax.scenarios import Scenario
from mfacjax.sim import SaveAt
from mfacjax.studies.claims.auv import metric_of, mission, tuned
from mfacjax.studies.claims.core import ClaimSpec, Outcome
from mfacjax.studies.claims.experiment import Context, Experiment
from mfacjax.studies.claims.records import MeanInterval, interval

DESCRIPTION = (
    "E-C architecture: Lv.2 feasible path, IESO-FFDL (and PID beside it) in the multi closed loop M and the single "
    "loop S, each tuned by the same budget"
)
C4 = ClaimSpec(
    "C4",
    "The multi closed-loop structure converges faster than a single loop",
    DESCRIPTION,
    "held-out settling time of the heading error into +-5 deg after the start and after each turn, mean over "
    "the events [s], M - S, paired per seed",
    "negative",
    1.5,
    band="+-5 deg (declared; sweep +-3, 5, 7.5, 10 deg)",
)
#: the settling bands of the sweep [deg]; :data:`BAND_DEG` (±5°) is C4's, declared before the run
BANDS_DEG: tuple[float, ...] = (3.0, 5.0, 7.5, 10.0)
BAND_DEG = 5.0


def band_spec(band: float) -> ClaimSpec:
    """The secondary row of C4 at the settling band ±``band`` [deg] (the band's sweep)."""
    return ClaimSpec(
        f"C4-band{band:g}",
        f"C4 at the settling band +-{band:g} deg (the sweep; the verdict of C4 uses +-{BAND_DEG:g} deg)",
        DESCRIPTION,
        f"held-out settling time of the heading error into +-{band:g} deg after the start and after each turn, mean "
        "over the events [s], M - S, paired per seed",
        "negative",
        1.5,
        role="secondary",
        band=f"+-{band:g} deg",
        of="C4",
    )


#: band [deg] → its secondary row (every band of the sweep but C4's own)
C4_BAND_ROWS: dict[float, ClaimSpec] = {b: band_spec(b) for b in BANDS_DEG if b != BAND_DEG}
C4B = ClaimSpec(
    "C4b",
    "Accuracy beside C4: the multi closed loop tracks the path more accurately than a single loop",
    DESCRIPTION,
    "held-out cross-track RMSE of the nominal mission [m], M - S, paired per seed",
    "negative",
    0.05,
    role="secondary",
    of="C4",
)
C5 = ClaimSpec(
    "C5",
    "The multi closed-loop structure is less sensitive to parameter jumps than a single loop",
    DESCRIPTION,
    "held-out jump effect dm = cross-track RMSE(rudder C_L x 0.7 from 150 s) - RMSE(no jump) [m], M - S, paired",
    "negative",
    0.02,
    band="rudder lift slope x 0.7 from 150 s",
)
SPECS = (C4, *C4_BAND_ROWS.values(), C4B, C5)


class Pair(NamedTuple):
    """A controller in the multi closed loop (row ``M``) and in the single loop (row ``S``)."""

    name: str
    M: str
    S: str


#: the compared pairs; the first is the claims'
PAIRS: tuple[Pair, ...] = (Pair("ieso_ffdl", "ieso_ffdl", "ieso_ffdl_s"), Pair("pid", "pid", "pid_s"))
#: the architectures of a pair (its fields), multi loop first (effects: M − S)
ARCHS: tuple[str, ...] = ("M", "S")
T_JUMP = 150.0


class Jump(NamedTuple):
    """A parameter jump at :data:`T_JUMP`: its name and the settings (dotted path, value) it applies."""

    name: str
    settings: tuple[tuple[str, float], ...]


#: the jumps; the first is claim C5's
JUMPS: tuple[Jump, ...] = (
    Jump("rudder x0.7", (("vehicle.jump.rudder", 0.7),)),
    Jump("rudder x0.5", (("vehicle.jump.rudder", 0.5),)),
    Jump("inertia x1.3", (("vehicle.jump.inertia", 1.3),)),
    Jump("shaft 1500->1100 rpm", (("vehicle.jump.shaft", 1100.0 / 1500.0),)),
)
#: the nominal run (no jump)
NOMINAL = Jump("none", ())
#: the dotted path of the jump time
JUMP_TIME_PATH = "vehicle.jump.t"
SKIP_S = 20.0
#: a vertex between two straight elements is a turn when the course changes by more than this [rad]
TURN_MIN_RAD = math.radians(1.0)
#: PG convergence: the band relative to |φ̂_ss| and the final fraction of the mission φ̂_ss is the mean of
PG_BAND, PG_LAST = 0.1, 0.2


class Signals(NamedTuple):
    """What E-C keeps per step (B, K) of each run: ``t`` [s], ``cross_track`` [m], ``heading_error``
    [rad], ``active``, ``path_s`` (arc length reached [m]) and ``phi_heading`` (the heading PG)."""

    t: Any
    cross_track: Any
    heading_error: Any
    active: Any
    path_s: Any
    phi_heading: Any


def signals(o: Any) -> Signals:
    """The per-step signals E-C keeps (module level: a stable, hashable selector)."""
    return Signals(*(getattr(o, f) for f in Signals._fields))


def outside_band(heading_error: np.ndarray, t: np.ndarray, active: np.ndarray, dt: float) -> np.ndarray:
    """Per run, the time [s] with ``|heading error| > 5°`` while the mission is active, after
    ``SKIP_S``: (B, K) arrays → (B,). The former C4 metric, kept in ``arms``."""
    use = active.astype(bool) & (t > SKIP_S)
    return np.sum((np.abs(heading_error) > math.radians(BAND_DEG)) & use, axis=1) * dt


def turn_starts(path: Any) -> np.ndarray:
    """The arc lengths [m] where the path's turns start: every arc element's start, and every
    vertex between two straight elements whose course changes by more than :data:`TURN_MIN_RAD`."""
    g = path.geometry("float32") if hasattr(path, "geometry") else path
    s0, start, end = (np.asarray(x, float) for x in (g.s0, g.start, g.end))
    arc = np.asarray(g.arc, float)
    turn = arc[:, 0] if arc.shape[0] else np.zeros(s0.shape)
    course = np.arctan2(end[:, 1] - start[:, 1], end[:, 0] - start[:, 0])
    out = []
    for e in range(1, s0.size):
        corner = (
            turn[e - 1] == 0 and turn[e] == 0 and abs(np.angle(np.exp(1j * (course[e] - course[e - 1])))) > TURN_MIN_RAD
        )
        if turn[e] != 0 or corner:
            out.append(s0[e])
    return np.asarray(out, float)


def event_times(t: np.ndarray, path_s: np.ndarray, active: np.ndarray, s_turns: np.ndarray,
                extra: tuple[float, ...] = ()) -> np.ndarray:
    """(B, 1 + n_turns + len(extra)) event times [s] of each run, in the order start, turns,
    ``extra``, from the (B, K) time ``t`` [s], arc length ``path_s`` [m] and ``active``: the first
    sample's time, the first active sample whose ``path_s`` reaches each turn (NaN if none), and
    the ``extra`` times."""
    t = np.asarray(t, float)
    s = np.asarray(path_s, float)
    act = np.asarray(active, bool)
    cols = [t[:, 0]]
    for st in s_turns:
        hit = act & (s >= st)
        cols.append(np.where(hit.any(axis=1), t[np.arange(t.shape[0]), np.argmax(hit, axis=1)], np.nan))
    cols += [np.full(t.shape[0], x) for x in extra]
    return np.stack(cols, axis=1)


def settle(heading_error: np.ndarray, t: np.ndarray, active: np.ndarray, events: np.ndarray,
           band_deg: float = BAND_DEG) -> np.ndarray:
    """(B, E) settling time [s] of the (B, K) heading error [rad] into ±``band_deg`` [deg] after each
    event (:func:`mfacjax.metrics.settling_times`, the events sorted in time and the result returned
    in the order of ``events``)."""
    order = np.argsort(events, axis=1)  # NaN (not reached) last
    ev = np.take_along_axis(events, order, axis=1)
    tau, _ = settling_times(np.asarray(heading_error, float), np.asarray(t, float)[0], ev, math.radians(band_deg),
                            np.asarray(active, bool))
    return np.take_along_axis(tau, np.argsort(order, axis=1), axis=1)


class Run(NamedTuple):
    """One controller's run (nominal or a jump) on the held-out keys: per key the cross-track RMSE
    ``cross`` [m] and ``ok`` (valid), the settling time per event ``settle`` (B, E) [s] into
    ±:data:`BAND_DEG`, the same at every band of :data:`BANDS_DEG` (``settle_sweep``, (bands, B, E)
    [s]) and the ``events`` (B, E) [s], the former proxy ``band`` [s], ``pg_motion``, the PG convergence time
    ``pg_conv`` [s] and whether it converged (``pg_settled``), the signals (``traj``, kept for the
    nominal run and the claim's jump) and ``k_fail``."""

    cross: np.ndarray
    ok: np.ndarray
    settle: np.ndarray
    settle_sweep: np.ndarray
    events: np.ndarray
    band: np.ndarray
    pg_motion: np.ndarray
    pg_conv: np.ndarray
    pg_settled: np.ndarray
    traj: Signals | None
    k_fail: np.ndarray


def run_jump(sc: Scenario, ctrl: str, held: Any, gains: dict, s_turns: np.ndarray, jump: Jump, keep: bool) -> Run:
    """``ctrl`` with ``gains`` under ``jump`` (:data:`NOMINAL`: none) on the keys ``held``."""
    settings = ((JUMP_TIME_PATH, T_JUMP), *jump.settings) if jump.settings else ()
    tr = mission(sc, ctrl, held, gains=gains, settings=settings, save=SaveAt(fn=signals))
    xt, ok = metric_of(tr, sc, "cross_track_rmse_m")
    traj = Signals(*(np.asarray(v) for v in tr.last.trajectory))
    ev = event_times(traj.t, traj.path_s, traj.active, s_turns, (T_JUMP,) if jump.settings else ())
    conv, conv_ok = pg_convergence_time(traj.phi_heading, traj.t[0], traj.active, rel=PG_BAND, last=PG_LAST)
    sweep = np.stack([settle(traj.heading_error, traj.t, traj.active, ev, b) for b in BANDS_DEG])
    return Run(xt, ok, sweep[BANDS_DEG.index(BAND_DEG)], sweep, ev,
               outside_band(traj.heading_error, traj.t, traj.active, sc.sample_time),
               np.asarray(tr.metrics["pg_motion"][:, -1], float), conv, conv_ok, traj if keep else None,
               np.asarray(tr.k_fail[:, -1]))


def runs_of(sc: Scenario, ctrl: str, held: Any, gains: dict, s_turns: np.ndarray) -> dict[str, Run]:
    """Nominal and every jump of :data:`JUMPS` for one controller, by jump name (the signals kept
    for the nominal run and the claim's jump)."""
    return {j.name: run_jump(sc, ctrl, held, gains, s_turns, j, j in (NOMINAL, JUMPS[0])) for j in (NOMINAL, *JUMPS)}


class ArchRecord(NamedTuple):
    """One architecture of a pair in ``arms``: its ``label``, ``controller`` and ``stated_gains``,
    the nominal failures and mean cross-track RMSE [m], the settling time [s] (mean over the events,
    and per event), the former proxy [s], the PG's median motion and whether it is fixed-gain, its
    convergence time [s] (adaptive PG only; else ``None`` and a note) and the runs that did not
    converge."""

    label: str
    controller: str
    stated_gains: Any
    failed_nominal: int
    cross_track_rmse_m_nominal_mean: float | None
    settling_s_mean_over_events: MeanInterval
    settling_s_per_event: dict[str, MeanInterval]
    time_outside_5deg_s_mean: float | None
    pg_motion_median: float
    fixed_gain: bool | None
    pg_convergence_s: MeanInterval | None
    pg_not_converged: int | None
    pg_convergence_note: str | None


def arch_record(sc: Scenario, ctrl: str, runs: Mapping[str, Run], event_names: Sequence[str]) -> ArchRecord:
    from mfacjax.scenarios.lv2_controllers import gains_source

    r = runs[NOMINAL.name]
    ok = r.ok
    motion = float(np.nanmedian(r.pg_motion[ok])) if ok.any() else math.nan
    fixed = bool(motion < FIXED_GAIN_THRESHOLD) if math.isfinite(motion) else None
    adaptive = fixed is False
    note = None if adaptive else (f"{FIXED_GAIN_LABEL}: the PG moved {motion:.3g} (median pg_motion) < "
                                  f"{FIXED_GAIN_THRESHOLD:g}, no convergence time" if fixed else "no valid run")
    return ArchRecord(sc.labels[ctrl], ctrl, gains_source(ctrl), int(np.sum(~ok)),
                      float(np.nanmean(r.cross[ok])) if ok.any() else None,
                      interval(np.nanmean(r.settle[ok], axis=1)),
                      {n: interval(r.settle[ok, i]) for i, n in enumerate(event_names)},
                      float(np.nanmean(r.band[ok])) if ok.any() else None, motion, fixed,
                      interval(r.pg_conv[ok]) if adaptive else None,
                      int(np.sum(~r.pg_settled[ok])) if adaptive else None, note)


def paired(m: Run, s: Run, field: str, col: int | None = None) -> stats.PairedEffect:
    """M − S of the per-key ``field`` of two runs (a (B, E) field: column ``col``, or the mean over
    the events), paired over the keys valid and finite in both."""
    a, b = (getattr(x, field) if col is None else getattr(x, field)[:, col] for x in (m, s))
    if a.ndim == 2:
        a, b = np.nanmean(a, axis=1), np.nanmean(b, axis=1)
    return stats.paired_effect(a, b, m.ok & np.isfinite(a), s.ok & np.isfinite(b))


def dm(runs: Mapping[str, Run], jump: str) -> tuple[np.ndarray, np.ndarray]:
    """Per key the jump effect ``Δm = RMSE(jump) − RMSE(none)`` [m] and where it is valid."""
    j, n = runs[jump], runs[NOMINAL.name]
    return j.cross - n.cross, j.ok & n.ok


class JumpEffect(NamedTuple):
    """One jump of a pair: ``Δm_M − Δm_S`` [m] paired and its verdict by the refereed rule with C5's δ
    (alone, no Holm: a secondary record), each
    architecture's ``Δm`` (one-sample) and the settling time after the jump M − S [s]."""

    dm_M_minus_dm_S: stats.PairedEffect
    verdict_same_rule: str
    dm_M: stats.PairedEffect
    dm_S: stats.PairedEffect
    settling_after_jump_s_M_minus_S: stats.PairedEffect


class PairRecord(NamedTuple):
    """One pair M/S in ``arms.pairs``: each architecture's :class:`ArchRecord` and the paired M − S
    effects (settling [s], per event, the proxy [s], the PG convergence [s] when both adapt, the
    nominal cross-track RMSE [m], every jump) and the wall time of its runs [s]."""

    M: ArchRecord
    S: ArchRecord
    settling_s_M_minus_S: stats.PairedEffect
    settling_s_per_event_M_minus_S: dict[str, stats.PairedEffect]
    time_outside_5deg_s_M_minus_S: stats.PairedEffect
    pg_convergence_s_M_minus_S: stats.PairedEffect | None
    nominal_cross_track_rmse_M_minus_S: stats.PairedEffect
    jumps: dict[str, JumpEffect]
    wall_s_runs: float


def pair_record(sc: Scenario, pair: Pair, per: Mapping[str, Mapping[str, Run]], event_names: Sequence[str],
                wall_s: float) -> PairRecord:
    """The record of one pair M/S: each architecture's, and the paired M − S effects."""
    m, s = (per[a] for a in ARCHS)
    nm, ns = m[NOMINAL.name], s[NOMINAL.name]
    archs = [arch_record(sc, getattr(pair, a), per[a], event_names) for a in ARCHS]
    n = len(event_names)
    jumps = {}
    for j in JUMPS:
        (am, vm), (as_, vs) = dm(m, j.name), dm(s, j.name)
        e = stats.paired_effect(am, as_, vm, vs)
        jumps[j.name] = JumpEffect(
            e,
            stats.refereed(stats.paired_differences(am, as_, vm, vs)[0], C5.delta, "negative").verdict,
            stats.paired_effect(am, np.zeros_like(am), vm),
            stats.paired_effect(as_, np.zeros_like(as_), vs),
            paired(m[j.name], s[j.name], "settle", n),
        )
    adapt = all(a.fixed_gain is False for a in archs)
    return PairRecord(
        *archs,
        paired(nm, ns, "settle"),
        {e: paired(nm, ns, "settle", i) for i, e in enumerate(event_names)},
        paired(nm, ns, "band"),
        paired(nm, ns, "pg_conv") if adapt else None,
        paired(nm, ns, "cross"),
        jumps,
        wall_s,
    )


class Events(NamedTuple):
    """The events the settling time is measured after: their ``names`` and the arc lengths [m] where
    the turns start."""

    names: list[str]
    turn_start_path_s_m: list[float]
    definition: str = (
        "the first sample (start) and the first active sample whose path_s reaches each turn's start (an arc, "
        "or a vertex where the course changes > 1 deg); in a jump run the jump time is one more event"
    )


class ArchitectureRecord(NamedTuple):
    """C4's and C5's ``arms``: every pair's :class:`PairRecord` by name (the claims' first), the
    jump time [s], the events and the definitions of the settling and PG convergence times."""

    pairs: dict[str, PairRecord]
    jump_time_s: float
    events: Events
    settling_definition: str
    pg_convergence_definition: str


class Trace(NamedTuple):
    """A run's signals for the figures: ``t`` (K,) [s], ``cross_track`` and ``heading_error`` (B, K)
    [m, rad] (NaN once the path is complete) and ``k_fail`` (B,)."""

    t: np.ndarray
    cross_track: np.ndarray
    heading_error: np.ndarray
    k_fail: np.ndarray


class ArchArrays(NamedTuple):
    """What the figures draw of one architecture of a pair: the ``nominal`` and claim's-``jump``
    traces; per key the proxy ``band`` [s], ``valid``, the settling time per event ``settle``
    (B, E) [s], the ``events`` (B, E) [s] and their mean ``settling`` [s], that mean at every band of
    :data:`BANDS_DEG` (``settling_sweep``, B × bands) [s], the nominal cross-track RMSE ``cross``
    (B,) [m]; the claim's jump effect ``dm`` [m] and where valid, and every jump's (``dm_all``,
    B × jumps)."""

    nominal: Trace
    jump: Trace
    band: np.ndarray
    valid: np.ndarray
    settle: np.ndarray
    events: np.ndarray
    settling: np.ndarray
    settling_sweep: np.ndarray
    cross: np.ndarray
    dm: np.ndarray
    valid_dm: np.ndarray
    dm_all: np.ndarray
    valid_dm_all: np.ndarray


class PairArrays(NamedTuple):
    """The arrays of one pair: its multi-loop (``M``) and single-loop (``S``) :class:`ArchArrays`."""

    M: ArchArrays
    S: ArchArrays


class ECArrays(NamedTuple):
    """The arrays of C4 and C5: pair name → :class:`PairArrays` (the claims' pair first), and the
    jump time ``t_jump`` [s]."""

    pairs: dict[str, PairArrays]
    t_jump: np.ndarray


def trace(r: Run) -> Trace:
    act = r.traj.active.astype(bool)  # until the path is complete
    return Trace(r.traj.t[0], np.where(act, r.traj.cross_track.astype(float), np.nan),
                 np.where(act, r.traj.heading_error.astype(float), np.nan), r.k_fail)


def arch_arrays(runs: Mapping[str, Run]) -> ArchArrays:
    nom = runs[NOMINAL.name]
    d, v = dm(runs, JUMPS[0].name)
    dms = [dm(runs, j.name) for j in JUMPS]
    return ArchArrays(trace(nom), trace(runs[JUMPS[0].name]), nom.band, nom.ok, nom.settle, nom.events,
                      np.nanmean(nom.settle, axis=1), np.nanmean(nom.settle_sweep, axis=2).T, nom.cross, d, v,
                      np.stack([x for x, _ in dms], axis=1),
                      np.stack([x for _, x in dms], axis=1))


def run(ctx: Context) -> list[Outcome]:
    """C4 and C5 on Lv.2's feasible path (module docstring)."""
    sc = ctx.lv2
    held = ctx.seeds.held_out()
    s_turns = turn_starts(sc.waypoints)
    event_names = ["start", *(f"turn {i + 1}" for i in range(s_turns.size))]
    tuning: dict[str, Any] = {}
    records: dict[str, PairRecord] = {}
    arrays: dict[str, PairArrays] = {}
    for pair in PAIRS:
        per, wall = {}, 0.0
        for arch in ARCHS:
            ctrl = getattr(pair, arch)
            gains, tuning[arch if pair == PAIRS[0] else f"{pair.name}_{arch}"] = tuned(ctx, sc, ctrl)
            t0 = time.perf_counter()
            per[arch] = runs_of(sc, ctrl, held, gains, s_turns)
            wall += time.perf_counter() - t0
        arrays[pair.name] = PairArrays(*(arch_arrays(per[a]) for a in ARCHS))
        records[pair.name] = pair_record(sc, pair, per, event_names, wall)
    arms = ArchitectureRecord(
        records,
        T_JUMP,
        Events(event_names, s_turns.tolist()),
        f"time from an event until |heading error| last enters the +-{BAND_DEG:g} deg band before the next event "
        "(0 if it "
        "never leaves; the whole interval if it never settles); mfacjax.metrics.settling_times",
        f"time until ||phi - phi_ss|| / ||phi_ss|| of the heading controller's PG stays below {PG_BAND:g}, "
        "phi_ss its mean "
        f"over the last {PG_LAST:.0%} of the mission; only where the median pg_motion >= "
        f"{FIXED_GAIN_THRESHOLD:g} (else "
        "fixed-gain)",
    )
    ec = ECArrays(arrays, np.asarray(T_JUMP))
    pair_labels = {p.name: Pair(p.name, *(sc.labels[getattr(p, a)] for a in ARCHS)) for p in PAIRS}
    m, s = arrays[PAIRS[0].name]
    listed = ", ".join(f"{p.name} ({p.M} / {p.S})" for p in PAIRS)
    notes = [
        f"pairs: {listed}; the claims' pair: {PAIRS[0].name}, the others in arms.pairs.<pair>",
        "stated gains (before the tuning step): "
        + ", ".join(f"{getattr(p, a)}: {getattr(records[p.name], a).stated_gains}" for p in PAIRS for a in ARCHS),
    ]
    notes += [f"{r.label}: {r.pg_convergence_note}" for p in PAIRS for a in ARCHS
              if (r := getattr(records[p.name], a)).pg_convergence_note]
    c4 = Outcome(
        C4,
        m.settling,
        s.settling,
        m.valid & np.isfinite(m.settling),
        s.valid & np.isfinite(s.settling),
        arms=arms,
        tuning=tuning,
        arrays=ec,
        notes=notes + ["the former proxy (time outside 5 deg after 20 s) and the PG convergence time: arms"],
        figure=functools.partial(_c4_figure, events=event_names, pairs=pair_labels),
    )
    bands = []
    for band, spec in C4_BAND_ROWS.items():
        i = BANDS_DEG.index(band)
        a, b = m.settling_sweep[:, i], s.settling_sweep[:, i]
        bands.append(Outcome(spec, a, b, m.valid & np.isfinite(a), s.valid & np.isfinite(b),
                             notes=["secondary: the settling band's sweep; the verdict of C4 uses +-5 deg"]))
    c4b = Outcome(C4B, m.cross, s.cross, m.valid, s.valid, arms={a: getattr(records[PAIRS[0].name], a).label
                                                                   for a in ARCHS},
                  notes=["secondary: accuracy beside C4, the nominal missions of C4; the PID pair's in "
                         "arms.pairs.pid.nominal_cross_track_rmse_M_minus_S of C4"])
    c5 = Outcome(
        C5,
        m.dm,
        s.dm,
        m.valid_dm,
        s.valid_dm,
        arms=arms,
        tuning=tuning,
        arrays=ec,
        notes=notes + [f"the other jumps: arms.pairs.<pair>.jumps (same rule, {', '.join(j.name for j in JUMPS[1:])})"],
        figure=functools.partial(_c5_figure, pairs=pair_labels),
    )
    return [c4, *bands, c4b, c5]


def _c4_figure(arrays: ECArrays, *, events: list[str], pairs: dict[str, Pair]) -> Any:
    from mfacjax.studies.claims import figures as F

    return F.architecture(arrays, events=events, pairs=pairs)


def _c5_figure(arrays: ECArrays, *, pairs: dict[str, Pair]) -> Any:
    from mfacjax.studies.claims import figures as F

    return F.jumps(arrays, jumps=[j.name for j in JUMPS], pairs=pairs)


#: E-C as an experiment of the claims study
EXPERIMENT = Experiment(
    "architecture", SPECS, run, "the multi closed loop converges faster and is less sensitive to jumps", on_lv2=True
)
