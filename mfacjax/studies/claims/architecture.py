"""Experiment E-C, claims C4 and C5: the multi closed loop M (attitude controller → rate command
→ rate PI → fins) against the single loop S (attitude controller → fins), IESO-FFDL in both,
each tuned by the same budget on the feasible Lv.2 path.

* C4 (converges faster): the time the heading error spends outside ±5° after the first 20 s [s]
  — the sum of the settling periods after every turn (and after the start's transient), i.e. the
  settling time of the heading-error envelope below 5° summed over the mission. M minus S,
  paired per key (negative: M settles faster).
* C5 (less sensitive to parameter jumps): the change a jump causes on the same key,
  ``Δm = m(jump) − m(no jump)`` of the cross-track RMSE, M minus S, paired (negative: M less
  sensitive). The claim's jump: rudder lift slope × 0.7 from t = 150 s; the other jumps (rudder
  × 0.5, inertia and added mass × 1.3, shaft 1500 → 1100 rpm) are recorded beside it with their
  own paired intervals.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mfacjax import stats
from mfacjax.scenarios import Scenario
from mfacjax.studies.claims.auv import metric_of, missing, mission, tuned
from mfacjax.studies.claims.core import ClaimSpec, Outcome, SeedSets

EXPERIMENT = "E-C architecture: Lv.2 feasible path, IESO-FFDL in the multi closed loop M and the single loop S, each tuned by the same budget"
C4 = ClaimSpec("C4", "The multi closed-loop structure converges faster than a single loop", EXPERIMENT,
               "held-out time with |heading error| > 5 deg after the first 20 s [s], M - S, paired per seed", "negative")
C5 = ClaimSpec("C5", "The multi closed-loop structure is less sensitive to parameter jumps than a single loop", EXPERIMENT,
               "held-out jump effect dm = cross-track RMSE(rudder C_L x 0.7 from 150 s) - RMSE(no jump) [m], M - S, paired",
               "negative")
SPECS = (C4, C5)
ARCHS = {"M": "ieso_ffdl", "S": "ieso_ffdl_s"}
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


def parts() -> list[str]:
    """The parts of the toolkit E-C needs that this tree lacks."""
    from mfacjax.plants.auv.vehicle import AUVJump
    from mfacjax.scenarios.lv2_controllers import CONTROLLERS

    need = [f"the single-loop controller {c!r}" for c in ARCHS.values() if c not in CONTROLLERS]
    if "rudder" not in AUVJump._fields:
        need.append("the vehicle's parameter jumps (vehicle.jump.*)")
    return need


def outside_band(heading_error: np.ndarray, t: np.ndarray, active: np.ndarray, dt: float) -> np.ndarray:
    """Per run, the time [s] with ``|heading error| > 5°`` while the mission is active, after
    ``SKIP_S``: (B, K) arrays → (B,)."""
    use = active.astype(bool) & (t > SKIP_S)
    return np.sum((np.abs(heading_error) > math.radians(BAND_DEG)) & use, axis=1) * dt


def run(sc: Scenario, seeds: SeedSets, *, tune: bool = True, cache: dict | None = None) -> list[Outcome]:
    if need := parts():
        return missing(SPECS, need)
    cache = {} if cache is None else cache
    held = seeds.held_out()
    arrays: dict[str, np.ndarray] = {}
    tuning, per = {}, {}
    for arch, ctrl in ARCHS.items():
        gains, tuning[arch] = tuned(sc, ctrl, seeds, tune, cache)
        runs = {}
        for name, settings in (("none", ()), *JUMPS.items()):
            jump = (("vehicle.jump.t", T_JUMP), *settings) if settings else ()
            tr = mission(sc, ctrl, held, gains=gains, settings=jump)
            xt, ok = metric_of(tr, sc, "cross_track_rmse_m")
            traj = tr.last.trajectory
            runs[name] = {"cross": xt, "ok": ok,
                          "band": outside_band(np.asarray(traj["heading_error"]), np.asarray(traj["t"]),
                                               np.asarray(traj["active"]), sc.sample_time)}
            if name in ("none", next(iter(JUMPS))):
                tag = f"{arch}_{'jump' if settings else 'nominal'}"
                arrays[f"t_{tag}"] = np.asarray(traj["t"])[0]
                act = np.asarray(traj["active"]).astype(bool)  # until the path is complete
                arrays[f"cross_track_{tag}"] = np.where(act, np.asarray(traj["cross_track"], float), np.nan)
                arrays[f"heading_error_{tag}"] = np.where(act, np.asarray(traj["heading_error"], float), np.nan)
                arrays[f"k_fail_{tag}"] = np.asarray(tr.k_fail[:, -1])
        per[arch] = runs
        arrays[f"band_{arch}"], arrays[f"valid_{arch}"] = runs["none"]["band"], runs["none"]["ok"]
    first = next(iter(JUMPS))

    def dm(arch: str, jump: str) -> tuple[np.ndarray, np.ndarray]:
        r = per[arch]
        return r[jump]["cross"] - r["none"]["cross"], r[jump]["ok"] & r["none"]["ok"]

    for arch in ARCHS:
        arrays[f"dm_{arch}"], arrays[f"valid_dm_{arch}"] = dm(arch, first)
    arrays["t_jump"] = np.asarray(T_JUMP)
    labels = {a: sc.labels[c] for a, c in ARCHS.items()}
    jumps = {}
    for j in JUMPS:
        (am, vm), (as_, vs) = dm("M", j), dm("S", j)
        e = stats.paired_effect(am, as_, vm, vs)
        jumps[j] = {"dm_M_minus_dm_S": e._asdict(), "verdict_same_rule": stats.verdict(e.ci, "negative"),
                    "dm_M": stats.paired_effect(am, np.zeros_like(am), vm)._asdict(),
                    "dm_S": stats.paired_effect(as_, np.zeros_like(as_), vs)._asdict()}
    nominal = stats.paired_effect(per["M"]["none"]["cross"], per["S"]["none"]["cross"], per["M"]["none"]["ok"],
                                  per["S"]["none"]["ok"])._asdict()
    arms = {a: {"label": labels[a], "controller": ARCHS[a], "failed_nominal": int(np.sum(~per[a]["none"]["ok"])),
                "cross_track_rmse_m_nominal_mean": float(np.nanmean(per[a]["none"]["cross"])),
                "time_outside_5deg_s_mean": float(np.nanmean(per[a]["none"]["band"]))} for a in ARCHS}
    arms["nominal_cross_track_rmse_M_minus_S"] = nominal
    arms["jumps"] = jumps
    arms["jump_time_s"] = T_JUMP
    c4 = Outcome(C4, per["M"]["none"]["band"], per["S"]["none"]["band"], per["M"]["none"]["ok"], per["S"]["none"]["ok"],
                 arms=arms, tuning=tuning, arrays=arrays, figure=lambda arr: _figure(arr, labels, "C4"))
    c5 = Outcome(C5, arrays["dm_M"], arrays["dm_S"], arrays["valid_dm_M"], arrays["valid_dm_S"], arms=arms, tuning=tuning,
                 arrays=arrays, notes=[f"the other jumps: arms.jumps (same rule, {', '.join(list(JUMPS)[1:])})"],
                 figure=lambda arr: _figure(arr, labels, "C5"))
    return [c4, c5]


def _figure(arrays: dict[str, np.ndarray], labels: dict[str, str], which: str) -> Any:
    from mfacjax.figures import claims as F

    return F.architecture(arrays, labels) if which == "C4" else F.jumps(arrays, labels)
