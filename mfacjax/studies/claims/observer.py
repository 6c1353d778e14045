"""Experiment E-B, claim C2: the IESO estimates and compensates the disturbance.

The single-loop architecture S (attitude controller → fins) on the feasible Lv.2 path with two
disturbances the feedback does not already reject: a constant rudder bias of 3° and a repeatable
position-dependent yaw moment ``N_d(s)`` (three Gaussian bumps of ±0.5 N·m — each about the moment of a 3° rudder — σ = 15 m, at 25, 50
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

import math
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from mfacjax import scenarios, stats
from mfacjax.scenarios import Scenario
from mfacjax.sim import SaveAt
from mfacjax.base import Status
from mfacjax.scenarios.lv2_controllers import gains_source
from mfacjax.studies.claims.auv import metric_of, missing, mission, tuned, waypoints_of
from mfacjax.studies.claims.core import ClaimSpec, Outcome, SeedSets, valid

EXPERIMENT = "E-B observer: architecture S on the feasible path, 3-degree rudder bias and a repeatable yaw moment N_d(s)"
C2A = ClaimSpec("C2a", "The IESO estimates the disturbance (its estimate follows the true data-model residual)", EXPERIMENT,
                "per-seed correlation of the heading observer's f_hat with the true residual r(k) after 20 s, held-out (kappa = 1)",
                "positive")
C2B = ClaimSpec("C2b", "The IESO compensates the disturbance (applying its estimate lowers the tracking error)", EXPERIMENT,
                "held-out heading RMSE [deg], IESO-FFDL (S) with the estimate applied (kappa = 1) - not applied (kappa = 0), paired",
                "negative")
SPECS = (C2A, C2B)
CONTROLLER = "ieso_ffdl_s"
BIAS_RAD = math.radians(3.0)
BUMPS = dict(amplitude=0.5, width=15.0, weight=(1.0, -1.0, 1.0), at=(0.25, 0.5, 0.75))
SKIP_S = 20.0
KAPPAS = (1.0, 0.0)

#: the grid's observers and their single-loop rows ("none": FFDL (S) without observer, one arm)
ROWS = {"none": "ffdl_s", "ieso": "ieso_ffdl_s", "gao": "gao_eso_ffdl_s"}
#: the grid's observer bandwidths [rad/s] (the heading observer's ω0)
OMEGAS = (0.3, 1.0, 2.0)
#: the full grid from this many held-out keys on; below (``--quick``: 16), each row's own ω0 only
FULL_GRID_FROM = 32
#: the noise budget: the sources and the params paths that switch each off (value 0)
SOURCES = {
    "sensor noise": ("ocean.sensors.sigma_position", "ocean.sensors.sigma_depth", "ocean.sensors.sigma_attitude",
                     "ocean.sensors.sigma_rate", "ocean.sensors.sigma_velocity"),
    "waves": ("ocean.waves.hs",),
    "current": ("ocean.current.speed", "ocean.current.sigma_speed"),
}
#: the depth [m] of the near-surface variant of the feasible path (every waypoint after the launch point)
SURFACE_DEPTH_M = 1.5


class Arm(NamedTuple):
    """One arm of the grid: ``observer`` ∈ :data:`ROWS`, the heading channel's ``kappa`` and its
    observer's ``omega0`` [rad/s] (both ``None`` for ``"none"``)."""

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

    return gain_value(default_gains(ROWS[observer]), "heading.observer.omega0")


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


def parts() -> list[str]:
    """The parts of the toolkit E-B needs that this tree lacks."""
    from mfacjax.loops.autopilot import AutopilotOutputs
    from mfacjax.loops.channel import ChannelParams
    from mfacjax.scenarios.lv2_controllers import CONTROLLERS

    need = []
    for f in ("residual_heading", "residual_pitch"):
        if f not in AutopilotOutputs._fields:
            need.append(f"AutopilotOutputs.{f} (the true data-model residual)")
    if "kappa" not in ChannelParams._fields:
        need.append("the estimate applied outside the law (ChannelParams.kappa)")
    need += [f"the single-loop controller {r!r}" for r in ROWS.values() if r not in CONTROLLERS]
    return need


def record(o: Any) -> dict:
    """What E-B keeps per step (module level: a stable, hashable selector)."""
    return {"t": o.t, "f_hat": o.f_hat_heading, "residual": o.residual_heading, "f_hat_pitch": o.f_hat_pitch,
            "residual_pitch": o.residual_pitch, "active": o.active, "yaw": o.yaw, "rudder_cmd": o.rudder_cmd}


def disturbed(sc: Scenario, kappa: float | None, omega0: float | None = None, law: tuple | None = None):
    """``edit(params)``: the disturbances of the module docstring, the heading channel's κ and its
    observer's ω0 (``None``: the row's) and, when given, the controller params ``law`` =
    ``(heading, pitch)`` of both channels (every arm of the grid runs the same FFDL law)."""
    from mfacjax.ocean.yaw_moment import bumps_along, yaw_moment_params

    L = float(sc.waypoints.length)
    centers = bumps_along(sc.waypoints, [f * L for f in BUMPS["at"]])

    def edit(p: dict) -> dict:
        dt = p["heading"].controller.lam.dtype
        ym = yaw_moment_params(BUMPS["amplitude"], centers, BUMPS["width"], BUMPS["weight"], dtype=dt)
        veh = p["vehicle"]._replace(bias=p["vehicle"].bias._replace(rudder=jnp.asarray(BIAS_RAD, dt)))
        h, q = p["heading"], p["pitch"]
        if law is not None:
            h, q = h._replace(controller=law[0]), q._replace(controller=law[1])
        if kappa is not None:
            h = h._replace(kappa=jnp.asarray(kappa, dt))
        if omega0 is not None:
            h = h._replace(observer=h.observer._replace(omega0=jnp.asarray(omega0, dt)))
        return dict(p, vehicle=veh, ocean=p["ocean"]._replace(yaw_moment=ym), heading=h, pitch=q)

    return edit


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
    return p["heading"].controller, p["pitch"].controller


def run_arm(sc: Scenario, arm: Arm, keys: Any, *, gains: dict | None = None,
            settings: tuple[tuple[str, float], ...] = ()) -> dict[str, np.ndarray]:
    """One arm under the disturbances on ``keys``: per key ``ok`` (valid), ``heading`` [deg],
    ``cross`` [m], ``fin`` [rad], the heading (``corr``, ``rel``) and pitch (``corr_pitch``,
    ``rel_pitch``) observer scores, the std of ``f̂`` and of ``r`` (``f_std``, ``r_std``), over the
    active samples after :data:`SKIP_S` and before a failure; ``t``, ``f_hat``, ``residual`` of
    the first two keys."""
    law = None if arm.row == CONTROLLER else law_of(sc)
    tr = mission(sc, arm.row, keys, gains=gains, edit=disturbed(sc, arm.kappa, arm.omega0, law), settings=settings,
                 save=SaveAt(fn=record))
    traj = {k: np.asarray(v) for k, v in tr.last.trajectory.items()}
    t = traj["t"]
    T = float(t[0, 1] - t[0, 0]) if t.shape[1] > 1 else 1.0
    k_fail = np.asarray(tr.k_fail[:, -1]).reshape(-1, 1)
    use = traj["active"].astype(bool) & (t > SKIP_S) & (np.arange(t.shape[1])[None, :] < k_fail)
    out = {"ok": valid(tr.status[:, 0]), "status": np.asarray(tr.status[:, 0])}
    for name, key in (("heading", "heading_rmse_deg"), ("cross", "cross_track_rmse_m"), ("fin", "fin_activity_rad")):
        out[name] = metric_of(tr, sc, key)[0]
    nan = np.full(out["ok"].shape, np.nan)
    for sfx, f, r in (("", "f_hat", "residual"), ("_pitch", "f_hat_pitch", "residual_pitch")):
        c, e = score(traj[f], traj[r], use, T) if arm.observer != "none" else (nan, nan)
        out["corr" + sfx], out["rel" + sfx] = c, e
    if arm.observer == "gao":  # its estimate against the disturbance of its own model, beside r
        from mfacjax.scenarios.lv2_controllers import default_gains, gain_value

        b0 = gain_value(default_gains(arm.row), "heading.observer.b0")
        out["corr_own"], out["rel_own"] = score(traj["f_hat"], gao_residual(traj["yaw"], traj["rudder_cmd"], T, b0), use, T)
    else:  # the IESO's own model is the data model of r
        out["corr_own"], out["rel_own"] = out["corr"], out["rel"]
    out["f_std"], out["r_std"] = _masked_std(traj["f_hat"], use), _masked_std(traj["residual"], use)
    out["t"], out["f_hat"], out["residual"] = t[0], traj["f_hat"][:2], traj["residual"][:2]
    return out


def failures(r: dict) -> dict[str, int]:
    """The failed keys of an arm by status name (``{"SURFACED": 3, …}``)."""
    codes, n = np.unique(r["status"][~r["ok"]], return_counts=True)
    return {Status(int(c)).name: int(m) for c, m in zip(codes, n)}


def _paired(a: dict, b: dict, key: str) -> dict:
    return stats.paired_effect(a[key], b[key], a["ok"], b["ok"])._asdict()


def surface_scenario(sc: Scenario) -> Scenario:
    """``sc``'s path (same horizontal track and turn radius) with every waypoint after the launch
    point at :data:`SURFACE_DEPTH_M`."""
    wp = waypoints_of(sc).copy()
    wp[1:, 2] = SURFACE_DEPTH_M
    return scenarios.get("lv2", steps=sc.steps, path=wp, turn_radius_m=float(sc.waypoints.turn_radius_m))


def noise_budget(runs: dict[str, dict]) -> dict[str, Any]:
    """From the C2a arm with ``"all on"`` and each source of :data:`SOURCES` off (and ``"all off"``):
    the per-key variance of the heading ``f̂`` (mean over the keys valid in both), the share of the
    all-on variance each source carries ``(var_on − var_off)/var_on`` with the paired CI of the
    variance difference, and the noise-driven part of ``T f̂`` against the std of ``r``."""
    on = runs["all on"]
    T = float(on["t"][1] - on["t"][0])
    out: dict[str, Any] = {}
    for name, r in runs.items():
        ok = on["ok"] & r["ok"]
        out[name] = {"f_hat_std_mean": stats.mean_interval(r["f_std"], r["ok"])["mean"],
                     "residual_std_mean": stats.mean_interval(r["r_std"], r["ok"])["mean"],
                     "corr_f_hat_residual": stats.mean_interval(r["corr"], r["ok"]), "failed": int(np.sum(~r["ok"]))}
        if name not in ("all on",):
            var_on, var_off = on["f_std"] ** 2, r["f_std"] ** 2
            d = stats.paired_effect(var_on, var_off, ok, ok)
            tot = float(np.nanmean(var_on[ok])) if ok.any() else math.nan
            out[name]["f_hat_variance_on_minus_off"] = d._asdict()
            out[name]["share_of_f_hat_variance"] = d.effect / tot if tot > 0 else None
            out[name]["f_hat_std_attributed"] = math.sqrt(max(d.effect, 0.0)) if math.isfinite(d.effect) else None
    noise = out.get("sensor noise off", {}).get("f_hat_std_attributed")
    r_std = out["all on"]["residual_std_mean"]
    out["noise_driven_T_f_hat_std"] = None if noise is None else T * noise
    out["residual_std"] = r_std
    out["noise_driven_below_residual"] = None if noise is None or r_std is None else bool(T * noise < r_std)
    return out


def run(sc: Scenario, seeds: SeedSets, *, tune: bool = True, cache: dict | None = None) -> list[Outcome]:
    if need := parts():
        return missing(SPECS, need)
    cache = {} if cache is None else cache
    held = seeds.held_out()
    gains, trec = tuned(sc, CONTROLLER, seeds, tune, cache)
    c_on, c_off = claim_arms()
    # the tuned gains (chosen on the nominal mission) under the disturbances: recorded beside the claim
    tuned_runs = {}
    for arm in (c_on, c_off):  # (ω0 as tuned: omega0 None leaves it)
        r = run_arm(sc, arm._replace(omega0=None), held, gains=gains)
        tuned_runs[f"kappa {arm.kappa:g}"] = {"failed": int(np.sum(~r["ok"])), "heading_rmse_deg_mean_valid":
                                              float(np.mean(r["heading"][r["ok"]])) if r["ok"].any() else None}
    # the grid (the claims' two arms among it), every arm with its row's stated gains except ω0 and κ
    arms_run = grid(seeds.sizes.held_out)
    if c_on not in arms_run or c_off not in arms_run:
        arms_run = (*arms_run, c_on, c_off)
    res = {a.tag: run_arm(sc, a, held) for a in arms_run}
    # the noise budget of the C2a arm, and the near-surface pair
    budget_runs = {"all on": res[c_on.tag]}
    for name, paths in SOURCES.items():
        budget_runs[f"{name} off"] = run_arm(sc, c_on, held, settings=tuple((p, 0.0) for p in paths))
    budget_runs["all off"] = run_arm(sc, c_on, held, settings=tuple((p, 0.0) for ps in SOURCES.values() for p in ps))
    surf = surface_scenario(sc)
    surface = {a.tag: run_arm(surf, a, held) for a in (c_on, c_off)}

    arrays: dict[str, np.ndarray] = {}
    for tag, r in res.items():
        for k in ("heading", "cross", "fin", "corr", "rel", "corr_pitch", "rel_pitch", "corr_own", "rel_own"):
            arrays[f"{k}_{tag}"] = r[k]
        arrays[f"valid_{tag}"] = r["ok"]
    for kappa, arm in ((1, c_on), (0, c_off)):  # the claims' arms under their former names (the figure's first row)
        r = res[arm.tag]
        arrays[f"heading_rmse_kappa{kappa}"], arrays[f"valid_kappa{kappa}"], arrays[f"corr_kappa{kappa}"] = r["heading"], r["ok"], r["corr"]
        arrays[f"t_kappa{kappa}"], arrays[f"f_hat_kappa{kappa}"], arrays[f"residual_kappa{kappa}"] = r["t"], r["f_hat"], r["residual"]
    for name, r in budget_runs.items():
        key = name.replace(" ", "_")
        arrays[f"budget_f_std_{key}"], arrays[f"budget_r_std_{key}"], arrays[f"budget_valid_{key}"] = r["f_std"], r["r_std"], r["ok"]
        arrays[f"budget_corr_{key}"] = r["corr"]
    for tag, r in surface.items():
        arrays[f"surface_heading_{tag}"], arrays[f"surface_valid_{tag}"] = r["heading"], r["ok"]
    arrays["claim_tags"] = np.asarray([c_on.tag, c_off.tag])

    on, off = res[c_on.tag], res[c_off.tag]
    labels = sc.labels
    grid_rec = {}
    for a in arms_run:
        r = res[a.tag]
        grid_rec[a.tag] = {
            "label": labels[a.row] + ("" if a.observer == "none" else f", kappa = {a.kappa:g}, omega0 = {a.omega0:g} rad/s"),
            "row": a.row, "observer": a.observer, "kappa": a.kappa, "omega0": a.omega0, "failed": int(np.sum(~r["ok"])),
            "failures": failures(r),
            **{name: stats.mean_interval(r[key], r["ok"]) for name, key in (
                ("heading_rmse_deg", "heading"), ("cross_track_rmse_m", "cross"), ("fin_activity_rad", "fin"),
                ("corr_f_hat_residual", "corr"), ("rel_error", "rel"), ("pitch_corr_f_hat_residual", "corr_pitch"),
                ("pitch_rel_error", "rel_pitch"), ("own_model_corr", "corr_own"), ("own_model_rel_error", "rel_own"))},
        }
    none = res["none"]
    vs_none = {a.tag: {m: _paired(res[a.tag], none, k) for m, k in
                       (("heading_rmse_deg", "heading"), ("cross_track_rmse_m", "cross"), ("fin_activity_rad", "fin"))}
               for a in arms_run if a.observer != "none"}
    by_kappa = {}
    for a in arms_run:
        if a.observer != "none" and a.kappa == 1.0 and (b := a._replace(kappa=0.0)).tag in res:
            by_kappa[f"{a.observer}_w{a.omega0:g}"] = {m: _paired(res[a.tag], res[b.tag], k) for m, k in
                                                       (("heading_rmse_deg", "heading"), ("cross_track_rmse_m", "cross"),
                                                        ("fin_activity_rad", "fin"))}
    s_on, s_off = surface[c_on.tag], surface[c_off.tag]
    near_surface = {
        "depth_m": SURFACE_DEPTH_M, "path_waypoints_ned_m": waypoints_of(surf).tolist(),
        **{f"kappa {a.kappa:g}": {"failed": int(np.sum(~surface[a.tag]["ok"])), "failures": failures(surface[a.tag]),
                                  "heading_rmse_deg": stats.mean_interval(surface[a.tag]["heading"], surface[a.tag]["ok"]),
                                  "corr_f_hat_residual": stats.mean_interval(surface[a.tag]["corr"], surface[a.tag]["ok"]),
                                  "residual_std": stats.mean_interval(surface[a.tag]["r_std"], surface[a.tag]["ok"])["mean"]}
           for a in (c_on, c_off)},
        "heading_rmse_deg_kappa1_minus_kappa0": _paired(s_on, s_off, "heading"),
        "residual_std_surface_minus_working_depth_kappa1": _paired(s_on, on, "r_std"),
    }
    arms = {f"kappa {a.kappa:g}": {"label": f"{labels[CONTROLLER]}, kappa = {a.kappa:g}", "failed": int(np.sum(~res[a.tag]["ok"])),
                                   "heading_rmse_deg_mean": float(np.nanmean(res[a.tag]["heading"])),
                                   "cross_track_rmse_m_mean": float(np.nanmean(res[a.tag]["cross"])),
                                   "corr_f_hat_residual_mean": float(np.nanmean(res[a.tag]["corr"]))} for a in (c_on, c_off)}
    arms["cross_track_rmse_m_kappa1_minus_kappa0"] = _paired(on, off, "cross")
    arms["grid"] = grid_rec
    arms["grid_vs_no_observer"] = vs_none
    arms["grid_kappa1_minus_kappa0"] = by_kappa
    arms["noise_budget"] = noise_budget(budget_runs)
    arms["near_surface"] = near_surface
    setup = {"controller": CONTROLLER, "rudder_bias_rad": BIAS_RAD, "yaw_moment": BUMPS, "skip_s": SKIP_S,
             "f_hat_std_seed0": float(np.nanstd(on["f_hat"][0])), "gains": "the row's stated gains in both arms",
             "grid": {"rows": ROWS, "law": f"every arm the FFDL law (controller params of both channels) of {CONTROLLER}",
                      "gains_source": {r: gains_source(r) for r in ROWS.values()}, "omega0_rad_s": sorted({a.omega0 for a in arms_run if a.omega0 is not None}),
                      "kappa": [0.0, 1.0], "acts_on": "the heading channel's kappa and its observer's omega0; the pitch "
                      "channel keeps its row's", "full_grid_from_held_out": FULL_GRID_FROM},
             "noise_budget_switches": {k: list(v) for k, v in SOURCES.items()},
             "tuned_gains_under_the_disturbances": tuned_runs}
    note = ("both arms run the row's stated gains; the fairly tuned gains (chosen on the nominal mission) under the same "
            f"disturbances: failed {tuned_runs['kappa 1']['failed']}/{held.shape[0]} (kappa 1), "
            f"{tuned_runs['kappa 0']['failed']}/{held.shape[0]} (kappa 0) held-out seeds (arms.setup)")
    grid_note = (f"grid of {len(arms_run)} arms (observer x kappa x omega0), the noise budget and the near-surface pair in "
                 "arms.grid, arms.noise_budget, arms.near_surface")
    a = Outcome(C2A, on["corr"], None, on["ok"], None, arms={**arms, "setup": setup}, tuning={CONTROLLER: trec}, arrays=arrays,
                notes=["one-sample: the effect is the mean per-seed correlation, its CI the t-interval of that mean", note,
                       grid_note], figure=_figure)
    b = Outcome(C2B, on["heading"], off["heading"], on["ok"], off["ok"], arms={**arms, "setup": setup},
                tuning={CONTROLLER: trec}, arrays=arrays, notes=[note, grid_note], figure=_figure)
    return [a, b]


def _figure(arrays: dict[str, np.ndarray]):
    from mfacjax.figures import claims as F

    return F.observer(arrays)
