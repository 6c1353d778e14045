"""What every claim experiment shares: the seed sets, the sizes, the rule of a valid run, the
claim record and the fair tuning step.

Seed sets (one root ``seed``; disjoint by construction, every key a different ``fold_in`` path):

* training   ``fold_in(fold_in(fold_in(key(seed), 0), t), i)`` — the tuner's keys of iteration
  ``t`` (``mfacjax.tuning.train_keys(seed, t, B)``: fresh keys every iteration, the same
  sequence for every method);
* validation ``fold_in(fold_in(key(seed), 3), i)`` (:func:`mfacjax.tuning.heldout_keys`, set 3);
* held-out   ``fold_in(fold_in(key(seed), 4), i)`` (set 4), the only keys any effect is measured on.

Every compared run of a claim uses the same held-out keys (common random numbers): run ``i`` of
each arm sees the same current direction, waves and noise, and the effect is the mean of the
per-key paired differences (:mod:`mfacjax.stats`).

Valid run (:data:`VALID_STATUSES`, :func:`valid`): a run counts only when it ended with status
``OK`` — on the AUV, the mission completed without leaving the corridor or the depth band; every
other status (``NOT_COMPLETED`` included: a mission not finished within the horizon has not seen
every turn and corner the metrics sum over) is a failed run, dropped from the pairs and counted
per arm. The tuning step of the claims scores its training and validation seeds by the same
rule (:func:`mfacjax.studies.claims.fair.fair_gains`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import jax
import numpy as np

from mfacjax import stats
from mfacjax._validate import check_ci_seeds, check_int
from mfacjax.base import Status
from mfacjax.tuning.search import DEFAULT_METHODS, METHODS
from mfacjax.studies.claims.records import (ClaimRecord, Draws, DrawRow, Holm, PathRow, Paths, Pooled, Referee,
                                            field_of, finite_or_none)
from mfacjax.studies.claims.arms import FULL_LEARNING_ARMS, QUICK_LEARNING_ARMS, LearningArm, as_arm

#: the statuses of a valid run (module docstring): completed missions only
VALID_STATUSES: tuple[int, ...] = (int(Status.OK),)
#: the verdicts of a claim record: the refereed rule's (:data:`mfacjax.stats.REFEREED_VERDICTS`),
#: ``"draw-dependent"`` (a tuned row over ``--draws`` N >= 2 whose draws disagree: :func:`mfacjax.stats.over_draws`)
#: ``"path-dependent"`` (a Lv.2 row over ``--path`` paths that disagree) and ``"error"`` (its experiment raised)
VERDICTS: tuple[str, ...] = (*stats.REFEREED_VERDICTS, "draw-dependent", "path-dependent", "error")
#: the verdicts of a row whose draws (``--draws``) or paths (``--path``) disagree: kept through Holm
DEPENDENT: tuple[str, ...] = ("draw-dependent", "path-dependent")
#: the role of a row of the table (docs/claims.md): ``primary`` (the paper's claim in its own form; its verdict Holm-
#: adjusted over the primary rows of the run), ``secondary`` (a variant, a sweep value, a share: refereed alone,
#: unadjusted) and ``control`` (a negative control: the statistic with the cause removed, refereed alone; it
#: holds when it reads ``equivalent``, i.e. inside (−δ, δ))
ROLES: tuple[str, ...] = ("primary", "secondary", "control")


def valid(status: Any) -> np.ndarray:
    """``status`` (any shape, int codes of :class:`mfacjax.base.Status`) → bool: the run is valid."""
    return np.isin(np.asarray(status), VALID_STATUSES)


@dataclasses.dataclass(frozen=True)
class Sizes:
    """Seeds per set, trials of the learning experiment and the tuning budget of a claims run.

    The benchmark's tuning (C1) is budgeted in wall-clock: ``budget_s`` per method and at most
    ``budget`` iterations. The AUV's (C2–C6) in iterations when ``auv_iterations`` is set: every
    method runs exactly that many (one Lv.2 iteration of a black-box method is one batch of its
    population on the training seeds over the whole mission, tens of seconds; a wall-clock budget of
    a few seconds would let every method run one batch and overrun it); ``None``: as the
    benchmark. :func:`mfacjax.studies.claims.fair.fair_gains` records per method the iterations
    and seconds actually spent."""

    train: int = 32
    validation: int = 32
    held_out: int = 64
    trials: int = 10
    budget: int = 32              # at most this many iterations per tuning method
    budget_s: float = 30.0        # wall-clock seconds per tuning method (after compilation)
    auv_iterations: int | None = None  # the AUV tuning budget: exactly this many iterations per method (None: as above)
    methods: tuple[str, ...] = DEFAULT_METHODS  # names of the tuning-method table (mfacjax.tuning.search.TABLE)
    #: steps of the tuning rollouts and of the validation choice (None: the scenario's tuning horizon, on Lv.2 the
    #: whole mission, so that the chosen gains are validated on the mission they are compared on)
    tune_horizon: int | None = None
    #: E-A arms (:class:`~mfacjax.studies.claims.arms.LearningArm`, or their text form
    #: ``controller[@k<κ>]/learning[+redrawn]``, parsed here); the first is claim C3's. Each is checked against the
    #: scenario E-A runs on when the run starts. :data:`~mfacjax.studies.claims.arms.LEARNING_GRID`: the whole grid
    learning_arms: tuple[LearningArm, ...] = FULL_LEARNING_ARMS

    def __post_init__(self) -> None:
        for f in ("train", "validation", "trials", "budget"):
            check_int(f, getattr(self, f), 1)
        # the held-out seeds give every claim's confidence interval: refused below 2, warned below 10
        check_ci_seeds("sizes.held_out", self.held_out, stacklevel=3)
        if self.auv_iterations is not None:
            check_int("auv_iterations", self.auv_iterations, 1)
        unknown = [m for m in self.methods if m not in METHODS]
        if not self.methods or unknown:
            raise ValueError(f"sizes.methods must name methods of {METHODS}, got {self.methods!r}")
        if not (self.budget_s > 0):
            raise ValueError(f"budget_s must be > 0, got {self.budget_s!r}")
        if not self.learning_arms:
            raise ValueError("learning_arms must name at least one arm (the first is claim C3's)")
        # a ValueError naming a malformed arm, before anything runs (the scenario's check: when the run starts)
        object.__setattr__(self, "learning_arms", tuple(as_arm(a) for a in self.learning_arms))


#: ``mfacjax claims --quick``
#: (the AUV arms tuned by one batch per method: "untuned beyond one batch", said in every such claim's notes)
QUICK = Sizes(
    train=8,
    validation=8,
    held_out=16,
    trials=4,
    budget=4,
    budget_s=3.0,
    auv_iterations=1,
    methods=("random", "cmaes"),
    learning_arms=QUICK_LEARNING_ARMS,
)
#: ``mfacjax claims``: the minimum seed counts of a fair comparison (32 training per iteration, 32 validation, 64
#: held-out), 10 trials; tuning by random search and CMA-ES: on the benchmark 10 s and at most 32 iterations each,
#: on the AUV 3 iterations each (the gradient method is left out of the default run to bound its wall time;
#: ``Sizes(methods=...)`` adds it)
FULL = Sizes(budget_s=10.0, auv_iterations=3, methods=("random", "cmaes"),
             learning_arms=FULL_LEARNING_ARMS)


@dataclasses.dataclass(frozen=True)
class SeedSets:
    """The three disjoint key sets of a claims run (module docstring). ``tuning_seed`` (default: ``seed``)
    roots the tuning's keys (training and validation) alone: a tuning draw of ``mfacjax claims --draws``
    (:func:`draw_seed`) tunes on its own keys while every draw measures on the same held-out keys of ``seed``."""

    seed: int
    sizes: Sizes
    tuning_seed: int | None = None

    @property
    def tune_seed(self) -> int:
        """The root seed of the tuning's training and validation keys."""
        return self.seed if self.tuning_seed is None else self.tuning_seed

    def draw(self, j: int) -> SeedSets:
        """These key sets with the tuning keys of draw ``j`` (:func:`draw_seed`); the held-out keys unchanged."""
        return dataclasses.replace(self, tuning_seed=draw_seed(self.seed, j))

    def train(self, t: int = 0) -> jax.Array:
        """The training keys of tuning iteration ``t`` (those the tuner draws for it)."""
        from mfacjax.tuning import train_keys

        return train_keys(self.tune_seed, t, self.sizes.train)

    def validation(self) -> jax.Array:
        from mfacjax.tuning import heldout_keys

        return heldout_keys(self.tune_seed, self.sizes.validation, 3)

    def held_out(self) -> jax.Array:
        from mfacjax.tuning import heldout_keys

        return heldout_keys(self.seed, self.sizes.held_out, 4)

    def record(self) -> SeedRecord:
        s = self.sizes
        return SeedRecord(self.seed, s.train, s.validation, s.held_out, KEY_PATHS)


#: the root seeds of two tuning draws differ by this much (draw ``j`` of root ``seed``: ``seed + DRAW_STRIDE * j``)
DRAW_STRIDE = 1_000_003


def draw_seed(seed: int, j: int) -> int:
    """The root seed of tuning draw ``j`` of a run of root ``seed``: draw 0 tunes on the run's own keys (what a
    run of one draw does), draw ``j`` on ``seed + DRAW_STRIDE * j``. A draw's tuning keys are its root's sets 0
    (training) and 3 (validation), never set 4 (held-out) of any root: disjoint from the held-out keys."""
    check_int("draw j", j, 0)
    return int(seed) + DRAW_STRIDE * int(j)


class KeyPaths(NamedTuple):
    """How each key set is drawn from the root seed (the ``fold_in`` path of key ``i``)."""

    train: str
    validation: str
    held_out: str


KEY_PATHS = KeyPaths("fold_in(fold_in(fold_in(key(seed),0),t),i) (the tuner's training keys of iteration t)",
                     "fold_in(fold_in(key(seed),3),i)", "fold_in(fold_in(key(seed),4),i)")


class SeedRecord(NamedTuple):
    """The seed sets of a run in ``claims.json``: the root seed, the keys per set, how each is drawn."""

    seed: int
    train: int
    validation: int
    held_out: int
    keys: KeyPaths
    pairing: str = "every arm of a claim runs on the same held-out keys (common random numbers)"


@dataclasses.dataclass(frozen=True)
class ClaimSpec:
    """A row of the claims table as a test, declared before any run (docs/claims.md): ``direction`` is the
    sign its paired effect has when the claim holds, ``delta`` > 0 the smallest effect of interest in
    the metric's units (:func:`mfacjax.stats.refereed`), ``role`` one of :data:`ROLES` and ``band``
    the band or threshold the metric is read with (``""`` where it has none); ``of`` the primary row a
    secondary or control row belongs to."""

    id: str
    statement: str
    experiment: str
    metric: str
    direction: str
    delta: float
    role: str = "primary"
    band: str = ""
    of: str | None = None

    def __post_init__(self) -> None:
        if self.direction not in stats.DIRECTIONS:
            raise ValueError(f"direction must be one of {stats.DIRECTIONS}, got {self.direction!r}")
        if not (isinstance(self.delta, (int, float)) and math.isfinite(self.delta) and self.delta > 0):
            raise ValueError(f"{self.id}: delta (the smallest effect of interest) must be a number > 0, "
                             f"got {self.delta!r}")
        if self.role not in ROLES:
            raise ValueError(f"{self.id}: role must be one of {ROLES}, got {self.role!r}")
        if (self.role == "primary") != (self.of is None):
            raise ValueError(f"{self.id}: a primary row belongs to no other (of=None), a {self.role} row names "
                             f"its primary row (of), got of={self.of!r}")


@dataclasses.dataclass
class Outcome:
    """One measured claim: per-key values ``a`` and ``b`` on the same held-out keys (effect
    ``a − b``; ``b`` ``None`` for a one-sample effect such as a correlation), the keys valid in
    each, what was compared (``arms``: the experiment's typed record), how the arms were tuned
    (``tuning``: controller → :class:`~mfacjax.studies.claims.fair.TuningRecord`), notes, the
    arrays the figure draws (a typed record; ``claims.npz`` keys them by tree path) and the figure
    itself (``figure(arrays) -> Figure``)."""

    spec: ClaimSpec
    a: np.ndarray
    b: np.ndarray | None
    valid_a: np.ndarray | None = None
    valid_b: np.ndarray | None = None
    arms: Any = None
    tuning: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    notes: list[str] = dataclasses.field(default_factory=list)
    arrays: Any = None
    figure: Callable[[Any], Any] | None = None
    wall_s: float = 0.0
    #: the exception of an experiment that raised (``"TypeName: message"``): verdict ``"error"``
    error: str | None = None
    #: the row's further tuning draws (draws 2 … N of ``mfacjax claims --draws N``): the same row measured on the
    #: same held-out keys with its arms tuned on each draw's own tuning keys (:meth:`SeedSets.draw`)
    other_draws: list[Outcome] = dataclasses.field(default_factory=list)
    #: why the row has one draw, when it has one (``""``: said by :meth:`draws_record`)
    draw_note: str = ""
    #: the built-in Lv.2 path it ran on (``mfacjax claims --path``; ``None``: the feasible Lv.2 path, no ``--path``)
    path: str | None = None
    #: the row on the further paths of ``--path`` (each with its own ``path``, draws and tuning)
    other_paths: list[Outcome] = dataclasses.field(default_factory=list)

    @classmethod
    def errored(cls, spec: ClaimSpec, exc: BaseException) -> Outcome:
        """The record of a claim whose experiment raised ``exc``: no effect, verdict ``"error"``."""
        return cls(spec, np.zeros(0), None, error=f"{type(exc).__name__}: {exc}")

    @classmethod
    def not_run(cls, spec: ClaimSpec) -> Outcome:
        """The record of a claim whose experiment was left out of the invocation (``--only``)."""
        return cls(spec, np.zeros(0), None, notes=["not run in this invocation (--only)"],
                   draw_note="not run in this invocation (--only)")

    def effect(self) -> stats.PairedEffect:
        b = np.zeros_like(np.asarray(self.a, float)) if self.b is None else self.b
        return stats.paired_effect(self.a, b, self.valid_a, self.valid_b)

    def differences(self) -> np.ndarray:
        """The paired differences ``a − b`` over the held-out keys valid in both arms."""
        b = np.zeros_like(np.asarray(self.a, float)) if self.b is None else self.b
        return stats.paired_differences(self.a, b, self.valid_a, self.valid_b)[0]

    @property
    def tuned(self) -> bool:
        """Whether an arm of the row was tuned (its gains depend on the tuning draw)."""
        return any(is_tuned(t) for t in self.tuning.values())

    def over_draws(self) -> stats.OverDraws | None:
        """The row over its tuning draws (:func:`mfacjax.stats.over_draws` of every draw's paired
        differences, this outcome's first), ``None`` when it has one draw."""
        if not self.other_draws:
            return None
        return stats.over_draws([o.differences() for o in (self, *self.other_draws)], self.spec.delta,
                                self.spec.direction)

    def draws_record(self, od: stats.OverDraws | None = None) -> Draws:
        """The row's :class:`~mfacjax.studies.claims.records.Draws` (``od``: :meth:`over_draws`)."""
        outs = (self, *self.other_draws)
        seeds = tuple(s for s in (tuning_seed_of(o) for o in outs) if s is not None) if self.tuned else ()
        per = od.per_draw if od is not None else ((self.refereed(),) if self.tuned else ())
        se = od.within_se if od is not None else tuple(_se(o.differences()) for o in outs[:len(per)])
        rows = tuple(
            DrawRow(tuning_seed_of(o), {k: t.chosen for k, t in o.tuning.items() if is_tuned(t)}, r.effect,
                    (r.lo, r.hi), r.n, finite_or_none(e), r.p_claimed, r.p_opposite, r.p_equivalent, r.verdict)
            for o, r, e in zip(outs, per, se))
        if od is None:
            note = self.draw_note or ("one tuning draw (--draws 1); the rule asks for >= 5 (--draws 5)" if self.tuned
                                      else "no tuned arm (stated gains): one draw")
            return Draws(1, seeds, rows, None, None, None, note)
        p = od.pooled
        pooled = Pooled(p.effect, (p.lo, p.hi), p.n, p.p_claimed, p.p_opposite, p.p_equivalent, p.verdict)
        note = (f"{len(outs)} tuning draws, each on its own tuning keys and the same held-out keys; pooled over the "
                f"draw means (t-interval over {len(outs)} draws)")
        return Draws(len(outs), seeds, rows, pooled, od.agreement, od.verdict, note, stats.MIN_DRAW_AGREEMENT)

    def refereed(self) -> stats.Refereed:
        """The row refereed alone (:func:`mfacjax.stats.refereed` of the paired differences against
        the spec's ``delta``); :func:`referee_study` adjusts the primary rows of a run together."""
        b = np.zeros_like(np.asarray(self.a, float)) if self.b is None else self.b
        d, _ = stats.paired_differences(self.a, b, self.valid_a, self.valid_b)
        return stats.refereed(d, self.spec.delta, self.spec.direction)

    def record(self) -> ClaimRecord:
        """The claim's entry of ``claims.json`` (:meth:`record_one`); a row run on several paths
        (``--path``) is pooled over them: the t-test over the path effects (each pooled over its draws
        where it has several), its verdict over the paths by :func:`mfacjax.stats.over_verdict`
        (``path-dependent`` when the paths disagree)."""
        one = self.record_one()
        if self.path is None or self.error is not None:
            return one
        outs = (self, *self.other_paths)
        recs = [one, *(o.record_one() for o in self.other_paths)]
        rows = tuple(PathRow(o.path, r.effect, r.ci95, r.n_seeds, r.draws.n, r.referee.p_claimed,
                             r.referee.p_opposite, r.referee.p_equivalent, r.verdict) for o, r in zip(outs, recs))
        if len(outs) == 1:
            return one._replace(paths=Paths(1, rows))
        s = self.spec
        p = stats.refereed([r.effect for r in recs], s.delta, s.direction, warn_few=False)
        agree = float(np.mean([r.verdict == p.verdict for r in recs]))
        verdict = stats.over_verdict([r.verdict for r in recs], p.verdict, "path-dependent")
        paths = Paths(len(outs), rows, p.effect, (p.lo, p.hi), p.p_claimed, p.p_opposite, p.p_equivalent, p.verdict,
                      agree, verdict, stats.MIN_DRAW_AGREEMENT)
        note = (f"paths: {', '.join(f'{r.path} {r.verdict} {r.effect:.3g}' for r in rows)}; over the {len(outs)} "
                f"paths alone {verdict} (agreement {agree:.0%}; a primary row's verdict after Holm on the pooled "
                "p-values)")
        return one._replace(effect=p.effect, ci95=(p.lo, p.hi), n_seeds=min(r.n_seeds for r in recs),
                            seeds_dropped=max(r.seeds_dropped for r in recs), verdict=verdict,
                            referee=Referee(p.p_claimed, p.p_opposite, p.p_equivalent, verdict, None),
                            verdict_vs_zero=stats.verdict((p.lo, p.hi), s.direction),
                            notes=(*one.notes, note), wall_s=sum(r.wall_s for r in recs), paths=paths)

    def record_one(self) -> ClaimRecord:
        """The claim's entry of ``claims.json`` on its one path, its verdict that of the row refereed
        alone (the primary rows' verdicts are Holm-adjusted by :func:`referee_study`) — over its tuning
        draws when it has several (:meth:`over_draws`: effect, interval and p-values pooled over the
        draw means); the tuning step's warnings of every arm and draw (an overrun wall-clock budget, an
        arm untuned beyond one batch) are repeated in its notes, each once."""
        e = self.effect()
        s = self.spec
        od = self.over_draws() if self.error is None else None
        draws = self.draws_record(od) if self.error is None else Draws(1, (), (), None, None, None,
                                                                          "the experiment raised")
        notes = ([f"error: the experiment raised {self.error}"] if self.error is not None else []) + list(self.notes)
        for o in (self, *self.other_draws):  # every draw's tuning warnings, each said once
            notes += [n for arm, t in o.tuning.items() for w in t.warnings
                      if (n := f"tuning of {arm}: {w}") not in notes]
        if od is None:
            r = self.refereed()
            effect, ci, n, dropped = e.effect, (e.lo, e.hi), e.n, e.dropped
            referee, alone = Referee(r.p_claimed, r.p_opposite, r.p_equivalent, r.verdict, None), r.verdict
        else:  # the pooled result over the draws (R15): Holm adjusts its p-values
            p = od.pooled
            effect, ci, alone = p.effect, (p.lo, p.hi), od.verdict
            n = min(r.n for r in od.per_draw)
            dropped = max(o.effect().dropped for o in (self, *self.other_draws))
            referee = Referee(p.p_claimed, p.p_opposite, p.p_equivalent, od.verdict, None)
            notes.append(f"draws: {draws.n} tuning draws, over the draws alone {od.verdict} (agreement "
                         f"{od.agreement:.0%}; per draw {', '.join(r.verdict for r in od.per_draw)}; a primary row's "
                         "verdict after Holm on the pooled p-values)")
        return ClaimRecord(
            s.id,
            s.role,
            s.of,
            s.statement,
            s.experiment,
            s.metric,
            s.band,
            s.direction,
            s.delta,
            effect,
            ci,
            n,
            dropped,
            "error" if self.error is not None else alone,
            referee,
            "error" if self.error is not None else stats.verdict(ci, s.direction),
            self.error,
            self.arms,
            dict(self.tuning),
            tuple(notes),
            self.wall_s,
            draws,
        )


def is_tuned(rec: Any) -> bool:
    """Whether ``rec`` (an arm's tuning record) is that of a tuning step (not the stated gains)."""
    return getattr(rec, "candidates", None) is not None


def tuning_seed_of(o: Outcome) -> int | None:
    """The root seed of the tuning keys of ``o``'s tuned arms (``None``: no tuned arm)."""
    return next((t.tuning_seed for t in o.tuning.values() if is_tuned(t)), None)


def _se(d: np.ndarray) -> float:
    return float(np.std(d, ddof=1) / math.sqrt(d.size)) if d.size >= 2 else math.nan


def pooled_n(r: ClaimRecord) -> int:
    """The sample count a row's test ran over: its paths when pooled over paths, its draws when pooled
    over draws, else its pairs."""
    if r.paths is not None and (field_of(r.paths, "n") or 0) >= 2:
        return int(field_of(r.paths, "n"))
    p = field_of(r.draws, "pooled") if r.draws is not None else None
    return int(field_of(p, "n_draws")) if p is not None else r.n_seeds


def referee_study(records: Sequence[ClaimRecord], alpha: float = 0.05) -> tuple[ClaimRecord, ...]:
    """``records`` with the verdicts of the primary rows Holm-adjusted together (docs/claims.md,
    :func:`mfacjax.stats.referee_rows`): the family is the primary rows that ran (``n_seeds`` ≥ 2,
    no error); each of the three families of one-sided p-values (claimed side beyond δ, opposite
    side beyond δ, inside ±δ) is adjusted over it and recorded in ``referee.holm``. Secondary and
    control rows keep the verdict of the row alone (unadjusted, labelled by their role).

    A row over tuning draws (``draws.n`` >= 2) carries its pooled p-values (over the draw means,
    :func:`mfacjax.stats.over_draws`) into the adjustment, a row over paths (``paths.n`` >= 2) those
    over the path effects; its verdict stays ``draw-dependent`` / ``path-dependent`` when its draws /
    paths disagree, else is the Holm-adjusted pooled verdict."""
    fam = [i for i, r in enumerate(records) if r.role == "primary" and r.error is None and r.n_seeds >= 2]
    rows = [stats.Refereed(records[i].effect, *records[i].ci95, pooled_n(records[i]), records[i].delta,
                           records[i].claimed_sign, records[i].referee.p_claimed, records[i].referee.p_opposite,
                           records[i].referee.p_equivalent) for i in fam]
    adjusted = stats.referee_rows(rows, alpha)
    holm = [stats.holm([getattr(r, f) for r in rows]) for f in ("p_claimed", "p_opposite", "p_equivalent")]
    ids = tuple(records[i].id for i in fam)
    out = list(records)
    for j, (i, a) in enumerate(zip(fam, adjusted)):
        h = Holm(float(holm[0][j]), float(holm[1][j]), float(holm[2][j]), ids, alpha)
        dependent = records[i].verdict in DEPENDENT  # the draws or paths disagree: so it stays
        out[i] = records[i]._replace(verdict=records[i].verdict if dependent else a.verdict,
                                     referee=records[i].referee._replace(holm=h))
    return tuple(out)


def timed(fn: Callable[..., list[Outcome]], *args: Any, **kw: Any) -> list[Outcome]:
    """``fn(*args, **kw)`` with its wall time split over the outcomes it returns."""
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    for o in out:
        o.wall_s = (time.perf_counter() - t0) / max(len(out), 1)
    return out
