"""Experiment E-A, claim C3: the IESO-MFAC learns from repeated iterations.

The Lv.2 mission repeated ``J`` trials per held-out key (the current's direction kept per key over
the trials unless an arm redraws it, waves and noise new in each). An arm is

    controller[@k<κ>]/learning[+redrawn]

(:class:`~mfacjax.studies.claims.arms.LearningArm`): a controller row of the scenario, optionally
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

Combinations that do not exist (:func:`~mfacjax.studies.claims.arms.why_not`): the IESO's learnings
(``ieso``, ``ieso_iter``)
learn the feedforward of an IESO, so they need the iterative ESO (``model="pg"``) in the heading
channel — PID and FFDL have no observer, and another ESO is not the IESO; ``κ`` applies an
observer's estimate, so it needs an observer.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import jax
import numpy as np

from mfacjax import stats
from mfacjax.scenarios import Scenario
from mfacjax.studies.claims.arms import LEARNING_GRID, LearningArm
from mfacjax.studies.claims.auv import metric_of, mission, tuned, with_channel_kappa
from mfacjax.studies.claims.core import ClaimSpec, Outcome, valid
from mfacjax.studies.claims.experiment import Context, Experiment
from mfacjax.studies.claims.records import MeanInterval, interval

DESCRIPTION = (
    "E-A learning: Lv.2 mission repeated J trials per key, current direction kept per key, waves and noise new"
)
C3 = ClaimSpec(
    "C3",
    "IESO-MFAC learns from repeated iterations (the tracking error falls over the trials)",
    DESCRIPTION,
    "held-out cross-track RMSE [m], last trial - first trial of IESO-FFDL with its iteration learning, paired per seed",
    "negative",
    # δ declared before the run: 2 % of trial 1's mean cross-track RMSE (2.234 m) in the run of docs/claims.md
    0.045,
)
METRIC = "cross_track_rmse_m"
#: the controllers and learnings of the specified grid (:data:`~mfacjax.studies.claims.arms.LEARNING_GRID`)
GRID_CONTROLLERS: tuple[tuple[str, float | None], ...] = (
    ("ieso_ffdl", None),
    ("ieso_ffdl", 1.0),
    ("ffdl", None),
    ("pid", None),
)
GRID_LEARNINGS = ("none", "ieso", "ilc", "mfailc", "ieso_iter")
#: the channels whose κ an arm's ``kappa`` sets (the estimate applied outside the law)
KAPPA_CHANNELS = ("heading", "pitch")


def check_arms(sc: Scenario, arms: Sequence[LearningArm]) -> None:
    """Every arm exists on ``sc`` (:meth:`LearningArm.check`: ``ValueError`` naming the first that does not)."""
    for arm in arms:
        arm.check(sc)


def grid(sc: Scenario) -> tuple[list[LearningArm], dict[str, str]]:
    """The arms ``controller/learning`` of the grid that exist on ``sc``, and those that do not
    with the reason (:func:`~mfacjax.studies.claims.arms.why_not`)."""
    arms, absent = [], {}
    for ctrl, kappa in GRID_CONTROLLERS:
        for n in GRID_LEARNINGS:
            arm = LearningArm(ctrl, n, kappa)
            try:
                arms.append(arm.check(sc))
            except ValueError as exc:
                absent[arm.name] = str(exc).partition(": ")[2]
    return arms, absent


def learner_of(arm: LearningArm, sc: Scenario) -> Any:
    """The learner of ``arm`` (:func:`mfacjax.learning.learner` for its controller on ``sc``), the
    current kept over the trials or redrawn every trial."""
    from mfacjax.learning import learner
    from mfacjax.learning.wrappers import Redrawn

    loop, _, _ = sc.build(arm.controller, steps=sc.steps, dtype="float32")
    if arm.learning == "ieso":  # the loop's own learner keeps the current and takes no keep_current
        own = learner(arm.learning, loop)
        return own if arm.keep_current else Redrawn(own)
    # the controller's design rule (mfacjax.learning.RULE), as the documented learning runs
    return learner(arm.learning, loop, keep_current=arm.keep_current, controller=arm.controller)


def design_of(arm: LearningArm) -> str | None:
    """Which heading design the ILC-type learners of ``arm`` run (``None`` for the others)."""
    from mfacjax.learning import RULE

    if arm.learning not in ("ilc", "mfailc"):
        return None
    return f"the design rule of {arm.controller}" if arm.controller in RULE else \
        f"the default ChannelDesign (no design rule for {arm.controller} in mfacjax.learning.RULE)"


class GuardCount(NamedTuple):
    """Of one learner channel, the keys whose learning the measured-error guard ``stopped``
    (``DIVERGED``) and those whose design check ``refused`` it after trial 1."""

    stopped: int
    refused: int


def guard_counts(learned: Any) -> dict[str, GuardCount] | None:
    """Per channel of the learner, the seeds whose learning the measured-error guard stopped
    (``DIVERGED``) and those whose design check refused it after trial 1 (``REFUSED``: that
    channel learned nothing), from the learner's final state — every
    :class:`mfacjax.learning.base.Watch` in it, named by its field (``watch_heading`` →
    ``heading``; a single ``watch``, MFAILC's, is the heading channel's). ``None`` for a learner
    without the guard."""
    from mfacjax.learning.base import DIVERGED, REFUSED, Watch

    found = jax.tree_util.tree_flatten_with_path(learned, is_leaf=lambda x: isinstance(x, Watch))[0]
    out = {}
    for path, w in found:
        if isinstance(w, Watch):
            name = str(getattr(path[-1], "name", getattr(path[-1], "key", path[-1]))) if path else "watch"
            name = "heading" if name == "watch" else name.removeprefix("watch_")
            st = np.asarray(w.status)
            out[name] = GuardCount(int(np.sum(st == DIVERGED)), int(np.sum(st == REFUSED)))
    return out or None


def trials_to_90(curve: np.ndarray) -> int | None:
    """The first trial (1-based) whose mean error has covered 90 % of the drop from trial 1 to the
    best trial (``None`` when the error never fell)."""
    c = np.asarray(curve, float)
    drop = c[0] - np.nanmin(c)
    if not np.isfinite(drop) or drop <= 0:
        return None
    return int(np.argmax(c <= c[0] - 0.9 * drop)) + 1


def baseline_of(arm: LearningArm, run: Sequence[LearningArm]) -> LearningArm | None:
    """The same controller's ``none`` arm among ``run`` (the same current rule when present, else
    the kept current); ``None`` when the run has none, or for a ``none`` arm itself."""
    if arm.learning == "none":
        return None
    same, kept = arm.baseline, dataclasses.replace(arm.baseline, redrawn=False)
    return same if same in run else kept if kept in run else None


class TrialRun(NamedTuple):
    """One arm over the trials: ``per_trial`` (B, J) cross-track RMSE [m] per key and trial,
    ``valid`` (B,) the keys valid in every trial."""

    per_trial: np.ndarray
    valid: np.ndarray


class VsNone(NamedTuple):
    """Trial J of an arm minus trial J of its ``baseline`` (the same controller's ``none`` arm),
    paired per key [m]: the effect of learning beyond trial-to-trial noise."""

    effect: float
    lo: float
    hi: float
    n: int
    dropped: int
    level: float
    baseline: str


class ArmRecord(NamedTuple):
    """One arm in C3's ``arms.by_arm``: its ``label``, ``controller``, ``kappa``, ``learning``, the
    current rule and the ILC ``design``; keys failed in any trial and per trial; the guard counts per
    channel; the per-trial mean cross-track RMSE [m] with its 95 % intervals; ``e_J/e_1`` of the
    means and per seed; the trials to 90 % of the drop; the paired ``e_J − e_1`` [m]; its own wall
    time [s] (its missions and their compilation, not its controller's tuning); trial J against its
    ``none`` arm (:class:`VsNone`)."""

    label: str
    controller: str
    kappa: float | None
    learning: str
    current: str
    design: str | None
    failed_any_trial: int
    failed_per_trial: list[int]
    guard: dict[str, GuardCount] | None
    per_trial_mean: list[float]
    per_trial_ci95: list[tuple[float, float]]
    e_last_over_e_first: float | None
    e_last_over_e_first_per_seed: MeanInterval
    trials_to_90_percent: int | None
    last_minus_first: stats.PairedEffect
    wall_s: float
    vs_none_trial_J: VsNone | None = None


class LearningRecord(NamedTuple):
    """C3's ``arms``: every arm's :class:`ArmRecord` by its name, the grid's combinations that do not
    exist (name → why) and the grid's arms this run left out."""

    by_arm: dict[str, ArmRecord]
    combinations_that_do_not_exist: dict[str, str]
    grid_arms_not_in_this_run: list[str]


def with_kappa(kappa: float) -> Any:
    """``edit(params)``: ``κ`` in both attitude channels (:data:`KAPPA_CHANNELS`). A row without the
    estimate applied holds ``kappa=None`` there, so this adds a leaf (a change of the tree's
    structure, which a setter of existing leaves cannot make); ``κ`` is range-checked by
    :class:`~mfacjax.studies.claims.arms.LearningArm`."""
    def edit(p: dict) -> dict:
        for ch in KAPPA_CHANNELS:
            p = with_channel_kappa(p, ch, kappa)
        return p

    return edit


def label_of(arm: LearningArm, sc: Scenario) -> str:
    kappa = "" if arm.kappa is None else f", kappa = {arm.kappa:g}"
    return f"{sc.labels[arm.controller]}{kappa}, {arm.learning}" + ("" if arm.keep_current else ", current redrawn")


def run_arm(ctx: Context, sc: Scenario, arm: LearningArm) -> tuple[TrialRun, ArmRecord, Any]:
    """``arm`` over ``ctx.sizes.trials`` trials on the held-out keys with its controller's tuned gains:
    its per-trial errors, its record (without the comparison against its ``none`` arm) and its
    controller's tuning record."""
    J = ctx.sizes.trials
    gains, tuning = tuned(ctx, sc, arm.controller)
    t0 = time.perf_counter()  # the arm's own cost (its compilation included, its controller's tuning not)
    tr = mission(sc, arm.controller, ctx.seeds.held_out(), gains=gains, trials=J, learner=learner_of(arm, sc),
                 edit=None if arm.kappa is None else with_kappa(arm.kappa))
    per = np.stack([metric_of(tr, sc, METRIC, j)[0] for j in range(J)], axis=1)  # (B, J)
    ok_j = valid(tr.status)
    ok = np.all(ok_j, axis=1)
    curve = [stats.t_interval(per[ok, j]) for j in range(J)]
    mean = np.array([c[0] for c in curve])
    rec = ArmRecord(label_of(arm, sc), arm.controller, arm.kappa, arm.learning,
                    "kept per key" if arm.keep_current else "redrawn every trial", design_of(arm), int(np.sum(~ok)),
                    np.sum(~ok_j, axis=0).astype(int).tolist(), guard_counts(tr.learned), mean.tolist(),
                    [(c[1], c[2]) for c in curve], float(mean[-1] / mean[0]) if ok.any() else None,
                    interval(per[ok, -1] / per[ok, 0]), trials_to_90(mean) if ok.any() else None,
                    stats.paired_effect(per[:, -1], per[:, 0], ok, ok), time.perf_counter() - t0)
    return TrialRun(per, ok), rec, tuning


def vs_none(arm: TrialRun, base: TrialRun, name: str) -> VsNone:
    """Trial J of ``arm`` against trial J of its ``none`` arm ``base`` (named ``name``), paired."""
    return VsNone(*stats.paired_effect(arm.per_trial[:, -1], base.per_trial[:, -1], arm.valid, base.valid), name)


def run(ctx: Context) -> list[Outcome]:
    """C3 on Lv.2's feasible path with every arm of ``ctx.sizes.learning_arms``."""
    sc = ctx.lv2
    arms = ctx.sizes.learning_arms
    check_arms(sc, arms)
    runs: dict[str, TrialRun] = {}
    recs: dict[str, ArmRecord] = {}
    tuning: dict[str, Any] = {}
    for arm in arms:
        runs[arm.name], recs[arm.name], tuning[arm.controller] = run_arm(ctx, sc, arm)
    versus = {a.name: b.name for a in arms if (b := baseline_of(a, arms)) is not None}
    for a, b in versus.items():
        recs[a] = recs[a]._replace(vs_none_trial_J=vs_none(runs[a], runs[b], b))
    _, absent = grid(sc)
    record = LearningRecord(recs, absent, [a.name for a in LEARNING_GRID if a not in arms])
    claim = runs[arms[0].name]
    groups: dict[str, list[str]] = {}
    for arm in arms:
        title = sc.labels[arm.controller] + ("" if arm.kappa is None else f", κ = {arm.kappa:g}") + \
            ("" if arm.keep_current else ", current redrawn every trial")
        groups.setdefault(title, []).append(arm.name)
    notes = [
        f"J = {ctx.sizes.trials} trials; pairs: the keys valid in every trial; the claim's arm: {arms[0].name}; "
        "wall_s of an "
        "arm: its mission runs and their compilation, not its controller's tuning",
        "vs_none_trial_J: trial J of the arm - trial J of the same controller's none arm, paired per key (the effect "
        "of learning beyond trial-to-trial noise)",
    ]
    if any(a.kappa is not None for a in arms):
        notes.append(
            "a kappa arm runs its controller's gains as tuned for the row (the estimate not applied outside the law)"
        )
    if absent:
        notes.append("combinations that do not exist (arms.combinations_that_do_not_exist): "
                     + "; ".join(f"{k}: {v}" for k, v in absent.items()))
    figure = functools.partial(
        _figure, arms=tuple(arms), labels={n: r.label for n, r in recs.items()}, groups=groups, versus=versus
    )
    return [
        Outcome(
            C3,
            claim.per_trial[:, -1],
            claim.per_trial[:, 0],
            claim.valid,
            claim.valid,
            arms=record,
            tuning=tuning,
            arrays=runs,
            notes=notes,
            figure=figure,
        )
    ]


def _figure(runs: Mapping[str, TrialRun], *, arms: tuple[LearningArm, ...], labels: dict[str, str],
            groups: dict[str, list[str]], versus: dict[str, str]) -> Any:
    from mfacjax.studies.claims import figures as F

    return F.learning(runs, labels, metric="cross-track RMSE [m]", unit="m", groups=groups, versus=versus,
                      learnings={a.name: a for a in arms})


#: E-A as an experiment of the claims study
EXPERIMENT = Experiment("learning", (C3,), run, "it learns from repeated iterations", on_lv2=True)
