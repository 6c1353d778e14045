"""Scenario ``lv2``: the AUV mission of ``mfacjax demo`` (docs/autopilot.md).

T-SEA I from the origin at rest, current 0.2 m/s (direction uniform per seed, kept over trials),
waves (modified Pierson–Moskowitz, H_s 0.5 m, T_p 3.5 s), sensor noise, the waypoint path
:data:`mfacjax.guidance.LV2_WAYPOINTS` at T = 0.1 s over K = 4200 samples (420 s). The four
attitude controllers share the guidance, the rate loops, the vehicle and the ocean, so the
comparison isolates the attitude controller.

Two paths through the same waypoints (same working depth, dive leg and ocean): the sharp polygon
(``turn_radius_m = 0``, three 90° corners a vehicle limited to 2°/s cannot fly: the stress
variant) and the feasible path (``turn_radius_m =`` :data:`FEASIBLE_RADIUS_M` = 50 m: straight
legs joined by arcs of curvature ≤ 0.75 r_lim/U, :func:`mfacjax.guidance.feasible_radius`).
``lv2(turn_radius_m=50)`` or ``lv2(path=FILE)`` (``--path FILE`` on the command line) selects
one; :data:`DEFAULT_TURN_RADIUS_M` is the default's.

Built-in feasible paths by name (:data:`PATHS`, ``lv2(path="survey")``, ``--path survey``): every
one has a turn radius of at least the feasible radius of the vehicle (:func:`feasible_radius` of
the 2°/s rate limit at the cruise speed :data:`CRUISE_SPEED`), checked when this module loads.

The default horizon is planned from the path (:class:`~mfacjax.scenarios.Horizon`): 1.25 times its
3-D length over the cruise speed, plus 15 s for the launch from rest, in whole 10 s (the default
path: 420 s, K = 4200); a horizon too short to finish the path at cruise speed is refused before
a run, one shorter than planned warned of (:meth:`~mfacjax.scenarios.Scenario.check_steps`).
"""

from __future__ import annotations

import math
import os
from typing import Any, NamedTuple

import numpy as np

from mfacjax.base import Status
from mfacjax.guidance import LV2_WAYPOINTS, Path, as_path, feasible_radius, lawnmower, path_length
from mfacjax.ocean import Ocean
from mfacjax.plants.auv.presets import TSEA1_SPEED
from mfacjax.scenarios import register
from mfacjax.scenarios.base import ControllerSpec, Horizon, MetricSpec, Scenario, TuningDefaults, WorstCaseSpace
from mfacjax.scenarios.options import MissionOptions
from mfacjax.scenarios.lv2_controllers import (
    CONTROLLER_TABLE, DEFAULT_GAINS, GAINS_SETTINGS, YAW_RATE_LIMIT, build_autopilot, default_gains, gains_source,
    setting_of,
)

SAMPLE_TIME = 0.1
#: turn radius [m] of the feasible Lv.2 path (T-SEA I at 2°/s and 1.29 m/s needs ≥ 49.3 m)
FEASIBLE_RADIUS_M = 50.0
#: turn radius [m] of the default ``lv2`` path: the feasible path (0 = the sharp polygon, the stress
#: variant: ``--path`` a file with ``"turn_radius_m": 0`` or ``lv2(turn_radius_m=0)``)
DEFAULT_TURN_RADIUS_M = FEASIBLE_RADIUS_M
#: cruise speed U [m/s] of the T-SEA I at 1500 rpm (2.5 kn): the planned horizon's speed
CRUISE_SPEED = TSEA1_SPEED


class MissionPath(NamedTuple):
    """One built-in path: ``name`` (``--path NAME``), ``waypoints`` ``(M, 3)`` NED [m], the turn
    radius ``turn_radius_m`` [m] of its arcs and a one-line ``description``."""

    name: str
    waypoints: tuple
    turn_radius_m: float
    description: str

    @property
    def path(self) -> Path:
        return Path(self.waypoints, self.turn_radius_m)


#: the built-in feasible paths (the default first); their names are :data:`PATH_NAMES`
PATHS = (
    MissionPath("lv2", LV2_WAYPOINTS, FEASIBLE_RADIUS_M,
                "the Lv.2 mission: three 90° corners and a dive from 4 m to 12 m, arcs of 50 m (416 m)"),
    MissionPath("survey", tuple(map(tuple, lawnmower(150.0, 110.0, 3, depth=6.0))), FEASIBLE_RADIUS_M,
                "a lawnmower survey at 6 m: three 150 m lanes 110 m apart, four 90° turns on arcs of 50 m"),
    MissionPath("long", ((0.0, 0.0, 0.0), (30.0, 0.0, 4.0), (200.0, 0.0, 4.0), (300.0, 100.0, 8.0),
                         (300.0, 300.0, 8.0), (150.0, 400.0, 12.0), (0.0, 400.0, 12.0)), 60.0,
                "a long mission: 45° and 90° turns on arcs of 60 m, descending from 4 m to 12 m"),
)
PATH_NAMES = tuple(p.name for p in PATHS)


def builtin_name(source: Any) -> str | None:
    """``source`` when it names a built-in path (one of :data:`PATH_NAMES` that is not a file of
    that name), else ``None``: the one rule by which ``--path``, :func:`mission_path` and the
    results' record tell a name from a file."""
    return source if isinstance(source, str) and source in PATH_NAMES and not os.path.exists(source) else None


def named_path(name: str) -> Path:
    """The built-in path ``name`` (one of :data:`PATH_NAMES`); ``ValueError`` naming them."""
    for p in PATHS:
        if p.name == name:
            return p.path
    raise ValueError(f"path must be one of the built-in paths {PATH_NAMES} or a path file, got {name!r}")


def check_feasible(path: Path, *, what: str = "path") -> None:
    """``ValueError`` unless every turn of ``path`` has a radius of at least the feasible radius of
    the vehicle, :func:`feasible_radius` (2°/s at :data:`CRUISE_SPEED`: 49.3 m)."""
    r_min = feasible_radius(YAW_RATE_LIMIT, CRUISE_SPEED)
    if path.max_curvature > 1.0 / r_min:
        raise ValueError(f"{what}: turn radius {path.turn_radius_m:g} m is below the feasible radius {r_min:.1f} m "
                         f"of the T-SEA I (2 deg/s at {CRUISE_SPEED:.3g} m/s)")


for _p in PATHS:  # the table holds feasible paths only
    check_feasible(_p.path, what=f"built-in path {_p.name!r}")


def planned_horizon(path: Path) -> Horizon:
    """The horizon planned for ``path`` (:class:`~mfacjax.scenarios.Horizon`: its 3-D length at
    :data:`CRUISE_SPEED`, at T = :data:`SAMPLE_TIME`)."""
    return Horizon(_length_3d(path), CRUISE_SPEED, SAMPLE_TIME)


def _length_3d(path: Path) -> float:
    """The 3-D length [m] of ``path``: of its polygon with sharp corners, of its legs and arcs otherwise."""
    return path_length(np.asarray(path)) if path.turn_radius_m == 0.0 else path.length_3d

#: the controllers ``mfacjax demo`` compares by default: the paper's IESO-FFDL-MFAC, traditional
#: CFDL-MFAC, the classic (Gao) ESO baseline and PID (every row stays reachable by ``--controllers``)
DEMO_CONTROLLERS = ("ieso_ffdl", "cfdl", "gao_eso_ffdl", "pid")

#: reported metrics: key → (loop metric, scale, unit, definition)
METRICS = (
    MetricSpec(
        "cross_track_rmse_m", "cross_track_rmse", 1.0, "m", "RMS horizontal distance to the path until completion [m]"
    ),
    MetricSpec(
        "cross_track_max_m",
        "cross_track_max_abs_e",
        1.0,
        "m",
        "max horizontal distance to the path until completion [m]",
    ),
    MetricSpec(
        "corner_deviation_m",
        "corner_deviation",
        1.0,
        "m",
        "max horizontal distance to the path within 30 m of a corner [m]",
    ),
    MetricSpec(
        "depth_rmse_m", "depth_rmse", 1.0, "m", "RMS depth error w.r.t. the path depth at the nearest path point [m]"
    ),
    MetricSpec("heading_rmse_deg", "heading_rmse", 180.0 / math.pi, "deg", "RMS of wrap(psi_R - psi) [deg]"),
    MetricSpec("pitch_rmse_deg", "pitch_rmse", 180.0 / math.pi, "deg", "RMS of theta_R - theta [deg]"),
    MetricSpec("fin_activity_rad", "fin_activity", 1.0, "rad", "total variation of rudder + stern-plane angles [rad]"),
    MetricSpec(
        "energy_kj", "energy", 1e-3, "kJ", "shaft power integral 2*pi*rho*D^5*K_Q0*|n|^3 dt until completion [kJ]"
    ),
    MetricSpec("completion_time_s", "completion_time", 1.0, "s", "time at which the final waypoint was reached [s]"),
)


def _controller(spec: Any, gains: str | None = None) -> ControllerSpec:
    def build(sc: Scenario, dt: Any, variant: str | None, steps: int):
        loop = build_autopilot(spec.name, gains=gains)
        return loop, loop.params(as_path(sc.waypoints), sample_time=sc.sample_time, dtype=dt)

    # the gains mfacjax tune --controller NAME tunes: a PID's own (kp, ki, kd of both loops), else
    # the scenario's MFAC/observer paths that the controller has (TuningDefaults.gains)
    tune = (
        tuple(f"{loop}.controller.{g}" for loop in ("heading", "pitch") for g in ("kp", "ki", "kd"))
        if spec.name == "pid"
        else ()
    )
    return ControllerSpec(
        spec.name,
        spec.label,
        build,
        color=spec.color,
        ls=spec.ls,
        data_model=spec.data_model,
        description=spec.description,
        gains=_jsonable_gains(default_gains(spec.name, gains=gains)),
        tune_gains=tune,
    )


def _jsonable_gains(g: Any) -> Any:
    if isinstance(g, dict):
        return {k: _jsonable_gains(v) for k, v in g.items()}
    if isinstance(g, (tuple, list)):
        return [_jsonable_gains(v) for v in g]
    if isinstance(g, float) and not math.isfinite(g):
        return str(g)
    return g


def _like(ref: Any, new: Any) -> Any:
    """``new`` with every field that is ``None`` in ``ref`` set to ``None`` (the autopilot fills
    the sample periods it leaves out of the tree from its one ``sample_time``)."""
    if ref is None:
        return None
    if hasattr(ref, "_fields"):
        return type(ref)(*(_like(getattr(ref, f), getattr(new, f)) for f in ref._fields))
    return new


def _inputs(loop: Any, steps: int, dt: Any, variant: str | None) -> Any:
    return loop.inputs(steps, dtype=dt)


#: the repeatable yaw-moment profile N_d(s) of the observer experiments: bumps at these arc
#: lengths [m] along the path (on straight legs of the feasible path), alternating in sign
YAW_BUMPS_S = (50.0, 158.0, 380.0)
YAW_BUMPS_WIDTH_M = 10.0


def with_yaw_moment(sc: Scenario, params: dict, amplitude: float = 0.5, at_s: tuple = YAW_BUMPS_S,
                    width: float = YAW_BUMPS_WIDTH_M, weight: Any = (1.0, -1.0, 1.0)) -> dict:
    """``params`` (an autopilot's) with the position-dependent yaw moment ``N_d(s) = A Σ_j w_j
    exp(−|p − p(s_j)|²/(2σ²))`` placed at the arc lengths ``at_s`` of the scenario's path
    (:mod:`mfacjax.ocean.yaw_moment`); ``amplitude`` A [N·m] (0.5 ≈ a 3° rudder) stays a traced
    leaf, ``ocean.yaw_moment.amplitude``, for ``--set``, sweeps and tuning."""
    from mfacjax.ocean import bumps_along, yaw_moment_params

    dt = params["ocean"].yaw_moment.amplitude.dtype
    ym = yaw_moment_params(amplitude, bumps_along(sc.waypoints, at_s), width, weight, dtype=dt)
    return dict(params, ocean=params["ocean"]._replace(yaw_moment=ym))


def _harsh(params: Any, dt: Any) -> Any:
    """Current 0.4 m/s and H_s 1.0 m (twice the mission's)."""
    harsh = Ocean().params(current_speed=0.4, hs=1.0, sample_time=float(params["sample_time"]), dtype=dt)
    return dict(params, ocean=_like(params["ocean"], harsh))


def mission_path(path: Any = None, turn_radius_m: float | None = None) -> Path:
    """The path of the mission: ``path`` — ``None`` (the Lv.2 waypoints with
    :data:`DEFAULT_TURN_RADIUS_M`), waypoints ``(M, 3)`` (sharp corners), a path file
    (``{"waypoints": …, "turn_radius_m": r}``) or a :class:`~mfacjax.guidance.Path`;
    ``turn_radius_m`` [m], when given, replaces its turn radius. A name of :data:`PATH_NAMES`
    (that is not a file) is the built-in path."""
    if builtin_name(path) is not None:
        return as_path(named_path(path), turn_radius_m)
    if path is None:
        return as_path(LV2_WAYPOINTS, DEFAULT_TURN_RADIUS_M if turn_radius_m is None else turn_radius_m)
    return as_path(path, turn_radius_m)


def _path_record(path: Path, source: Any) -> tuple:
    """What the results record of the path: waypoints, turn radius, lengths, the file it came from."""
    out = (("waypoints_ned_m", [list(p) for p in path]), ("turn_radius_m", path.turn_radius_m),
           ("path_length_m", _length_3d(path)), ("path_arc_length_m", path.length))
    if builtin_name(source) is not None:
        return out + (("path_name", source),)
    return out + ((("path_file", str(source)),) if isinstance(source, (str, os.PathLike)) else ())


def schedule_variables(path: Path) -> tuple:
    """The variables a gain schedule of the mission may use (besides ``"time"``), each read from
    the previous step's outputs (true state at ``k``, :mod:`mfacjax.loops.schedule`):
    ``arc_length`` (of the nearest path point, ``path_s``) over ``[0, path length]`` m;
    ``curvature`` of the path there (0 on a leg, 1/r on an arc; piecewise constant) over
    ``[0, max curvature]`` 1/m (refused by the factory of a sharp-cornered path: infinite);
    ``speed`` — surge speed over ground ``u`` over ``[0, 1.5]`` m/s (0 at the launch)."""
    from mfacjax.loops.schedule import Variable

    out = [Variable("arc_length", 0.0, float(path.length), "path_s", 0.0, "m",
                    "horizontal arc length of the nearest path point (true position) [m]")]
    kmax = path.max_curvature
    if 0.0 < kmax < math.inf:
        el = path.elements()
        s0 = np.asarray(el["s0"][1:], np.float64)
        kappa = np.where(el["turn"] != 0.0, 1.0 / np.maximum(el["radius"], 1e-12), 0.0)

        def curvature(o: Any) -> Any:
            import jax.numpy as jnp

            dt = o.path_s.dtype
            e = jnp.searchsorted(jnp.asarray(s0, dt), o.path_s, side="right")
            return jnp.asarray(kappa, dt)[e]

        out.append(Variable("curvature", 0.0, float(kmax), curvature, 0.0, "1/m",
                            "path curvature at the nearest path point (0 on legs, 1/r on arcs) [1/m]"))
    out.append(Variable("speed", 0.0, 1.5, "u", 0.0, "m/s", "surge speed over ground u [m/s] (0 at the launch)"))
    return tuple(out)


def lv2(
    *, steps: int | None = None, path: Any = None, turn_radius_m: float | None = None, gains: str | None = None
) -> Scenario:
    """The Lv.2 mission (see the module docstring); ``steps`` at T = 0.1 s (default: planned from
    the path, :func:`planned_horizon`; 4200 for the default path); ``path`` (a name of
    :data:`PATH_NAMES` too) and
    ``turn_radius_m`` as in :func:`mission_path` (``ValueError`` naming the field on a bad one);
    ``gains`` ∈ ``("tuned", "design")`` the rows' default gains (``None``: ``"tuned"``, the shipped
    gains of the fair tuning protocol where a row has them; :mod:`~mfacjax.scenarios.lv2_controllers`)."""
    gains = setting_of("gains", gains, GAINS_SETTINGS, DEFAULT_GAINS)
    wp = mission_path(path, turn_radius_m)
    horizon = planned_horizon(wp)
    steps = horizon.planned_steps if steps is None else steps
    tuning = TuningDefaults(
        gains=(
            "heading.controller.lam",
            "heading.controller.rho",
            "heading.observer.omega0",
            "pitch.controller.lam",
            "pitch.controller.rho",
            "pitch.observer.omega0",
        ),
        terms=(("cross_track_ise", 1e-3), ("depth_ise", 1e-2), ("fin_activity", 1e-2)),
        steps=50,
        seeds=64,
        horizon=None,
        test_seeds=256,
        lr=0.3,
        grad_mode="forward",
        fail_cost=50.0,
        ok_status=(int(Status.OK), int(Status.NOT_COMPLETED)),
        controller="ieso_ffdl",
        budget_s=150.0,
        validation_seeds=64,
        restarts=3,
        curriculum=(1500, 3000),
    )
    worst = WorstCaseSpace(
        "parameters", metric="cross_track_rmse", steps=12,
        bounds=(("ocean.current.speed", 0.0, 0.4), ("sea.current_direction", 0.0, 2 * math.pi)),
        labels=(("ocean.current.speed", "current speed [m/s]"),
                ("sea.current_direction", "current direction (towards, from north) [rad]")),
    )
    record = (
        ("vehicle", "tsea1"), *_path_record(wp, path),
        ("ocean", {"current_speed_mps": 0.2, "current_direction": "uniform per seed, kept over trials",
                   "waves": "modified PM, Hs 0.5 m, Tp 3.5 s, new phases per trial",
                   "sensor_noise": "position 0.5 m, depth 0.05 m, attitude 0.2 deg, rates 0.1 deg/s, DVL 0.01 m/s"}),
        ("shaft_speed_rpm", 1500.0),
        ("default_gains", {s.name: gains_source(s.name, gains=gains) for s in CONTROLLER_TABLE}),
    )
    return Scenario(
        name="lv2", description="AUV T-SEA I, Lv.2 waypoint mission in current, waves and sensor noise",
        controllers=tuple(_controller(s, gains) for s in CONTROLLER_TABLE), inputs=_inputs, steps=steps,
        main_metric="cross_track_rmse_m", study="mission", default_controllers=("ieso_ffdl",), sample_time=SAMPLE_TIME,
        metrics=METRICS, tuning=tuning, harsh=_harsh, worst_case=worst, record=record, waypoints=wp,
        chunk=4096, options=MissionOptions(seeds=32, trials=3, controllers=tuple(DEMO_CONTROLLERS)),
        schedule_variables=schedule_variables(wp), horizon=horizon,
    )


def lv2_design(**kw: Any) -> Scenario:
    """:func:`lv2` with every row on its design-rule gains (``gains="design"``): the starting
    point of the shipped tuning runs, ``mfacjax tune --scenario mfacjax.scenarios.lv2:lv2_design``."""
    return lv2(gains="design", **kw)


register("lv2", lv2)
