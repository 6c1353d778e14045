"""The AUV's multi closed-loop autopilot as one loop step (docs/autopilot.md §2, docs/equations.md §5).

Step ``k`` in causal order:

1. **ocean** at the vehicle's true position: fluid velocity/acceleration (current + waves);
2. **sensors**: noisy position, attitude, rates, DVL velocity (:meth:`mfacjax.ocean.Ocean.measure`);
3. **navigation**: a complementary filter of the position fixes and DVL dead reckoning,
   ``p̂(k) = p̂⁻(k) + K_nav (p_meas(k) − p̂⁻(k))``, ``p̂⁻(k+1) = p̂(k) + T R(φ,θ,ψ)_meas ν_meas``;
4. **guidance** (:class:`mfacjax.guidance.LOS`) on ``p̂(k)``: ``ψ_R``, ``θ_R``;
5. **attitude loops** — two :class:`~mfacjax.loops.channel.Channel` s: heading (``y = ψ`` wrapped,
   ``u = r_c``) and pitch (``y = θ``, ``u = q_c``), each an MFAC (± IESO/ESO) or a PID;
6. **rate loops**: incremental PI (:class:`mfacjax.controllers.PID`) from ``r_c − r`` to the
   rudder command and from ``q − q_c`` to the stern-plane command (positive stern plane pitches
   the nose down), with the fin saturation and rate limit (:mod:`mfacjax.controllers.limits`);
7. **vehicle**: one sample of the 6-DOF model at constant shaft speed.

Controller variants (static ``controller``): ``"ieso_ffdl"`` (IESO-FFDL-MFAC, the paper's),
``"cfdl"`` (traditional CFDL-MFAC, no observer — the paper's baseline), ``"eso_ffdl"``
(FFDL-MFAC with a classic linear ESO), ``"pid"`` (PID attitude loops). Everything else — guidance,
rate loops, vehicle, ocean — is shared, so the comparison isolates the attitude controller.

Params are a dict, so tuning paths read ``("heading", "controller", "lam")`` or
``("pitch", "observer", "omega0")``. :func:`autopilot` wraps the loop in :class:`AutopilotGuard`
(statuses: non-finite, surfaced, left the working depth, left the corridor, not completed).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax import metrics as M
from mfacjax._validate import float_dtype
from mfacjax.angles import wrap_pi
from mfacjax.base import Status, dtype_of
from mfacjax.controllers import PID, cfdl, ffdl
from mfacjax.controllers.mfac import MFACInputs
from mfacjax.guidance import LOS, LOSInputs
from mfacjax.loops.channel import Channel, ChannelInputs, ChannelParams
from mfacjax.loops.wrappers import Guard, GuardState, select
from mfacjax.observers import ieso, learn_feedforward, linear_eso
from mfacjax.ocean import Ocean, OceanInputs
from mfacjax.plants.auv import AUV, AUVInputs
from mfacjax.sim.result import NEVER

CONTROLLERS = ("ieso_ffdl", "cfdl", "eso_ffdl", "pid")
LABELS = {"ieso_ffdl": "IESO-FFDL-MFAC", "cfdl": "CFDL-MFAC", "eso_ffdl": "ESO-FFDL-MFAC", "pid": "PID"}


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
    (the trial learner keeps one seed's current over its trials). rpm: constant shaft speed [rpm].
    nav_gain: the navigation filter's position-fix gain K_nav ∈ (0, 1] per sample (1: raw fixes)."""

    current_direction: Array
    rpm: Array
    nav_gain: Array

    def constraints(self) -> dict[str, C.Interval]:
        return {"rpm": C.Interval(0.0, math.inf, lo_open=False), "nav_gain": C.unit()}


class AutopilotInputs(NamedTuple):
    """Per step: ``k`` and the IESO feedforward of each attitude loop (shape (K,) each)."""

    k: Array
    f_ff_heading: Array
    f_ff_pitch: Array


class Extras(NamedTuple):
    """Streaming accumulators beyond the tracking metrics."""

    fin_tv: Array         # Σ|Δδr| + Σ|Δδs| [rad]
    energy: Array         # Σ P_shaft T [J]
    corner_max: Array     # max cross-track distance within corner_radius of an inner waypoint [m]
    k_done: Array         # int32 step at which the path was completed (NEVER if not)
    dived: Array          # bool: has been deeper than safety.dive_depth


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


def _path_errors(wp: Array, north: Array, east: Array, down: Array):
    """Horizontal distance to the polyline, the depth error at its nearest point and the 3-D
    distance (to the nearest point in the horizontal sense)."""
    a, b = wp[:-1], wp[1:]
    dn, de = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    L2 = dn * dn + de * de
    t = jnp.clip(((north - a[:, 0]) * dn + (east - a[:, 1]) * de) / L2, 0.0, 1.0)
    hn, he = north - (a[:, 0] + t * dn), east - (a[:, 1] + t * de)
    h2 = hn * hn + he * he
    i = jnp.argmin(h2)
    dz = down - (a[i, 2] + t[i] * (b[i, 2] - a[i, 2]))
    h = jnp.sqrt(h2[i] + 1e-12)
    return h, dz, jnp.sqrt(h2[i] + dz * dz + 1e-12)


@dataclasses.dataclass(frozen=True)
class Autopilot:
    """The multi closed-loop autopilot (static configuration; see the module docstring).

    Attributes:
      controller: one of :data:`CONTROLLERS`.
      vehicle, ocean, guidance: the blocks (T-SEA I, the Lv.2 ocean, ALOS by default).
      Ly, Lu: FFDL windows of the MFAC variants (CFDL is (0, 1)).
      corner_radius: radius [m] around each inner waypoint within which the corner deviation is taken.
    """

    controller: str = "ieso_ffdl"
    vehicle: AUV = AUV("tsea1")
    ocean: Ocean = Ocean()
    guidance: LOS = LOS("alos")
    Ly: int = 1
    Lu: int = 1
    corner_radius: float = 30.0

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {CONTROLLERS}, got {self.controller!r}")

    @property
    def label(self) -> str:
        return LABELS[self.controller]

    def _channel(self, wrap: bool) -> Channel:
        c = self.controller
        if c == "pid":
            return Channel(PID(wrap_angle=wrap))
        if c == "cfdl":
            return Channel(cfdl(wrap_angle=wrap))
        obs = ieso(wrap_angle=wrap) if c == "ieso_ffdl" else linear_eso(wrap_angle=wrap)
        return Channel(ffdl(self.Ly, self.Lu, wrap_angle=wrap), obs)

    @property
    def heading(self) -> Channel:
        return self._channel(True)

    @property
    def pitch(self) -> Channel:
        return self._channel(False)

    rate = PID()  # the yaw- and pitch-rate loops (class attribute: one static block)

    # ------------------------------------------------------------------ params
    def params(self, waypoints, *, heading: ChannelParams | None = None, pitch: ChannelParams | None = None,
               yaw_rate=None, pitch_rate=None, guidance=None, vehicle=None, ocean=None, sea=None, safety=None,
               sample_time: float = 0.1, dtype=None) -> dict:
        """Parameters; anything left out gets the stated defaults of :func:`default_gains`."""
        dt = float_dtype(dtype)
        g = default_gains(self.controller)
        T = sample_time
        p_v = self.vehicle.params(sample_time=T, dtype=dt) if vehicle is None else vehicle
        fin_max, fin_rate = float(p_v.fin_max), float(p_v.fin_rate_max)
        out: dict[str, Any] = {}
        out["vehicle"] = p_v
        out["ocean"] = self.ocean.params(sample_time=T, dtype=dt) if ocean is None else ocean
        out["guidance"] = self.guidance.params(waypoints, T=T, dtype=dt, **g["guidance"]) if guidance is None else guidance
        out["heading"] = heading if heading is not None else self._channel_params(self.heading, g["heading"], T, dt)
        out["pitch"] = pitch if pitch is not None else self._channel_params(self.pitch, g["pitch"], T, dt)
        rl = dict(T=T, u_min=-fin_max, u_max=fin_max, du_max=fin_rate * T, dtype=dt)
        out["yaw_rate"] = self.rate.params(**g["yaw_rate"], **rl) if yaw_rate is None else yaw_rate
        out["pitch_rate"] = self.rate.params(**g["pitch_rate"], **rl) if pitch_rate is None else pitch_rate
        out["sea"] = C.validate(SeaParams(*(jnp.asarray(v, dt) for v in (math.nan, g["rpm"], g["nav_gain"])))) if sea is None else sea
        out["safety"] = C.validate(SafetyParams(*(jnp.asarray(v, dt) for v in (-0.5, 60.0, 50.0, 1.0)))) if safety is None else safety
        return out

    @staticmethod
    def _channel_params(ch: Channel, gains: dict, T: float, dt) -> ChannelParams:
        c = dict(gains["controller"])
        lim = c.pop("limit")
        if isinstance(ch.controller, PID):
            cp = ch.controller.params(**c, T=T, u_min=-lim, u_max=lim, dtype=dt)
        else:
            cp = ch.controller.params(**c, u_min=-lim, u_max=lim, dtype=dt)
        op = None if ch.observer is None else ch.observer.params(T=T, dtype=dt, **gains["observer"])
        return ChannelParams(cp, op)

    def inputs(self, K: int, dtype=None) -> AutopilotInputs:
        dt = float_dtype(dtype)
        z = jnp.zeros((K,), dt)
        return AutopilotInputs(k=jnp.arange(K, dtype=jnp.int32), f_ff_heading=z, f_ff_pitch=z)

    # ------------------------------------------------------------------ protocol
    def init(self, params: dict, key: Array) -> dict:
        p_v, sea = params["vehicle"], params["sea"]
        s_v = self.vehicle.init(p_v)
        s_o = self.ocean.init(params["ocean"], key)
        cur = s_o.current
        d = jnp.where(jnp.isnan(sea.current_direction), cur.direction, sea.current_direction)
        s_o = s_o._replace(current=cur._replace(direction=d, mean_direction=d))
        y0 = self.vehicle.output(p_v, s_v)
        dt = dtype_of(params)
        z = jnp.zeros((), dt)
        acc = {n: M.init(dt) for n in ("cross_track", "depth", "heading", "pitch")}
        return {
            "vehicle": s_v, "ocean": s_o, "guidance": self.guidance.init(params["guidance"]),
            "nav": (y0.north + z, y0.east + z, y0.down + z),
            "heading": self.heading.init(params["heading"], y0.yaw),
            "pitch": self.pitch.init(params["pitch"], y0.pitch),
            "yaw_rate": self.rate.init(params["yaw_rate"], y0.r), "pitch_rate": self.rate.init(params["pitch_rate"], -y0.q),
            "acc": acc, "extras": Extras(z, z, z, jnp.int32(NEVER), jnp.zeros((), bool)), "k": jnp.int32(0),
        }

    def step(self, params: dict, state: dict, inputs: AutopilotInputs):
        k = inputs.k
        p_v, p_o, sea = params["vehicle"], params["ocean"], params["sea"]
        dt = dtype_of(params)
        T = p_v.sample_time
        y = self.vehicle.output(p_v, state["vehicle"])
        s_o, fluid = self.ocean.step(p_o, state["ocean"], OceanInputs(k, y.north, y.east, y.down))
        m = self.ocean.measure(p_o, s_o, k, y)
        # navigation: position fix + DVL dead reckoning (complementary filter)
        nn, ne, nd = state["nav"]
        Kn = sea.nav_gain
        nn, ne, nd = nn + Kn * (m.north - nn), ne + Kn * (m.east - ne), nd + Kn * (m.down - nd)
        # guidance
        s_g, g = self.guidance.step(params["guidance"], state["guidance"], LOSInputs(nn, ne, nd))
        # attitude loops
        s_h, c_h = self.heading.step(params["heading"], state["heading"],
                                     ChannelInputs(wrap_pi(m.yaw), g.psi_ref, inputs.f_ff_heading.astype(dt)))
        s_p, c_p = self.pitch.step(params["pitch"], state["pitch"],
                                   ChannelInputs(m.pitch, g.theta_ref, inputs.f_ff_pitch.astype(dt)))
        r_cmd, q_cmd = c_h.u, c_p.u
        # rate loops (stern plane: positive pitches the nose down, so it acts on −q)
        s_yr, o_yr = self.rate.step(params["yaw_rate"], state["yaw_rate"], MFACInputs(m.r, r_cmd, jnp.zeros((), dt)))
        s_pr, o_pr = self.rate.step(params["pitch_rate"], state["pitch_rate"], MFACInputs(-m.q, -q_cmd, jnp.zeros((), dt)))
        rudder_cmd, stern_cmd = o_yr.u, o_pr.u
        s_v, y1 = self.vehicle.step(p_v, state["vehicle"], AUVInputs.with_fluid(rudder_cmd, stern_cmd, sea.rpm, fluid))
        # dead-reckoning prediction with the measured attitude and DVL velocity
        phi, th, psi = m.roll, m.pitch, m.yaw
        cph, sph, cth, sth, cps, sps = jnp.cos(phi), jnp.sin(phi), jnp.cos(th), jnp.sin(th), jnp.cos(psi), jnp.sin(psi)
        vn = cps * cth * m.u + (-sps * cph + cps * sth * sph) * m.v + (sps * sph + cps * cph * sth) * m.w
        ve = sps * cth * m.u + (cps * cph + sph * sth * sps) * m.v + (-cps * sph + sth * sps * cph) * m.w
        vd = -sth * m.u + cth * sph * m.v + cth * cph * m.w
        nav = (nn + T * vn, ne + T * ve, nd + T * vd)
        # errors on the true state at k+1
        h, dz, dist = _path_errors(params["guidance"].waypoints, y1.north, y1.east, y1.down)
        e_psi = wrap_pi(g.psi_ref - y1.yaw)
        e_th = g.theta_ref - y1.pitch
        # monitors
        saf = params["safety"]
        flag = jnp.int32(Status.OK)
        # the corridor holds until the final waypoint is reached (the run goes on past it)
        flag = jnp.where((dist > saf.corridor) & ~state["guidance"].done, jnp.int32(Status.LEFT_CORRIDOR), flag)
        flag = jnp.where(y1.down > saf.max_depth, jnp.int32(Status.LEFT_DEPTH), flag)
        dived = state["extras"].dived | (y1.down > saf.dive_depth)
        flag = jnp.where(dived & (y1.down < saf.surface_depth), jnp.int32(Status.SURFACED), flag)
        # metrics while the path is not yet complete
        active = ~state["guidance"].done
        zero = jnp.zeros((), dt)
        acc = state["acc"]
        acc = {
            "cross_track": M.accumulate(acc["cross_track"], h, rudder_cmd - state["yaw_rate"].u_prev, active),
            "depth": M.accumulate(acc["depth"], dz, stern_cmd - state["pitch_rate"].u_prev, active),
            "heading": M.accumulate(acc["heading"], e_psi, c_h.du, active),
            "pitch": M.accumulate(acc["pitch"], e_th, c_p.du, active),
        }
        ex = state["extras"]
        fin = jnp.abs(y1.rudder - y.rudder) + jnp.abs(y1.stern - y.stern)
        n_rps = y1.rpm / 60.0
        power = 2.0 * jnp.pi * p_v.rho * p_v.prop_diameter**5 * p_v.kq0 * jnp.abs(n_rps) ** 3
        wp = params["guidance"].waypoints[1:-1]
        near = jnp.min((wp[:, 0] - y1.north) ** 2 + (wp[:, 1] - y1.east) ** 2) < self.corner_radius**2 if wp.shape[0] else False
        k_done = jnp.where((ex.k_done == NEVER) & g.done, k, ex.k_done).astype(jnp.int32)
        ex = Extras(
            fin_tv=ex.fin_tv + jnp.where(active, fin, zero),
            energy=ex.energy + jnp.where(active, power * T, zero),
            corner_max=jnp.where(active & near, jnp.maximum(ex.corner_max, h), ex.corner_max),
            k_done=k_done,
            dived=dived,
        )
        new = {"vehicle": s_v, "ocean": s_o, "guidance": s_g, "nav": nav, "heading": s_h, "pitch": s_p,
               "yaw_rate": s_yr, "pitch_rate": s_pr, "acc": acc, "extras": ex, "k": state["k"] + 1}
        out = AutopilotOutputs(
            t=(k + 1).astype(dt) * T, north=y1.north, east=y1.east, down=y1.down, roll=y1.roll, pitch=y1.pitch,
            yaw=y1.yaw, u=y1.u, v=y1.v, w=y1.w, p=y1.p, q=y1.q, r=y1.r, rudder=y1.rudder, stern=y1.stern,
            psi_ref=g.psi_ref, theta_ref=g.theta_ref, r_cmd=r_cmd, q_cmd=q_cmd, rudder_cmd=rudder_cmd,
            stern_cmd=stern_cmd, cross_track=h, depth_error=dz, distance=dist, heading_error=e_psi,
            pitch_error=e_th, f_hat_heading=c_h.f_hat, f_hat_pitch=c_p.f_hat,
            current_direction=s_o.current.direction, segment=g.segment, done=g.done, flag=flag,
        )
        return new, out

    def metrics(self, params: dict, state: dict) -> dict[str, Array]:
        """Per run: tracking metrics over the samples before path completion (``<signal>_rmse``,
        ``_max_abs_e``, ``_iae``, ``_ise``, ``_effort``), fin activity, energy, corner deviation
        and completion time (NaN when the path was not completed)."""
        T = params["vehicle"].sample_time
        out = {f"{n}_{k}": v for n, a in state["acc"].items() for k, v in M.summarize(a, T).items()}
        ex = state["extras"]
        out["fin_activity"] = ex.fin_tv
        out["energy"] = ex.energy
        out["corner_deviation"] = ex.corner_max
        out["completion_time"] = jnp.where(ex.k_done == NEVER, jnp.nan, (ex.k_done + 1).astype(T.dtype) * T)
        return out

    def learner(self, *, lead: int | None = None, q_window: int = 25) -> "AutopilotLearner":
        return AutopilotLearner(lead=lead if lead is not None else 3, q_window=q_window,
                                has_observer=self.controller in ("ieso_ffdl", "eso_ffdl"))


# ----------------------------------------------------------------------------- selectors
def commands(out: AutopilotOutputs):
    """Selector of every command (for the guard's non-finite input check)."""
    return (out.r_cmd, out.q_cmd, out.rudder_cmd, out.stern_cmd)


def vehicle_state(out: AutopilotOutputs):
    """Selector of the vehicle state at k+1 (for the guard's non-finite output check)."""
    return (out.north, out.east, out.down, out.roll, out.pitch, out.yaw, out.u, out.v, out.w, out.p, out.q, out.r)


def monitor(out: AutopilotOutputs):
    return out.flag


@dataclasses.dataclass(frozen=True)
class AutopilotGuard(Guard):
    """:class:`~mfacjax.loops.Guard` plus a monitor selector returning an ``int32``
    :class:`~mfacjax.base.Status` code per step (0: fine), checked after the guard's non-finite
    checks; and, at the end, ``NOT_COMPLETED`` for a run that stayed valid but never reached the
    final waypoint. A flagged run is frozen like any guarded run."""

    monitor: Any = monitor

    def step(self, params: Any, state: GuardState, inputs: Any):
        new, out = super().step(params, state, inputs)
        code = select(out, self.monitor)
        newly = (state.status == Status.OK) & (new.status == Status.OK) & (code != Status.OK)
        status = jnp.where(newly, code, new.status).astype(jnp.int32)
        k_fail = jnp.where(newly, state.k + 1, new.k_fail).astype(jnp.int32)
        loop = jax.tree.map(lambda old, nw: jnp.where(newly, old, nw), state.loop, new.loop)
        return new._replace(loop=loop, status=status, k_fail=k_fail), out

    def status(self, state: GuardState):
        done = state.loop["extras"].k_done != NEVER
        incomplete = (state.status == Status.OK) & ~done
        status = jnp.where(incomplete, jnp.int32(Status.NOT_COMPLETED), state.status).astype(jnp.int32)
        k_fail = jnp.where(incomplete, state.k, state.k_fail).astype(jnp.int32)
        return status, k_fail


def autopilot(controller: str = "ieso_ffdl", **kw) -> AutopilotGuard:
    """The guarded autopilot loop the studies run."""
    return AutopilotGuard(Autopilot(controller, **kw), output=vehicle_state, input=commands, bound=math.inf)


# ----------------------------------------------------------------------------- trials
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
    has_observer: bool = True

    def init(self, params: dict, xs: AutopilotInputs):
        return (xs.f_ff_heading, xs.f_ff_pitch, params["sea"].current_direction)

    def apply(self, state, params: dict, xs: AutopilotInputs):
        fh, fp, d = state
        params = dict(params)
        params["sea"] = params["sea"]._replace(current_direction=d)
        return params, xs._replace(f_ff_heading=fh, f_ff_pitch=fp)

    def save(self, out: AutopilotOutputs):
        return (out.f_hat_heading, out.f_hat_pitch, out.current_direction)

    def update(self, state, params: dict, recorded):
        fh, fp, _ = state
        if self.has_observer:
            gh, gp = params["heading"].observer.gamma, params["pitch"].observer.gamma
        else:
            gh = gp = jnp.zeros((), fh.dtype)
        fh = learn_feedforward(fh, recorded[0], gh, lead=self.lead, q_window=self.q_window)
        fp = learn_feedforward(fp, recorded[1], gp, lead=self.lead, q_window=self.q_window)
        return (fh, fp, recorded[2][0])


# ----------------------------------------------------------------------------- default gains
def default_gains(controller: str) -> dict:
    """The stated default gains of each variant (method: docs/autopilot.md §4)."""
    T = 0.1
    guidance = dict(lookahead=25.0, lookahead_v=20.0, gamma=1e-3, gamma_v=1e-3, crab_max=math.radians(15.0),
                    crab_max_v=math.radians(5.0), acceptance=40.0, pitch_max=math.radians(10.0))
    rate = dict(yaw_rate=dict(kp=4.0, ki=1.0, kd=0.0), pitch_rate=dict(kp=4.0, ki=1.0, kd=0.0))
    r_lim, q_lim = math.radians(2.0), math.radians(2.0)
    # One nominal design for every attitude controller: the loop "rate command → attitude" is an
    # integrator, y(k+1) = y(k) + T u(k), i.e. the FFDL data model Δy(k+1) = Δy(k) + T Δu(k) with
    # φ = (1, T). Closed-loop poles s² + 2ζω_n s + ω_n² with ω_n = 0.15 rad/s, ζ = 1 (docs/autopilot.md §4).
    wn, zeta = 0.15, 1.0
    k1 = 2.0 * zeta * wn                 # φ_2 ρ_1 φ_1 / (λ + φ_2²): damping by the Δy(k) term
    den = T / k1                         # λ + φ_2²
    lam = den - T * T
    rho_p = wn * wn * T * den / T        # φ_2 ρ_2 / (λ + φ_2²) = ω_n² T
    mfac = dict(lam=lam, rho=(1.0, rho_p), mu=1.0, eta=0.05, eps=1e-5, phi1=(1.0, T))
    if controller == "cfdl":
        # the paper's baseline shares λ and the pivot ρ (CFDL has no Δy(k) term, hence no damping)
        att = dict(lam=lam, rho=rho_p, mu=1.0, eta=0.05, eps=1e-5, phi_p1=T)
        h = dict(controller=dict(att, limit=r_lim), observer=None)
        p = dict(controller=dict(att, limit=q_lim), observer=None)
    elif controller == "pid":
        # the same poles: u = k_p e + k_i ∫e on ẏ = u gives s² + k_p s + k_i
        pid = dict(kp=2.0 * zeta * wn, ki=wn * wn, kd=0.0, tf=0.0)
        h = dict(controller=dict(pid, limit=r_lim), observer=None)
        p = dict(controller=dict(pid, limit=q_lim), observer=None)
    else:
        obs = dict(omega0=2.0, xi=math.inf, b0=T, gamma=0.5 if controller == "ieso_ffdl" else 0.0)
        h = dict(controller=dict(mfac, limit=r_lim), observer=obs)
        p = dict(controller=dict(mfac, limit=q_lim), observer=obs)
    return dict(guidance=guidance, heading=h, pitch=p, rpm=1500.0, nav_gain=0.05, **rate)
