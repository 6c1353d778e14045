"""Experiment E-A, claim C3: the IESO-MFAC learns from repeated iterations.

The Lv.2 mission repeated ``J`` trials per held-out key (the current's direction kept per key over
the trials unless an arm redraws it, waves and noise new in each). An arm is

    controller[@k<κ>]/learning[+redrawn]

(:func:`parse_arm`): a controller row of :mod:`mfacjax.scenarios.lv2_controllers`, optionally
with the observer's estimate applied outside the law with ``κ`` (``@k1``: ``κ = 1`` in both
attitude channels, ``heading.kappa`` / ``pitch.kappa`` of :mod:`mfacjax.loops.channel`; without
``@k`` the row as it is, the paper's in-law term only, i.e. ``κ = 0``), a learner of
:data:`mfacjax.learning.LEARNINGS` and ``+redrawn`` for the current drawn anew every trial. The
arms of a run are :attr:`~mfacjax.studies.claims.core.Sizes.learning_arms`; the first is the
claim's, IESO-FFDL with the IESO's own trial-to-trial learning.

Effect: the paired per-key difference of the cross-track RMSE between the last trial and the
first, ``e_J − e_1`` (negative: it learned). Every arm's record: the per-trial mean curve with
95 % t-intervals, the failures per trial, ``e_J/e_1`` (of the means, and per seed with its
interval), the trials to 90 % of the drop, the seeds the measured-error guard stopped or the
design check refused, and the paired difference of its trial-``J`` error against the same
controller's ``none`` arm (the effect of learning beyond trial-to-trial noise).

Combinations that do not exist (:func:`why_not`): the IESO's learnings (``ieso``, ``ieso_iter``)
learn the feedforward of an IESO, so they need the iterative ESO (``model="pg"``) in the heading
channel — PID and FFDL have no observer, and another ESO is not the IESO; ``κ`` applies an
observer's estimate, so it needs an observer.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax import stats
from mfacjax.scenarios import Scenario
from mfacjax.studies.claims.auv import metric_of, mission, tuned
from mfacjax.studies.claims.core import (IESO_LEARNINGS, LEARNING_GRID, Arm, ClaimSpec, Outcome, SeedSets, parse_arm, valid,
                                         why_not)

__all__ = ["C3", "IESO_LEARNINGS", "Arm", "grid", "parse_arm", "run", "why_not"]

EXPERIMENT = "E-A learning: Lv.2 mission repeated J trials per key, current direction kept per key, waves and noise new"
C3 = ClaimSpec("C3", "IESO-MFAC learns from repeated iterations (the tracking error falls over the trials)", EXPERIMENT,
               "held-out cross-track RMSE [m], last trial - first trial of IESO-FFDL with its iteration learning, paired per seed",
               "negative")
METRIC = "cross_track_rmse_m"
#: the controllers and learnings of the specified grid (:data:`~mfacjax.studies.claims.core.LEARNING_GRID`)
GRID_CONTROLLERS = ("ieso_ffdl", "ieso_ffdl@k1", "ffdl", "pid")
GRID_LEARNINGS = ("none", "ieso", "ilc", "mfailc", "ieso_iter")


def grid(controllers: tuple[str, ...] = GRID_CONTROLLERS, learnings: tuple[str, ...] = GRID_LEARNINGS) -> tuple[list[str], dict[str, str]]:
    """The arms ``controller/learning`` of the grid that exist, and those that do not with the
    reason (:func:`why_not`)."""
    arms, absent = [], {}
    for c in controllers:
        for n in learnings:
            try:
                arms.append(parse_arm(f"{c}/{n}").name)
            except ValueError as exc:
                absent[f"{c}/{n}"] = str(exc).partition(": ")[2]
    return arms, absent


@dataclasses.dataclass(frozen=True)
class Redrawn:
    """The learner ``inner`` with the current redrawn every trial: each trial's sea gets a NaN
    current direction, which the autopilot draws from that trial's key. For a learner that keeps
    the current itself and has no ``keep_current`` of its own (the IESO's, ``ieso``)."""

    inner: Any

    def init(self, params: dict, xs: Any) -> Any:
        return self.inner.init(params, xs)

    def apply(self, state: Any, params: dict, xs: Any) -> tuple[dict, Any]:
        params, xs = self.inner.apply(state, params, xs)
        sea = params["sea"]
        return dict(params, sea=sea._replace(current_direction=jnp.full_like(sea.current_direction, jnp.nan))), xs

    def save(self, out: Any) -> Any:
        return self.inner.save(out)

    def update(self, state: Any, params: dict, recorded: Any) -> Any:
        return self.inner.update(state, params, recorded)


def learner_of(name: str, keep_current: bool, sc: Scenario, ctrl: str) -> Any:
    """The learner ``name`` of :func:`mfacjax.learning.learner` for ``ctrl`` of ``sc``, the current
    kept over the trials or redrawn every trial (``keep_current`` false)."""
    from mfacjax.learning import learner

    loop, _, _ = sc.build(ctrl, steps=sc.steps, dtype="float32")
    if name == "ieso":  # the loop's own learner keeps the current and takes no keep_current
        own = learner(name, loop)
        return own if keep_current else Redrawn(own)
    # the controller's design rule (mfacjax.learning.RULE), as the documented learning runs
    return learner(name, loop, keep_current=keep_current, controller=ctrl)


def design_of(arm: Arm) -> str | None:
    """Which heading design the ILC-type learners of ``arm`` run (``None`` for the others)."""
    from mfacjax.learning import RULE

    if arm.learning not in ("ilc", "mfailc"):
        return None
    return f"the design rule of {arm.controller}" if arm.controller in RULE else \
        f"the default ChannelDesign (no design rule for {arm.controller} in mfacjax.learning.RULE)"


def with_kappa(kappa: float):
    """``edit(params)``: ``κ`` in both attitude channels (the estimate applied outside the law)."""

    def edit(p: dict) -> dict:
        dt = jax.tree.leaves(p["heading"].controller)[0].dtype
        k = jnp.asarray(kappa, dt)
        return dict(p, heading=p["heading"]._replace(kappa=k), pitch=p["pitch"]._replace(kappa=k))

    return edit


def guard_counts(learned: Any) -> dict[str, dict[str, int]] | None:
    """Per channel of the learner, the seeds whose learning the measured-error guard stopped
    (``DIVERGED``) and those whose design check refused it after trial 1 (``REFUSED``: that
    channel learned nothing), from the learner's final state — every
    :class:`mfacjax.learning.base.Watch` in it, named by its field (``watch_heading`` →
    ``heading``; a single ``watch``, MFAILC's, is the heading channel's). ``None`` for a learner
    without the guard."""
    from mfacjax.learning.base import DIVERGED, REFUSED, Watch

    leaves = jax.tree_util.tree_flatten_with_path(learned, is_leaf=lambda x: isinstance(x, Watch))[0]
    out = {}
    for path, w in leaves:
        if isinstance(w, Watch):
            name = str(getattr(path[-1], "name", getattr(path[-1], "key", path[-1]))) if path else "watch"
            name = "heading" if name == "watch" else name.removeprefix("watch_")
            st = np.asarray(w.status)
            out[name] = {"stopped": int(np.sum(st == DIVERGED)), "refused": int(np.sum(st == REFUSED))}
    return out or None


def trials_to_90(curve: np.ndarray) -> int | None:
    """The first trial (1-based) whose mean error has covered 90 % of the drop from trial 1 to the
    best trial (``None`` when the error never fell)."""
    c = np.asarray(curve, float)
    drop = c[0] - np.nanmin(c)
    if not np.isfinite(drop) or drop <= 0:
        return None
    return int(np.argmax(c <= c[0] - 0.9 * drop)) + 1


def baseline_of(arm: Arm, names: tuple[str, ...]) -> str | None:
    """The same controller's ``none`` arm among ``names`` (the same current rule when present,
    else the kept current); ``None`` when the run has none, or for a ``none`` arm itself."""
    if arm.learning == "none":
        return None
    same = f"{arm.spec}/none" + ("" if arm.keep_current else "+redrawn")
    kept = f"{arm.spec}/none"
    return same if same in names else kept if kept in names else None


def run(sc: Scenario, seeds: SeedSets, *, tune: bool = True, cache: dict | None = None) -> list[Outcome]:
    """C3 on ``sc`` with every arm of ``seeds.sizes.learning_arms``."""
    cache = {} if cache is None else cache
    J = seeds.sizes.trials
    held = seeds.held_out()
    arms = [parse_arm(a) for a in seeds.sizes.learning_arms]
    names = tuple(a.name for a in arms)
    arrays: dict[str, np.ndarray] = {}
    rec: dict[str, Any] = {}
    tuning: dict[str, Any] = {}
    per_arm: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for arm in arms:
        gains, tuning[arm.controller] = tuned(sc, arm.controller, seeds, tune, cache)
        t0 = time.perf_counter()  # the arm's own cost (its compilation included, its controller's tuning not)
        tr = mission(sc, arm.controller, held, gains=gains, trials=J,
                     learner=learner_of(arm.learning, arm.keep_current, sc, arm.controller),
                     edit=None if arm.kappa is None else with_kappa(arm.kappa))
        per = np.stack([metric_of(tr, sc, METRIC, j)[0] for j in range(J)], axis=1)  # (B, J)
        ok_j = valid(tr.status)
        ok = np.all(ok_j, axis=1)
        per_arm[arm.name] = (per, ok)
        arrays[f"per_trial_{arm.name}"], arrays[f"valid_{arm.name}"] = per, ok
        curve = [stats.t_interval(per[ok, j]) for j in range(J)]
        mean = np.array([c[0] for c in curve])
        kappa = "" if arm.kappa is None else f", kappa = {arm.kappa:g}"
        rec[arm.name] = {
            "label": f"{sc.labels[arm.controller]}{kappa}, {arm.learning}" + ("" if arm.keep_current else ", current redrawn"),
            "controller": arm.controller, "kappa": arm.kappa, "learning": arm.learning,
            "current": "kept per key" if arm.keep_current else "redrawn every trial", "design": design_of(arm),
            "failed_any_trial": int(np.sum(~ok)), "failed_per_trial": np.sum(~ok_j, axis=0).astype(int).tolist(),
            "guard": guard_counts(tr.learned),
            "per_trial_mean": mean.tolist(), "per_trial_ci95": [[c[1], c[2]] for c in curve],
            "e_last_over_e_first": float(mean[-1] / mean[0]) if ok.any() else None,
            "e_last_over_e_first_per_seed": stats.mean_interval(per[ok, -1] / per[ok, 0]),
            "trials_to_90_percent": trials_to_90(mean) if ok.any() else None,
            "last_minus_first": stats.paired_effect(per[:, -1], per[:, 0], ok, ok)._asdict(),
            "wall_s": time.perf_counter() - t0}
    for arm in arms:
        base = baseline_of(arm, names)
        if base is None:
            rec[arm.name]["vs_none_trial_J"] = None
            continue
        (a, va), (b, vb) = per_arm[arm.name], per_arm[base]
        rec[arm.name]["vs_none_trial_J"] = dict(stats.paired_effect(a[:, -1], b[:, -1], va, vb)._asdict(), baseline=base)
    _, absent = grid()
    rec["combinations_that_do_not_exist"] = absent
    rec["grid_arms_not_in_this_run"] = [a for a in LEARNING_GRID if a not in names]
    per, ok = per_arm[names[0]]
    labels = {n: rec[n]["label"] for n in names}
    groups: dict[str, list[str]] = {}
    for arm in arms:
        title = sc.labels[arm.controller] + ("" if arm.kappa is None else f", κ = {arm.kappa:g}") + \
            ("" if arm.keep_current else ", current redrawn every trial")
        groups.setdefault(title, []).append(arm.name)
    versus = {a.name: b for a in arms if (b := baseline_of(a, names)) is not None}
    notes = [f"J = {J} trials; pairs: the keys valid in every trial; the claim's arm: {names[0]}; wall_s of an arm: its "
             "mission runs and their compilation, not its controller's tuning",
             "vs_none_trial_J: trial J of the arm - trial J of the same controller's none arm, paired per key (the effect "
             "of learning beyond trial-to-trial noise)"]
    if any(a.kappa is not None for a in arms):
        notes.append("a kappa arm runs its controller's gains as tuned for the row (the estimate not applied outside the law)")
    if absent:
        notes.append("combinations that do not exist (arms.combinations_that_do_not_exist): "
                     + "; ".join(f"{k}: {v}" for k, v in absent.items()))
    return [Outcome(C3, per[:, -1], per[:, 0], ok, ok, arms=rec, tuning=tuning, arrays=arrays, notes=notes,
                    figure=lambda arr: _figure(arr, labels, groups, versus))]


def _figure(arrays: dict[str, np.ndarray], labels: dict[str, str], groups: dict[str, list[str]], versus: dict[str, str]):
    from mfacjax.figures import claims as F

    return F.learning(arrays, labels, metric="cross-track RMSE [m]", unit="m", groups=groups, versus=versus)
