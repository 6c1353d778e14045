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
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from mfacjax import stats
from mfacjax.metrics import FIXED_GAIN_LABEL, FIXED_GAIN_THRESHOLD, pg_convergence_time, settling_times
from mfacjax.scenarios import Scenario
from mfacjax.sim import SaveAt
from mfacjax.studies.claims.auv import metric_of, missing, mission, tuned
from mfacjax.studies.claims.core import ClaimSpec, Outcome, SeedSets

EXPERIMENT = ("E-C architecture: Lv.2 feasible path, IESO-FFDL (and PID beside it) in the multi closed loop M and the single "
              "loop S, each tuned by the same budget")
C4 = ClaimSpec("C4", "The multi closed-loop structure converges faster than a single loop", EXPERIMENT,
               "held-out settling time of the heading error into +-5 deg after the start and after each turn, mean over "
               "the events [s], M - S, paired per seed", "negative")
C5 = ClaimSpec("C5", "The multi closed-loop structure is less sensitive to parameter jumps than a single loop", EXPERIMENT,
               "held-out jump effect dm = cross-track RMSE(rudder C_L x 0.7 from 150 s) - RMSE(no jump) [m], M - S, paired",
               "negative")
SPECS = (C4, C5)
#: pair → architecture → controller row; the first pair is the claims'
PAIRS = {"ieso_ffdl": {"M": "ieso_ffdl", "S": "ieso_ffdl_s"}, "pid": {"M": "pid", "S": "pid_s"}}
ARCHS = PAIRS["ieso_ffdl"]
T_JUMP = 150.0
#: jump name → settings (dotted path, value); the first is claim C5's
JUMPS = {
    "rudder x0.7": (("vehicle.jump.rudder", 0.7),),
    "rudder x0.5": (("vehicle.jump.rudder", 0.5),),
    "inertia x1.3": (("vehicle.jump.inertia", 1.3),),
    "shaft 1500->1100 rpm": (("vehicle.jump.shaft", 1100.0 / 1500.0),),
}
BAND_DEG = 5.0
SKIP_S = 20.0
#: a vertex between two straight elements is a turn when the course changes by more than this [rad]
TURN_MIN_RAD = math.radians(1.0)
#: PG convergence: the band relative to |φ̂_ss| and the final fraction of the mission φ̂_ss is the mean of
PG_BAND, PG_LAST = 0.1, 0.2
#: what E-C keeps per step (every trajectory of each run)
SIGNALS = ("t", "cross_track", "heading_error", "active", "path_s", "phi_heading")


def signals(o: Any) -> dict:
    """The per-step signals E-C keeps (module level: a stable, hashable selector)."""
    return {k: getattr(o, k) for k in SIGNALS}


def parts() -> list[str]:
    """The parts of the toolkit E-C needs that this tree lacks."""
    from mfacjax.plants.auv.vehicle import AUVJump
    from mfacjax.scenarios.lv2_controllers import CONTROLLERS

    need = [f"the single-loop controller {c!r}" for p in PAIRS.values() for c in p.values() if c not in CONTROLLERS]
    if "rudder" not in AUVJump._fields:
        need.append("the vehicle's parameter jumps (vehicle.jump.*)")
    return need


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
        corner = turn[e - 1] == 0 and turn[e] == 0 and abs(np.angle(np.exp(1j * (course[e] - course[e - 1])))) > TURN_MIN_RAD
        if turn[e] != 0 or corner:
            out.append(s0[e])
    return np.asarray(out, float)


def event_times(traj: dict, s_turns: np.ndarray, extra: tuple[float, ...] = ()) -> np.ndarray:
    """(B, 1 + n_turns + len(extra)) event times [s] of each run, in the order start, turns,
    ``extra``: the first sample's time, the first active sample whose ``path_s`` reaches each turn
    (NaN if none), and the ``extra`` times."""
    t = np.asarray(traj["t"], float)
    s = np.asarray(traj["path_s"], float)
    act = np.asarray(traj["active"], bool)
    cols = [t[:, 0]]
    for st in s_turns:
        hit = act & (s >= st)
        cols.append(np.where(hit.any(axis=1), t[np.arange(t.shape[0]), np.argmax(hit, axis=1)], np.nan))
    cols += [np.full(t.shape[0], x) for x in extra]
    return np.stack(cols, axis=1)


def settle(traj: dict, events: np.ndarray) -> np.ndarray:
    """(B, E) settling time [s] of the heading error into ±:data:`BAND_DEG` after each event
    (:func:`mfacjax.metrics.settling_times`, the events sorted in time and the result returned in
    the order of ``events``)."""
    order = np.argsort(events, axis=1)  # NaN (not reached) last
    ev = np.take_along_axis(events, order, axis=1)
    tau, _ = settling_times(np.asarray(traj["heading_error"], float), np.asarray(traj["t"], float)[0], ev,
                            math.radians(BAND_DEG), np.asarray(traj["active"], bool))
    return np.take_along_axis(tau, np.argsort(order, axis=1), axis=1)


def _runs(sc: Scenario, ctrl: str, held: Any, gains: dict, s_turns: np.ndarray) -> dict[str, dict[str, Any]]:
    """Nominal and every jump of :data:`JUMPS` for one controller: per run name the cross-track
    RMSE, validity, settling per event, the proxy, PG motion and convergence, and the trajectory."""
    runs = {}
    for name, settings in (("none", ()), *JUMPS.items()):
        jump = (("vehicle.jump.t", T_JUMP), *settings) if settings else ()
        tr = mission(sc, ctrl, held, gains=gains, settings=jump, save=SaveAt(fn=signals))
        xt, ok = metric_of(tr, sc, "cross_track_rmse_m")
        traj = {k: np.asarray(v) for k, v in tr.last.trajectory.items()}
        ev = event_times(traj, s_turns, (T_JUMP,) if settings else ())
        conv, conv_ok = pg_convergence_time(traj["phi_heading"], traj["t"][0], traj["active"], rel=PG_BAND, last=PG_LAST)
        runs[name] = {"cross": xt, "ok": ok, "settle": settle(traj, ev), "events": ev,
                      "band": outside_band(traj["heading_error"], traj["t"], traj["active"], sc.sample_time),
                      "pg_motion": np.asarray(tr.metrics["pg_motion"][:, -1], float), "pg_conv": conv, "pg_settled": conv_ok,
                      "traj": traj if name in ("none", next(iter(JUMPS))) else None, "k_fail": np.asarray(tr.k_fail[:, -1])}
    return runs


def _arch_record(sc: Scenario, ctrl: str, runs: dict, event_names: list[str]) -> dict[str, Any]:
    from mfacjax.scenarios.lv2_controllers import gains_source

    r = runs["none"]
    ok = r["ok"]
    motion = float(np.nanmedian(r["pg_motion"][ok])) if ok.any() else math.nan
    fixed = bool(motion < FIXED_GAIN_THRESHOLD) if math.isfinite(motion) else None
    rec = {"label": sc.labels[ctrl], "controller": ctrl, "stated_gains": gains_source(ctrl),
           "failed_nominal": int(np.sum(~ok)),
           "cross_track_rmse_m_nominal_mean": float(np.nanmean(r["cross"][ok])) if ok.any() else None,
           "settling_s_mean_over_events": stats.mean_interval(np.nanmean(r["settle"][ok], axis=1)),
           "settling_s_per_event": {n: stats.mean_interval(r["settle"][ok, i]) for i, n in enumerate(event_names)},
           "time_outside_5deg_s_mean": float(np.nanmean(r["band"][ok])) if ok.any() else None,
           "pg_motion_median": motion, "fixed_gain": fixed}
    if fixed is False:
        rec["pg_convergence_s"] = stats.mean_interval(r["pg_conv"][ok])
        rec["pg_not_converged"] = int(np.sum(~r["pg_settled"][ok]))
    else:
        rec["pg_convergence_s"] = None
        rec["pg_convergence_note"] = (f"{FIXED_GAIN_LABEL}: the PG moved {motion:.3g} (median pg_motion) < "
                                      f"{FIXED_GAIN_THRESHOLD:g}, no convergence time" if fixed else "no valid run")
    return rec


def _paired(per: dict, key: str, run: str = "none", col: int | None = None) -> dict[str, Any]:
    m, s = per["M"][run], per["S"][run]
    a, b = (x[key] if col is None else x[key][:, col] for x in (m, s))
    if a.ndim == 2:
        a, b = np.nanmean(a, axis=1), np.nanmean(b, axis=1)
    return stats.paired_effect(a, b, m["ok"] & np.isfinite(a), s["ok"] & np.isfinite(b))._asdict()


def _dm(per: dict, arch: str, jump: str) -> tuple[np.ndarray, np.ndarray]:
    r = per[arch]
    return r[jump]["cross"] - r["none"]["cross"], r[jump]["ok"] & r["none"]["ok"]


def _pair_record(sc: Scenario, pair: dict[str, str], per: dict, event_names: list[str]) -> dict[str, Any]:
    """The record of one pair M/S: each architecture's, and the paired M − S effects."""
    rec: dict[str, Any] = {a: _arch_record(sc, c, per[a], event_names) for a, c in pair.items()}
    rec["settling_s_M_minus_S"] = _paired(per, "settle")
    rec["settling_s_per_event_M_minus_S"] = {n: _paired(per, "settle", col=i) for i, n in enumerate(event_names)}
    rec["time_outside_5deg_s_M_minus_S"] = _paired(per, "band")
    adapt = all(rec[a]["fixed_gain"] is False for a in pair)
    rec["pg_convergence_s_M_minus_S"] = _paired(per, "pg_conv") if adapt else None
    rec["nominal_cross_track_rmse_M_minus_S"] = _paired(per, "cross")
    jumps = {}
    n = len(event_names)
    for j in JUMPS:
        (am, vm), (as_, vs) = _dm(per, "M", j), _dm(per, "S", j)
        e = stats.paired_effect(am, as_, vm, vs)
        jumps[j] = {"dm_M_minus_dm_S": e._asdict(), "verdict_same_rule": stats.verdict(e.ci, "negative"),
                    "dm_M": stats.paired_effect(am, np.zeros_like(am), vm)._asdict(),
                    "dm_S": stats.paired_effect(as_, np.zeros_like(as_), vs)._asdict(),
                    "settling_after_jump_s_M_minus_S": _paired(per, "settle", j, col=n)}
    rec["jumps"] = jumps
    return rec


def run(sc: Scenario, seeds: SeedSets, *, tune: bool = True, cache: dict | None = None) -> list[Outcome]:
    if need := parts():
        return missing(SPECS, need)
    cache = {} if cache is None else cache
    held = seeds.held_out()
    s_turns = turn_starts(sc.waypoints)
    event_names = ["start", *(f"turn {i + 1}" for i in range(s_turns.size))]
    arrays: dict[str, np.ndarray] = {}
    tuning: dict[str, Any] = {}
    records: dict[str, dict[str, Any]] = {}
    per_pair: dict[str, dict] = {}
    first_jump = next(iter(JUMPS))
    for pname, pair in PAIRS.items():
        per, wall = {}, 0.0
        pre = "" if pname == "ieso_ffdl" else f"{pname}_"
        for arch, ctrl in pair.items():
            gains, tuning[pre + arch] = tuned(sc, ctrl, seeds, tune, cache)
            t0 = time.perf_counter()
            per[arch] = runs = _runs(sc, ctrl, held, gains, s_turns)
            wall += time.perf_counter() - t0
            for name, tag in (("none", "nominal"), (first_jump, "jump")):
                r, act = runs[name], runs[name]["traj"]["active"].astype(bool)  # until the path is complete
                arrays[f"t_{pre}{arch}_{tag}"] = r["traj"]["t"][0]
                arrays[f"cross_track_{pre}{arch}_{tag}"] = np.where(act, r["traj"]["cross_track"].astype(float), np.nan)
                arrays[f"heading_error_{pre}{arch}_{tag}"] = np.where(act, r["traj"]["heading_error"].astype(float), np.nan)
                arrays[f"k_fail_{pre}{arch}_{tag}"] = r["k_fail"]
            arrays[f"band_{pre}{arch}"], arrays[f"valid_{pre}{arch}"] = runs["none"]["band"], runs["none"]["ok"]
            arrays[f"settle_{pre}{arch}"], arrays[f"events_{pre}{arch}"] = runs["none"]["settle"], runs["none"]["events"]
            arrays[f"settling_{pre}{arch}"] = np.nanmean(runs["none"]["settle"], axis=1)
            arrays[f"dm_{pre}{arch}"], arrays[f"valid_dm_{pre}{arch}"] = _dm(per, arch, first_jump)
            dms = [_dm(per, arch, j) for j in JUMPS]
            arrays[f"dm_all_{pre}{arch}"] = np.stack([d for d, _ in dms], axis=1)
            arrays[f"valid_dm_all_{pre}{arch}"] = np.stack([v for _, v in dms], axis=1)
        per_pair[pname] = per
        records[pname] = dict(_pair_record(sc, pair, per, event_names), wall_s_runs=wall)
    arrays["t_jump"] = np.asarray(T_JUMP)
    first = next(iter(PAIRS))
    arms = {**records[first], **{p: r for p, r in records.items() if p != first}, "jump_time_s": T_JUMP,
            "events": {"names": event_names, "turn_start_path_s_m": s_turns.tolist(),
                       "definition": "the first sample (start) and the first active sample whose path_s reaches each turn's "
                                     "start (an arc, or a vertex where the course changes > 1 deg); in a jump run the jump "
                                     "time is one more event"},
            "settling_definition": f"time from an event until |heading error| last enters the +-{BAND_DEG:g} deg band before "
                                   "the next event (0 if it never leaves; the whole interval if it never settles); "
                                   "mfacjax.metrics.settling_times",
            "pg_convergence_definition": f"time until ||phi - phi_ss|| / ||phi_ss|| of the heading controller's PG stays "
                                         f"below {PG_BAND:g}, phi_ss its mean over the last {PG_LAST:.0%} of the mission; "
                                         f"only where the median pg_motion >= {FIXED_GAIN_THRESHOLD:g} (else fixed-gain)"}
    labels = {a: sc.labels[c] for a, c in ARCHS.items()}
    pair_labels = {p: {a: sc.labels[c] for a, c in pair.items()} for p, pair in PAIRS.items()}
    per = per_pair[first]
    okm, oks = per["M"]["none"]["ok"], per["S"]["none"]["ok"]
    listed = ", ".join(f"{p} ({pr['M']} / {pr['S']})" for p, pr in PAIRS.items())
    notes = [f"pairs: {listed}; the claims' pair: {first}, the others in arms.<pair>",
             "stated gains (before the tuning step): " + ", ".join(f"{c}: {records[p][a]['stated_gains']}"
                                                                    for p, pr in PAIRS.items() for a, c in pr.items())]
    notes += [f"{records[p][a]['label']}: {records[p][a]['pg_convergence_note']}" for p, pr in PAIRS.items() for a in pr
              if records[p][a].get("pg_convergence_note")]
    c4 = Outcome(C4, arrays["settling_M"], arrays["settling_S"], okm & np.isfinite(arrays["settling_M"]),
                 oks & np.isfinite(arrays["settling_S"]), arms=arms, tuning=tuning, arrays=arrays,
                 notes=notes + ["the former proxy (time outside 5 deg after 20 s) and the PG convergence time: arms"],
                 figure=lambda arr: _figure(arr, labels, "C4", event_names, pair_labels))
    c5 = Outcome(C5, arrays["dm_M"], arrays["dm_S"], arrays["valid_dm_M"], arrays["valid_dm_S"], arms=arms, tuning=tuning,
                 arrays=arrays, notes=notes + [f"the other jumps: arms.jumps (same rule, {', '.join(list(JUMPS)[1:])})"],
                 figure=lambda arr: _figure(arr, labels, "C5", event_names, pair_labels))
    return [c4, c5]


def _figure(arrays: dict[str, np.ndarray], labels: dict[str, str], which: str, events: list[str],
            pairs: dict[str, dict[str, str]]) -> Any:
    from mfacjax.figures import claims as F

    if which == "C4":
        return F.architecture(arrays, labels, events=events, pairs=pairs)
    return F.jumps(arrays, labels, jumps=list(JUMPS), pairs=pairs)
