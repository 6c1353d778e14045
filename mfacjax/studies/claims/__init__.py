"""The paper's claims, tested (``mfacjax claims``; docs/claims.md): each claim C1–C6 turned into an
experiment with a paired effect on held-out keys, its 95 % t-interval and a verdict by the refereed
rule of :mod:`mfacjax.stats` (docs/claims.md): each row declares its role (primary / secondary /
control), band and smallest effect of interest δ before the run (:class:`ClaimSpec`); the primary
rows' verdicts are Holm-adjusted together (:func:`referee_study`), the others refereed alone.

The study is the one tuple :data:`EXPERIMENTS` (:class:`~mfacjax.studies.claims.experiment.Experiment`
values, in the order of the table); the claims (:data:`SPECS`), the parts of ``--only``
(:data:`PARTS`), its help text and the registry table of docs/claims.md (:func:`registry_table`)
are derived from it. Adding a claim is one module holding its experiment and one entry here.

==========  =====================================================  ================================
claim       statement                                              experiment (module)
==========  =====================================================  ================================
C1a–C1c     FFDL-MFAC beats CFDL- and PFDL-MFAC, more so with noise benchmark (``benchmark``)
C2a, C2b    the IESO estimates and compensates the disturbance      E-B observer (``observer``)
C3          it learns from repeated iterations                      E-A learning (``learning``)
C4          the multi closed loop converges faster                  E-C architecture (``architecture``)
C5          and is less sensitive to parameter jumps                E-C architecture
C6          IESO-MFAC is more accurate at sharp corners than CFDL   sharp polygon (``corners``)
==========  =====================================================  ================================

Beside the primary rows: C2a's negative control (``C2a-control``) and κ = 1 variant, C2b's κ = 1
and single-loop variants, C4's settling-band sweep and accuracy row (``C4b``), C6's observer share
(:data:`SPECS` lists them all, docs/claims.md the table declared before the run).

Protocol (:mod:`~mfacjax.studies.claims.core`, :mod:`~mfacjax.studies.claims.fair`): disjoint
training, validation and held-out keys from one root seed; every compared controller tuned by the
same budget on the training keys, chosen on the validation keys; effects measured on the held-out
keys only, every arm on the same keys. An experiment that raises leaves the others standing: its
claims get the verdict ``"error"`` with the exception recorded (``mfacjax claims`` then exits 1).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from mfacjax import stats
from mfacjax._io import command, versions
from mfacjax.studies.claims import architecture, benchmark, corners, learning, observer
from mfacjax.studies.claims.arms import LEARNING_GRID, LearningArm
from mfacjax.studies.claims.core import (
    FULL,
    QUICK,
    VALID_STATUSES,
    VERDICTS,
    ClaimSpec,
    Outcome,
    ROLES,
    SeedSets,
    Sizes,
    referee_study,
    timed,
)
from mfacjax.scenarios.lv2 import PATH_NAMES, builtin_name
from mfacjax.studies.claims.experiment import Context, Experiment, path_scenario
from mfacjax.studies.claims.merge import PartRun, merge_summaries
from mfacjax.studies.claims.records import DEFINITIONS, ClaimRecord, RunConfig, Summary, arrays_of, to_json
from mfacjax.studies.claims.table import draws_markdown, markdown_table, paths_markdown, report_markdown, rows, table
from mfacjax.studies.result import StudyResult

#: every experiment of the study, in the order of the table: the one registry
EXPERIMENTS: tuple[Experiment, ...] = (benchmark.EXPERIMENT, observer.EXPERIMENT, learning.EXPERIMENT,
                                       architecture.EXPERIMENT, corners.EXPERIMENT)
#: every claim, in the order of the table
SPECS: tuple[ClaimSpec, ...] = tuple(s for e in EXPERIMENTS for s in e.specs)
#: what each part of a run is called on the command line (``--only``)
PARTS: tuple[str, ...] = tuple(e.name for e in EXPERIMENTS)
#: the rule every run states (``claims.json`` ``verdict_rule``)
VERDICT_RULE = (f"{stats.REFEREED_RULE}; the family of the Holm adjustment: the primary rows that ran (n >= 2, no "
                "error); secondary and control rows refereed alone (unadjusted), each labelled by its role; a control "
                "row holds when it reads equivalent; with --draws N >= 2, a row with a tuned arm is refereed over "
                "its N tuning draws: the t-test over the draw means (its p-values those Holm adjusts), draw-dependent "
                f"when fewer than {stats.MIN_DRAW_AGREEMENT:.0%} of the draws give the pooled verdict; with --path, "
                "a Lv.2 row is refereed per path and over the paths alike (the t-test over the path effects, "
                "path-dependent when the paths disagree)")

__all__ = [
    "DEFINITIONS",
    "EXPERIMENTS",
    "FULL",
    "LEARNING_GRID",
    "PARTS",
    "QUICK",
    "ROLES",
    "SPECS",
    "VALID_STATUSES",
    "VERDICTS",
    "VERDICT_RULE",
    "ClaimRecord",
    "ClaimSpec",
    "Context",
    "Experiment",
    "LearningArm",
    "Outcome",
    "PartRun",
    "SeedSets",
    "Sizes",
    "Summary",
    "experiment",
    "draws_markdown",
    "markdown_table",
    "merge_claims",
    "paths_markdown",
    "report_markdown",
    "parts_help",
    "declared_table",
    "referee_study",
    "registry_table",
    "rows",
    "run_claims",
    "table",
]


def experiment(name: str) -> Experiment:
    """The experiment whose part is ``name`` (``ValueError`` naming the parts)."""
    for e in EXPERIMENTS:
        if e.name == name:
            return e
    raise ValueError(f"parts must be among {PARTS}, got {name!r}")


def parts_help() -> str:
    """The ``--only`` help text: every part and the claims it tests."""
    listed = "; ".join(f"{e.name} ({', '.join(s.id for s in e.specs)})" for e in EXPERIMENTS)
    return f"comma-separated parts to run: {listed} (default all)"


def registry_table() -> str:
    """The registry table of docs/claims.md (Markdown): per claim its part, module and claimed sign."""
    lines = ["| claim | role | part (`--only`) | module | statement | claimed sign |", "|---|---|---|---|---|---|"]
    for e in EXPERIMENTS:
        module = e.run.__module__.rpartition(".")[2]
        lines += [f"| {s.id} | {s.role} | `{e.name}` | `{module}` | {s.statement} | {s.direction} |" for s in e.specs]
    return "\n".join(lines)


def declared_table() -> str:
    """The table "declared before the run" of docs/claims.md (Markdown): per row its
    role, the primary row it belongs to, its metric, band or threshold, smallest effect of interest
    δ (metric units) and claimed sign, from the specs of the registry."""
    lines = ["| row | role | of | metric | band | δ | claimed sign |", "|---|---|---|---|---|---|---|"]
    lines += [f"| {s.id} | {s.role} | {s.of or '—'} | {s.metric} | {s.band or '—'} | {s.delta:g} | {s.direction} |"
              for s in SPECS]
    return "\n".join(lines)


def _run_one(e: Experiment, ctx: Context) -> list[Outcome]:
    """``e``'s outcomes, or every claim of ``e`` with the verdict error when it raises: one
    experiment's error leaves the others' results standing, and is recorded."""
    try:
        return timed(e.outcomes, ctx)
    except Exception as exc:
        return [Outcome.errored(s, exc) for s in e.specs]


def _run_draws(e: Experiment, ctx: Context, draws: int,
               progress: Callable[[str, float], None] | None = None, t0: float = 0.0) -> list[Outcome]:
    """``e``'s outcomes over ``draws`` tuning draws (docs/claims.md, "Tuning draws"): the first draw
    is ``ctx`` itself (a run of one draw); when ``ctx.tune`` is on and a row of ``e`` has a tuned arm,
    ``e`` runs again for each further draw on ``ctx.draw(j)`` (its own tuning keys, the same held-out
    keys) and each tuned row carries the others (``Outcome.other_draws``). A row with no tuned arm
    keeps the first draw only (its further runs are the same gains on the same keys). ``progress``
    hears of each draw but the last (``"<part> draw j/N"``); the caller, of the part."""
    first = _run_one(e, ctx)
    if draws < 2 or any(o.error is not None for o in first):
        return first
    if not ctx.tune or not any(o.tuned for o in first):
        why = "tuning off (--no-tune): one draw" if not ctx.tune else "no tuned arm (stated gains): one draw"
        for o in first:
            o.draw_note = why
        return first
    rest = []
    for j in range(1, draws):
        if progress is not None:
            progress(f"{e.name} draw {j}/{draws}", time.perf_counter() - t0)
        outs = _run_one(e, ctx.draw(j))
        if any(o.error is not None for o in outs):  # a draw that raised: the experiment's rows are errors
            return outs
        rest.append(outs)
    for i, o in enumerate(first):
        o.wall_s += sum(r[i].wall_s for r in rest)
        if o.tuned:
            o.other_draws = [r[i] for r in rest]
        else:
            o.draw_note = "no tuned arm (stated gains): one draw (its further draws ran the same gains)"
    return first


def _run_paths(e: Experiment, contexts: dict[str, Context], draws: int,
               progress: Callable[[str, float], None] | None = None, t0: float = 0.0) -> list[Outcome]:
    """``e``'s outcomes on every path of ``contexts`` (path → its context, in order; each over
    ``draws`` tuning draws, :func:`_run_draws`): the first path's outcomes, each carrying the same row
    on the others (``Outcome.other_paths``); an experiment that raised on a path: its error rows."""
    per = []
    for k, (name, c) in enumerate(contexts.items()):
        outs = _run_draws(e, c, draws, progress, t0)
        if any(o.error is not None for o in outs):
            for o in outs:
                o.error = f"on path {name}: {o.error}"
            return outs
        for o in outs:
            o.path = name
        per.append(outs)
        if progress is not None and k < len(contexts) - 1:
            progress(f"{e.name} path {name}", time.perf_counter() - t0)
    for i, o in enumerate(per[0]):
        o.other_paths = [outs[i] for outs in per[1:]]
        o.wall_s += sum(outs[i].wall_s for outs in per[1:])
    return per[0]


def run_claims(sizes: Sizes = FULL, *, seed: int = 0, tune: bool = True, parts: Sequence[str] = PARTS,
               progress: Callable[[str, float], None] | None = None, context: Context | None = None,
               draws: int = 1, paths: Sequence[str] = ()) -> StudyResult:
    """Run the experiments of ``parts`` at ``sizes`` and return the ``claims`` study: summary
    :class:`~mfacjax.studies.claims.records.Summary` as JSON, the arrays of every figure (by tree
    path: ``<claim id>/<arm or part>/<field>``) and one figure per claim (``claim_<id>.png``). A
    claim whose part is not run is recorded as not run (verdict *inconclusive*); one whose
    experiment raised gets the verdict *error* with the exception (``summary["errors"]``).
    ``context`` (default: a new one of ``sizes``, ``seed`` and ``tune``) is what the experiments
    share. ``draws`` >= 2: every row with a tuned arm is tuned ``draws`` times on independent tuning
    keys and refereed over the draws (:func:`mfacjax.stats.over_draws`; docs/claims.md, "Tuning draws").
    ``paths`` (built-in Lv.2 path names, ``--path``): the Lv.2 experiments (``Experiment.on_lv2``) run
    on each path, every path with its own tuning, and each of their rows is refereed per path and
    pooled over the paths (docs/claims.md, "Paths"); the others run once."""
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise ValueError(f"draws (the tuning draws, --draws) must be an integer >= 1, got {draws!r}")
    paths = tuple(paths)
    if len(set(paths)) != len(paths) or any(builtin_name(p) is None for p in paths):
        raise ValueError(f"paths (--path) must be distinct built-in paths among {PATH_NAMES}, got {list(paths)}")
    chosen = [experiment(p) for p in parts]  # a ValueError naming the parts, before anything runs
    t0 = time.perf_counter()
    ctx = context if context is not None else Context(SeedSets(seed, sizes), tune)
    on_path = {p: Context(ctx.seeds, ctx.tune, lv2_factory=functools.partial(path_scenario, p)) for p in paths}
    if learning.EXPERIMENT in chosen:  # the arms exist on the scenario they run on, before anything runs
        for c in on_path.values() or (ctx,):
            learning.check_arms(c.lv2, ctx.sizes.learning_arms)
    done: dict[str, Outcome] = {}
    for e in EXPERIMENTS:
        if e in chosen:
            outs = (_run_paths(e, on_path, draws, progress, t0) if paths and e.on_lv2
                    else _run_draws(e, ctx, draws, progress, t0))
            done.update((o.spec.id, o) for o in outs)
            if progress is not None:
                progress(e.name, time.perf_counter() - t0)
    outcomes = [done.get(s.id) or Outcome.not_run(s) for s in SPECS]
    records = referee_study([o.record() for o in outcomes])
    arrays = {k: v for o in outcomes for k, v in arrays_of(o.spec.id, o.arrays).items()}
    figures = {f"claim_{o.spec.id}.png": (lambda o=o: o.figure(o.arrays)) for o in outcomes if o.figure is not None}
    sz = ctx.sizes
    config = RunConfig(
        dict(dataclasses.asdict(sz), learning_arms=[str(a) for a in sz.learning_arms]),
        ctx.seeds.record(),
        ctx.tune,
        tuple(parts),
        ({p: c.lv2.describe() for p, c in on_path.items() if c.lv2_built} or None) if paths
        else ctx.lv2.describe() if ctx.lv2_built else None,
        VALID_STATUSES,
        draws=draws,
        tuning_seeds=tuple(ctx.seeds.draw(j).tune_seed for j in range(draws)) if ctx.tune else (),
        paths=paths,
    )
    summary = Summary(
        records,
        VERDICT_RULE,
        config,
        tuple(r.id for r in records if r.verdict == "error"),
        command(),
        versions(),
        time.perf_counter() - t0,
    )
    return StudyResult("claims", to_json(summary), arrays, figures, table_fn=table)


def merge_claims(dirs: Sequence[str | Path], *, figures: bool = True) -> StudyResult:
    """The study combined from runs of its parts (``mfacjax claims --only P --out DIR``, one run per
    part or group of parts; ``mfacjax claims --merge DIR …``): each run's own rows, the primary rows
    Holm-adjusted again over every run's primary rows (:mod:`mfacjax.studies.claims.merge`: the
    runs must be one study), the arrays of each run's claims, and (``figures``) its figures copied.
    ``ValueError`` names a folder without a ``claims.json`` or a run that does not belong."""
    import json
    import shutil

    import numpy as np

    srcs = [Path(d) for d in dirs]
    for d in srcs:
        if not (d / "claims.json").is_file():
            raise ValueError(f"--merge {str(d)!r}: no claims.json in it")
    raw = [json.loads((d / "claims.json").read_text()) for d in srcs]
    part_specs = {e.name: tuple(s.id for s in e.specs) for e in EXPERIMENTS}
    summary = merge_summaries(raw, [str(d) for d in srcs], part_specs, [s.id for s in SPECS], command(),
                              versions())
    arrays: dict[str, Any] = {}
    files: dict[str, Any] = {}
    for d, r in zip(srcs, raw):
        ids = {i for p in (r.get("config") or {}).get("parts") or () for i in part_specs.get(p, ())}
        if (d / "claims.npz").is_file():
            with np.load(d / "claims.npz") as z:
                arrays.update((k, z[k]) for k in z.files if k.split("/", 1)[0] in ids)
        if figures:
            for i in sorted(ids):
                png = d / f"claim_{i}.png"
                if png.is_file():
                    files[png.name] = lambda path, png=png: Path(shutil.copyfile(png, path))
    return StudyResult("claims", to_json(summary), arrays, table_fn=table, files=files)
