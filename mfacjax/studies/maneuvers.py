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
from collections.abc import Callable
from functools import partial
from typing import Any, NamedTuple

import jax
import numpy as np

from mfacjax.loops.open_loop import OpenLoop, ZigZag
from mfacjax.ocean import Ocean
from mfacjax.plants.auv import AUV, PRESET_INFO
from mfacjax.plants.auv.presets import PRESETS
from mfacjax.sim import SaveAt, rollout
from mfacjax.studies.result import Definition, StudyResult, definitions

VEHICLES = tuple(PRESETS)
APPROACH_S = 60.0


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
    vehicle = (
        AUV(vehicle_name, **({} if n_sub is None else {"n_sub": n_sub}))
        if isinstance(vehicle_name, str)
        else vehicle_name
    )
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
    seconds = kind("speed").seconds if seconds is None else seconds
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
    seconds = kind("turn").seconds if seconds is None else seconds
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
    seconds = kind("pitch").seconds if seconds is None else seconds
    rpm = PRESET_INFO[vehicle]["rpm_max"] if rpm is None else rpm
    tr, K0 = _approach_then(vehicle, rpm, seconds, approach, stern_deg=stern, **kw)
    last = tr["t"] >= tr["t"][-1] - 10.0
    ddown = np.gradient(tr["down"], tr["t"])
    res = dict(steady_pitch_deg=float(np.degrees(np.mean(tr["pitch"][last]))),
               steady_depth_rate_mps=float(np.mean(ddown[last])))
    return res, tr | {"k_execute": K0}


def zigzag_trial(vehicle="remus100", rpm=None, rudder=10.0, heading=10.0, seconds=None, approach=APPROACH_S, **kw):
    seconds = kind("zigzag").seconds if seconds is None else seconds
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
    return dict(
        method="RK4",
        order=4,
        sample_time_s=sample_time,
        n_sub=v.n_sub,
        substep_s=sample_time / v.n_sub,
        crossflow="closed form" if v.n_strips is None else f"{v.n_strips} midpoint strips",
        actuators=v.actuators,
    )


# ----------------------------------------------------------------------------- the trial table
class Inputs(NamedTuple):
    """The inputs a trial reads besides the shaft speed and its length: ``rudder`` [deg],
    ``stern`` [deg], ``heading`` (the zig-zag check angle) [deg], ``approach`` [s]."""

    rudder: float
    stern: float
    heading: float
    approach: float


class Kind(NamedTuple):
    """One manoeuvring trial of :data:`TABLE`: ``name``; ``run(vehicle, rpm, seconds, inputs, kw)
    -> (results, trajectory, recorded inputs)``; ``seconds`` its default length after the
    approach [s]; ``rudder`` its default rudder angle [deg] (``None``: no rudder input); ``takes``:
    the :class:`Inputs` fields it reads (the CLI refuses the others for it)."""

    name: str
    run: Callable[..., tuple[dict, dict, dict]]
    seconds: float
    rudder: float | None = None
    takes: tuple[str, ...] = ()


def _speed(vehicle, rpm, seconds, i: Inputs, kw):
    res, tr = speed_trial(vehicle, rpm, seconds, **kw)
    return res, tr, {}


def _turn(vehicle, rpm, seconds, i: Inputs, kw):
    res, tr = turn_trial(vehicle, rpm, i.rudder, seconds, i.approach, **kw)
    return res, tr, dict(rudder_deg=i.rudder)


def _pitch(vehicle, rpm, seconds, i: Inputs, kw):
    res, tr = pitch_trial(vehicle, rpm, i.stern, seconds, i.approach, **kw)
    return res, tr, dict(stern_deg=i.stern)


def _zigzag(vehicle, rpm, seconds, i: Inputs, kw):
    res, tr = zigzag_trial(vehicle, rpm, i.rudder, i.heading, seconds, i.approach, **kw)
    return res, tr, dict(rudder_deg=i.rudder, heading_deg=i.heading)


#: the manoeuvring trials. Adding one: a function ``(vehicle, rpm, seconds, inputs, kw) ->
#: (results, trajectory, recorded inputs)``, an entry here, a panel in
#: :func:`mfacjax.figures.maneuvers.maneuver` and its name in ``mfacjax.cli.maneuver.KINDS``
#: (written out there so that parsing imports no JAX; a test keeps the two equal).
TABLE: tuple[Kind, ...] = (
    Kind("speed", _speed, 120.0),
    Kind("turn", _turn, 120.0, rudder=15.0, takes=("rudder", "approach")),
    Kind("pitch", _pitch, 90.0, takes=("stern", "approach")),
    Kind("zigzag", _zigzag, 60.0, rudder=10.0, takes=("rudder", "heading", "approach")),
)
KINDS: tuple[str, ...] = tuple(k.name for k in TABLE)
#: trial → its default length after the approach [s]
DEFAULT_SECONDS: dict[str, float] = {k.name: k.seconds for k in TABLE}


def kind(name: str) -> Kind:
    """The table entry ``name``; ``ValueError`` naming the allowed values otherwise."""
    for k in TABLE:
        if k.name == name:
            return k
    raise ValueError(f"kind must be one of {KINDS}, got {name!r}")


class ManeuverRecord(NamedTuple):
    """``maneuver_<kind>.json``: ``trial`` (the kind), ``vehicle`` and its ``preset``; ``inputs``
    (``rpm``, ``seconds`` [s], ``approach_s`` [s], and the kind's ``rudder_deg`` / ``stern_deg`` /
    ``heading_deg``); ``ocean`` (current, waves, seed; ``current_speed_mps`` [m/s], ``hs_m`` [m],
    ``tp_s`` [s]); ``integrator`` (RK4 sub-steps, cross-flow model, actuators); ``units``;
    ``results`` (the kind's measures, SI, degrees where the key says deg); ``versions``."""

    trial: str
    vehicle: str
    preset: dict[str, Any]
    inputs: dict[str, Any]
    ocean: dict[str, Any]
    integrator: dict[str, Any]
    units: str
    results: dict[str, Any]
    versions: dict[str, str]


#: field → meaning and units of ``maneuver_<kind>.json`` (written beside the record)
DEFINITIONS: dict[str, Definition] = definitions(
    ManeuverRecord,
    trial=Definition("the trial kind (mfacjax.studies.maneuvers.TABLE)"),
    vehicle=Definition("the vehicle preset"),
    preset=Definition("the preset's record: name, mass, full shaft speed, ..."),
    inputs=Definition(
        "shaft speed, trial length and approach, the kind's rudder / stern / heading angles", "rpm, s, deg"
    ),
    ocean=Definition(
        "current and waves of the trial: on/off, seed, current speed, significant height, peak period", "m/s, m, s"
    ),
    integrator=Definition("what integrated the vehicle: RK4 sub-steps, cross-flow model, actuator lags", "s"),
    units=Definition("the units of the results"),
    results=Definition("the trial's measures (module docstring: definitions)", "SI; deg where the key says deg"),
    versions=Definition("package versions, XLA flags, git commit"),
)


def run_trial(kind_name: str, vehicle: str = "remus100", *, rpm: float | None = None, rudder: float | None = None,
              stern: float = 5.0, heading: float = 10.0, seconds: float | None = None, approach: float = APPROACH_S,
              current: bool = False, waves: bool = False, seed: int = 0, sample_time: float = 0.1,
              n_sub: int | None = None) -> StudyResult:
    """One trial of ``kind_name`` (:data:`TABLE`) with the given inputs: a :class:`StudyResult`
    ``maneuver_<kind>`` whose record is a :class:`ManeuverRecord`, ``data`` the trajectory
    (signal → (K,)), and the figure ``maneuver_<kind>.png``; nothing is written (``.save(dir)``)."""
    from mfacjax._io import versions

    k = kind(kind_name)
    if vehicle not in VEHICLES:
        raise ValueError(f"vehicle must be one of {VEHICLES}, got {vehicle!r}")
    kw = dict(sample_time=sample_time, n_sub=n_sub, current=current, waves=waves, seed=seed)
    rpm = rpm if rpm is not None else PRESET_INFO[vehicle]["rpm_max"]
    seconds = seconds if seconds is not None else k.seconds
    given = Inputs(k.rudder if rudder is None else rudder, stern, heading, approach)
    res, tr, used = k.run(vehicle, rpm, seconds, given, kw)
    inputs = dict(rpm=rpm, seconds=seconds, approach_s=approach if "approach" in k.takes else 0.0, **used)
    record = ManeuverRecord(
        k.name, vehicle, PRESET_INFO[vehicle], inputs,
        dict(current=current, waves=waves, seed=seed, current_speed_mps=0.2 if current else 0.0,
             hs_m=0.5 if waves else 0.0, tp_s=3.5 if waves else None),
        _integrator(AUV(vehicle, **({} if n_sub is None else {"n_sub": n_sub})), sample_time),
        "SI; angles in degrees where the key says deg", res, versions(),
    )
    name = f"maneuver_{k.name}"
    return StudyResult.of(
        name, record, tr, definitions=DEFINITIONS, figures={f"{name}.png": lambda: figure(record, tr)}
    )


def figure(record: ManeuverRecord, tr: dict):
    """The trial's figure (:func:`mfacjax.figures.maneuvers.maneuver`) from its record and trajectory."""
    from mfacjax.figures.maneuvers import maneuver

    name = PRESET_INFO[record.vehicle]["name"]
    return maneuver(
        record.trial, record.results, tr, title=f"{name}: {record.trial} trial at {record.inputs['rpm']:.0f} rpm"
    )
