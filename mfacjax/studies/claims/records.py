"""The typed records of the claims study and the two ways they leave it: ``claims.json``
(:func:`to_json`: a NamedTuple or dataclass becomes an object of its fields) and ``claims.npz``
(:func:`arrays_of`: every array leaf keyed by its tree path, ``<claim id>/<arm or part>/<field>``).

:class:`ClaimRecord` is one claim's entry of ``claims.json``; :data:`DEFINITIONS` (field → meaning
and units), written beside the claims in ``claims.json``, says what each of its fields holds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping
from typing import Any, NamedTuple

import numpy as np


def _is_record(x: Any) -> bool:
    return isinstance(x, tuple) and hasattr(x, "_fields")


def _fields(x: Any) -> Iterator[tuple[str, Any]]:
    """The ``(name, value)`` of a NamedTuple's or dataclass's fields."""
    if _is_record(x):
        yield from zip(x._fields, x)
    else:
        yield from ((f.name, getattr(x, f.name)) for f in dataclasses.fields(x))


def field_of(x: Any, f: str) -> Any:
    """Field ``f`` of a record, typed (a NamedTuple) or read back from ``claims.json`` (a mapping);
    ``None`` when absent."""
    return x.get(f) if isinstance(x, Mapping) else getattr(x, f, None)


def to_json(x: Any) -> Any:
    """``x`` as JSON-able data: a NamedTuple or dataclass → an object of its fields, a mapping →
    an object (keys as strings), a sequence or array → a list, a NumPy scalar → a Python number."""
    if _is_record(x) or (dataclasses.is_dataclass(x) and not isinstance(x, type)):
        return {k: to_json(v) for k, v in _fields(x)}
    if isinstance(x, Mapping):
        return {str(k): to_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_json(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_json(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    return x


def leaves(tree: Any, prefix: tuple[str, ...] = ()) -> Iterator[tuple[tuple[str, ...], Any]]:
    """``(path, leaf)`` of every non-``None`` leaf of ``tree`` (NamedTuples and dataclasses by field,
    mappings by key; anything else — an array, a number — is a leaf)."""
    if tree is None:
        return
    if _is_record(tree) or (dataclasses.is_dataclass(tree) and not isinstance(tree, type)):
        for k, v in _fields(tree):
            yield from leaves(v, (*prefix, k))
    elif isinstance(tree, Mapping):
        for k, v in tree.items():
            yield from leaves(v, (*prefix, str(k)))
    else:
        yield prefix, tree


def arrays_of(prefix: str, tree: Any) -> dict[str, np.ndarray]:
    """The array leaves of ``tree`` keyed ``<prefix>/<path>`` (the one convention of
    ``claims.npz``: the tree path of the record, joined by ``/``)."""
    return {"/".join((prefix, *path)): np.asarray(v) for path, v in leaves(tree)}


class MeanInterval(NamedTuple):
    """The mean of the finite values and its 95 % t-interval ``[lo, hi]`` over ``n`` of them, in
    the values' units (``None`` where a bound cannot be formed)."""

    mean: float | None
    lo: float | None
    hi: float | None
    n: int


def interval(x: Any, valid: Any = None) -> MeanInterval:
    """:func:`mfacjax.stats.mean_interval` of ``x`` where ``valid`` as a :class:`MeanInterval`."""
    from mfacjax import stats

    return MeanInterval(**stats.mean_interval(x, valid))


def finite_or_none(v: float) -> float | None:
    """``v`` as a float, ``None`` when it is not finite (JSON has no NaN)."""
    return float(v) if math.isfinite(v) else None


class Holm(NamedTuple):
    """The Holm-adjusted one-sided p-values of a primary row (claimed side beyond δ, opposite side
    beyond δ, inside ±δ), the ids of the primary rows the adjustment ran over (``family``) and α."""

    p_claimed: float
    p_opposite: float
    p_equivalent: float
    family: tuple[str, ...]
    alpha: float


class Referee(NamedTuple):
    """The refereed rule's tests of one row (:func:`mfacjax.stats.refereed`): the raw one-sided
    p-values, the verdict of the row alone (``verdict_alone``) and, for a primary row, the Holm
    adjustment its verdict was read from (``holm``; ``None`` for secondary and control rows)."""

    p_claimed: float
    p_opposite: float
    p_equivalent: float
    verdict_alone: str
    holm: Holm | None


class DrawRow(NamedTuple):
    """One tuning draw of a row (``mfacjax claims --draws``): the root seed of its tuning keys
    (``tuning_seed``), the candidate each tuned arm kept (``chosen``: arm → candidate), its paired
    effect over the held-out keys with the 95 % t-interval, pairs and within-draw standard error,
    and the draw refereed alone (raw one-sided p-values, ``verdict``)."""

    tuning_seed: int | None
    chosen: dict[str, str]
    effect: float
    ci95: tuple[float, float]
    n_seeds: int
    within_se: float | None
    p_claimed: float
    p_opposite: float
    p_equivalent: float
    verdict: str


class Pooled(NamedTuple):
    """The pooled effect of a row over its tuning draws (:func:`mfacjax.stats.over_draws`): the mean of
    the draw means, its 95 % t-interval over the draws (``n_draws`` − 1 degrees of freedom: the
    tuning's spread and the seeds' alike), the raw one-sided p-values (those Holm adjusts for a
    primary row) and the pooled verdict of the row alone."""

    effect: float
    ci95: tuple[float, float]
    n_draws: int
    p_claimed: float
    p_opposite: float
    p_equivalent: float
    verdict: str


class Draws(NamedTuple):
    """A row's tuning draws: how many (``n``), the root seed of every draw's tuning keys
    (``tuning_seeds``; empty when no arm of the row was tuned), the draws (``per_draw``, :class:`DrawRow`),
    the pooled result (``pooled``, ``None`` for one draw), the share of draws whose verdict equals the
    pooled one (``agreement``), the verdict over the draws alone (``verdict``: the pooled one, or
    ``draw-dependent`` when fewer than ``min_agreement`` of the draws agree; ``None`` for one draw)
    and why the row has the draws it has (``note``)."""

    n: int
    tuning_seeds: tuple[int, ...]
    per_draw: tuple[DrawRow, ...]
    pooled: Pooled | None
    agreement: float | None
    verdict: str | None
    note: str
    min_agreement: float | None = None


class PathRow(NamedTuple):
    """A row on one Lv.2 path (``mfacjax claims --path``): the built-in ``path``, its effect with the 95 %
    interval (pooled over its tuning draws where it has several), its pairs, its tuning draws, its raw
    one-sided p-values and its verdict alone."""

    path: str
    effect: float
    ci95: tuple[float, float]
    n_seeds: int
    n_draws: int
    p_claimed: float
    p_opposite: float
    p_equivalent: float
    verdict: str


class Paths(NamedTuple):
    """A Lv.2 row over the paths of ``--path`` (``n`` of them): each path's result (``per_path``,
    :class:`PathRow`) and, for ``n`` >= 2, the pooled effect with the t-interval over the path effects
    (``n`` − 1 degrees of freedom), its raw one-sided p-values (those Holm adjusts for a primary row),
    the pooled verdict alone, the share of paths whose verdict equals it (``agreement``) and the
    ``verdict`` over the paths (``path-dependent`` when fewer than ``min_agreement`` of them agree)."""

    n: int
    per_path: tuple[PathRow, ...]
    effect: float | None = None
    ci95: tuple[float, float] | None = None
    p_claimed: float | None = None
    p_opposite: float | None = None
    p_equivalent: float | None = None
    pooled_verdict: str | None = None
    agreement: float | None = None
    verdict: str | None = None
    min_agreement: float | None = None


class ClaimRecord(NamedTuple):
    """One claim's entry of ``claims.json`` (:data:`DEFINITIONS` says what each field holds)."""

    id: str
    role: str
    of: str | None
    statement: str
    experiment: str
    metric: str
    band: str
    claimed_sign: str
    delta: float
    effect: float
    ci95: tuple[float, float]
    n_seeds: int
    seeds_dropped: int
    verdict: str
    referee: Referee
    verdict_vs_zero: str
    error: str | None
    arms: Any
    tuning: Any
    notes: tuple[str, ...]
    wall_s: float
    draws: Draws | None = None
    paths: Paths | None = None

    @classmethod
    def read(cls, entry: Mapping[str, Any]) -> ClaimRecord:
        """The record of one entry of a ``claims.json`` read back (fields it lacks: ``None``)."""
        if isinstance(entry, ClaimRecord):
            return entry
        return cls(*(entry.get(f) for f in cls._fields))


#: field → meaning and units of :class:`ClaimRecord`, written in ``claims.json`` as ``definitions``
DEFINITIONS: tuple[tuple[str, str], ...] = (
    ("id", "the row's id (C1a … C6; a secondary or control row: <primary id>-<what>, e.g. C2a-control)"),
    ("role", "primary (the paper's claim in its own form, Holm-adjusted with the other primary rows), secondary "
             "(a variant, a sweep value or a share, refereed alone) or control (a negative control: the statistic "
             "with the cause removed, refereed alone; it holds when it reads equivalent)"),
    ("of", "the primary row a secondary or control row belongs to (null for a primary row)"),
    ("statement", "the claim as the paper states it (a secondary or control row: what it measures)"),
    ("experiment", "the experiment that tests it"),
    ("metric", "what the effect measures, with its units and the sign convention (arm a - arm b)"),
    ("band", "the band or threshold the metric is read with, declared before the run (empty where none)"),
    ("claimed_sign", "the sign the effect has when the claim holds: negative or positive"),
    ("delta", "the smallest effect of interest, declared before the run, in the metric's units"),
    ("effect", "the mean per-key paired difference a - b on the held-out keys valid in both arms (a one-sample "
               "mean when there is no arm b), in the metric's units; NaN/null when not measured"),
    ("ci95", "[lo, hi]: the 95 % t-interval of the effect, in the metric's units"),
    ("n_seeds", "the held-out keys valid in both arms (the pairs)"),
    ("seeds_dropped", "the held-out keys left out because a run of either arm was not valid (status other than OK)"),
    ("verdict", "supported / contradicted / equivalent / inconclusive by the rule verdict_rule (primary rows: after "
                "Holm over the primary rows that ran), or error (the experiment raised)"),
    ("referee", "the one-sided p-values of the refereed rule (claimed side beyond delta, opposite side beyond delta, "
                "inside +-delta), the verdict of the row alone and, for a primary row, the Holm-adjusted p-values "
                "and the family they were adjusted over"),
    ("verdict_vs_zero", "the former rule, for comparison: the 95 % interval against 0 (no delta, no Holm)"),
    ("error", "the exception of an experiment that raised ('TypeName: message'), else null"),
    ("arms", "what was compared: per arm its label, failures and summary statistics (the experiment's own record)"),
    ("tuning", "per tuned controller: the candidates, their validation costs and what each method spent"),
    ("notes", "what the reader must know of this claim's run (pairing, tuning warnings, runs not made)"),
    ("wall_s", "wall-clock seconds of the claim's experiment, shared evenly among its claims [s]"),
    ("draws", "the tuning draws of the row (mfacjax claims --draws N): n, the root seed of every draw's tuning keys, "
              "per draw its chosen candidates, effect, 95 % CI, pairs and verdict alone, the pooled effect with the "
              "t-interval over the draw means and its p-values, the agreement of the draws and their verdict "
              "(draw-dependent when they disagree); a row with no tuned arm, or --no-tune, has one draw. With "
              "n >= 2, effect, ci95, referee and verdict are the pooled ones"),
    ("paths", "a Lv.2 row run on the paths of mfacjax claims --path (null without --path): per path its effect, 95 % "
              "CI, pairs, tuning draws, p-values and verdict alone; with two or more paths the pooled effect with the "
              "t-interval over the path effects, its p-values, the agreement of the paths and their verdict "
              "(path-dependent when they disagree); then effect, ci95, referee and verdict are the pooled ones and "
              "arms, tuning and draws those of the first path"),
)


class RunConfig(NamedTuple):
    """How a claims run was configured (``claims.json`` ``config``): the ``sizes``, the ``seeds``
    (:class:`~mfacjax.studies.claims.core.SeedRecord`), ``tune``, the ``parts`` run, the Lv.2
    scenario's record (``None`` when no part used it), the ``dtype``, the statuses of a valid run,
    the tuning ``draws`` with their ``tuning_seeds`` and the rule of the fair comparison."""

    sizes: dict[str, Any]
    seeds: Any
    tune: bool
    parts: tuple[str, ...]
    lv2: Any
    valid_statuses: tuple[int, ...]
    dtype: str = "float32"
    #: the tuning draws asked for (``--draws``) and the root seed of each draw's tuning keys
    draws: int = 1
    tuning_seeds: tuple[int, ...] = ()
    #: the built-in paths of the Lv.2 rows (``--path``; empty: the feasible Lv.2 path alone, ``lv2`` its record)
    paths: tuple[str, ...] = ()
    fair_comparison: str = (
        "each compared controller tuned by the same methods with the same budget on the same training keys "
        "(benchmark: the same wall-clock budget and iteration cap per method; AUV: the same number of "
        "iterations per method when sizes.auv_iterations is set), the iterations and seconds each method "
        "spent recorded under tuning; the candidate with the lowest validation cost kept (the stated gains "
        "included); effects on the held-out keys only")


class Summary(NamedTuple):
    """``claims.json``: one :class:`ClaimRecord` per claim in the order of the table, the
    ``definitions`` of their fields, the verdict rule, the run's config, the ids of the claims whose
    experiment raised (``errors``), the command line, the versions and the run's wall time [s]; a
    study combined from runs of its parts (``mfacjax claims --merge``) lists them in ``merged_from``
    (:class:`~mfacjax.studies.claims.merge.PartRun`; its wall time is their sum)."""

    claims: tuple[ClaimRecord, ...]
    verdict_rule: str
    config: Any
    errors: tuple[str, ...]
    command: Any
    versions: Any
    wall_s: float
    definitions: dict[str, str] = dict(DEFINITIONS)
    merged_from: tuple[Any, ...] = ()

    @classmethod
    def read(cls, summary: Mapping[str, Any]) -> Summary:
        """A ``claims.json`` read back (its claims as :class:`ClaimRecord`; fields it lacks: ``None``)."""
        s = cls(*(summary.get(f) for f in cls._fields))
        return s._replace(claims=tuple(ClaimRecord.read(c) for c in s.claims or ()), errors=tuple(s.errors or ()),
                          definitions=s.definitions or dict(DEFINITIONS), merged_from=tuple(s.merged_from or ()))
