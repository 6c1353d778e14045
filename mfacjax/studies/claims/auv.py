"""The AUV claims on the Lv.2 mission (scenario ``lv2``, docs/autopilot.md): what every AUV
experiment shares — one mission run of a controller on the held-out keys with its chosen gains,
trials and learner — and the claim C6 (sharp corners).

A claim whose experiment needs a part of the toolkit that this tree does not have is still
recorded, with no effect, verdict *inconclusive* and a note naming the missing part
(:func:`missing`), never with a number that was not measured.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import jax
import numpy as np

from mfacjax import scenarios
from mfacjax.scenarios import Scenario
from mfacjax.sim import SaveAt, run_trials
from mfacjax.studies.claims.core import ClaimSpec, Outcome, SeedSets, valid
from mfacjax.studies.claims.fair import apply_gains, fair_gains
from mfacjax.studies.settings import set_value

#: what the figures of the AUV claims draw per step (the last trial)
SIGNALS = ("t", "north", "east", "cross_track", "heading_error", "rudder", "active")


def signals(o: Any) -> dict:
    """The per-step signals kept for the figures (module level: a stable, hashable selector)."""
    return {k: getattr(o, k) for k in SIGNALS}


def missing(specs: Sequence[ClaimSpec], what: Sequence[str]) -> list[Outcome]:
    """The records of claims whose experiment could not run: ``what`` names the missing parts."""
    return [Outcome(spec, np.zeros(0), None, notes=[f"not run: this tree lacks {', '.join(what)}"]) for spec in specs]


def mission(sc: Scenario, ctrl: str, keys: Any, *, gains: dict[str, Any] | None = None, trials: int = 1,
            learner: Any = None, settings: Sequence[tuple[str, float]] = (), edit: Callable[[Any], Any] | None = None,
            save: SaveAt | None = None) -> Any:
    """``run_trials`` of controller ``ctrl`` of ``sc`` over its whole horizon on ``keys`` with
    ``gains`` and ``settings`` (dotted path → value) set and then ``edit(params)`` applied (a
    change of the tree's structure, e.g. an observer's κ); ``learner`` the loop's own by default.
    Returns the host copy of :class:`mfacjax.sim.trials.Trials`."""
    loop, params, xs = sc.build(ctrl, steps=sc.steps, dtype="float32")
    if gains:
        params = apply_gains(params, gains)
    if edit is not None:
        params = edit(params)
    for path, value in settings:
        params = set_value(params, path, value)
    return jax.device_get(run_trials(loop, params, keys, xs, trials, learner=learner or loop.learner(),
                                     save=save or SaveAt(fn=signals)))


def tuned(sc: Scenario, ctrl: str, seeds: SeedSets, tune: bool, cache: dict) -> tuple[dict[str, Any], dict[str, Any]]:
    """The fairly tuned gains of ``ctrl`` on ``sc`` (once per scenario and controller: ``cache``),
    budgeted in ``seeds.sizes.auv_iterations`` iterations per method when set, or the stated gains
    when ``tune`` is off."""
    if not tune:
        return {}, {"chosen": "stated", "rule": "tuning off (--no-tune): the controller's stated gains"}
    key = (sc.name, sc.describe().get("path_length_m"), ctrl)
    if key not in cache:
        cache[key] = fair_gains(sc, ctrl, seeds, iterations=seeds.sizes.auv_iterations)
    return cache[key]


def metric_of(tr: Any, sc: Scenario, key: str, trial: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(values, valid)`` of the scenario metric ``key`` in trial ``trial`` (scaled to its unit;
    valid: the claims' rule, :func:`~mfacjax.studies.claims.core.valid`)."""
    m = sc.metric(key)
    return np.asarray(tr.metrics[m.source][:, trial], float) * m.scale, valid(tr.status[:, trial])


# ----------------------------------------------------------------------------- C6: sharp corners
C6 = ClaimSpec("C6", "IESO-MFAC is more accurate at sharp corners than traditional MFAC",
               "C6 sharp polygon: Lv.2 with 90-degree corners, IESO-FFDL against CFDL, each tuned by the same budget",
               "held-out max horizontal distance to the path within 30 m of a corner [m], IESO-FFDL - CFDL, paired per seed",
               "negative")


def sharp_scenario() -> Scenario:
    """Lv.2 on the sharp polygon (corners not rounded)."""
    return scenarios.get("lv2", turn_radius_m=0.0)


def feasible_scenario() -> Scenario:
    """Lv.2 on the feasible path (straight legs joined by arcs of the feasible radius)."""
    from mfacjax.scenarios.lv2 import FEASIBLE_RADIUS_M

    return scenarios.get("lv2", turn_radius_m=FEASIBLE_RADIUS_M)


def waypoints_of(sc: Scenario) -> np.ndarray:
    """The vertices (n, 3) of the scenario's path (the polygon its arcs round)."""
    wp = sc.waypoints
    return np.asarray(getattr(wp, "waypoints", wp), float)


def run_c6(seeds: SeedSets, *, tune: bool = True, cache: dict | None = None) -> list[Outcome]:
    sc = sharp_scenario()
    cache = {} if cache is None else cache
    held = seeds.held_out()
    arrays: dict[str, np.ndarray] = {"waypoints": waypoints_of(sc)}
    arms, tuning = {}, {}
    vals = {}
    for ctrl in ("ieso_ffdl", "cfdl"):
        gains, rec = tuned(sc, ctrl, seeds, tune, cache)
        tuning[ctrl] = rec
        tr = mission(sc, ctrl, held, gains=gains)
        v, ok = metric_of(tr, sc, "corner_deviation_m")
        vals[ctrl] = (v, ok)
        arrays[f"corner_{ctrl}"], arrays[f"valid_{ctrl}"] = v, ok
        for s in ("north", "east"):
            arrays[f"{s}_{ctrl}"] = np.asarray(tr.last.trajectory[s])
        arrays[f"k_fail_{ctrl}"] = np.asarray(tr.k_fail[:, -1])
        arms[ctrl] = {"label": sc.labels[ctrl], "failed": int(np.sum(~ok)), "corner_deviation_m_mean": float(np.nanmean(v[ok]))
                      if ok.any() else None}
    (a, va), (b, vb) = vals["ieso_ffdl"], vals["cfdl"]
    labels = {c: sc.labels[c] for c in ("ieso_ffdl", "cfdl")}
    return [Outcome(C6, a, b, va, vb, arms=arms, tuning=tuning, arrays=arrays,
                    notes=["pairs: the held-out keys valid in both arms; each arm's failures are counted in arms"],
                    figure=lambda arr: _corners_figure(arr, labels))]


def _corners_figure(arrays: dict[str, np.ndarray], labels: dict[str, str]):
    from mfacjax.figures import claims as F

    return F.corners(arrays, labels)
