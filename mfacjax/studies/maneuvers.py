"""Standard manoeuvring trials of the open-loop vehicle (``mfacjax maneuver``).

Definitions (open loop, calm water unless a current or waves are asked for; after a straight
approach at the trial's shaft speed, from rest, long enough to be steady):

* **speed**: constant shaft speed from rest. ``steady_speed_mps``: speed through the water at the
  end of the run, once its change over 5 s is below 0.1 % (``steady`` records whether it was);
  ``time_to_90pct_s``: first time at 90 % of it.
* **turn**: rudder step after the approach. ``turning_diameter_m = 2U/r`` from the steady speed
  ``U`` and yaw rate ``r`` (mean of the last 10 s); ``advance_m``: distance travelled along the
  original heading when the heading has changed by 90°; ``transfer_m``: lateral offset then;
  ``tactical_diameter_m``: lateral offset at 180°; ``drift_angle_deg = atan2(v_r, u_r)`` in the
  steady turn.
* **pitch**: stern-plane step after the approach; ``steady_pitch_deg`` and
  ``steady_depth_rate_mps`` (mean of the last 10 s; depth rate positive diving).
* **zigzag** δ/ψ (10°/10° default): rudder +δ until the heading has changed by +ψ, then −δ until
  −ψ, and so on; ``first_overshoot_deg``, ``second_overshoot_deg``: how far the heading change goes
  beyond ±ψ after the first and second rudder reversals.

Signs: positive rudder turns to starboard, positive stern plane pitches the nose down (Fossen).
"""

from __future__ import annotations

import math
from functools import partial

import jax
import numpy as np

from mfacjax.loops.open_loop import OpenLoop, ZigZag
from mfacjax.ocean import Ocean
from mfacjax.plants.auv import AUV, PRESET_INFO
from mfacjax.plants.auv.presets import PRESETS
from mfacjax.sim import SaveAt, rollout

KINDS = ("speed", "turn", "pitch", "zigzag")
VEHICLES = tuple(PRESETS)
APPROACH_S = 60.0
DEFAULT_SECONDS = {"speed": 120.0, "turn": 120.0, "pitch": 90.0, "zigzag": 60.0}


# ----------------------------------------------------------------------------- simulation
_FIELDS = ("north", "east", "down", "roll", "pitch", "yaw", "u", "v", "w", "p", "q", "r", "rudder", "stern", "rpm")


def _record(out):
    """What a trial keeps of each step of the open loop (a static function: one compilation)."""
    y = out.y
    return dict(t=out.t, **{f: getattr(y, f) for f in _FIELDS}, ur=out.ur, vr=out.vr, wr=out.wr)


_SAVE = SaveAt(fn=_record)


@partial(jax.jit, static_argnums=0)
def _run(loop: OpenLoop, params, key, xs):
    return rollout(loop, params, key, xs, save=_SAVE).trajectory


def _setup(vehicle_name, sample_time, n_sub, current, waves, seed, param_overrides):
    # ``vehicle_name``: a preset name, or an AUV (the model variant of an accuracy study)
    vehicle = AUV(vehicle_name, **({} if n_sub is None else {"n_sub": n_sub})) if isinstance(vehicle_name, str) else vehicle_name
    p_v = vehicle.params(sample_time, **(param_overrides or {}))
    ocean = Ocean(current=current, waves=waves, noise=False)
    p_o = ocean.params(sample_time=sample_time)
    return vehicle, p_v, ocean, p_o, jax.random.key(seed)


def run_schedule(vehicle_name="remus100", *, rudder, stern, rpm, sample_time=0.1, n_sub=None, current=False,
                 waves=False, seed=0, zigzag=None, param_overrides=None):
    """Run per-step command arrays (rad, rad, rpm) through :class:`mfacjax.loops.open_loop.OpenLoop`
    and :func:`mfacjax.sim.rollout`, from rest; ``zigzag = (δ, ψ, k_execute)`` [rad, rad, step]
    replaces the rudder by the zig-zag schedule. Returns a dict of NumPy traces (with ``t = 0``
    prepended)."""
    vehicle, p_v, ocean, p_o, key = _setup(vehicle_name, sample_time, n_sub, current, waves, seed, param_overrides)
    dt = p_v.mass.dtype
    sched = None if zigzag is None else ZigZag()
    loop = OpenLoop(vehicle, ocean, sched)
    p_s = None if zigzag is None else sched.params(*zigzag, dtype=dt)
    params = loop.params(p_v, p_o, vehicle.init(p_v), p_s)
    rec = _run(loop, params, key, loop.inputs(rudder, stern, rpm, dtype=dt))
    out = {k: np.concatenate([[0.0], np.asarray(v)]) for k, v in rec.items()}
    out["speed_through_water"] = np.sqrt(out["ur"] ** 2 + out["vr"] ** 2 + out["wr"] ** 2)
    return out


def _steps(seconds, T):
    return int(round(seconds / T))


def _cross_at(x, y, level):
    """Linear interpolation of ``y`` where ``x`` first reaches ``level`` (NaN if never)."""
    idx = np.nonzero(x >= level)[0]
    if idx.size == 0:
        return float("nan")
    i = idx[0]
    if i == 0:
        return float(y[0])
    f = (level - x[i - 1]) / (x[i] - x[i - 1])
    return float(y[i - 1] + f * (y[i] - y[i - 1]))


def speed_trial(vehicle="remus100", rpm=None, seconds=None, **kw):
    T = kw.get("sample_time", 0.1)
    seconds = DEFAULT_SECONDS["speed"] if seconds is None else seconds
    rpm = PRESET_INFO[vehicle]["rpm_max"] if rpm is None else rpm
    K = _steps(seconds, T)
    tr = run_schedule(vehicle, rudder=np.zeros(K), stern=np.zeros(K), rpm=np.full(K, rpm), **kw)
    U = tr["speed_through_water"]
    Us = float(U[-1])
    n5 = _steps(5.0, T)
    steady = bool(abs(U[-1] - U[-1 - n5]) < 1e-3 * abs(U[-1]))
    return dict(steady_speed_mps=Us, time_to_90pct_s=_cross_at(U, tr["t"], 0.9 * Us), steady=steady), tr


def _approach_then(vehicle, rpm, seconds, approach, rudder_deg=0.0, stern_deg=0.0, zigzag=None, **kw):
    T = kw.get("sample_time", 0.1)
    K0, K1 = _steps(approach, T), _steps(seconds, T)
    K = K0 + K1
    rud = np.where(np.arange(K) >= K0, math.radians(rudder_deg), 0.0)
    ste = np.where(np.arange(K) >= K0, math.radians(stern_deg), 0.0)
    zz = None if zigzag is None else (math.radians(zigzag[0]), math.radians(zigzag[1]), K0)
    return run_schedule(vehicle, rudder=rud, stern=ste, rpm=np.full(K, rpm), zigzag=zz, **kw), K0


def turn_trial(vehicle="remus100", rpm=None, rudder=15.0, seconds=None, approach=APPROACH_S, **kw):
    seconds = DEFAULT_SECONDS["turn"] if seconds is None else seconds
    rpm = PRESET_INFO[vehicle]["rpm_max"] if rpm is None else rpm
    tr, K0 = _approach_then(vehicle, rpm, seconds, approach, rudder_deg=rudder, **kw)
    psi0 = tr["yaw"][K0]
    dpsi = np.degrees(np.abs(tr["yaw"][K0:] - psi0))
    dN = tr["north"][K0:] - tr["north"][K0]
    dE = tr["east"][K0:] - tr["east"][K0]
    along = dN * math.cos(psi0) + dE * math.sin(psi0)
    lateral = np.abs(-dN * math.sin(psi0) + dE * math.cos(psi0))
    last = tr["t"] >= tr["t"][-1] - 10.0
    U = float(np.mean(tr["speed_through_water"][last]))
    r = float(np.mean(tr["r"][last]))
    drift = float(np.degrees(np.mean(np.arctan2(tr["vr"][last], tr["ur"][last]))))
    res = dict(
        turning_diameter_m=2.0 * U / abs(r) if r != 0 else float("inf"),
        tactical_diameter_m=_cross_at(dpsi, lateral, 180.0),
        advance_m=_cross_at(dpsi, along, 90.0),
        transfer_m=_cross_at(dpsi, lateral, 90.0),
        steady_yaw_rate_degps=math.degrees(r),
        steady_speed_mps=U,
        drift_angle_deg=drift,
    )
    return res, tr | {"k_execute": K0}


def pitch_trial(vehicle="remus100", rpm=None, stern=5.0, seconds=None, approach=APPROACH_S, **kw):
    seconds = DEFAULT_SECONDS["pitch"] if seconds is None else seconds
    rpm = PRESET_INFO[vehicle]["rpm_max"] if rpm is None else rpm
    tr, K0 = _approach_then(vehicle, rpm, seconds, approach, stern_deg=stern, **kw)
    last = tr["t"] >= tr["t"][-1] - 10.0
    ddown = np.gradient(tr["down"], tr["t"])
    res = dict(steady_pitch_deg=float(np.degrees(np.mean(tr["pitch"][last]))),
               steady_depth_rate_mps=float(np.mean(ddown[last])))
    return res, tr | {"k_execute": K0}


def zigzag_trial(vehicle="remus100", rpm=None, rudder=10.0, heading=10.0, seconds=None, approach=APPROACH_S, **kw):
    seconds = DEFAULT_SECONDS["zigzag"] if seconds is None else seconds
    rpm = PRESET_INFO[vehicle]["rpm_max"] if rpm is None else rpm
    tr, K0 = _approach_then(vehicle, rpm, seconds, approach, zigzag=(rudder, heading), **kw)
    dpsi = np.degrees(tr["yaw"][K0:] - tr["yaw"][K0])
    rud = tr["rudder"][K0:]
    # reversals: the commanded sign changes; find from the actual rudder's sign of motion
    cmd_sign = np.sign(np.where(np.abs(rud) > 1e-9, rud, 0.0))
    rev = []
    cur = 1.0
    for i, dp in enumerate(dpsi):
        if cur > 0 and dp >= heading:
            rev.append(i)
            cur = -1.0
        elif cur < 0 and dp <= -heading:
            rev.append(i)
            cur = 1.0
    del cmd_sign
    first = second = float("nan")
    if len(rev) >= 2:
        first = float(np.max(dpsi[rev[0]:rev[1]]) - heading)
    if len(rev) >= 3:
        second = float(-np.min(dpsi[rev[1]:rev[2]]) - heading)
    elif len(rev) == 2:
        second = float(-np.min(dpsi[rev[1]:]) - heading)
    res = dict(first_overshoot_deg=first, second_overshoot_deg=second,
               reversal_times_s=[float(tr["t"][K0 + i]) for i in rev], rudder_deg=float(rudder))
    return res, tr | {"k_execute": K0, "dpsi_deg": dpsi, "check_deg": float(heading)}


# ----------------------------------------------------------------------------- figures
def _integrator(v: AUV, sample_time: float) -> dict:
    """What integrated the vehicle: RK4 sub-steps, the cross-flow model, the actuator lags."""
    return dict(method="RK4", order=4, sample_time_s=sample_time, n_sub=v.n_sub, substep_s=sample_time / v.n_sub,
                crossflow="closed form" if v.n_strips is None else f"{v.n_strips} midpoint strips", actuators=v.actuators)


def run_trial(kind: str, vehicle: str = "remus100", *, rpm: float | None = None, rudder: float | None = None, stern: float = 5.0,
              heading: float = 10.0, seconds: float | None = None, approach: float = APPROACH_S, current: bool = False,
              waves: bool = False, seed: int = 0, sample_time: float = 0.1, n_sub: int | None = None) -> tuple[dict, dict, dict]:
    """One trial of ``kind`` with the given inputs: ``(record, results, trajectory)`` where
    ``record`` is the JSON content of ``maneuver_<kind>.json`` (inputs, ocean, integrator, units,
    results, versions)."""
    from mfacjax._io import versions

    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if vehicle not in VEHICLES:
        raise ValueError(f"vehicle must be one of {VEHICLES}, got {vehicle!r}")
    kw = dict(sample_time=sample_time, n_sub=n_sub, current=current, waves=waves, seed=seed)
    inputs = dict(rpm=rpm if rpm is not None else PRESET_INFO[vehicle]["rpm_max"],
                  seconds=seconds if seconds is not None else DEFAULT_SECONDS[kind],
                  approach_s=approach if kind != "speed" else 0.0)
    if kind == "speed":
        res, tr = speed_trial(vehicle, inputs["rpm"], inputs["seconds"], **kw)
    elif kind == "turn":
        inputs["rudder_deg"] = 15.0 if rudder is None else rudder
        res, tr = turn_trial(vehicle, inputs["rpm"], inputs["rudder_deg"], inputs["seconds"], approach, **kw)
    elif kind == "pitch":
        inputs["stern_deg"] = stern
        res, tr = pitch_trial(vehicle, inputs["rpm"], stern, inputs["seconds"], approach, **kw)
    else:
        inputs["rudder_deg"] = 10.0 if rudder is None else rudder
        inputs["heading_deg"] = heading
        res, tr = zigzag_trial(vehicle, inputs["rpm"], inputs["rudder_deg"], heading, inputs["seconds"], approach, **kw)
    record = dict(
        trial=kind, vehicle=vehicle, preset=PRESET_INFO[vehicle], inputs=inputs,
        ocean=dict(current=current, waves=waves, seed=seed, current_speed_mps=0.2 if current else 0.0,
                   hs_m=0.5 if waves else 0.0, tp_s=3.5 if waves else None),
        integrator=_integrator(AUV(vehicle, **({} if n_sub is None else {"n_sub": n_sub})), sample_time),
        units="SI; angles in degrees where the key says deg", results=res, versions=versions(),
    )
    return record, res, tr


def figure(kind: str, vehicle: str, record: dict, res: dict, tr: dict):
    """The trial's figure."""
    from mfacjax.figures.maneuvers import maneuver

    name = PRESET_INFO[vehicle]["name"]
    return maneuver(kind, res, tr, title=f"{name}: {kind} trial at {record['inputs']['rpm']:.0f} rpm")
