"""The controller table of the Lv.2 autopilot: which attitude controllers the AUV studies compare,
how each channel is built, their labels, styles and default gains.

Each row (:class:`Lv2Controller`) builds the heading and pitch :class:`~mfacjax.loops.Channel`
of :class:`~mfacjax.loops.autopilot.Autopilot`; everything else (guidance, rate loops, vehicle,
ocean) is shared. Rows: ``"ieso_ffdl"`` (IESO-FFDL-MFAC, the paper's), ``"cfdl"`` (traditional
CFDL-MFAC, no observer — the paper's baseline), ``"eso_ffdl"`` (FFDL-MFAC with the CFDL-model ESO,
formerly called "linear ESO"), ``"pid"`` (PID attitude loops), ``"ffdl"`` (FFDL-MFAC, no
observer), ``"gao_eso_ffdl"`` (FFDL-MFAC with Gao's ESO applied outside the law, ``κ = 1``: the
classic ESO baseline), ``"pid_b"`` (PID with setpoint weight ``b``), and the single-loop
architecture S (:class:`~mfacjax.loops.autopilot.Autopilot` ``architecture="S"``, attitude → fins)
of ``"ieso_ffdl_s"``, ``"ffdl_s"``, ``"pid_s"``, ``"gao_eso_ffdl_s"`` (Gao's ESO in S, κ = 1, ``b0`` of the
rudder and stern-plane channels: :data:`_GAO_OBS_S`). A controller outside this table needs no edit
here: ``Autopilot(Channel(my_controller(wrap_angle=True)), Channel(my_controller()))``.

Two settings of every row (static, options of :func:`autopilot` / :func:`default_gains`), each
with its one-line default below (:data:`DEFAULT_PG`, :data:`DEFAULT_RATE_LOOPS`):

* ``pg="scaled"`` (the default) or ``"raw"`` (the former): the PG estimator (docs/equations.md §2.1) on
  ``ΔH`` normalised by nominal scales — :data:`PG_SCALE_DY` for ``Δψ``/``Δθ`` (ten times their
  noise std), ``r_lim`` for the rate command (S: the fin limit) — and ``η`` = :data:`PG_SCALED_ETA`,
  so that ``μ = 1`` weighs increments of order one;
* ``rate_loops="rule"`` (the default) or ``"shipped"`` (the former PI ``k_p = 4, k_i = 1``) (docs/autopilot.md
  "Inner loops by a rule"): PI with the zero on the identified fin-response pole
  (``k_i/k_p = 1/T``), ``k_p`` for a rate-loop bandwidth ``RATE_RULE_RATIO = 10`` × the attitude
  bandwidth ``ω_n = 0.15 rad/s``, and a low-pass (the PID's ``tm = 0.1 s``) on the measured rate; the same inner loops
  for every attitude controller.

* ``gains="tuned"`` (the default) or ``"design"``: the rows tuned by the fair protocol of
  docs/tuning.md ("Shipped Lv.2 gains": every row the same tuner budget, the method that wins on
  the validation seeds, paired held-out CIs) take those gains from :data:`TUNED_FILE` — where the
  row was tuned and the other two settings are the ones it was tuned under; ``"design"`` (and
  every other row or setting) takes the design rules below. :func:`tuned_record` reads the
  record: gains by dotted path, the method, its held-out cost and CI and the command that made it.

Old names → new: ``loops.autopilot.autopilot(c)`` → :func:`build_autopilot`; ``CONTROLLERS``,
``LABELS``, ``default_gains`` → the same names here.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
from pathlib import Path
from collections.abc import Callable
from typing import Any

import jax.numpy as jnp

from mfacjax import constraints as C
from mfacjax import tree
from mfacjax._validate import float_dtype
from mfacjax.controllers import PID, cfdl, ffdl
from mfacjax.loops.autopilot import Autopilot, SeaParams, guarded, period_kwargs
from mfacjax.loops.channel import Channel, ChannelParams
from mfacjax.observers import cfdl_model_eso, gao_eso, ieso

PG_SETTINGS = ("raw", "scaled")
RATE_LOOPS = ("shipped", "rule")
#: The defaults (switched together with the feasible path of the lv2 scenario; the former stay selectable):
DEFAULT_PG = "scaled"          # "raw": the PG estimator on unscaled increments (it freezes at mu = 1)
DEFAULT_RATE_LOOPS = "rule"    # "shipped": the former slow PI rate loops (kp = 4, ki = 1)
GAINS_SETTINGS = ("tuned", "design")
DEFAULT_GAINS = "tuned"        # "design": the design rules of this module for every row
#: The PG reset rule of every MFAC row (:class:`mfacjax.controllers.MFAC` ``excitation_reset``):
#: ``False`` — φ̂ holds without excitation instead of the paper's reset to φ̂(1) on ``‖ΔH(k−1)‖ ≤ ε``,
#: which fired by chance while the rate command sat on its limit (``Δu = 0``) and made the tuning
#: cost jump between neighbouring gains (docs/tuning.md, "Jumps in the Lv.2 cost: cause and removal");
#: ``True`` (the paper's rule, the former) stays selectable: ``autopilot(name, heading=…, pitch=…)``
#: with ``ffdl(…, excitation_reset=True)`` channels.
EXCITATION_RESET = False

#: The shipped tuned gains (written by ``tuning/ship_lv2_defaults.py`` from ``mfacjax tune`` runs).
TUNED_FILE = Path(__file__).with_name("lv2_tuned.json")

#: Identified fin responses of T-SEA I at 1500 rpm (:func:`identify_fin_response`, 3° steps from
#: the straight run, T = 0.1 s): yaw rate ``r/δr = K/(T_N s + 1)``, pitch ``θ/δs = −K/(T s + 1)``.
FIN_RESPONSE = {"yaw": (0.22, 0.65), "pitch": (0.93, 3.0)}
#: Rate-loop bandwidth over the attitude bandwidth (the rule asks for at least 5).
RATE_RULE_RATIO = 10.0
#: Time constant [s] of the low-pass on the measured rate.
RATE_FILTER_TAU = 0.1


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
#: the multi loop's yaw-rate command limit |r_c| ≤ 2°/s [rad/s] (what a feasible path's turns must allow)
YAW_RATE_LIMIT = _R_LIM


#: φ̂(1) of the single-loop data model ``y(k+1) = y(k) + φ_1 Δy(k) + φ_2 Δu(k)`` (Nomoto, T = 0.1 s):
#: yaw ``(1, T K)`` (ψ̇ = K δr once the 0.6 s lag has passed), pitch ``(e^{−T/3}, 0.93 (1 − e^{−T/3}))``
#: for ``θ = 0.93 u / (3 s + 1)``, ``u = −δs``.
PHI1_S = {"heading": (1.0, 0.1 * FIN_RESPONSE["yaw"][0]),
          "pitch": (math.exp(-0.1 / 3.0), 0.93 * (1.0 - math.exp(-0.1 / 3.0)))}
_WN_S = 0.3  # attitude bandwidth of the single-loop designs [rad/s]


def _design_s(phi: tuple[float, float], wn: float = _WN_S, T: float = 0.1) -> tuple[float, float]:
    # FFDL(1,1) on Δy(k+1) = a Δy(k) + b Δu(k) with ρ_1 = 1: the closed loop has the characteristic
    # polynomial z² − (1 + α − β) z + α, α = a (1 − g), β = g ρ_2, g = b²/(λ + b²); a double pole
    # at z = e^{−ω_n T} gives α = z², β = 1 + α − 2 z.
    a, b = phi
    z = math.exp(-wn * T)
    alpha, beta = z * z, 1.0 + z * z - 2.0 * z
    g = 1.0 - alpha / a
    return b * b / g - b * b, beta / g  # λ, ρ_2


#: Nominal scale of the Δψ, Δθ elements of ΔH [rad]: ten times the increment's noise std
#: (attitude noise 0.2°, so σ_Δy = √2 · 0.2° ≈ 0.005 rad): sensor noise adds ≈ 1 % to ‖ΔH/s‖².
PG_SCALE_DY = 0.05
#: Step factor η with the scales (the normalised estimator adapts at η = 0.005; larger η
#: lets the noise-driven drift of φ̂_1 grow, measured in docs/autopilot.md "PG that adapts").
PG_SCALED_ETA = 0.005


def _scale(part: str, arch: str, Ly: int = 1, Lu: int = 1) -> tuple[float, ...]:
    # Nominal scales of ΔH — Δy by PG_SCALE_DY, the input by its full range: the rate limit
    # (M) or the fin limit (S; 15° on T-SEA I).
    lim = (_R_LIM if part == "heading" else _Q_LIM) if arch == "M" else math.radians(15.0)
    return (PG_SCALE_DY,) * Ly + (lim,) * Lu


def _mfac_gains(observer: dict | None, arch: str = "M", *, pg: str = "raw", kappa: float | None = None) -> dict:
    T = 0.1
    out = {}
    for part, lim in (("heading", _R_LIM), ("pitch", _Q_LIM)):
        if arch == "M":
            lam, rho_p, _, _ = _design()
            mfac = dict(lam=lam, rho=(1.0, rho_p), mu=1.0, eta=0.05, eps=1e-5, phi1=(1.0, T), limit=lim)
        else:
            lam, rho_p = _design_s(PHI1_S[part])
            mfac = dict(lam=lam, rho=(1.0, rho_p), mu=1.0, eta=0.05, eps=1e-5, phi1=PHI1_S[part], limit="fins")
        if pg == "scaled":
            mfac.update(pg_scale=_scale(part, arch), eta=PG_SCALED_ETA)
        out[part] = dict(controller=mfac, observer=observer, **({} if kappa is None else {"kappa": kappa}))
    return out


def _cfdl_gains(*, pg: str = "raw") -> dict:
    # the paper's baseline shares λ and the pivot ρ (CFDL has no Δy(k) term, hence no damping)
    lam, rho_p, _, _ = _design()
    att = dict(lam=lam, rho=rho_p, mu=1.0, eta=0.05, eps=1e-5, phi_p1=0.1)
    if pg == "scaled":
        att.update(pg_scale=_scale("heading", "M", 0, 1), eta=PG_SCALED_ETA)
    return dict(heading=dict(controller=dict(att, limit=_R_LIM), observer=None),
                pitch=dict(controller=dict(att, limit=_Q_LIM), observer=None))


def _pid_gains(arch: str = "M", b: float | None = None) -> dict:
    # the same poles: u = k_p e + k_i ∫e on ẏ = K u gives s² + K k_p s + K k_i (K = 1 for a rate
    # command; S: the fin-to-attitude-rate gain φ_2 / T of the Nomoto model)
    _, _, wn, zeta = _design()
    out = {}
    for part, lim in (("heading", _R_LIM), ("pitch", _Q_LIM)):
        if arch == "M":
            K, w, limit = 1.0, wn, lim
        else:
            K, w, limit = PHI1_S[part][1] / 0.1, _WN_S, "fins"
        pid = dict(kp=2.0 * zeta * w / K, ki=w * w / K, kd=0.0, tf=0.0, limit=limit, **({} if b is None else {"b": b}))
        out[part] = dict(controller=pid, observer=None)
    return out


def rate_gains(rate_loops: str = "shipped") -> dict:
    """The rate-loop PI gains: ``"shipped"`` ``k_p = 4, k_i = 1`` (both axes), or ``"rule"``
    (docs/autopilot.md "Inner loops by a rule"): for each axis the PI zero on the identified
    pole, ``k_i = k_p / T``, and ``k_p`` for a loop bandwidth ``RATE_RULE_RATIO ω_n``:
    yaw ``r/δr = K/(T_N s + 1)`` → ``k_p = RATIO ω_n T_N / K``; pitch ``q/δs = −K s/(T s + 1)``
    (no integrator: the loop gain is the constant ``k_p K / T``) → ``k_p = RATIO ω_n T / K`` with
    ``ω_n`` in rad/s read as a number, i.e. the same static loop gain ``RATIO ω_n = 1.5``."""
    if rate_loops not in RATE_LOOPS:
        raise ValueError(f"rate_loops must be one of {RATE_LOOPS}, got {rate_loops!r}")
    if rate_loops == "shipped":
        return dict(yaw_rate=dict(kp=4.0, ki=1.0, kd=0.0), pitch_rate=dict(kp=4.0, ki=1.0, kd=0.0))
    _, _, wn, _ = _design()
    out = {}
    for part, axis in (("yaw_rate", "yaw"), ("pitch_rate", "pitch")):
        K, Tc = FIN_RESPONSE[axis]
        kp = RATE_RULE_RATIO * wn * Tc / K
        out[part] = dict(kp=kp, ki=kp / Tc, kd=0.0, tm=RATE_FILTER_TAU)
    return out


def identify_fin_response(
    axis: str, *, step_deg: float = 3.0, seconds: float = 30.0, vehicle: Any = None
) -> tuple[float, float]:
    """Identify ``(K, T)`` of the fin response of the vehicle (T-SEA I by default) from a step of
    ``step_deg`` from the straight run at 1500 rpm, in still water, T = 0.1 s.

    yaw: ``r/δr = K/(T_N s + 1)``: ``K = r_ss/δ``, ``T_N`` = time to 63 % of ``r_ss`` less half
    the fin's ramp time ``δ / (2 δ̇_max)`` (the actuator's rate limit is not the hull's lag).
    pitch: ``θ/δs = −K/(T s + 1)``: ``K = −θ_ss/δ``, ``T`` the time to 63 % of ``θ_ss``.
    Recorded values: :data:`FIN_RESPONSE`."""
    import jax
    import numpy as np

    from mfacjax.plants.auv import AUV, AUVInputs

    if axis not in ("yaw", "pitch"):
        raise ValueError(f"axis must be 'yaw' or 'pitch', got {axis!r}")
    v = AUV("tsea1") if vehicle is None else vehicle
    p = v.params(sample_time=0.1)
    T = 0.1

    def run(rudder, stern, n, s0):
        def f(s, _):
            s, y = v.step(p, s, AUVInputs.calm(rudder, stern, 1500.0))
            return s, (y.r, y.pitch)
        return jax.lax.scan(f, s0, None, length=n)

    s0, _ = run(0.0, 0.0, 1500, v.init(p, u=1.3, rpm=1500.0))
    d = math.radians(step_deg)
    n = int(round(seconds / T))
    _, (r, th) = run(d, 0.0, n, s0) if axis == "yaw" else run(0.0, d, n, s0)
    x = np.asarray(r if axis == "yaw" else np.asarray(th) - float(s0.pitch), float)
    xs = x[-1]
    t = (np.arange(n) + 1) * T
    i = int(np.argmax(np.abs(x) >= 0.632 * abs(xs)))
    t63 = np.interp(0.632 * abs(xs), [abs(x[i - 1]) if i else 0.0, abs(x[i])], [t[i] - T, t[i]])
    if axis == "yaw":
        return float(xs / d), float(t63 - d / (2.0 * float(p.fin_rate_max)))
    return float(-xs / d), float(t63)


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
    architecture: str = "M"

    @property
    def description(self) -> str:
        return self.label

    @property
    def style(self) -> dict[str, str]:
        return {"label": self.label, "color": self.color, "ls": self.ls}


_IESO_OBS = dict(omega0=2.0, xi=math.inf, b0=0.1, gamma=0.5)
_CFDL_ESO_OBS = dict(omega0=2.0, xi=math.inf, b0=0.1, gamma=0.0)
# Gao's ESO on (ψ, r): b0 = 1 (the rate command integrates to the heading). ω0 = 0.5 rad/s, below
# the IESO's 2 rad/s because the sensor noise reaches f̂ through β2 = ω0² (a starting value, not
# tuned: the noise budget of docs/equations.md §4.1 is for the claims study to measure).
_GAO_OBS = dict(omega0=0.5, xi=math.inf, b0=1.0, gamma=0.0)


#: Gao's ESO in the single loop S, on (ψ, δr) and (θ, −δs): ``y(k+1) = y(k) + T (b0 u(k) + f(k))``
#: with ``b0 = φ_2(1)/T`` of :data:`PHI1_S` — heading ``b0 = K = 0.22 1/s`` (ψ̇ ≈ K δr once the 0.65 s
#: fin-response lag has passed; the lag is left to ``f``), pitch ``b0 = 0.93 (1 − e^{−T/3})/T ≈ 0.30 1/s``
#: (θ̇ = (0.93 u − θ)/3, the ``−θ/3`` left to ``f``) — so that its one-step input gain ``T b0`` is the
#: data model's ``φ_2(1)``, the value the IESO's ``φ̂_p`` starts from. ω0 = 1 rad/s: the design rule's
#: starting value; the row's shipped gains are tuned (:data:`TUNED_FILE`), and the claims' experiment E-B
#: measures 0.3, 1 and 2 rad/s.
_GAO_OBS_S = dict(omega0=1.0, xi=math.inf, gamma=0.0)


def _gao_s_gains(pg: str = "raw") -> dict:
    g = _mfac_gains(None, "S", pg=pg, kappa=1.0)
    for part in ("heading", "pitch"):
        g[part]["observer"] = dict(_GAO_OBS_S, b0=PHI1_S[part][1] / 0.1)
    return g


def _gao_ch(w, Ly, Lu):
    return Channel(ffdl(Ly, Lu, wrap_angle=w, excitation_reset=EXCITATION_RESET), gao_eso(wrap_angle=w))


def _ieso_ch(w, Ly, Lu):
    return Channel(ffdl(Ly, Lu, wrap_angle=w, excitation_reset=EXCITATION_RESET), ieso(wrap_angle=w))


def _ffdl_ch(w, Ly, Lu):
    return Channel(ffdl(Ly, Lu, wrap_angle=w, excitation_reset=EXCITATION_RESET))


def _pid_ch(w, Ly, Lu):
    return Channel(PID(wrap_angle=w))


CONTROLLER_TABLE: tuple[Lv2Controller, ...] = (
    Lv2Controller(
        "ieso_ffdl", "IESO-FFDL-MFAC", _ieso_ch, lambda pg="raw": _mfac_gains(_IESO_OBS, pg=pg), "#d62728", "-", True
    ),
    Lv2Controller(
        "cfdl",
        "CFDL-MFAC",
        lambda w, Ly, Lu: Channel(cfdl(wrap_angle=w, excitation_reset=EXCITATION_RESET)),
        _cfdl_gains,
        "#1f77b4",
        "-",
        True,
    ),
    Lv2Controller(
        "eso_ffdl",
        "CFDL-model-ESO-FFDL-MFAC",
        lambda w, Ly, Lu: Channel(
            ffdl(Ly, Lu, wrap_angle=w, excitation_reset=EXCITATION_RESET), cfdl_model_eso(wrap_angle=w)
        ),
        lambda pg="raw": _mfac_gains(_CFDL_ESO_OBS, pg=pg),
        "#2ca02c",
        "--",
        True,
    ),
    Lv2Controller("pid", "PID", _pid_ch, lambda pg="raw": _pid_gains(), "#9467bd", ":", False),
    Lv2Controller("ffdl", "FFDL-MFAC", _ffdl_ch, lambda pg="raw": _mfac_gains(None, pg=pg), "#ff7f0e", "-", True),
    Lv2Controller(
        "gao_eso_ffdl",
        "Gao-ESO-FFDL-MFAC",
        _gao_ch,
        lambda pg="raw": _mfac_gains(_GAO_OBS, pg=pg, kappa=1.0),
        "#8c564b",
        "-.",
        True,
    ),
    Lv2Controller(
        "pid_b", "PID (setpoint weight b)", _pid_ch, lambda pg="raw": _pid_gains(b=0.5), "#e377c2", ":", False
    ),
    Lv2Controller(
        "ieso_ffdl_s",
        "IESO-FFDL-MFAC (S)",
        _ieso_ch,
        lambda pg="raw": _mfac_gains(_IESO_OBS, "S", pg=pg),
        "#d62728",
        "-.",
        True,
        "S",
    ),
    Lv2Controller(
        "ffdl_s", "FFDL-MFAC (S)", _ffdl_ch, lambda pg="raw": _mfac_gains(None, "S", pg=pg), "#ff7f0e", "-.", True, "S"
    ),
    Lv2Controller("pid_s", "PID (S)", _pid_ch, lambda pg="raw": _pid_gains("S"), "#9467bd", "-.", False, "S"),
    Lv2Controller("gao_eso_ffdl_s", "Gao-ESO-FFDL-MFAC (S)", _gao_ch, _gao_s_gains, "#8c564b", ":", True, "S"),
)

CONTROLLERS: tuple[str, ...] = tuple(c.name for c in CONTROLLER_TABLE)
LABELS: dict[str, str] = {c.name: c.label for c in CONTROLLER_TABLE}


def controller(name: str) -> Lv2Controller:
    """The row of ``name`` (``ValueError`` naming the allowed ones)."""
    for c in CONTROLLER_TABLE:
        if c.name == name:
            return c
    raise ValueError(f"controller must be one of {CONTROLLERS}, got {name!r}")


def setting_of(name: str, value: str | None, allowed: tuple[str, ...], default: str) -> str:
    """``value`` (``None``: ``default``) if it is one of ``allowed``, else ``ValueError`` naming ``name`` and
    ``allowed``."""
    value = default if value is None else value
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return value


@functools.cache
def _tuned() -> dict:
    return json.loads(TUNED_FILE.read_text())


def tuned_record(name: str) -> dict | None:
    """The shipped tuning record of row ``name`` (``None``: the row was not tuned): ``gains``
    ``{dotted path: value}``, ``method``, ``heldout_cost``, ``heldout_ci95``, ``initial_heldout_cost``,
    ``paired_vs_initial_ci95``, ``budget_s``, ``command``, ``git_commit``; the settings it was tuned
    under are ``_tuned()["settings"]``."""
    controller(name)
    rec = _tuned()["controllers"].get(name)
    return None if rec is None else copy.deepcopy(rec)


def gains_source(name: str, *, pg: str | None = None, rate_loops: str | None = None, gains: str | None = None) -> str:
    """``"tuned"`` when :func:`default_gains` of these settings takes the shipped tuned gains of
    row ``name``, else ``"design"``."""
    pg = setting_of("pg", pg, PG_SETTINGS, DEFAULT_PG)
    rl = setting_of("rate_loops", rate_loops, RATE_LOOPS, DEFAULT_RATE_LOOPS)
    src = setting_of("gains", gains, GAINS_SETTINGS, DEFAULT_GAINS)
    at = _tuned()["settings"]
    ok = src == "tuned" and tuned_record(name) is not None and (pg, rl) == (at["pg"], at["rate_loops"])
    return "tuned" if ok else "design"


def gain_value(gains: dict, path: str) -> float:
    """The value at the dotted ``path`` (``part.block.key[.index]``, the params tree's paths) of a
    :func:`default_gains` dict."""
    part, block, key, *idx = path.split(".")
    v = gains[part][block][key]
    return float(v[int(idx[0])] if idx else v)


def _overlay(c: dict, values: dict[str, float]) -> dict:
    """``c`` (``{"heading"|"pitch": {"controller"|"observer": {...}}}``) with ``values`` set by
    dotted path ``part.block.key[.index]`` through :func:`mfacjax.tree.set_checked` — the paths of
    the params tree, so a gains file of ``mfacjax tune`` reads the same here and under ``--gains``.
    A missing path or a non-finite value is refused here; the declared ranges are checked when
    the blocks' ``params(...)`` are built from ``c``. (``tree.set`` copies every dict on the path:
    the rows share one observer dict between heading and pitch, which stays unchanged.)"""
    return tree.set_many(c, values, what=TUNED_FILE.name)


def default_gains(name: str, *, pg: str | None = None, rate_loops: str | None = None, gains: str | None = None) -> dict:
    """The stated default gains of controller ``name``: guidance, heading, pitch, yaw_rate,
    pitch_rate, rpm, nav_gain (method: docs/autopilot.md §4); ``pg`` ∈ :data:`PG_SETTINGS`,
    ``rate_loops`` ∈ :data:`RATE_LOOPS`, ``gains`` ∈ :data:`GAINS_SETTINGS` (``None``:
    :data:`DEFAULT_PG`, :data:`DEFAULT_RATE_LOOPS`, :data:`DEFAULT_GAINS`). With the tuned gains
    (:func:`gains_source`), the attitude-loop values the tuner chose replace the design rule's."""
    pg = setting_of("pg", pg, PG_SETTINGS, DEFAULT_PG)
    rl = setting_of("rate_loops", rate_loops, RATE_LOOPS, DEFAULT_RATE_LOOPS)
    n, c = _nominal(), controller(name).gains(pg=pg)
    if gains_source(name, pg=pg, rate_loops=rl, gains=gains) == "tuned":
        c = _overlay(c, tuned_record(name)["gains"])
    rate = rate_gains(rl)
    return dict(guidance=n["guidance"], heading=c["heading"], pitch=c["pitch"], rpm=n["rpm"], nav_gain=n["nav_gain"],
                yaw_rate=rate["yaw_rate"], pitch_rate=rate["pitch_rate"])


def _channel_params(ch: Channel, gains: dict, T: float, dt: Any, fins: dict) -> ChannelParams:
    c = dict(gains["controller"])
    lim = c.pop("limit")
    lims = dict(fins) if lim == "fins" else dict(u_min=-lim, u_max=lim)
    cp = ch.controller.params(**c, **period_kwargs(ch.controller.params, T), **lims, dtype=dt)
    op = None if ch.observer is None else ch.observer.params(T=T, dtype=dt, **gains["observer"])
    kappa = gains.get("kappa")
    return ChannelParams(cp, op, None if kappa is None else jnp.asarray(kappa, dt))


@dataclasses.dataclass(frozen=True)
class TableDefaults:
    """:attr:`Autopilot.defaults` of a row: the parts of the params tree from its default gains
    (an attitude channel other than the row's, e.g. a user's controller, gets its block's defaults)."""

    name: str
    Ly: int = 1
    Lu: int = 1
    pg: str | None = None
    rate_loops: str | None = None
    gains: str | None = None

    def __call__(self, ap: Autopilot, waypoints: Any, *, sample_time: float, dtype: Any, vehicle: Any) -> dict:
        row, g = (
            controller(self.name),
            default_gains(self.name, pg=self.pg, rate_loops=self.rate_loops, gains=self.gains),
        )
        T, dt = sample_time, float_dtype(dtype)
        lim = ap.fin_limits(vehicle, T)
        out = {
            "guidance": lambda: ap.guidance.params(waypoints, T=T, dtype=dt, **g["guidance"]),
            "navigation": lambda: ap.navigation.params(g["nav_gain"], T=T, dtype=dt),
            "yaw_rate": lambda: ap.yaw_rate.params(
                **g["yaw_rate"], **period_kwargs(ap.yaw_rate.params, T), **lim, dtype=dt
            ),
            "pitch_rate": lambda: ap.pitch_rate.params(
                **g["pitch_rate"], **period_kwargs(ap.pitch_rate.params, T), **lim, dtype=dt
            ),
            "sea": lambda: C.validate(SeaParams(*(jnp.asarray(v, dt) for v in (math.nan, g["rpm"])))),
        }
        for part, wrap in (("heading", True), ("pitch", False)):
            ch = getattr(ap, part)
            if ch == row.channel(wrap, self.Ly, self.Lu):
                out[part] = lambda ch=ch, part=part: _channel_params(ch, g[part], T, dt, lim)
        return out


def autopilot(name: str, *, Ly: int = 1, Lu: int = 1, pg: str | None = None, rate_loops: str | None = None,
              gains: str | None = None, **blocks: Any) -> Autopilot:
    """The (unguarded) autopilot with controller ``name`` in both attitude loops; FFDL windows
    ``Ly``, ``Lu`` (CFDL and PID ignore them); ``pg``, ``rate_loops``, ``gains`` the settings of the module
    docstring (``None``: the defaults); ``blocks`` replace the shared blocks (``vehicle``,
    ``ocean``, ``guidance``, ``navigation``, ``yaw_rate``, ``pitch_rate``, ``corner_radius``) or a
    channel (``heading``, ``pitch``). ``loop.params(...)`` then gives this row's default gains.
    A row of architecture S builds ``Autopilot(architecture="S")``."""
    row = controller(name)
    setting_of("pg", pg, PG_SETTINGS, DEFAULT_PG)
    setting_of("rate_loops", rate_loops, RATE_LOOPS, DEFAULT_RATE_LOOPS)
    setting_of("gains", gains, GAINS_SETTINGS, DEFAULT_GAINS)
    blocks.setdefault("heading", row.channel(True, Ly, Lu))
    blocks.setdefault("pitch", row.channel(False, Ly, Lu))
    blocks.setdefault("architecture", row.architecture)
    return Autopilot(defaults=TableDefaults(name, Ly, Lu, pg, rate_loops, gains), **blocks)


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
