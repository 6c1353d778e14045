"""The AUV's multi closed-loop autopilot composed from blocks (docs/autopilot.md §2, docs/equations.md §5).

Step ``k`` in causal order:

1. **ocean** at the vehicle's true position: fluid velocity/acceleration (current + waves) and
   the position-dependent yaw moment ``N_d`` (:mod:`mfacjax.ocean.yaw_moment`, none by default);
2. **sensors**: noisy position, attitude, rates, DVL velocity (:meth:`mfacjax.ocean.Ocean.measure`);
3. **navigation** (:class:`mfacjax.guidance.Navigation`): a complementary filter of the position
   fixes and DVL dead reckoning gives ``p̂(k)``;
4. **guidance** (:class:`mfacjax.guidance.LOS`) on ``p̂(k)``: ``ψ_R``, ``θ_R``;
5. **attitude loops** — two :class:`~mfacjax.loops.channel.Channel` s, passed in: heading (``y = ψ``
   wrapped, ``u = r_c``; its controller must wrap angles) and pitch (``y = θ``, ``u = q_c``);
6. **rate loops** — two controllers, passed in (an incremental PI by default): from ``r_c − r``
   to the rudder command and from ``q − q_c`` to the stern-plane command (positive stern plane
   pitches the nose down, so that loop acts on ``−q``), limited to the fin saturation and rate;
7. **vehicle**: one sample of the 6-DOF model at constant shaft speed, ``N_d`` its external yaw
   moment, at time ``t = kT`` (its parameter jumps, ``vehicle.jump``, act from ``jump.t``).

Any controller of the contract :mod:`mfacjax.controllers.base` fits steps 5 and 6; which ones a
study compares, with which gains, is its scenario's table (nothing here knows a controller by
name). Everything else — guidance, rate loops, vehicle, ocean — is shared, so a comparison
isolates the attitude controller.

**One sample period**: ``params["sample_time"]`` (given once to :meth:`Autopilot.params`; not a
gain: no declared range, so tuning never lists it). The blocks' own period fields (``T``,
``sample_time``) are ``None`` in the params tree and filled from it inside the step
(:meth:`Autopilot.resolve`).

Params are a dict, so paths read ``heading.controller.lam`` or ``pitch.observer.omega0``.
:func:`guarded` wraps the loop in the generic :class:`~mfacjax.loops.Metrics` (tracking metrics
until the path is complete, fin activity, energy, corner deviation, completion time) and
:class:`~mfacjax.loops.Guard` (non-finite, surfaced, left the working depth, left the corridor,
not completed), so every wrapper — :func:`~mfacjax.loops.truncate_gradients` included — applies.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax._validate import float_dtype
from mfacjax.angles import wrap_pi
from mfacjax.base import Status, dtype_of
from mfacjax.controllers import PID
from mfacjax.controllers.base import ControllerInputs
from mfacjax.guidance import LOS, LOSInputs, Navigation, path_projection
from mfacjax.loops.channel import Channel, ChannelInputs, ChannelParams
from mfacjax.loops.wrappers import First, Guard, Metrics, Peak, Total, pg_metrics
from mfacjax.metrics import pg_deviation
from mfacjax.observers import learn_feedforward
from mfacjax.ocean import Ocean, OceanInputs
from mfacjax.plants.auv import AUV, AUVInputs
from mfacjax.plants.auv.power import shaft_power


class SafetyParams(NamedTuple):
    """surface_depth [m] (depth above it: surfaced; negative = above the mean surface),
    max_depth [m] (working depth), corridor [m] (largest 3-D distance to the path),
    dive_depth [m] (the vehicle counts as submerged once deeper than this).

    ``surfaced`` means *broke the surface again after having dived*: the Lv.2 vehicle is launched
    at the surface (depth 0), where a neutrally buoyant hull at rest rides the wave orbits (up to
    the crest height, ≈ H_s for the largest waves of a 400 s record) before it has the speed to
    dive — that is the launch, not a failure of the autopilot (measured: without this rule 1 seed
    in 8 was flagged in the first seconds for every controller alike)."""

    surface_depth: Array
    max_depth: Array
    corridor: Array
    dive_depth: Array

    def constraints(self) -> dict[str, C.Interval]:
        return {"max_depth": C.positive(), "corridor": C.positive(), "dive_depth": C.nonnegative()}


class SeaParams(NamedTuple):
    """current_direction [rad]: NaN draws it from the run's key (per seed); a finite value fixes it
    (the trial learner keeps one seed's current over its trials). rpm: constant shaft speed [rpm]."""

    current_direction: Array
    rpm: Array

    def constraints(self) -> dict[str, C.Interval]:
        return {"rpm": C.Interval(0.0, math.inf, lo_open=False)}


class AutopilotInputs(NamedTuple):
    """Per step: ``k``, the IESO feedforward of each attitude loop, and the guidance-level
    feedforward ``psi_ff``, ``theta_ff`` [rad] added to ψ_R, θ_R before the attitude loops
    (learning over trials, :mod:`mfacjax.learning`); shape (K,) each, zeros by default."""

    k: Array
    f_ff_heading: Array
    f_ff_pitch: Array
    psi_ff: Array | None = None
    theta_ff: Array | None = None


class AutopilotOutputs(NamedTuple):
    """Step ``k`` (true values unless ``_meas``)."""

    t: Array              # (k+1) T [s]
    north: Array          # position at k+1 [m]
    east: Array
    down: Array
    roll: Array           # attitude at k+1 [rad]
    pitch: Array
    yaw: Array
    u: Array              # body velocities over ground at k+1 [m/s]
    v: Array
    w: Array
    p: Array              # angular rates at k+1 [rad/s]
    q: Array
    r: Array
    rudder: Array         # actual fin angles at k+1 [rad]
    stern: Array
    psi_ref: Array        # ψ_R, θ_R from guidance at k [rad]
    theta_ref: Array
    r_cmd: Array          # attitude-loop outputs [rad/s]
    q_cmd: Array
    rudder_cmd: Array     # rate-loop outputs [rad]
    stern_cmd: Array
    cross_track: Array    # horizontal distance to the path at k+1 [m]
    depth_error: Array    # depth − path depth at the nearest path point, at k+1 [m]
    distance: Array       # 3-D distance to the path at k+1 [m]
    heading_error: Array  # wrap(ψ_R − ψ(k+1)) [rad]
    pitch_error: Array    # θ_R − θ(k+1) [rad]
    f_hat_heading: Array  # observers' f̂ (0 without observer)
    f_hat_pitch: Array
    current_direction: Array
    segment: Array        # int32 active guidance segment
    done: Array           # bool: final waypoint reached
    flag: Array           # int32 monitor code of this step (0 ok, else a Status)
    active: Array         # bool: the path was not yet complete before this step (metrics count it)
    heading_du: Array     # Δr_c, Δq_c, Δδr_c, Δδs_c applied by the four controllers at k
    pitch_du: Array
    rudder_du: Array
    stern_du: Array
    fin_change: Array     # |Δδr| + |Δδs| of the actual fins over the step [rad]
    energy_step: Array    # shaft energy P T of the step [J] (mfacjax.plants.auv.power)
    near_corner: Array  # bool: within corner_radius of an inner waypoint (horizontally) at k+1
    path_s: Array  # arc length along the path of the nearest path point at k+1 [m] (mfacjax.guidance.path_projection)
    phi_heading: Array    # PG estimate φ̂(k) of each attitude controller, (L,); zeros (1,) without data model
    phi_pitch: Array
    pg_deviation: Array   # max_i |φ̂_i(k) − φ̂_i(1)| / |φ̂_i(1)| over both loops (0 without data model)
    residual_heading: Array  # data-model residual on the true state: ψ(k+1) − ψ(k) − φ̂(k)ᵀΔH_true(k) [rad]
    residual_pitch: Array    # the same for the pitch loop: θ(k+1) − θ(k) − φ̂(k)ᵀΔH_true(k) [rad]


# ----------------------------------------------------------------------------- the one sample period
#: Field names under which a block's params hold its sample period [s].
PERIOD_FIELDS = ("T", "sample_time")


def _map_periods(tree: Any, fn: Callable[[str, Any], Any], path: str = "") -> Any:
    """``tree`` with every sample-period field of its params nodes replaced by ``fn(path, value)``."""
    if hasattr(tree, "_fields"):
        return type(tree)(*(fn(f"{path}{f}", v) if f in PERIOD_FIELDS and not hasattr(v, "_fields")
                            else _map_periods(v, fn, f"{path}{f}.") for f, v in zip(tree._fields, tree)))
    if isinstance(tree, dict):
        return {k: _map_periods(v, fn, f"{path}{k}.") for k, v in tree.items()}
    return tree


def period_kwargs(fn: Callable[..., Any], T: float) -> dict[str, float]:
    """``{"T": T}`` or ``{"sample_time": T}`` if ``fn`` (a block's ``params``) takes its sample
    period under that name, else ``{}``: how the autopilot hands its one period to a block."""
    names = inspect.signature(fn).parameters
    return {n: T for n in PERIOD_FIELDS if n in names}


def _strip(part: Any, name: str, T: float, given: bool) -> Any:
    """``part`` with its sample-period fields set to ``None``; a *given* part whose period differs
    from ``T`` is refused by name (defaults built here carry the block's own default period)."""
    def drop(path: str, v: Any) -> None:
        if given and v is not None:
            x = C.concrete_float(v)
            # compared at the part's precision: a float32 part holds 0.1 as 0.100000001
            tol = (
                4 * float(jnp.finfo(jnp.asarray(v).dtype).eps)
                if jnp.issubdtype(jnp.asarray(v).dtype, jnp.floating)
                else 1e-9
            )
            if x is not None and abs(x - T) > tol * T:
                raise ValueError(
                    f"{name}.{path} = {x:g} differs from sample_time = {T:g}: the autopilot has one sample period"
                )
        return None

    return _map_periods(part, drop)


# ----------------------------------------------------------------------------- the loop
#: ``"M"``: attitude → rate command → rate loop → fins; ``"S"``: attitude → fins.
ARCHITECTURES = ("M", "S")


def _phi1(params: ChannelParams) -> Array | None:
    """φ̂(1) (L,) of a channel's controller, ``None`` for one without PG estimator."""
    pg = getattr(params.controller, "pg", None)
    return None if pg is None else jnp.stack(pg.phi1, axis=-1)


@dataclasses.dataclass(frozen=True)
class Autopilot:
    """The multi closed-loop autopilot (static configuration; see the module docstring).

    Attributes:
      heading, pitch: the attitude :class:`~mfacjax.loops.channel.Channel` s (controller ± observer);
        the heading controller must wrap angles (``wrap_angle=True``).
      yaw_rate, pitch_rate: the rate-loop controllers (:mod:`mfacjax.controllers.base` contract).
      vehicle, ocean, guidance, navigation: the blocks (T-SEA I, the Lv.2 ocean, ALOS, the
        complementary position filter by default).
      corner_radius: radius [m] around each inner waypoint within which the corner deviation is taken.
      architecture: ``"M"`` (default) the multi closed loop: attitude controller → rate command →
        rate loop → fins; ``"S"`` the single loop: the attitude controllers command the fins
        directly (heading: ``u = δr``; pitch: ``u = −δs``, so that a nose-up θ needs a positive
        ``u``), the rate loops are not run, no rate-command limit (the channels carry the fin limits).
        docs/autopilot.md, "Single loop".
      defaults: optional table of default parameters, ``defaults(autopilot, waypoints, *,
        sample_time, dtype, vehicle) -> {part: () -> params}`` (hashable; e.g. a scenario's
        controller table), called by :meth:`params` for the parts not given.
    """

    heading: Channel
    pitch: Channel
    yaw_rate: Any = PID()
    pitch_rate: Any = PID()
    vehicle: AUV = AUV("tsea1")
    ocean: Ocean = Ocean()
    guidance: LOS = LOS("alos")
    navigation: Navigation = Navigation()
    corner_radius: float = 30.0
    defaults: Any = None
    architecture: str = "M"

    def __post_init__(self) -> None:
        if self.architecture not in ARCHITECTURES:
            raise ValueError(f"architecture must be one of {ARCHITECTURES}, got {self.architecture!r}")
        for name in ("heading", "pitch"):
            if not isinstance(getattr(self, name), Channel):
                raise ValueError(f"{name} must be a mfacjax.loops.Channel, got {type(getattr(self, name)).__name__}")
        if not getattr(self.heading.controller, "wrap_angle", False):
            raise ValueError(
                "heading: the heading controller must wrap angles (wrap_angle=True): y = ψ is wrapped to (−π, π]"
            )
        from mfacjax.protocol import (
            check_block,
        )  # the environment block (a user's own ocean) named at build, as a SISO loop's

        check_block(self.ocean, "ocean")

    #: the codes of the step's ``flag`` (the guard's ``monitor``)
    statuses = (Status.SURFACED, Status.LEFT_DEPTH, Status.LEFT_CORRIDOR)

    # ------------------------------------------------------------------ params
    def fin_limits(self, vehicle: Any, sample_time: float) -> dict[str, float]:
        """The rate loops' output limits from the vehicle's fins: ``±fin_max``, ``fin_rate_max T``."""
        fin_max, fin_rate = float(vehicle.fin_max), float(vehicle.fin_rate_max)
        return dict(u_min=-fin_max, u_max=fin_max, du_max=fin_rate * sample_time)

    def params(self, waypoints, *, sample_time: float = 0.1, dtype=None, **parts: Any) -> dict:
        """Parameters ``{"sample_time", "vehicle", "ocean", "guidance", "navigation", "heading",
        "pitch", "yaw_rate", "pitch_rate", "sea", "safety"}``; a part left out comes from
        :attr:`defaults` when set, else from its block's defaults (rate loops limited by
        :meth:`fin_limits`). ``sample_time`` [s] is the one sample period (``ValueError`` if a
        given part holds another)."""
        C.positive().check("sample_time", sample_time)
        T, dt = float(sample_time), float_dtype(dtype)
        known = (
            "vehicle",
            "ocean",
            "guidance",
            "navigation",
            "heading",
            "pitch",
            "yaw_rate",
            "pitch_rate",
            "sea",
            "safety",
        )
        unknown = sorted(set(parts) - set(known))
        if unknown:
            raise ValueError(f"unknown autopilot part(s) {unknown}; the parts are {list(known)}")
        given = {k: v for k, v in parts.items() if v is not None}
        p_v = given.get("vehicle")
        if p_v is None:
            p_v = self.vehicle.params(sample_time=T, dtype=dt)
        table = (
            {} if self.defaults is None else dict(self.defaults(self, waypoints, sample_time=T, dtype=dt, vehicle=p_v))
        )
        lim = self.fin_limits(p_v, T)
        build = {
            "vehicle": lambda: p_v,
            "ocean": lambda: self.ocean.params(sample_time=T, dtype=dt),
            "guidance": lambda: self.guidance.params(waypoints, T=T, dtype=dt),
            "navigation": lambda: self.navigation.params(T=T, dtype=dt),
            "heading": lambda: self._channel_defaults(self.heading, T, dt),
            "pitch": lambda: self._channel_defaults(self.pitch, T, dt),
            "yaw_rate": lambda: self.yaw_rate.params(**lim, **period_kwargs(self.yaw_rate.params, T), dtype=dt),
            "pitch_rate": lambda: self.pitch_rate.params(**lim, **period_kwargs(self.pitch_rate.params, T), dtype=dt),
            "sea": lambda: C.validate(SeaParams(*(jnp.asarray(v, dt) for v in (math.nan, 1500.0)))),
            "safety": lambda: C.validate(SafetyParams(*(jnp.asarray(v, dt) for v in (-0.5, 60.0, 50.0, 1.0)))),
        }
        out: dict[str, Any] = {"sample_time": jnp.asarray(T, dt)}
        for k in known:
            if k in given:
                out[k] = _strip(given[k], k, T, given=True)
            else:
                out[k] = _strip((table[k] if k in table else build[k])(), k, T, given=False)
        self.check(out)
        return out

    @staticmethod
    def _channel_defaults(ch: Channel, T: float, dt) -> ChannelParams:
        cp = ch.controller.params(**period_kwargs(ch.controller.params, T), dtype=dt)
        op = None if ch.observer is None else ch.observer.params(T=T, dtype=dt)
        return ChannelParams(cp, op)

    def resolve(self, params: dict) -> dict:
        """The params tree with every block's sample-period field set to ``params["sample_time"]``
        (what the blocks receive inside :meth:`step`)."""
        T = params["sample_time"]
        return {k: (v if k == "sample_time" else _map_periods(v, lambda path, _: T)) for k, v in params.items()}

    def check(self, params: dict) -> None:
        """Validate every part against its declared ranges with the sample period in place
        (e.g. an observer's ``ω0 < 2/T``); ``ValueError`` naming the path and the range."""
        C.positive().check("sample_time", params["sample_time"])
        for k, v in self.resolve(params).items():
            for node, prefix in _params_nodes(v, f"{k}."):
                for name, interval in C.constraints_of(node).items():
                    interval.check(prefix + name, getattr(node, name))

    def inputs(self, K: int, dtype=None) -> AutopilotInputs:
        dt = float_dtype(dtype)
        z = jnp.zeros((K,), dt)
        return AutopilotInputs(k=jnp.arange(K, dtype=jnp.int32), f_ff_heading=z, f_ff_pitch=z, psi_ff=z, theta_ff=z)

    # ------------------------------------------------------------------ protocol
    def init(self, params: dict, key: Array) -> dict:
        p = self.resolve(params)
        p_v, sea = p["vehicle"], p["sea"]
        s_v = self.vehicle.init(p_v)
        s_o = self.ocean.init(p["ocean"], key)
        cur = s_o.current
        d = jnp.where(jnp.isnan(sea.current_direction), cur.direction, sea.current_direction)
        s_o = s_o._replace(current=cur._replace(direction=d, mean_direction=d))
        y0 = self.vehicle.output(p_v, s_v)
        return {
            "vehicle": s_v, "ocean": s_o, "guidance": self.guidance.init(p["guidance"]),
            "navigation": self.navigation.init(p["navigation"], y0),
            "heading": self.heading.init(p["heading"], y0.yaw),
            "pitch": self.pitch.init(p["pitch"], y0.pitch),
            "yaw_rate": self.yaw_rate.init(p["yaw_rate"]), "pitch_rate": self.pitch_rate.init(p["pitch_rate"]),
            "dived": jnp.zeros((), bool), "residual_heading": self._residual_init(y0.yaw.dtype),
            "residual_pitch": self._residual_init(y0.yaw.dtype, "pitch"),
        }

    # ------------------------------------------------------------------ the attitude loops' data-model residuals
    def _residual_init(self, dt, part: str = "heading") -> tuple:
        """``(y(k−1) true, y(k−1) measured, Δy window true, measured)`` of the ``part`` loop
        (``y = ψ`` or ``θ``; windows: its controller's ``Ly`` scalars each); zero before step 0 like
        the controller's ``y(−1)`` (docs/equations.md §6)."""
        n = getattr(getattr(self, part).controller, "Ly", 0)
        z = jnp.zeros((), dt)
        return (z, z, (z,) * n, (z,) * n)

    def _residual(self, st: tuple, y_true: Array, y_meas: Array, phi: Array, increment: Array, wrap: bool = True):
        """The data-model prediction ``φ̂(k)ᵀΔH_true(k)`` on the true attitude: the controller's
        ``φ̂(k)ᵀΔH(k)`` with its ``Ly`` measured ``Δy`` replaced by the true ones (``wrap``: the
        increments wrapped to (−π, π], the heading's; the pitch's are not)."""
        t_prev, m_prev, win_t, win_m = st
        n = len(win_t)
        w = wrap_pi if wrap else (lambda x: x)
        if n:
            win_t = (w(y_true - t_prev),) + win_t[:-1]
            win_m = (w(y_meas - m_prev),) + win_m[:-1]
        pred = increment
        for i in range(n):
            pred = pred + phi[i] * (win_t[i] - win_m[i])
        return (y_true, y_meas, win_t, win_m), pred

    def step(self, params: dict, state: dict, inputs: AutopilotInputs):
        k = inputs.k
        p = self.resolve(params)
        p_v, p_o, sea, saf = p["vehicle"], p["ocean"], p["sea"], p["safety"]
        dt = dtype_of(params)
        T = params["sample_time"]
        zero = jnp.zeros((), dt)
        y = self.vehicle.output(p_v, state["vehicle"])
        s_o, fluid = self.ocean.step(p_o, state["ocean"], OceanInputs(k, y.north, y.east, y.down))
        m = self.ocean.measure(p_o, s_o, k, y)
        s_n, nav = self.navigation.step(p["navigation"], state["navigation"], m)
        s_g, g = self.guidance.step(p["guidance"], state["guidance"], LOSInputs(nav.north, nav.east, nav.down))
        # the guidance-level feedforward of the trial learner enters as a correction of ψ_R, θ_R
        psi_ref = g.psi_ref if inputs.psi_ff is None else wrap_pi(g.psi_ref + inputs.psi_ff.astype(dt))
        theta_ref = g.theta_ref if inputs.theta_ff is None else g.theta_ref + inputs.theta_ff.astype(dt)
        s_h, c_h = self.heading.step(p["heading"], state["heading"],
                                     ChannelInputs(wrap_pi(m.yaw), psi_ref, inputs.f_ff_heading.astype(dt)))
        s_p, c_p = self.pitch.step(p["pitch"], state["pitch"],
                                   ChannelInputs(m.pitch, theta_ref, inputs.f_ff_pitch.astype(dt)))
        if self.architecture == "M":
            r_cmd, q_cmd = c_h.u, c_p.u
            # rate loops (stern plane: positive pitches the nose down, so it acts on −q)
            s_yr, o_yr = self.yaw_rate.step(p["yaw_rate"], state["yaw_rate"], ControllerInputs(m.r, r_cmd, zero))
            s_pr, o_pr = self.pitch_rate.step(
                p["pitch_rate"], state["pitch_rate"], ControllerInputs(-m.q, -q_cmd, zero)
            )
            rudder_cmd, stern_cmd, rudder_du, stern_du = o_yr.u, o_pr.u, o_yr.du, o_pr.du
        else:  # single loop: the attitude channels command the fins (pitch through u = −δs)
            r_cmd = q_cmd = zero
            s_yr, s_pr = state["yaw_rate"], state["pitch_rate"]
            rudder_cmd, stern_cmd, rudder_du, stern_du = c_h.u, -c_p.u, c_h.du, -c_p.du
        s_v, y1 = self.vehicle.step(p_v, state["vehicle"], AUVInputs.with_fluid(rudder_cmd, stern_cmd, sea.rpm, fluid,
                                                                                   t=k.astype(dt) * T))
        # errors on the true state at k+1
        h, dz, dist, s_path = path_projection(p["guidance"].path, y1.north, y1.east, y1.down)
        e_psi = wrap_pi(g.psi_ref - y1.yaw)
        e_th = g.theta_ref - y1.pitch
        # monitors; the corridor holds until the final waypoint is reached (the run goes on past it)
        before = state["guidance"].done
        flag = jnp.int32(Status.OK)
        flag = jnp.where((dist > saf.corridor) & ~before, jnp.int32(Status.LEFT_CORRIDOR), flag)
        flag = jnp.where(y1.down > saf.max_depth, jnp.int32(Status.LEFT_DEPTH), flag)
        dived = state["dived"] | (y1.down > saf.dive_depth)
        flag = jnp.where(dived & (y1.down < saf.surface_depth), jnp.int32(Status.SURFACED), flag)
        wp = p["guidance"].waypoints[1:-1]
        if wp.shape[0]:
            near = jnp.min((wp[:, 0] - y1.north) ** 2 + (wp[:, 1] - y1.east) ** 2) < self.corner_radius**2
        else:
            near = jnp.zeros((), bool)
        s_r, pred = self._residual(state["residual_heading"], y.yaw, wrap_pi(m.yaw), c_h.phi, c_h.increment)
        s_rp, pred_p = self._residual(state["residual_pitch"], y.pitch, m.pitch, c_p.phi, c_p.increment, wrap=False)
        no_phi = jnp.zeros((1,), dt)
        new = {"vehicle": s_v, "ocean": s_o, "guidance": s_g, "navigation": s_n, "heading": s_h, "pitch": s_p,
               "yaw_rate": s_yr, "pitch_rate": s_pr, "dived": dived, "residual_heading": s_r,
               "residual_pitch": s_rp}
        out = AutopilotOutputs(
            t=(k + 1).astype(dt) * T,
            north=y1.north,
            east=y1.east,
            down=y1.down,
            roll=y1.roll,
            pitch=y1.pitch,
            yaw=y1.yaw,
            u=y1.u,
            v=y1.v,
            w=y1.w,
            p=y1.p,
            q=y1.q,
            r=y1.r,
            rudder=y1.rudder,
            stern=y1.stern,
            psi_ref=g.psi_ref,
            theta_ref=g.theta_ref,
            r_cmd=r_cmd,
            q_cmd=q_cmd,
            rudder_cmd=rudder_cmd,
            stern_cmd=stern_cmd,
            cross_track=h,
            depth_error=dz,
            distance=dist,
            heading_error=e_psi,
            pitch_error=e_th,
            f_hat_heading=c_h.f_hat,
            f_hat_pitch=c_p.f_hat,
            current_direction=s_o.current.direction,
            segment=g.segment,
            done=g.done,
            flag=flag,
            active=~before,
            heading_du=c_h.du,
            pitch_du=c_p.du,
            rudder_du=rudder_du,
            stern_du=stern_du,
            fin_change=jnp.abs(y1.rudder - y.rudder) + jnp.abs(y1.stern - y.stern),
            energy_step=shaft_power(p_v, y1.rpm) * T,
            near_corner=near,
            path_s=s_path,
            phi_heading=c_h.phi if c_h.phi.shape[-1] else no_phi,
            phi_pitch=c_p.phi if c_p.phi.shape[-1] else no_phi,
            pg_deviation=jnp.zeros((), dt),  # set below, from the same pairs the pg metrics read
            residual_heading=wrap_pi(y1.yaw - y.yaw) - pred,
            residual_pitch=(y1.pitch - y.pitch) - pred_p,
        )
        dev = jnp.zeros((), dt)
        for phi, phi1 in pg_pairs(p, out):
            dev = jnp.maximum(dev, pg_deviation(phi, phi1))
        return new, out._replace(pg_deviation=dev)

    def learner(self, *, lead: int | None = None, q_window: int = 25) -> "AutopilotLearner":
        return AutopilotLearner(lead=lead if lead is not None else 3, q_window=q_window,
                                heading_observer=self.heading.observer is not None,
                                pitch_observer=self.pitch.observer is not None)


@dataclasses.dataclass(frozen=True)
class AutopilotLearner:
    """Trial-to-trial learning of each attitude loop's IESO feedforward (docs/equations.md §4):
    ``f_ff,j+1(k) = f_ff,j(k) + γ Q[f̂_j(k + lead)]`` per loop (γ: that loop's observer ``gamma``;
    :func:`mfacjax.observers.learn_feedforward`), for :func:`mfacjax.sim.run_trials`. It also keeps
    each seed's current direction from its first trial, so that the repeated path is run in the
    same current (waves and sensor noise are new each trial). Without an observer nothing is
    learned. State: ``(f_ff_heading (K,), f_ff_pitch (K,), current direction)``.
    """

    lead: int = 3
    q_window: int = 25
    heading_observer: bool = True
    pitch_observer: bool = True

    def init(self, params: dict, xs: Any):
        return (xs.f_ff_heading, xs.f_ff_pitch, params["sea"].current_direction)

    def apply(self, state, params: dict, xs: Any):
        fh, fp, d = state
        params = dict(params)
        params["sea"] = params["sea"]._replace(current_direction=d)
        return params, xs._replace(f_ff_heading=fh, f_ff_pitch=fp)

    def save(self, out: Any):
        return (out.f_hat_heading, out.f_hat_pitch, out.current_direction)

    def update(self, state, params: dict, recorded):
        fh, fp, _ = state
        z = jnp.zeros((), fh.dtype)
        gh = params["heading"].observer.gamma if self.heading_observer else z
        gp = params["pitch"].observer.gamma if self.pitch_observer else z
        fh = learn_feedforward(fh, recorded[0], gh, lead=self.lead, q_window=self.q_window)
        fp = learn_feedforward(fp, recorded[1], gp, lead=self.lead, q_window=self.q_window)
        return (fh, fp, recorded[2][0])



def _params_nodes(tree: Any, prefix: str):
    """Every params node (NamedTuple) of ``tree`` with its path prefix (``"pitch.observer."``)."""
    if hasattr(tree, "_fields"):
        yield tree, prefix
        for f, v in zip(tree._fields, tree):
            yield from _params_nodes(v, f"{prefix}{f}.")
    elif isinstance(tree, dict):
        for k, v in tree.items():
            yield from _params_nodes(v, f"{prefix}{k}.")


# ----------------------------------------------------------------------------- selectors and the guarded loop
def commands(out: AutopilotOutputs):
    """Selector of every command (for the guard's non-finite input check)."""
    return (out.r_cmd, out.q_cmd, out.rudder_cmd, out.stern_cmd)


def vehicle_state(out: AutopilotOutputs):
    """Selector of the vehicle state at k+1 (for the guard's non-finite output check)."""
    return (out.north, out.east, out.down, out.roll, out.pitch, out.yaw, out.u, out.v, out.w, out.p, out.q, out.r)


def errors(out: AutopilotOutputs) -> dict[str, Array]:
    """The tracking errors: cross-track and depth error at the nearest path point [m], heading
    and pitch error [rad]."""
    return {
        "cross_track": out.cross_track,
        "depth": out.depth_error,
        "heading": out.heading_error,
        "pitch": out.pitch_error,
    }


def efforts(out: AutopilotOutputs) -> dict[str, Array]:
    """The input increment behind each error: rudder and stern-plane commands for the path
    errors, the rate commands for the attitude errors."""
    return {"cross_track": out.rudder_du, "depth": out.stern_du, "heading": out.heading_du, "pitch": out.pitch_du}


def sample_time(params: dict) -> Array:
    """The autopilot's one sample period (for :class:`~mfacjax.loops.Metrics`)."""
    return params["sample_time"]


def pg_pairs(params: dict, out: AutopilotOutputs) -> tuple[tuple[Array, Array], ...]:
    """The attitude loops' PG estimators as ``(φ̂(k) (L,), φ̂(1) (L,))`` (a controller without
    one left out), for :func:`mfacjax.loops.wrappers.pg_metrics` and ``pg_deviation``."""
    pairs = []
    for part, phi in (("heading", out.phi_heading), ("pitch", out.phi_pitch)):
        phi1 = _phi1(params[part])
        if phi1 is not None and phi1.shape[-1]:
            pairs.append((phi, phi1))
    return tuple(pairs)


#: The autopilot's extra metrics, over the samples before path completion.
EXTRA_METRICS = (
    Total("fin_activity", "fin_change"),
    Total("energy", "energy_step"),
    Peak("corner_deviation", "cross_track", where="near_corner"),
    First("completion_time", "t", when="done"),
    *pg_metrics(pg_pairs),
)


def guarded(loop: Autopilot) -> Guard:
    """The guarded autopilot the studies run: ``Guard(Metrics(loop))``.

    Metrics (until the final waypoint is reached): ``<signal>_<metric>`` for the cross-track,
    depth, heading and pitch errors (:func:`errors`, efforts :func:`efforts`), fin activity
    ``Σ(|Δδr| + |Δδs|)`` [rad], energy ``Σ P T`` [J], corner deviation (max cross-track within
    ``corner_radius`` of an inner waypoint) [m], completion time [s] (NaN if never) and
    ``pg_motion = max_k max_i |φ̂_i(k) − φ̂_i(1)| / |φ̂_i(1)|`` over both attitude loops (0 for
    controllers without PG; below 2 % the controller is *fixed-gain*, :func:`mfacjax.metrics.fixed_gain`) and
    ``pg_drift = max_k max(‖φ̂(k)‖_∞/‖φ̂(1)‖_∞, ‖φ̂(1)‖_∞/‖φ̂(k)‖_∞)`` (1 without PG; beyond ×1000
    *drifted*, :func:`mfacjax.metrics.drifted`), both dimensionless
    (:func:`mfacjax.loops.wrappers.pg_metrics`). Statuses:
    non-finite command or vehicle state, the step's ``flag`` (surfaced, left the working depth,
    left the corridor), ``NOT_COMPLETED``."""
    if not isinstance(loop, Autopilot):
        raise ValueError(f"guarded needs an Autopilot, got {type(loop).__name__}")
    m = Metrics(loop, error=errors, effort=efforts, T=sample_time, names=("cross_track", "depth", "heading", "pitch"),
                active="active", extra=EXTRA_METRICS)
    return Guard(m, output=vehicle_state, input=commands, bound=math.inf, monitor="flag", complete="done")
