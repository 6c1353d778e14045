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

Wave yaw near the surface (the third disturbance of the experiment's design) is not part of this
run: the mission's working depth is kept.
"""

from __future__ import annotations

import math
from typing import Any

import jax.numpy as jnp
import numpy as np

from mfacjax import stats
from mfacjax.scenarios import Scenario
from mfacjax.sim import SaveAt
from mfacjax.studies.claims.auv import metric_of, missing, mission, tuned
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


def parts() -> list[str]:
    """The parts of the toolkit E-B needs that this tree lacks."""
    from mfacjax.loops.autopilot import AutopilotOutputs
    from mfacjax.loops.channel import ChannelParams
    from mfacjax.scenarios.lv2_controllers import CONTROLLERS

    need = []
    if "residual_heading" not in AutopilotOutputs._fields:
        need.append("AutopilotOutputs.residual_heading (the true data-model residual)")
    if "kappa" not in ChannelParams._fields:
        need.append("the estimate applied outside the law (ChannelParams.kappa)")
    if CONTROLLER not in CONTROLLERS:
        need.append(f"the single-loop controller {CONTROLLER!r}")
    return need


def record(o: Any) -> dict:
    """What E-B keeps per step (module level: a stable, hashable selector)."""
    return {"t": o.t, "f_hat": o.f_hat_heading, "residual": o.residual_heading, "heading_error": o.heading_error,
            "active": o.active}


def disturbed(sc: Scenario, kappa: float):
    """``edit(params)``: the disturbances of the module docstring and the channel's κ."""
    from mfacjax.ocean.yaw_moment import bumps_along, yaw_moment_params

    L = float(sc.waypoints.length)
    centers = bumps_along(sc.waypoints, [f * L for f in BUMPS["at"]])

    def edit(p: dict) -> dict:
        dt = p["heading"].controller.lam.dtype
        ym = yaw_moment_params(BUMPS["amplitude"], centers, BUMPS["width"], BUMPS["weight"], dtype=dt)
        veh = p["vehicle"]._replace(bias=p["vehicle"].bias._replace(rudder=jnp.asarray(BIAS_RAD, dt)))
        return dict(p, vehicle=veh, ocean=p["ocean"]._replace(yaw_moment=ym),
                    heading=p["heading"]._replace(kappa=jnp.asarray(kappa, dt)))

    return edit


def correlation(f_hat: np.ndarray, r: np.ndarray, use: np.ndarray) -> np.ndarray:
    """Per run, the Pearson correlation of ``f_hat`` and ``r`` over the samples ``use`` (B, K)
    (:func:`mfacjax.metrics.observer_score`; NaN where a signal is constant over them)."""
    from mfacjax.metrics import observer_score

    return np.asarray(observer_score(f_hat, r, use)["corr"], float)


def run(sc: Scenario, seeds: SeedSets, *, tune: bool = True, cache: dict | None = None) -> list[Outcome]:
    if need := parts():
        return missing(SPECS, need)
    cache = {} if cache is None else cache
    held = seeds.held_out()
    gains, trec = tuned(sc, CONTROLLER, seeds, tune, cache)
    # the tuned gains (chosen on the nominal mission) under the disturbances: recorded beside the claim
    tuned_runs = {}
    for kappa in KAPPAS:
        tr = mission(sc, CONTROLLER, held, gains=gains, edit=disturbed(sc, kappa), save=SaveAt(fn=record))
        hd, ok = metric_of(tr, sc, "heading_rmse_deg")
        tuned_runs[f"kappa {kappa:g}"] = {"failed": int(np.sum(~ok)), "heading_rmse_deg_mean_valid": float(np.mean(hd[ok])) if ok.any()
                                          else None}
    arrays: dict[str, np.ndarray] = {}
    res = {}
    for kappa in KAPPAS:  # the claim: both arms with the row's stated gains (the estimate is the only difference)
        tr = mission(sc, CONTROLLER, held, edit=disturbed(sc, kappa), save=SaveAt(fn=record))
        traj = {k: np.asarray(v) for k, v in tr.last.trajectory.items()}
        ok = valid(tr.status[:, 0])
        tag = f"kappa{kappa:g}"
        hd, _ = metric_of(tr, sc, "heading_rmse_deg")
        xt, _ = metric_of(tr, sc, "cross_track_rmse_m")
        use = traj["active"].astype(bool) & (traj["t"] > SKIP_S)
        res[tag] = {"ok": ok, "heading": hd, "cross": xt, "corr": correlation(traj["f_hat"], traj["residual"], use)}
        arrays[f"heading_rmse_{tag}"], arrays[f"valid_{tag}"], arrays[f"corr_{tag}"] = hd, ok, res[tag]["corr"]
        arrays[f"t_{tag}"] = traj["t"][0]
        arrays[f"f_hat_{tag}"], arrays[f"residual_{tag}"] = traj["f_hat"][:2], traj["residual"][:2]
    on, off = res["kappa1"], res["kappa0"]
    sd_on = [float(np.nanstd(arrays["f_hat_kappa1"][0]))]
    arms = {f"kappa {k:g}": {"label": f"{sc.labels[CONTROLLER]}, kappa = {k:g}", "failed": int(np.sum(~res[f'kappa{k:g}']['ok'])),
                             "heading_rmse_deg_mean": float(np.nanmean(res[f"kappa{k:g}"]["heading"])),
                             "cross_track_rmse_m_mean": float(np.nanmean(res[f"kappa{k:g}"]["cross"])),
                             "corr_f_hat_residual_mean": float(np.nanmean(res[f"kappa{k:g}"]["corr"]))} for k in KAPPAS}
    arms["cross_track_rmse_m_kappa1_minus_kappa0"] = stats.paired_effect(on["cross"], off["cross"], on["ok"], off["ok"])._asdict()
    setup = {"controller": CONTROLLER, "rudder_bias_rad": BIAS_RAD, "yaw_moment": BUMPS, "skip_s": SKIP_S,
             "f_hat_std_seed0": sd_on[0], "gains": "the row's stated gains in both arms",
             "tuned_gains_under_the_disturbances": tuned_runs}
    note = ("both arms run the row's stated gains; the fairly tuned gains (chosen on the nominal mission) under the same "
            f"disturbances: failed {tuned_runs['kappa 1']['failed']}/{held.shape[0]} (kappa 1), "
            f"{tuned_runs['kappa 0']['failed']}/{held.shape[0]} (kappa 0) held-out seeds (arms.setup)")
    a = Outcome(C2A, on["corr"], None, on["ok"], None, arms={**arms, "setup": setup}, tuning={CONTROLLER: trec}, arrays=arrays,
                notes=["one-sample: the effect is the mean per-seed correlation, its CI the t-interval of that mean", note],
                figure=_figure)
    b = Outcome(C2B, on["heading"], off["heading"], on["ok"], off["ok"], arms={**arms, "setup": setup},
                tuning={CONTROLLER: trec}, arrays=arrays, notes=[note], figure=_figure)
    return [a, b]


def _figure(arrays: dict[str, np.ndarray]):
    from mfacjax.figures import claims as F

    return F.observer(arrays)
