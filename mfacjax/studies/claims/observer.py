"""Experiment E-B, claim C2: the IESO estimates and compensates the disturbance.

The single-loop architecture S (attitude controller → fins) on the feasible Lv.2 path with two
disturbances the feedback does not already reject: a constant rudder bias of 3° and a repeatable
position-dependent yaw moment ``N_d(s)`` (three Gaussian bumps of ±0.5 N·m — each about the moment of a 3° rudder —
σ = 15 m, at 25, 50
and 75 % of the path). IESO-FFDL (S) with its estimate applied outside the law, κ = 1
(``u = u_MFAC − κ d̂/φ̂_p``), against the same controller with κ = 0, both with the row's stated
gains, so that the estimate is the only difference; the gains the fair tuning step chooses on the
nominal mission are run under the same disturbances too and their failures recorded.

* C2a (estimation): per held-out key, the correlation of the heading observer's ``f̂(k)`` with
  the true data-model residual ``r(k) = ψ(k+1) − ψ(k) − φ̂(k)ᵀΔH(k)`` (on the true state) over
  the mission after the first 20 s (κ = 1). Claimed positive; one-sample t-interval of the mean.
* C2b (compensation): the paired per-key difference of the heading RMSE, κ = 1 minus κ = 0
  (negative: applying the estimate helps). The cross-track RMSE difference is recorded beside it.

Beside the claims, on the same held-out keys (common random numbers), each arm with its row's
observer gains except the heading observer's ω0 and the heading channel's κ, and every arm with
the FFDL law of the IESO row (:func:`law_of`: the rows' laws are the same design today, and a row
tuned on its own would otherwise change the law with the observer) (``arms``, the figure,
``claims.npz``):

* **the grid** (:func:`grid`): observer {none, IESO, Gao ESO} × κ {0, 1} × ω0 {0.3, 1, 2} rad/s —
  rows ``ffdl_s`` (no observer, one arm), ``ieso_ffdl_s``, ``gao_eso_ffdl_s`` (Gao's classic ESO
  ``ŷ(k+1) = ŷ(k) + T (b0 u(k) + f̂(k)) + T β1 e(k)``, ``f̂(k+1) = f̂(k) + T β2 e(k)`` on the rudder
  channel, ``b0 = K = 0.22 1/s``). κ and ω0 act on the heading channel (the disturbances are yaw);
  the pitch channel keeps its row's (IESO: not applied; Gao: κ = 1). At fewer than
  :data:`FULL_GRID_FROM` held-out keys (``--quick``) the grid runs each row's own ω0 only. Per arm:
  ``corr(f̂, r)`` and ``‖T f̂ − r‖/‖r‖`` (:func:`mfacjax.metrics.observer_score`) of the heading
  and of the pitch observer (against ``residual_pitch``, the same construction on θ), for Gao's ESO
  also against the disturbance of its own model ``ψ(k+1) − ψ(k) − T b0 u(k)`` (:func:`gao_residual`;
  ``r`` is the FFDL data model's residual, which the IESO's model shares and Gao's does not),
  heading and cross-track RMSE, fin activity (rudder + stern plane), failures; paired CIs of each
  arm against the no-observer arm and of κ = 1 − κ = 0 at each (observer, ω0);
* **the noise budget** (:data:`SOURCES`): the C2a arm with the sensor noise, the waves or the
  current switched off one at a time and all together: the std of the heading ``f̂`` per source,
  the share of its variance each source carries, and whether the noise-driven part of ``T f̂``
  stays below the std of the residual ``r`` it should estimate;
* **near the surface** (:data:`SURFACE_DEPTH_M`): the same feasible path at 1.5 m depth (wave yaw
  acts on the hull there), IESO κ = 0 and 1 at the row's ω0.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from mfacjax import scenarios, stats, tree
from mfacjax.base import Status
from mfacjax.scenarios import Scenario
from mfacjax.scenarios.lv2_controllers import gains_source
from mfacjax.sim import SaveAt
from mfacjax.studies.claims.auv import metric_of, mission, tuned, waypoints_of, with_channel_kappa
from mfacjax.studies.claims.core import ClaimSpec, Outcome, valid
from mfacjax.studies.claims.experiment import Context, Experiment
from mfacjax.studies.claims.records import MeanInterval, interval

DESCRIPTION = (
    "E-B observer: architecture S on the feasible path, 3-degree rudder bias and a repeatable yaw moment N_d(s)"
)
C2A = ClaimSpec(
    "C2a",
    "The IESO estimates the disturbance (its estimate follows the true data-model residual)",
    DESCRIPTION,
    "per-seed correlation of the heading observer's f_hat with the true residual r(k) after 20 s, held-out (kappa = 1)",
    "positive",
)
C2B = ClaimSpec(
    "C2b",
    "The IESO compensates the disturbance (applying its estimate lowers the tracking error)",
    DESCRIPTION,
    "held-out heading RMSE [deg], IESO-FFDL (S) with the estimate applied (kappa = 1) - not applied (kappa = 0), "
    "paired",
    "negative",
)
SPECS = (C2A, C2B)
CONTROLLER = "ieso_ffdl_s"
BIAS_RAD = math.radians(3.0)


class Bumps(NamedTuple):
    """The repeatable yaw moment ``N_d(s)``: Gaussian bumps of ``amplitude`` [N·m] times ``weight``,
    σ = ``width`` [m], centred at the fractions ``at`` of the path length."""

    amplitude: float
    width: float
    weight: tuple[float, ...]
    at: tuple[float, ...]


BUMPS = Bumps(amplitude=0.5, width=15.0, weight=(1.0, -1.0, 1.0), at=(0.25, 0.5, 0.75))
SKIP_S = 20.0
KAPPAS = (1.0, 0.0)

#: the grid's observers and their single-loop rows ("none": FFDL (S) without observer, one arm)
ROWS = dict(none="ffdl_s", ieso="ieso_ffdl_s", gao="gao_eso_ffdl_s")
#: the grid's observer bandwidths [rad/s] (the heading observer's ω0)
OMEGAS = (0.3, 1.0, 2.0)
#: the full grid from this many held-out keys on; below (``--quick``: 16), each row's own ω0 only
FULL_GRID_FROM = 32
#: the dotted path of the heading observer's ω0 (set range-checked)
OMEGA0_PATH = "heading.observer.omega0"
#: the attitude channels, heading first (κ and ω0 act on the heading channel only)
CHANNELS = ("heading", "pitch")
#: the paths of the disturbances: the rudder bias [rad] (range-checked) and the yaw moment's params
RUDDER_BIAS, YAW_MOMENT = "vehicle.bias.rudder", "ocean.yaw_moment"
#: the leaf whose dtype every value the disturbances add takes
HEADING_LAM = "heading.controller.lam"


class Source(NamedTuple):
    """A source of the noise budget: its ``name`` and the params ``paths`` that switch it off (value 0)."""

    name: str
    paths: tuple[str, ...]


#: the noise budget's sources
SOURCES: tuple[Source, ...] = (
    Source("sensor noise", ("ocean.sensors.sigma_position", "ocean.sensors.sigma_depth", "ocean.sensors.sigma_attitude",
                            "ocean.sensors.sigma_rate", "ocean.sensors.sigma_velocity")),
    Source("waves", ("ocean.waves.hs",)),
    Source("current", ("ocean.current.speed", "ocean.current.sigma_speed")),
)
#: the noise budget's runs with everything on and everything off (the others: ``"<source> off"``)
ALL_ON, ALL_OFF = "all on", "all off"
#: the depth [m] of the near-surface variant of the feasible path (every waypoint after the launch point)
SURFACE_DEPTH_M = 1.5


class Arm(NamedTuple):
    """One arm of the grid: ``observer`` ∈ :data:`ROWS`, the heading channel's ``kappa`` and its
    observer's ``omega0`` [rad/s] (both ``None`` for ``"none"``; ``omega0`` ``None``: the row's, or
    as tuned)."""

    observer: str
    kappa: float | None = None
    omega0: float | None = None

    @property
    def tag(self) -> str:
        """The arm's name in ``arms`` and the arrays: ``none`` or ``<observer>_k<κ>_w<ω0>``."""
        w = "row" if self.omega0 is None else f"{self.omega0:g}"
        return "none" if self.observer == "none" else f"{self.observer}_k{self.kappa:g}_w{w}"

    @property
    def row(self) -> str:
        return ROWS[self.observer]


def row_omega0(observer: str) -> float:
    """The heading observer's ω0 [rad/s] in the default gains of ``observer``'s row."""
    from mfacjax.scenarios.lv2_controllers import default_gains, gain_value

    return gain_value(default_gains(ROWS[observer]), OMEGA0_PATH)


def grid(held_out: int) -> tuple[Arm, ...]:
    """The arms of the grid at ``held_out`` keys (module docstring), "none" first."""
    arms = [Arm("none")]
    for obs in ("ieso", "gao"):
        omegas = OMEGAS if held_out >= FULL_GRID_FROM else (row_omega0(obs),)
        arms += [Arm(obs, k, w) for w in omegas for k in (0.0, 1.0)]
    return tuple(arms)


def claim_arms() -> tuple[Arm, Arm]:
    """The arms of C2a/C2b: IESO-FFDL (S) at the row's ω0, κ = 1 and κ = 0."""
    w = row_omega0("ieso")
    return Arm("ieso", 1.0, w), Arm("ieso", 0.0, w)


class Signals(NamedTuple):
    """What E-B keeps per step (B, K): ``t`` [s], the heading and pitch observers' ``f_hat`` and the
    true data-model residuals (``residual``, ``residual_pitch``) [rad per step], ``active``, the
    heading ``yaw`` [rad] and the rudder command ``rudder_cmd`` [rad]."""

    t: Any
    f_hat: Any
    residual: Any
    f_hat_pitch: Any
    residual_pitch: Any
    active: Any
    yaw: Any
    rudder_cmd: Any


def record(o: Any) -> Signals:
    """What E-B keeps per step (module level: a stable, hashable selector)."""
    return Signals(
        o.t, o.f_hat_heading, o.residual_heading, o.f_hat_pitch, o.residual_pitch, o.active, o.yaw, o.rudder_cmd
    )


def disturbed(sc: Scenario, kappa: float | None, law: tuple | None = None):
    """``edit(params)``: the disturbances of the module docstring (they add the yaw moment and the
    rudder bias to the tree), the heading channel's κ (``None``: the row's) and, when given, the
    controller params ``law`` = ``(heading, pitch)`` of both channels (every arm of the grid runs
    the same FFDL law). The observer's ω0 is a setting of the arm (:func:`arm_settings`)."""
    from mfacjax.ocean.yaw_moment import bumps_along, yaw_moment_params

    L = float(sc.waypoints.length)
    centers = bumps_along(sc.waypoints, [f * L for f in BUMPS.at])

    def edit(p: dict) -> dict:
        dt = tree.get(p, HEADING_LAM).dtype
        # the yaw moment's bumps replace the row's empty one (a change of the subtree's shapes: tree.set)
        p = tree.set(p, YAW_MOMENT, yaw_moment_params(BUMPS.amplitude, centers, BUMPS.width, BUMPS.weight, dtype=dt))
        p = tree.set_checked(p, RUDDER_BIAS, BIAS_RAD)
        if law is not None:  # the IESO row's law in both channels (a subtree of the same structure)
            for channel, controller in zip(CHANNELS, law):
                p = tree.set(p, (channel, "controller"), controller)
        return p if kappa is None else with_channel_kappa(p, CHANNELS[0], kappa)

    return edit


def arm_settings(arm: Arm, settings: tuple[tuple[str, float], ...] = ()) -> tuple[tuple[str, float], ...]:
    """The settings (dotted path, value; range-checked) of ``arm``: its observer's ω0 when given, then ``settings``."""
    return (((OMEGA0_PATH, arm.omega0),) if arm.omega0 is not None else ()) + tuple(settings)


def correlation(f_hat: np.ndarray, r: np.ndarray, use: np.ndarray) -> np.ndarray:
    """Per run, the Pearson correlation of ``f_hat`` and ``r`` over the samples ``use`` (B, K)
    (:func:`mfacjax.metrics.observer_score`; NaN where a signal is constant over them)."""
    return score(f_hat, r, use)[0]


def score(f_hat: np.ndarray, r: np.ndarray, use: np.ndarray, T: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Per run ``(corr(f̂, r), ‖T f̂ − r‖/‖r‖)`` over the samples ``use`` (B, K)
    (:func:`mfacjax.metrics.observer_score`; ``T f̂ = d̂`` is in the residual's units)."""
    from mfacjax.metrics import observer_score

    s = observer_score(T * np.asarray(f_hat, float), np.asarray(r, float), use)
    return np.asarray(s["corr"], float), np.asarray(s["rel_error"], float)


def gao_residual(yaw: np.ndarray, rudder: np.ndarray, T: float, b0: float) -> np.ndarray:
    """Gao's own-model disturbance on the true heading, per step: ``wrap(ψ(k+1) − ψ(k)) − T b0 u(k)``
    (``u = δr``, the heading channel's applied input in S) from the recorded ``ψ(k+1)`` (B, K);
    0 at ``k = 0`` (``ψ(0)`` is not recorded; the scores skip the first :data:`SKIP_S` anyway)."""
    d = np.diff(np.asarray(yaw, float), axis=1)
    d = np.concatenate([np.zeros_like(d[:, :1]), (d + np.pi) % (2.0 * np.pi) - np.pi], axis=1)
    out = d - T * b0 * np.asarray(rudder, float)
    out[:, 0] = 0.0
    return out


def _masked_std(x: np.ndarray, use: np.ndarray) -> np.ndarray:
    """Per run, the std of ``x`` over the samples ``use`` (NaN where none)."""
    n = use.sum(axis=1)
    m = np.where(use, x, 0.0).sum(axis=1) / np.maximum(n, 1)
    v = np.where(use, (x - m[:, None]) ** 2, 0.0).sum(axis=1) / np.maximum(n, 1)
    return np.where(n > 0, np.sqrt(v), np.nan)


def law_of(sc: Scenario) -> tuple:
    """The controller params ``(heading, pitch)`` of the IESO row (:data:`CONTROLLER`) in ``sc``:
    the FFDL law every arm of the grid runs, so that the observer is the only difference."""
    _, p, _ = sc.build(CONTROLLER, steps=1)
    return tuple(tree.get(p, (channel, "controller")) for channel in CHANNELS)


class ArmResult(NamedTuple):
    """One arm under the disturbances, per held-out key (B,): ``ok`` (valid) and ``status``, the
    ``heading`` RMSE [deg], ``cross``-track RMSE [m], ``fin`` activity [rad], the heading observer's
    ``corr(f̂, r)`` and ``rel`` ``‖T f̂ − r‖/‖r‖``, the same of the pitch observer (``corr_pitch``,
    ``rel_pitch``) and against the observer's own model (``corr_own``, ``rel_own``), the std of
    ``f̂`` and of ``r`` (``f_std``, ``r_std``) over the active samples after :data:`SKIP_S` and
    before a failure; ``t`` (K,) [s], ``f_hat`` and ``residual`` (2, K) of the first two keys."""

    ok: np.ndarray
    status: np.ndarray
    heading: np.ndarray
    cross: np.ndarray
    fin: np.ndarray
    corr: np.ndarray
    rel: np.ndarray
    corr_pitch: np.ndarray
    rel_pitch: np.ndarray
    corr_own: np.ndarray
    rel_own: np.ndarray
    f_std: np.ndarray
    r_std: np.ndarray
    t: np.ndarray
    f_hat: np.ndarray
    residual: np.ndarray


def run_arm(sc: Scenario, arm: Arm, keys: Any, *, gains: dict | None = None,
            settings: tuple[tuple[str, float], ...] = ()) -> ArmResult:
    """One arm under the disturbances on ``keys`` (:class:`ArmResult`)."""
    law = None if arm.row == CONTROLLER else law_of(sc)
    tr = mission(
        sc,
        arm.row,
        keys,
        gains=gains,
        edit=disturbed(sc, arm.kappa, law),
        settings=arm_settings(arm, settings),
        save=SaveAt(fn=record),
    )
    traj = Signals(*(np.asarray(v) for v in tr.last.trajectory))
    t = traj.t
    T = float(t[0, 1] - t[0, 0]) if t.shape[1] > 1 else 1.0
    k_fail = np.asarray(tr.k_fail[:, -1]).reshape(-1, 1)
    use = traj.active.astype(bool) & (t > SKIP_S) & (np.arange(t.shape[1])[None, :] < k_fail)
    ok = valid(tr.status[:, 0])
    heading, cross, fin = (
        metric_of(tr, sc, key)[0] for key in ("heading_rmse_deg", "cross_track_rmse_m", "fin_activity_rad")
    )
    nan = np.full(ok.shape, np.nan)
    has = arm.observer != "none"
    corr, rel = score(traj.f_hat, traj.residual, use, T) if has else (nan, nan)
    corr_pitch, rel_pitch = score(traj.f_hat_pitch, traj.residual_pitch, use, T) if has else (nan, nan)
    if arm.observer == "gao":  # its estimate against the disturbance of its own model, beside r
        from mfacjax.scenarios.lv2_controllers import default_gains, gain_value

        b0 = gain_value(default_gains(arm.row), "heading.observer.b0")
        corr_own, rel_own = score(traj.f_hat, gao_residual(traj.yaw, traj.rudder_cmd, T, b0), use, T)
    else:  # the IESO's own model is the data model of r
        corr_own, rel_own = corr, rel
    return ArmResult(
        ok,
        np.asarray(tr.status[:, 0]),
        heading,
        cross,
        fin,
        corr,
        rel,
        corr_pitch,
        rel_pitch,
        corr_own,
        rel_own,
        _masked_std(traj.f_hat, use),
        _masked_std(traj.residual, use),
        t[0],
        traj.f_hat[:2],
        traj.residual[:2],
    )


def failures(r: ArmResult) -> dict[str, int]:
    """The failed keys of an arm by status name (``{"SURFACED": 3, …}``)."""
    codes, n = np.unique(r.status[~r.ok], return_counts=True)
    return {Status(int(c)).name: int(m) for c, m in zip(codes, n)}


def paired(a: ArmResult, b: ArmResult, field: str) -> stats.PairedEffect:
    """``a − b`` of the per-key ``field``, paired over the keys valid in both."""
    return stats.paired_effect(getattr(a, field), getattr(b, field), a.ok, b.ok)


def surface_scenario(sc: Scenario) -> Scenario:
    """``sc``'s path (same horizontal track and turn radius) with every waypoint after the launch
    point at :data:`SURFACE_DEPTH_M`."""
    wp = waypoints_of(sc).copy()
    wp[1:, 2] = SURFACE_DEPTH_M
    return scenarios.get("lv2", steps=sc.steps, path=wp, turn_radius_m=float(sc.waypoints.turn_radius_m))


# ----------------------------------------------------------------------------- the records
class Effects(NamedTuple):
    """Paired effects of an arm against another on the three tracking metrics: heading RMSE [deg],
    cross-track RMSE [m], fin activity [rad]."""

    heading_rmse_deg: stats.PairedEffect
    cross_track_rmse_m: stats.PairedEffect
    fin_activity_rad: stats.PairedEffect


def effects(a: ArmResult, b: ArmResult) -> Effects:
    return Effects(paired(a, b, "heading"), paired(a, b, "cross"), paired(a, b, "fin"))


class GridArm(NamedTuple):
    """One grid arm in ``arms.grid``: label, row, observer, κ, ω0 [rad/s], failures (count and by
    status), and the mean and 95 % interval over the valid keys of each per-key value of
    :class:`ArmResult` (units there)."""

    label: str
    row: str
    observer: str
    kappa: float | None
    omega0: float | None
    failed: int
    failures: dict[str, int]
    heading_rmse_deg: MeanInterval
    cross_track_rmse_m: MeanInterval
    fin_activity_rad: MeanInterval
    corr_f_hat_residual: MeanInterval
    rel_error: MeanInterval
    pitch_corr_f_hat_residual: MeanInterval
    pitch_rel_error: MeanInterval
    own_model_corr: MeanInterval
    own_model_rel_error: MeanInterval


def grid_arm(sc: Scenario, a: Arm, r: ArmResult) -> GridArm:
    label = sc.labels[a.row] + ("" if a.observer == "none" else f", kappa = {a.kappa:g}, omega0 = {a.omega0:g} rad/s")
    means = (
        interval(x, r.ok)
        for x in (r.heading, r.cross, r.fin, r.corr, r.rel, r.corr_pitch, r.rel_pitch, r.corr_own, r.rel_own)
    )
    return GridArm(label, a.row, a.observer, a.kappa, a.omega0, int(np.sum(~r.ok)), failures(r), *means)


class SourceRow(NamedTuple):
    """One run of the noise budget (everything on, one source off, everything off): the mean std of
    the heading ``f̂`` and of the residual ``r`` [rad per step], ``corr(f̂, r)``, failures; for a run
    with something off, the paired variance difference on − off, the share of the all-on variance
    it carries and the std attributed to it."""

    f_hat_std_mean: float | None
    residual_std_mean: float | None
    corr_f_hat_residual: MeanInterval
    failed: int
    f_hat_variance_on_minus_off: stats.PairedEffect | None = None
    share_of_f_hat_variance: float | None = None
    f_hat_std_attributed: float | None = None


class NoiseBudget(NamedTuple):
    """The noise budget of the C2a arm: per run (:data:`ALL_ON`, ``"<source> off"``,
    :data:`ALL_OFF`) its :class:`SourceRow`; the noise-driven part of ``T f̂`` [rad], the std of
    ``r`` [rad] and whether the first stays below the second."""

    runs: dict[str, SourceRow]
    noise_driven_T_f_hat_std: float | None
    residual_std: float | None
    noise_driven_below_residual: bool | None


def noise_budget(runs: Mapping[str, ArmResult]) -> NoiseBudget:
    """From the C2a arm with :data:`ALL_ON` and each source of :data:`SOURCES` off (and
    :data:`ALL_OFF`): the per-key variance of the heading ``f̂`` (mean over the keys valid in both),
    the share of the all-on variance each source carries ``(var_on − var_off)/var_on`` with the
    paired CI of the variance difference, and the noise-driven part of ``T f̂`` against the std of ``r``."""
    on = runs[ALL_ON]
    T = float(on.t[1] - on.t[0])
    rows = {}
    for name, r in runs.items():
        row = SourceRow(
            interval(r.f_std, r.ok).mean, interval(r.r_std, r.ok).mean, interval(r.corr, r.ok), int(np.sum(~r.ok))
        )
        if name != ALL_ON:
            ok = on.ok & r.ok
            var_on, var_off = on.f_std ** 2, r.f_std ** 2
            d = stats.paired_effect(var_on, var_off, ok, ok)
            tot = float(np.nanmean(var_on[ok])) if ok.any() else math.nan
            row = row._replace(
                f_hat_variance_on_minus_off=d,
                share_of_f_hat_variance=d.effect / tot if tot > 0 else None,
                f_hat_std_attributed=math.sqrt(max(d.effect, 0.0)) if math.isfinite(d.effect) else None,
            )
        rows[name] = row
    noise = rows[f"{SOURCES[0].name} off"].f_hat_std_attributed if f"{SOURCES[0].name} off" in rows else None
    r_std = rows[ALL_ON].residual_std_mean
    return NoiseBudget(rows, None if noise is None else T * noise, r_std,
                       None if noise is None or r_std is None else bool(T * noise < r_std))


class SurfaceArm(NamedTuple):
    """An arm near the surface: failures, heading RMSE [deg], ``corr(f̂, r)``, mean std of ``r`` [rad]."""

    failed: int
    failures: dict[str, int]
    heading_rmse_deg: MeanInterval
    corr_f_hat_residual: MeanInterval
    residual_std: float | None


class NearSurface(NamedTuple):
    """The claims' pair on the feasible path at :data:`SURFACE_DEPTH_M`: the depth [m], the path, each
    κ's :class:`SurfaceArm` (``"kappa 1"``, ``"kappa 0"``), κ = 1 − κ = 0 heading RMSE [deg] and the
    residual's std at the surface − at working depth (κ = 1) [rad]."""

    depth_m: float
    path_waypoints_ned_m: list
    by_kappa: dict[str, SurfaceArm]
    heading_rmse_deg_kappa1_minus_kappa0: stats.PairedEffect
    residual_std_surface_minus_working_depth_kappa1: stats.PairedEffect


class ClaimArm(NamedTuple):
    """A claims' arm (κ = 1 or 0): label, failures, mean heading RMSE [deg], cross-track RMSE [m] and
    ``corr(f̂, r)``."""

    label: str
    failed: int
    heading_rmse_deg_mean: float
    cross_track_rmse_m_mean: float
    corr_f_hat_residual_mean: float


class TunedRun(NamedTuple):
    """The fairly tuned gains (chosen on the nominal mission) under the disturbances: failures and
    mean heading RMSE over the valid keys [deg]."""

    failed: int
    heading_rmse_deg_mean_valid: float | None


class GridSetup(NamedTuple):
    """How the grid was made (module docstring)."""

    rows: dict[str, str]
    law: str
    gains_source: dict[str, Any]
    omega0_rad_s: list[float]
    kappa: tuple[float, ...]
    acts_on: str
    full_grid_from_held_out: int


class Setup(NamedTuple):
    """E-B's disturbances and arms: the controller, the rudder bias [rad], the yaw moment, the
    samples skipped [s], the std of ``f̂`` on key 0 (κ = 1), the gains, the grid, the noise
    budget's switches and the tuned gains' runs under the disturbances (by κ)."""

    controller: str
    rudder_bias_rad: float
    yaw_moment: Bumps
    skip_s: float
    f_hat_std_seed0: float
    gains: str
    grid: GridSetup
    noise_budget_switches: dict[str, list[str]]
    tuned_gains_under_the_disturbances: dict[str, TunedRun]


class ObserverRecord(NamedTuple):
    """C2a's and C2b's ``arms``: the claims' arms by κ (``"kappa 1"``, ``"kappa 0"``), their
    cross-track RMSE difference [m], the grid (tag → :class:`GridArm`), each grid arm against no
    observer and κ = 1 − κ = 0 per (observer, ω0) (:class:`Effects`), the noise budget, the
    near-surface pair and the setup."""

    claim_arms: dict[str, ClaimArm]
    cross_track_rmse_m_kappa1_minus_kappa0: stats.PairedEffect
    grid: dict[str, GridArm]
    grid_vs_no_observer: dict[str, Effects]
    grid_kappa1_minus_kappa0: dict[str, Effects]
    noise_budget: NoiseBudget
    near_surface: NearSurface
    setup: Setup


class ObserverArrays(NamedTuple):
    """What the C2 figure draws: every grid arm's :class:`ArmResult` by tag (the claims' arms among
    them: ``on`` κ = 1, ``off`` κ = 0), the noise budget's runs and the near-surface pair."""

    grid: dict[str, ArmResult]
    on: str
    off: str
    budget: dict[str, ArmResult]
    surface: dict[str, ArmResult]


def kappa_name(a: Arm) -> str:
    return f"kappa {a.kappa:g}"


# ----------------------------------------------------------------------------- the runs
def tuned_under_disturbances(sc: Scenario, arms: Sequence[Arm], held: Any, gains: dict) -> dict[str, TunedRun]:
    """The tuned gains (chosen on the nominal mission) under the disturbances, per κ of ``arms``
    (ω0 as tuned)."""
    out = {}
    for arm in arms:
        r = run_arm(sc, arm._replace(omega0=None), held, gains=gains)
        out[kappa_name(arm)] = TunedRun(int(np.sum(~r.ok)), float(np.mean(r.heading[r.ok])) if r.ok.any() else None)
    return out


def budget_runs(sc: Scenario, arm: Arm, held: Any, all_on: ArmResult) -> dict[str, ArmResult]:
    """``arm`` with every source on (``all_on``, already run), each source off and all off."""
    runs = {ALL_ON: all_on}
    for src in SOURCES:
        runs[f"{src.name} off"] = run_arm(sc, arm, held, settings=tuple((p, 0.0) for p in src.paths))
    runs[ALL_OFF] = run_arm(sc, arm, held, settings=tuple((p, 0.0) for src in SOURCES for p in src.paths))
    return runs


def near_surface(surf: Scenario, pair: tuple[Arm, Arm], surface: Mapping[str, ArmResult], on: ArmResult) -> NearSurface:
    c_on, c_off = pair
    s_on, s_off = surface[c_on.tag], surface[c_off.tag]
    by = {kappa_name(a): SurfaceArm(int(np.sum(~r.ok)), failures(r), interval(r.heading, r.ok), interval(r.corr, r.ok),
                                    interval(r.r_std, r.ok).mean) for a in pair for r in (surface[a.tag],)}
    return NearSurface(SURFACE_DEPTH_M, waypoints_of(surf).tolist(), by, paired(s_on, s_off, "heading"),
                       paired(s_on, on, "r_std"))


def by_kappa(arms: Sequence[Arm], res: Mapping[str, ArmResult]) -> dict[str, Effects]:
    """κ = 1 − κ = 0 at each (observer, ω0) of the grid where both ran."""
    out = {}
    for a in arms:
        if a.observer != "none" and a.kappa == 1.0 and (b := a._replace(kappa=0.0)).tag in res:
            out[f"{a.observer}_w{a.omega0:g}"] = effects(res[a.tag], res[b.tag])
    return out


def setup_of(arms: Sequence[Arm], on: ArmResult, tuned_runs: dict[str, TunedRun]) -> Setup:
    grid_setup = GridSetup(
        dict(ROWS),
        f"every arm the FFDL law (controller params of both channels) of {CONTROLLER}",
        {r: gains_source(r) for r in ROWS.values()},
        sorted({a.omega0 for a in arms if a.omega0 is not None}),
        (0.0, 1.0),
        "the heading channel's kappa and its observer's omega0; the pitch channel keeps its row's",
        FULL_GRID_FROM,
    )
    return Setup(
        CONTROLLER,
        BIAS_RAD,
        BUMPS,
        SKIP_S,
        float(np.nanstd(on.f_hat[0])),
        "the row's stated gains in both arms",
        grid_setup,
        {src.name: list(src.paths) for src in SOURCES},
        tuned_runs,
    )


def run(ctx: Context) -> list[Outcome]:
    """C2a and C2b on Lv.2's feasible path (module docstring), with the grid, the noise budget and
    the near-surface pair beside them."""
    sc = ctx.lv2
    held = ctx.seeds.held_out()
    gains, trec = tuned(ctx, sc, CONTROLLER)
    c_on, c_off = claim_arms()
    tuned_runs = tuned_under_disturbances(sc, (c_on, c_off), held, gains)
    # the grid (the claims' two arms among it), every arm with its row's stated gains except ω0 and κ
    arms_run = grid(ctx.sizes.held_out)
    if c_on not in arms_run or c_off not in arms_run:
        arms_run = (*arms_run, c_on, c_off)
    res = {a.tag: run_arm(sc, a, held) for a in arms_run}
    on, off = res[c_on.tag], res[c_off.tag]
    budget = budget_runs(sc, c_on, held, on)
    surf = surface_scenario(sc)
    surface = {a.tag: run_arm(surf, a, held) for a in (c_on, c_off)}

    labels = sc.labels
    none = res[Arm("none").tag]
    claim = {
        kappa_name(a): ClaimArm(
            f"{labels[CONTROLLER]}, kappa = {a.kappa:g}",
            int(np.sum(~r.ok)),
            float(np.nanmean(r.heading)),
            float(np.nanmean(r.cross)),
            float(np.nanmean(r.corr)),
        )
        for a in (c_on, c_off)
        for r in (res[a.tag],)
    }
    record_ = ObserverRecord(
        claim,
        paired(on, off, "cross"),
        {a.tag: grid_arm(sc, a, res[a.tag]) for a in arms_run},
        {a.tag: effects(res[a.tag], none) for a in arms_run if a.observer != "none"},
        by_kappa(arms_run, res),
        noise_budget(budget),
        near_surface(surf, (c_on, c_off), surface, on),
        setup_of(arms_run, on, tuned_runs),
    )
    B = held.shape[0]
    note = (
        "both arms run the row's stated gains; the fairly tuned gains (chosen on the nominal mission) under the same "
        f"disturbances: failed {tuned_runs[kappa_name(c_on)].failed}/{B} (kappa 1), "
        f"{tuned_runs[kappa_name(c_off)].failed}/{B} (kappa 0) held-out seeds (arms.setup)"
    )
    grid_note = (
        f"grid of {len(arms_run)} arms (observer x kappa x omega0), the noise budget and the near-surface pair in "
        "arms.grid, arms.noise_budget, arms.near_surface"
    )
    arrays = ObserverArrays(res, c_on.tag, c_off.tag, budget, surface)
    figure = functools.partial(_figure, arms=arms_run)
    a = Outcome(
        C2A,
        on.corr,
        None,
        on.ok,
        None,
        arms=record_,
        tuning={CONTROLLER: trec},
        arrays=arrays,
        notes=[
            "one-sample: the effect is the mean per-seed correlation, its CI the t-interval of that mean",
            note,
            grid_note,
        ],
        figure=figure,
    )
    b = Outcome(C2B, on.heading, off.heading, on.ok, off.ok, arms=record_, tuning={CONTROLLER: trec}, arrays=arrays,
                notes=[note, grid_note], figure=figure)
    return [a, b]


def _figure(arrays: ObserverArrays, *, arms: Sequence[Arm]) -> Any:
    from mfacjax.studies.claims import figures as F

    return F.observer(arrays, arms)


#: E-B as an experiment of the claims study
EXPERIMENT = Experiment("observer", SPECS, run, "the IESO estimates and compensates the disturbance")
