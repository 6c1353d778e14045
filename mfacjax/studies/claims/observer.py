"""Experiment E-B, claim C2: the IESO estimates and compensates the disturbance.

The single-loop architecture S (attitude controller → fins) on the feasible Lv.2 path with two
disturbances the feedback does not already reject: a constant rudder bias of 3° and a repeatable
position-dependent yaw moment ``N_d(s)`` (three Gaussian bumps of ±0.5 N·m — each about the moment of a 3° rudder —
σ = 15 m, at 25, 50
and 75 % of the path). IESO-FFDL (S) with its estimate applied outside the law, κ = 1
(``u = u_MFAC − κ d̂/φ̂_p``), against the same controller with κ = 0, both with the row's stated
gains, so that the estimate is the only difference; the gains the fair tuning step chooses on the
nominal mission are run under the same disturbances too and their failures recorded.

The rows (δ and the roles declared before the run in docs/claims.md):

* **C2a** (estimation, primary), scored against the injected disturbance: IESO-FFDL (S),
  κ = 0 (the paper's form: the estimate inside the law), the row's ω0, run on the same keys with the
  disturbances on and off. The disturbance-attributable parts are ``Δf̂ = f̂_on − f̂_off`` and
  ``Δr = r_on − r_off`` (common random numbers: the noise, waves and current of key ``i`` are the
  same draw in both halves, so what they put in ``f̂`` and ``r`` cancels to first order); the
  statistic is, per key, the correlation ``corr(T Δf̂, Δr)`` over the samples active in both halves
  after :data:`SKIP_S` (:func:`attributable_score`; its relative error ``‖T Δf̂ − Δr‖/‖Δr‖`` is
  recorded beside it). The row's effect is that statistic minus the control's, paired per key,
  claimed positive with δ = 0.1: supported only when the statistic with the cause exceeds the
  control's by more than the margin. The correlation, not the relative error, is the statistic
  because its control has a known value (0) whatever the scale of the two signals.
* **C2a-control** (the negative control): the same statistic with the cause removed from the
  estimate — ``f̂_off − f̂'_off`` of two disturbance-free runs on two noise draws (key ``i`` and
  ``fold_in(key_i, 1)``: every random input drawn anew, the current's direction included) against the
  same injected ``Δr`` (:func:`control_score`). An observer that does not see the disturbance gives
  ~0; the row holds when it reads *equivalent* (inside ±0.1). (The control cannot be the same key
  twice: with the disturbance off in both halves of one key ``Δf̂ = Δr = 0``.)
* **C2a-k1** (secondary): C2a with κ = 1 (the estimate applied outside the law), its own control.
* **C2b** (compensation, primary, the paper's form): the multi closed loop M on Lv.2 (the
  scenario's waves and current, no injected disturbance), the tuned IESO-FFDL (the IESO inside the
  law, κ = 0) against FFDL-MFAC running the same law (the tuned IESO-FFDL's controller params in
  both attitude channels, :func:`~mfacjax.studies.claims.auv.law_edit`): held-out heading RMSE
  [deg], IESO − no observer, paired (negative: the observer helps). Cross-track beside it.
* **C2b-k1** (secondary): the same M pair's IESO-FFDL with κ = 1 in both attitude channels minus
  κ = 0.
* **C2b-S**, **C2b-S-k1** (secondary): E-B's single loop under the disturbances, IESO κ = 0 minus no
  observer, and κ = 1 minus κ = 0 (the former C2b), the row's stated gains.

δ (declared before the run): 0.1 for the correlations; 0.09° of heading RMSE (2 % of the 4.70° of
the single loop without observer in the run of docs/claims.md) for every C2b row.

Departure from the negative control's "same seeds" (docs/claims.md): C2a-control uses a second draw of every key
(above); its target ``Δr`` is the one of the same keys.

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
    "The IESO estimates the disturbance (the disturbance-attributable part of its estimate follows the injected one)",
    DESCRIPTION,
    "per-seed corr(T df_hat, dr) of the heading observer, df_hat = f_hat(disturbance on) - f_hat(off), dr = the "
    "same of the true residual, same keys, after 20 s, IESO-FFDL (S) kappa = 0; minus the control's, paired",
    "positive",
    0.1,
    band="after 20 s, samples active in every run",
)
C2A_CONTROL = ClaimSpec(
    "C2a-control",
    "Negative control of C2a: the same statistic with the disturbance off in both halves (two noise draws)",
    DESCRIPTION,
    "per-seed corr(T (f_hat_off - f_hat_off'), dr): two disturbance-free runs (key i and fold_in(key i, 1)) against "
    "the injected dr of key i, IESO-FFDL (S) kappa = 0; one-sample",
    "positive",
    0.1,
    role="control",
    band="after 20 s, samples active in every run",
    of="C2a",
)
C2A_K1 = ClaimSpec(
    "C2a-k1",
    "C2a with the estimate applied outside the law (kappa = 1)",
    DESCRIPTION,
    "as C2a with kappa = 1 (its own control): corr(T df_hat, dr) - control, paired",
    "positive",
    0.1,
    role="secondary",
    band="after 20 s, samples active in every run",
    of="C2a",
)
#: δ of the C2b rows [deg of heading RMSE] (module docstring)
C2B_DELTA = 0.09
C2B = ClaimSpec(
    "C2b",
    "The IESO compensates the disturbance (with the IESO inside the law the tracking error is lower than without it)",
    "E-B / Lv.2 multi closed loop: the tuned IESO-FFDL against FFDL-MFAC running the same law, waves and current",
    "held-out heading RMSE [deg], IESO-FFDL (M, kappa = 0) - FFDL (M) with the same law, paired",
    "negative",
    C2B_DELTA,
    band="the whole mission",
)
C2B_K1 = ClaimSpec(
    "C2b-k1",
    "C2b with the estimate applied outside the law (kappa = 1) against inside it (kappa = 0)",
    "E-B / Lv.2 multi closed loop, the tuned IESO-FFDL",
    "held-out heading RMSE [deg], IESO-FFDL (M) kappa = 1 in both attitude channels - kappa = 0, paired",
    "negative",
    C2B_DELTA,
    role="secondary",
    band="the whole mission",
    of="C2b",
)
C2B_S = ClaimSpec(
    "C2b-S",
    "C2b on the single loop under the injected disturbances: IESO inside the law against no observer",
    DESCRIPTION,
    "held-out heading RMSE [deg], IESO-FFDL (S) kappa = 0 - FFDL (S) with the same law, stated gains, paired",
    "negative",
    C2B_DELTA,
    role="secondary",
    band="the whole mission",
    of="C2b",
)
C2B_S_K1 = ClaimSpec(
    "C2b-S-k1",
    "The former C2b: on the single loop under the disturbances, applying the estimate (kappa = 1) against not",
    DESCRIPTION,
    "held-out heading RMSE [deg], IESO-FFDL (S) with the estimate applied (kappa = 1) - not applied (kappa = 0), "
    "paired",
    "negative",
    C2B_DELTA,
    role="secondary",
    band="the whole mission",
    of="C2b",
)
SPECS = (C2A, C2A_CONTROL, C2A_K1, C2B, C2B_K1, C2B_S, C2B_S_K1)
#: the multi-loop rows of C2b: the IESO-FFDL and the row without observer that runs its law
MULTI, NO_OBSERVER_M = "ieso_ffdl", "ffdl"
#: the second noise draw of C2a-control: key i → fold_in(key i, CONTROL_DRAW)
CONTROL_DRAW = 1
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


def disturbed(sc: Scenario, kappa: float | None, law: tuple | None = None, *, on: bool = True):
    """``edit(params)``: the disturbances of the module docstring (they add the yaw moment and the
    rudder bias to the tree), the heading channel's κ (``None``: the row's) and, when given, the
    controller params ``law`` = ``(heading, pitch)`` of both channels (every arm of the grid runs
    the same FFDL law). The observer's ω0 is a setting of the arm (:func:`arm_settings`). ``on``
    off: the same tree with the yaw moment's amplitude and the rudder bias 0 (the disturbance-free
    half of C2a: the same structure, so the same compiled run)."""
    from mfacjax.ocean.yaw_moment import bumps_along, yaw_moment_params

    L = float(sc.waypoints.length)
    centers = bumps_along(sc.waypoints, [f * L for f in BUMPS.at])

    def edit(p: dict) -> dict:
        dt = tree.get(p, HEADING_LAM).dtype
        # the yaw moment's bumps replace the row's empty one (a change of the subtree's shapes: tree.set)
        amp, bias = (BUMPS.amplitude, BIAS_RAD) if on else (0.0, 0.0)
        p = tree.set(p, YAW_MOMENT, yaw_moment_params(amp, centers, BUMPS.width, BUMPS.weight, dtype=dt))
        p = tree.set_checked(p, RUDDER_BIAS, bias)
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


class Estimate(NamedTuple):
    """The heading observer's estimate and the true residual of one run, per key and step (B, K):
    ``f_hat`` [rad/s], ``residual`` [rad per step], ``use`` (active, after :data:`SKIP_S`, before a
    failure), ``ok`` (B,) (valid) and the sample time ``T`` [s]."""

    f_hat: np.ndarray
    residual: np.ndarray
    use: np.ndarray
    ok: np.ndarray
    T: float


def run_arm(sc: Scenario, arm: Arm, keys: Any, *, gains: dict | None = None,
            settings: tuple[tuple[str, float], ...] = ()) -> ArmResult:
    """One arm under the disturbances on ``keys`` (:class:`ArmResult`)."""
    return run_arm_estimate(sc, arm, keys, gains=gains, settings=settings)[0]


def run_arm_estimate(sc: Scenario, arm: Arm, keys: Any, *, gains: dict | None = None,
                     settings: tuple[tuple[str, float], ...] = (), on: bool = True) -> tuple[ArmResult, Estimate]:
    """One arm on ``keys`` with the disturbances ``on`` (off: the same tree, amplitude and bias 0):
    its :class:`ArmResult` and the per-step :class:`Estimate` C2a is scored from."""
    law = None if arm.row == CONTROLLER else law_of(sc)
    tr = mission(
        sc,
        arm.row,
        keys,
        gains=gains,
        edit=disturbed(sc, arm.kappa, law, on=on),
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
    est = Estimate(np.asarray(traj.f_hat, float), np.asarray(traj.residual, float), use, ok, T)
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
    ), est


def attributable_score(on: Estimate, off: Estimate) -> tuple[np.ndarray, np.ndarray]:
    """C2a's statistic per key (B,): ``(corr(T Δf̂, Δr), ‖T Δf̂ − Δr‖/‖Δr‖)`` with ``Δf̂ = f̂_on −
    f̂_off`` and ``Δr = r_on − r_off`` of the same keys (disturbance on and off), over the samples
    used in both (:func:`score`); NaN for a key whose ``Δf̂`` or ``Δr`` is constant there."""
    use = on.use & off.use
    return score(on.f_hat - off.f_hat, on.residual - off.residual, use, on.T)


def control_score(on: Estimate, off: Estimate, off2: Estimate) -> tuple[np.ndarray, np.ndarray]:
    """C2a-control's statistic per key (B,): the same as :func:`attributable_score` with the cause
    removed from the estimate — ``Δf̂' = f̂_off − f̂'_off`` of two disturbance-free runs (``off``,
    ``off2``: two noise draws) against the injected ``Δr = r_on − r_off`` of ``on`` and ``off``
    (~0 for an observer that does not see the disturbance)."""
    use = on.use & off.use & off2.use
    return score(off.f_hat - off2.f_hat, on.residual - off.residual, use, on.T)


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
    """C2a's and C2b's ``arms``: C2a's statistic by κ name (:class:`Attribution`), C2b's multi-loop
    runs (:class:`MultiLoop`), the single-loop arms by κ (``"kappa 1"``, ``"kappa 0"``), their
    cross-track RMSE difference [m], the grid (tag → :class:`GridArm`), each grid arm against no
    observer and κ = 1 − κ = 0 per (observer, ω0) (:class:`Effects`), the noise budget, the
    near-surface pair and the setup."""

    attribution: dict[str, Attribution]
    multi_loop: MultiLoop
    claim_arms: dict[str, ClaimArm]
    cross_track_rmse_m_kappa1_minus_kappa0: stats.PairedEffect
    grid: dict[str, GridArm]
    grid_vs_no_observer: dict[str, Effects]
    grid_kappa1_minus_kappa0: dict[str, Effects]
    noise_budget: NoiseBudget
    near_surface: NearSurface
    setup: Setup


class Attribution(NamedTuple):
    """C2a's statistic at one κ (IESO-FFDL (S), the row's ω0), mean and 95 % interval over the keys:
    ``corr(T Δf̂, Δr)`` and ``‖T Δf̂ − Δr‖/‖Δr‖`` with the cause (:func:`attributable_score`) and
    of the control (:func:`control_score`); the former statistic ``corr(f̂, r)`` with the disturbance
    on and off (it cannot fail: both follow the same sensor noise); the failed keys of the
    disturbance-free runs (key i and the second draw) and how the second draw is made."""

    kappa: float
    corr_attributable: MeanInterval
    rel_error_attributable: MeanInterval
    corr_control: MeanInterval
    rel_error_control: MeanInterval
    corr_f_hat_r_disturbance_on: MeanInterval
    corr_f_hat_r_disturbance_off: MeanInterval
    failed_off: int
    failed_off_second_draw: int
    second_draw: str = f"every held-out key i drawn again as fold_in(key i, {CONTROL_DRAW})"


class AttributionArrays(NamedTuple):
    """Per key (B,) at one κ: C2a's statistic ``corr`` with the cause, the control's ``control``,
    and where each is valid (``valid``: both halves valid; ``valid_control``: all three runs)."""

    corr: np.ndarray
    control: np.ndarray
    valid: np.ndarray
    valid_control: np.ndarray


class MultiLoop(NamedTuple):
    """C2b's runs on the multi closed loop M (Lv.2, tuned IESO-FFDL): per arm (``ieso`` κ = 0,
    ``ieso_kappa1``, ``no_observer``: FFDL with the same law) its label, failures and mean heading
    [deg] and cross-track RMSE [m]; the paired effects IESO − no observer and κ = 1 − κ = 0 of both
    metrics."""

    labels: dict[str, str]
    failed: dict[str, int]
    heading_rmse_deg_mean: dict[str, float | None]
    cross_track_rmse_m_mean: dict[str, float | None]
    heading_ieso_minus_no_observer: stats.PairedEffect
    cross_track_ieso_minus_no_observer: stats.PairedEffect
    heading_kappa1_minus_kappa0: stats.PairedEffect
    cross_track_kappa1_minus_kappa0: stats.PairedEffect


class MultiArrays(NamedTuple):
    """Per key (B,) of each multi-loop arm (``ieso``, ``ieso_kappa1``, ``no_observer``): heading RMSE
    [deg], cross-track RMSE [m] and ``ok``."""

    heading: dict[str, np.ndarray]
    cross: dict[str, np.ndarray]
    ok: dict[str, np.ndarray]


class ObserverArrays(NamedTuple):
    """What the C2 figure draws: every grid arm's :class:`ArmResult` by tag (the claims' arms among
    them: ``on`` κ = 1, ``off`` κ = 0), the noise budget's runs, the near-surface pair, C2a's
    per-key statistic and control by κ name and the multi-loop arms of C2b."""

    grid: dict[str, ArmResult]
    on: str
    off: str
    budget: dict[str, ArmResult]
    surface: dict[str, ArmResult]
    attribution: dict[str, AttributionArrays]
    multi: MultiArrays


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


def attribution(sc: Scenario, arm: Arm, held: Any, on: tuple[ArmResult, Estimate]
                ) -> tuple[Attribution, AttributionArrays]:
    """C2a's statistic at ``arm`` (its run with the disturbances ``on`` given): the disturbance-free
    run on the same keys and on their second draw, the statistic and its control per key."""
    import jax

    r_on, e_on = on
    r_off, e_off = run_arm_estimate(sc, arm, held, on=False)
    held2 = jax.vmap(lambda k: jax.random.fold_in(k, CONTROL_DRAW))(held)
    r_off2, e_off2 = run_arm_estimate(sc, arm, held2, on=False)
    corr, rel = attributable_score(e_on, e_off)
    c_corr, c_rel = control_score(e_on, e_off, e_off2)
    ok = r_on.ok & r_off.ok
    ok_c = ok & r_off2.ok
    rec = Attribution(float(arm.kappa), interval(corr, ok), interval(rel, ok), interval(c_corr, ok_c),
                      interval(c_rel, ok_c), interval(r_on.corr, r_on.ok), interval(r_off.corr, r_off.ok),
                      int(np.sum(~r_off.ok)), int(np.sum(~r_off2.ok)))
    return rec, AttributionArrays(corr, c_corr, ok, ok_c)


def multi_loop(ctx: Context, sc: Scenario, held: Any) -> tuple[MultiLoop, MultiArrays, Any]:
    """C2b's three runs on the multi closed loop (module docstring) and the IESO-FFDL's tuning record."""
    from mfacjax.studies.claims.auv import ATTITUDE_CHANNELS, law_edit

    gains, trec = tuned(ctx, sc, MULTI)

    def kappa1(p: dict) -> dict:
        for ch in ATTITUDE_CHANNELS:
            p = with_channel_kappa(p, ch, 1.0)
        return p

    runs = {
        "ieso": mission(sc, MULTI, held, gains=gains),
        "ieso_kappa1": mission(sc, MULTI, held, gains=gains, edit=kappa1),
        "no_observer": mission(sc, NO_OBSERVER_M, held, edit=law_edit(sc, MULTI, gains)),
    }
    heading = {k: metric_of(tr, sc, "heading_rmse_deg")[0] for k, tr in runs.items()}
    cross = {k: metric_of(tr, sc, "cross_track_rmse_m")[0] for k, tr in runs.items()}
    ok = {k: metric_of(tr, sc, "heading_rmse_deg")[1] for k, tr in runs.items()}
    lab = sc.labels
    labels = {"ieso": f"{lab[MULTI]} (tuned, kappa = 0)", "ieso_kappa1": f"{lab[MULTI]} (tuned, kappa = 1)",
              "no_observer": f"{lab[NO_OBSERVER_M]} with the law of the tuned {lab[MULTI]}"}

    def mean(x: np.ndarray, v: np.ndarray) -> float | None:
        return float(np.mean(x[v])) if v.any() else None

    def pe(x: dict, a: str, b: str) -> stats.PairedEffect:
        return stats.paired_effect(x[a], x[b], ok[a], ok[b])

    rec = MultiLoop(labels, {k: int(np.sum(~v)) for k, v in ok.items()},
                    {k: mean(heading[k], ok[k]) for k in runs}, {k: mean(cross[k], ok[k]) for k in runs},
                    pe(heading, "ieso", "no_observer"), pe(cross, "ieso", "no_observer"),
                    pe(heading, "ieso_kappa1", "ieso"), pe(cross, "ieso_kappa1", "ieso"))
    return rec, MultiArrays(heading, cross, ok), trec


def run(ctx: Context) -> list[Outcome]:
    """The rows of E-B (module docstring) on Lv.2's feasible path, with the grid, the noise budget
    and the near-surface pair beside them."""
    sc = ctx.lv2
    held = ctx.seeds.held_out()
    gains, trec = tuned(ctx, sc, CONTROLLER)
    c_on, c_off = claim_arms()
    tuned_runs = tuned_under_disturbances(sc, (c_on, c_off), held, gains)
    # the grid (the claims' two arms among it), every arm with its row's stated gains except ω0 and κ
    arms_run = grid(ctx.sizes.held_out)
    if c_on not in arms_run or c_off not in arms_run:
        arms_run = (*arms_run, c_on, c_off)
    res, est = {}, {}
    for a in arms_run:
        res[a.tag], e = run_arm_estimate(sc, a, held)
        if a in (c_on, c_off):  # the per-step estimate is kept of C2a's arms only
            est[a.tag] = e
    on, off = res[c_on.tag], res[c_off.tag]
    # C2a: the statistic with the cause and its control, at κ = 0 (the row) and κ = 1 (secondary)
    attr, attr_arrays = {}, {}
    for a in (c_off, c_on):
        attr[kappa_name(a)], attr_arrays[kappa_name(a)] = attribution(sc, a, held, (res[a.tag], est[a.tag]))
    del est
    multi, multi_arrays, trec_m = multi_loop(ctx, sc, held)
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
        attr,
        multi,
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
        "the single-loop arms run the row's stated gains; the fairly tuned gains (chosen on the nominal mission) "
        f"under the same disturbances: failed {tuned_runs[kappa_name(c_on)].failed}/{B} (kappa 1), "
        f"{tuned_runs[kappa_name(c_off)].failed}/{B} (kappa 0) held-out seeds (arms.setup)"
    )
    grid_note = (
        f"grid of {len(arms_run)} arms (observer x kappa x omega0), the noise budget and the near-surface pair in "
        "arms.grid, arms.noise_budget, arms.near_surface"
    )
    arrays = ObserverArrays(res, c_on.tag, c_off.tag, budget, surface, attr_arrays, multi_arrays)
    figure = functools.partial(_figure, arms=arms_run)
    k0, k1 = attr_arrays[kappa_name(c_off)], attr_arrays[kappa_name(c_on)]
    tun = {CONTROLLER: trec}
    c2a_note = ("paired per key: the statistic with the cause minus the control's; the former statistic corr(f_hat, "
                "r) with the disturbance on and off in arms.attribution")
    h, m_ok = multi_arrays.heading, multi_arrays.ok
    m_note = "multi closed loop M on Lv.2 (waves and current, no injected disturbance): arms.multi_loop"
    return [
        Outcome(C2A, k0.corr, k0.control, k0.valid, k0.valid_control, arms=record_, tuning=tun, arrays=arrays,
                notes=[c2a_note, note, grid_note], figure=figure),
        Outcome(C2A_CONTROL, k0.control, None, k0.valid_control, None,
                notes=["one-sample: the control's mean per-key correlation; it holds when it reads equivalent "
                       "(inside +-delta)", "arms: C2a's arms.attribution"]),
        Outcome(C2A_K1, k1.corr, k1.control, k1.valid, k1.valid_control, notes=[c2a_note]),
        Outcome(C2B, h["ieso"], h["no_observer"], m_ok["ieso"], m_ok["no_observer"], arms=multi,
                tuning={MULTI: trec_m}, notes=[m_note]),
        Outcome(C2B_K1, h["ieso_kappa1"], h["ieso"], m_ok["ieso_kappa1"], m_ok["ieso"], arms=multi,
                notes=[m_note]),
        Outcome(C2B_S, off.heading, none.heading, off.ok, none.ok, notes=[note, "arms: C2a's arms.grid"]),
        Outcome(C2B_S_K1, on.heading, off.heading, on.ok, off.ok, notes=[note, "arms: C2a's arms.claim_arms"]),
    ]


def _figure(arrays: ObserverArrays, *, arms: Sequence[Arm]) -> Any:
    from mfacjax.studies.claims import figures as F

    return F.observer(arrays, arms)


#: E-B as an experiment of the claims study
EXPERIMENT = Experiment("observer", SPECS, run, "the IESO estimates and compensates the disturbance", on_lv2=True)
