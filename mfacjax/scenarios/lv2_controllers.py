"""The controller table of the Lv.2 autopilot: which attitude controllers the AUV studies compare,
how each channel is built, their labels, styles and default gains.

Each row (:class:`Lv2Controller`) builds the heading and pitch :class:`~mfacjax.loops.Channel`
of :class:`~mfacjax.loops.autopilot.Autopilot`; everything else (guidance, rate loops, vehicle,
ocean) is shared. Rows: ``"ieso_ffdl"`` (IESO-FFDL-MFAC, the paper's), ``"cfdl"`` (traditional
CFDL-MFAC, no observer — the paper's baseline), ``"eso_ffdl"`` (FFDL-MFAC with a classic linear
ESO), ``"pid"`` (PID attitude loops). A controller outside this table needs no edit here:
``Autopilot(Channel(my_controller(wrap_angle=True)), Channel(my_controller()))``.

Old names → new: ``loops.autopilot.autopilot(c)`` → :func:`build_autopilot`; ``CONTROLLERS``,
``LABELS``, ``default_gains`` → the same names here.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import jax.numpy as jnp

from mfacjax import constraints as C
from mfacjax._validate import float_dtype
from mfacjax.controllers import PID, cfdl, ffdl
from mfacjax.loops.autopilot import Autopilot, SeaParams, guarded, period_kwargs
from mfacjax.loops.channel import Channel, ChannelParams
from mfacjax.observers import ieso, linear_eso


def _nominal() -> dict:
    """The shared part of the gains (method: docs/autopilot.md §4)."""
    guidance = dict(lookahead=25.0, lookahead_v=20.0, gamma=1e-3, gamma_v=1e-3, crab_max=math.radians(15.0),
                    crab_max_v=math.radians(5.0), acceptance=40.0, pitch_max=math.radians(10.0))
    rate = dict(yaw_rate=dict(kp=4.0, ki=1.0, kd=0.0), pitch_rate=dict(kp=4.0, ki=1.0, kd=0.0))
    return dict(guidance=guidance, rpm=1500.0, nav_gain=0.05, **rate)


def _design(T: float = 0.1) -> tuple[float, float, float, float]:
    # One nominal design for every attitude controller: the loop "rate command → attitude" is an
    # integrator, y(k+1) = y(k) + T u(k), i.e. the FFDL data model Δy(k+1) = Δy(k) + T Δu(k) with
    # φ = (1, T). Closed-loop poles s² + 2ζω_n s + ω_n² with ω_n = 0.15 rad/s, ζ = 1 (docs/autopilot.md §4).
    wn, zeta = 0.15, 1.0
    k1 = 2.0 * zeta * wn                 # φ_2 ρ_1 φ_1 / (λ + φ_2²): damping by the Δy(k) term
    den = T / k1                         # λ + φ_2²
    lam = den - T * T
    rho_p = wn * wn * T * den / T        # φ_2 ρ_2 / (λ + φ_2²) = ω_n² T
    return lam, rho_p, wn, zeta


_R_LIM = _Q_LIM = math.radians(2.0)  # attitude-loop output limits: |r_c|, |q_c| ≤ 2°/s


def _mfac_gains(observer_gamma: float | None) -> dict:
    lam, rho_p, _, _ = _design()
    T = 0.1
    mfac = dict(lam=lam, rho=(1.0, rho_p), mu=1.0, eta=0.05, eps=1e-5, phi1=(1.0, T))
    obs = dict(omega0=2.0, xi=math.inf, b0=T, gamma=observer_gamma)
    return dict(heading=dict(controller=dict(mfac, limit=_R_LIM), observer=obs),
                pitch=dict(controller=dict(mfac, limit=_Q_LIM), observer=obs))


def _cfdl_gains() -> dict:
    # the paper's baseline shares λ and the pivot ρ (CFDL has no Δy(k) term, hence no damping)
    lam, rho_p, _, _ = _design()
    att = dict(lam=lam, rho=rho_p, mu=1.0, eta=0.05, eps=1e-5, phi_p1=0.1)
    return dict(heading=dict(controller=dict(att, limit=_R_LIM), observer=None),
                pitch=dict(controller=dict(att, limit=_Q_LIM), observer=None))


def _pid_gains() -> dict:
    # the same poles: u = k_p e + k_i ∫e on ẏ = u gives s² + k_p s + k_i
    _, _, wn, zeta = _design()
    pid = dict(kp=2.0 * zeta * wn, ki=wn * wn, kd=0.0, tf=0.0)
    return dict(heading=dict(controller=dict(pid, limit=_R_LIM), observer=None),
                pitch=dict(controller=dict(pid, limit=_Q_LIM), observer=None))


@dataclasses.dataclass(frozen=True)
class Lv2Controller:
    """One row: ``channel(wrap_angle, Ly, Lu) -> Channel`` builds an attitude channel;
    ``gains() -> {"heading": {...}, "pitch": {...}}`` its default gains (``controller`` with its
    output ``limit``, ``observer`` or ``None``); ``data_model``: the controller carries a data model
    (a PG estimate); ``color``/``ls``: its style in every figure."""

    name: str
    label: str
    channel: Callable[[bool, int, int], Channel]
    gains: Callable[[], dict]
    color: str
    ls: str
    data_model: bool

    @property
    def description(self) -> str:
        return self.label

    @property
    def style(self) -> dict[str, str]:
        return {"label": self.label, "color": self.color, "ls": self.ls}


CONTROLLER_TABLE: tuple[Lv2Controller, ...] = (
    Lv2Controller("ieso_ffdl", "IESO-FFDL-MFAC", lambda w, Ly, Lu: Channel(ffdl(Ly, Lu, wrap_angle=w), ieso(wrap_angle=w)),
                  lambda: _mfac_gains(0.5), "#d62728", "-", True),
    Lv2Controller("cfdl", "CFDL-MFAC", lambda w, Ly, Lu: Channel(cfdl(wrap_angle=w)), _cfdl_gains, "#1f77b4", "-", True),
    Lv2Controller("eso_ffdl", "ESO-FFDL-MFAC", lambda w, Ly, Lu: Channel(ffdl(Ly, Lu, wrap_angle=w), linear_eso(wrap_angle=w)),
                  lambda: _mfac_gains(0.0), "#2ca02c", "--", True),
    Lv2Controller("pid", "PID", lambda w, Ly, Lu: Channel(PID(wrap_angle=w)), _pid_gains, "#9467bd", ":", False),
)

CONTROLLERS: tuple[str, ...] = tuple(c.name for c in CONTROLLER_TABLE)
LABELS: dict[str, str] = {c.name: c.label for c in CONTROLLER_TABLE}


def controller(name: str) -> Lv2Controller:
    """The row of ``name`` (``ValueError`` naming the allowed ones)."""
    for c in CONTROLLER_TABLE:
        if c.name == name:
            return c
    raise ValueError(f"controller must be one of {CONTROLLERS}, got {name!r}")


def default_gains(name: str) -> dict:
    """The stated default gains of controller ``name``: guidance, heading, pitch, yaw_rate,
    pitch_rate, rpm, nav_gain (method: docs/autopilot.md §4)."""
    n, c = _nominal(), controller(name).gains()
    return dict(guidance=n["guidance"], heading=c["heading"], pitch=c["pitch"], rpm=n["rpm"], nav_gain=n["nav_gain"],
                yaw_rate=n["yaw_rate"], pitch_rate=n["pitch_rate"])


def _channel_params(ch: Channel, gains: dict, T: float, dt: Any) -> ChannelParams:
    c = dict(gains["controller"])
    lim = c.pop("limit")
    cp = ch.controller.params(**c, **period_kwargs(ch.controller.params, T), u_min=-lim, u_max=lim, dtype=dt)
    op = None if ch.observer is None else ch.observer.params(T=T, dtype=dt, **gains["observer"])
    return ChannelParams(cp, op)


@dataclasses.dataclass(frozen=True)
class TableDefaults:
    """:attr:`Autopilot.defaults` of a row: the parts of the params tree from its default gains
    (an attitude channel other than the row's, e.g. a user's controller, gets its block's defaults)."""

    name: str
    Ly: int = 1
    Lu: int = 1

    def __call__(self, ap: Autopilot, waypoints: Any, *, sample_time: float, dtype: Any, vehicle: Any) -> dict:
        row, g = controller(self.name), default_gains(self.name)
        T, dt = sample_time, float_dtype(dtype)
        lim = ap.fin_limits(vehicle, T)
        out = {
            "guidance": lambda: ap.guidance.params(waypoints, T=T, dtype=dt, **g["guidance"]),
            "navigation": lambda: ap.navigation.params(g["nav_gain"], T=T, dtype=dt),
            "yaw_rate": lambda: ap.yaw_rate.params(**g["yaw_rate"], **period_kwargs(ap.yaw_rate.params, T), **lim, dtype=dt),
            "pitch_rate": lambda: ap.pitch_rate.params(**g["pitch_rate"], **period_kwargs(ap.pitch_rate.params, T), **lim, dtype=dt),
            "sea": lambda: C.validate(SeaParams(*(jnp.asarray(v, dt) for v in (math.nan, g["rpm"])))),
        }
        for part, wrap in (("heading", True), ("pitch", False)):
            ch = getattr(ap, part)
            if ch == row.channel(wrap, self.Ly, self.Lu):
                out[part] = lambda ch=ch, part=part: _channel_params(ch, g[part], T, dt)
        return out


def autopilot(name: str, *, Ly: int = 1, Lu: int = 1, **blocks: Any) -> Autopilot:
    """The (unguarded) autopilot with controller ``name`` in both attitude loops; FFDL windows
    ``Ly``, ``Lu`` (CFDL and PID ignore them); ``blocks`` replace the shared blocks (``vehicle``,
    ``ocean``, ``guidance``, ``navigation``, ``yaw_rate``, ``pitch_rate``, ``corner_radius``) or a
    channel (``heading``, ``pitch``). ``loop.params(...)`` then gives this row's default gains."""
    row = controller(name)
    blocks.setdefault("heading", row.channel(True, Ly, Lu))
    blocks.setdefault("pitch", row.channel(False, Ly, Lu))
    return Autopilot(defaults=TableDefaults(name, Ly, Lu), **blocks)


def build_autopilot(name: str, **kw: Any):
    """The guarded loop the studies run (:func:`mfacjax.loops.autopilot.guarded`) with controller
    ``name``; ``kw`` as :func:`autopilot`. Replaces the former ``loops.autopilot.autopilot(name)``."""
    return guarded(autopilot(name, **kw))


def build_params(loop: Any, waypoints: Any, name: str | None = None, *, sample_time: float = 0.1, dtype: Any = None,
                 **parts: Any) -> dict:
    """Params of ``loop`` (guarded or not) with row ``name``'s default gains (default: the row the
    loop was built with), the one sample period ``sample_time`` [s] and ``parts`` overriding."""
    ap = loop
    while not isinstance(ap, Autopilot):
        ap = ap.loop
    if name is not None:
        old = ap.defaults if isinstance(ap.defaults, TableDefaults) else TableDefaults(name)
        ap = dataclasses.replace(ap, defaults=dataclasses.replace(old, name=controller(name).name))
    return ap.params(waypoints, sample_time=sample_time, dtype=dtype, **parts)
