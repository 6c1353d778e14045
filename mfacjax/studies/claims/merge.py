"""A claims study run in parts, refereed as one: ``mfacjax claims --merge DIR --merge DIR …``.

The parts of the study (``--only``) are independent experiments on the same key sets, so a study
may be run part by part — one process per part, at different times or on different machines, each
within a session's or a machine's limit — and combined afterwards. The combination is exact: each
part's rows are the rows that part's run computed, and the primary rows are Holm-adjusted again
over the primary rows of *every* part (:func:`~mfacjax.studies.claims.core.referee_study`, from
the raw one-sided p-values each row recorded), which is what a single run of all the parts would
have done. Runs are combined only when they are one study: the same sizes, key sets, tuning
switch, draws, paths, dtype, valid statuses and versions (the git commit included), and no part in
two of them.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

from mfacjax import stats
from mfacjax.studies.claims.core import referee_study
from mfacjax.studies.claims.records import ClaimRecord, Holm, Referee, RunConfig, Summary, field_of, to_json

#: the fields of :class:`RunConfig` the runs of one study share (``lv2``: where a part used it)
SHARED_CONFIG: tuple[str, ...] = ("sizes", "seeds", "tune", "valid_statuses", "dtype", "draws", "tuning_seeds",
                                  "paths", "fair_comparison")


class PartRun(NamedTuple):
    """One run a merged study was made of (``claims.json`` ``merged_from``): where it was read,
    its ``parts`` (``--only``), its command line, its wall time [s] and the versions it ran with
    (the merged study's ``versions`` are those of the process that merged)."""

    source: str
    parts: tuple[str, ...]
    command: str
    wall_s: float
    versions: Any = None


def _with(x: Any, **kw: Any) -> Any:
    return {**x, **kw} if isinstance(x, Mapping) else x._replace(**kw)


def reverdict(rec: ClaimRecord) -> ClaimRecord:
    """``rec`` with its verdict over its tuning draws and over its paths derived again by the rule of
    this code (:func:`mfacjax.stats.over_verdict`) from the per-draw and per-path verdicts it
    recorded, its ``referee.verdict_alone`` with it (Holm is applied after, by
    :func:`referee_study`). The first path's own verdict is its draws'; a further path's own
    verdict is taken as its run recorded it (its draws' verdicts are not in the record). A changed
    verdict is said in the notes."""
    if rec.error is not None:
        return rec
    alone, draws, paths = field_of(rec.referee, "verdict_alone"), rec.draws, rec.paths
    pooled = field_of(draws, "pooled") if draws is not None else None
    if pooled is not None and field_of(draws, "per_draw"):
        per = [field_of(r, "verdict") for r in field_of(draws, "per_draw")]
        alone = stats.over_verdict(per, field_of(pooled, "verdict"), "draw-dependent",
                                   field_of(draws, "min_agreement") or stats.MIN_DRAW_AGREEMENT)
        draws = _with(draws, verdict=alone)
    if paths is not None and (field_of(paths, "n") or 0) >= 2:
        rows = list(field_of(paths, "per_path"))
        if pooled is not None:
            rows[0] = _with(rows[0], verdict=alone)
        alone = stats.over_verdict([field_of(r, "verdict") for r in rows], field_of(paths, "pooled_verdict"),
                                   "path-dependent", field_of(paths, "min_agreement") or stats.MIN_DRAW_AGREEMENT)
        paths = _with(paths, per_path=tuple(rows), verdict=alone)
    notes = tuple(rec.notes or ())
    if alone != field_of(rec.referee, "verdict_alone"):
        notes += (f"verdict over the draws and paths derived again when merged, by the rule of this code: {alone} "
                  f"(the run recorded {field_of(rec.referee, 'verdict_alone')})",)
    return rec._replace(draws=draws, paths=paths, verdict=alone, notes=notes,
                        referee=_with(rec.referee, verdict_alone=alone))


def _typed(rec: ClaimRecord) -> ClaimRecord:
    """A read-back record with its referee as :class:`Referee` (and its Holm as :class:`Holm`):
    what :func:`referee_study` reads."""
    ref = rec.referee
    if isinstance(ref, Mapping):
        holm = ref.get("holm")
        if isinstance(holm, Mapping):
            holm = Holm(*(holm.get(f) for f in Holm._fields))._replace(family=tuple(holm.get("family") or ()))
        ref = Referee(*(ref.get(f) for f in Referee._fields))._replace(holm=holm)
    return reverdict(rec._replace(referee=ref, ci95=tuple(rec.ci95), notes=tuple(rec.notes or ())))


def merge_summaries(summaries: Sequence[Mapping[str, Any]], sources: Sequence[str], part_specs: Mapping[str, Any],
                    order: Sequence[str], command: str, versions: Any) -> Summary:
    """One :class:`Summary` of the study whose parts ``summaries`` (``claims.json`` read back, one
    per run; ``sources`` says where each was read) ran, re-refereed over all of them.

    ``part_specs``: part name → the ids of its rows; ``order``: every row id in the table's order.
    Raises ``ValueError`` naming the field when the runs are not one study (a shared config field
    or the versions differ), when a part ran in two of them, or when a run ran no part."""
    if len(summaries) < 2:
        raise ValueError(f"--merge: at least two claims runs to combine, got {len(summaries)}")
    read = [Summary.read(s) for s in summaries]
    configs = [RunConfig(*(_field(s.config, f) for f in RunConfig._fields)) for s in read]
    first = configs[0]
    for src, c, s in zip(sources[1:], configs[1:], read[1:]):
        for f in SHARED_CONFIG:
            if not _same(getattr(c, f), getattr(first, f)):
                raise ValueError(f"--merge {src}: config.{f} differs from {sources[0]}'s ({getattr(c, f)!r} against "
                                 f"{getattr(first, f)!r}): the runs are not one study")
        if not _same(s.versions, read[0].versions):
            raise ValueError(f"--merge {src}: versions differ from {sources[0]}'s ({s.versions!r} against "
                             f"{read[0].versions!r}): the runs are not one study")
    owner: dict[str, str] = {}
    for src, c in zip(sources, configs):
        parts = tuple(c.parts or ())
        if not parts:
            raise ValueError(f"--merge {src}: the run records no parts (config.parts)")
        for p in parts:
            if p not in part_specs:
                raise ValueError(f"--merge {src}: unknown part {p!r} (parts: {', '.join(part_specs)})")
            if p in owner:
                raise ValueError(f"--merge {src}: part {p!r} ran in {owner[p]} too: each part in one run")
            owner[p] = src
    lv2 = [c.lv2 for c in configs if c.lv2 is not None]
    if any(not _same(x, lv2[0]) for x in lv2[1:]):
        raise ValueError("--merge: config.lv2 (the Lv.2 scenario's record) differs between the runs")
    by_id: dict[str, ClaimRecord] = {}
    for src, c, s in zip(sources, configs, read):
        ran = {i for p in c.parts for i in part_specs[p]}
        by_id.update((r.id, _typed(r)) for r in s.claims if r.id in ran)
    missing = [i for i in order if i not in by_id]
    if missing:  # a part none of the runs ran: its rows stay as the first run recorded them (not run)
        rows_of_first = {r.id: _typed(r) for r in read[0].claims}
        by_id.update((i, rows_of_first[i]) for i in missing if i in rows_of_first)
    records = referee_study([by_id[i] for i in order if i in by_id])
    parts = tuple(p for p in part_specs if p in owner)
    config = first._replace(parts=parts, lv2=lv2[0] if lv2 else None)
    errors = tuple(i for s in read for i in s.errors)
    merged = tuple(PartRun(src, tuple(c.parts), str(s.command), float(s.wall_s or 0.0), s.versions)
                   for src, c, s in zip(sources, configs, read))
    return Summary(records, read[0].verdict_rule, config, errors, command, versions,
                   sum(m.wall_s for m in merged), merged_from=merged)


def _field(config: Any, f: str) -> Any:
    v = config.get(f) if isinstance(config, Mapping) else getattr(config, f, None)
    if v is None and f in RunConfig._field_defaults:
        return RunConfig._field_defaults[f]
    return tuple(v) if isinstance(v, list) else v


def _same(a: Any, b: Any) -> bool:
    """Whether two config values are equal as ``claims.json`` writes them (records and tuples as JSON)."""
    return json.dumps(to_json(a), sort_keys=True) == json.dumps(to_json(b), sort_keys=True)
