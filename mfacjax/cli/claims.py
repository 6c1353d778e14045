"""``mfacjax claims``: the paper's claims C1–C6 as experiments with paired effects on held-out
seeds, 95 % t-intervals and a verdict per claim; ``DIR/claims.{json,npz}``, one figure per claim
(``DIR/claim_<id>.png``), ``DIR/claims.md`` (the table). ``--table FILE`` prints the table of an
existing ``claims.json`` instead of running anything. Exit status 1 when an experiment raised
(its claims' verdict ``error``; every file is written first)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from mfacjax.cli import _args as A


def add_arguments(p: argparse.ArgumentParser) -> None:
    # the parts and their help come from the study's one registry of experiments
    from mfacjax.studies.claims import parts_help

    p.add_argument(
        "--quick",
        action="store_true",
        help="small sizes (8 training, 8 validation, 16 held-out seeds, 4 trials; tuning: random search and CMA-ES, "
        "on the benchmark 3 s and at most 4 iterations each, on the AUV 1 iteration each: untuned beyond one batch)",
    )
    p.add_argument("--auv-iterations", type=A.int_at_least(1, "--auv-iterations"), default=None,
                   help="the AUV tuning budget: exactly this many iterations per method (default 3, --quick 1)")
    p.add_argument(
        "--seeds",
        type=A.int_at_least(2, "--seeds"),
        default=None,
        help="held-out seeds (default 64, --quick 16); training and validation get half as many each (at least 2)",
    )
    p.add_argument(
        "--seed",
        type=A.int_at_least(0, "--seed"),
        default=0,
        help="root seed of the three disjoint key sets (default 0)",
    )
    p.add_argument("--no-tune", action="store_true", help="compare the stated gains (no tuning step)")
    p.add_argument(
        "--draws",
        type=A.int_at_least(1, "--draws"),
        default=1,
        help="independent tuning draws per tuned row (default 1: one tuning draw). N >= 2: each row with a tuned arm "
        "is tuned N times on disjoint tuning keys, measured on the same held-out keys, and refereed over the draws "
        "(pooled verdict, 'draw-dependent' when the draws disagree); the rule asks for >= 5, so the full study runs "
        "--draws 5 (N times the tuning and the runs of the parts with a tuned arm)",
    )
    p.add_argument(
        "--path",
        action="append",
        type=_path,
        default=None,
        metavar="NAME",
        help="repeatable: run the Lv.2 rows (parts observer, learning, architecture) on this built-in path "
        "(lv2, survey, long; its horizon planned from the path), each path with its own tuning; each row refereed "
        "per path and pooled over the paths ('path-dependent' when they disagree); default: the feasible Lv.2 "
        "path alone",
    )
    p.add_argument("--only", type=_parts, default=None, metavar="PARTS", help=parts_help())
    p.add_argument(
        "--merge",
        action="append",
        default=None,
        metavar="DIR",
        help="repeatable: combine the claims runs of parts (each DIR a run's --out of mfacjax claims --only ...) into "
        "one study, the primary rows Holm-adjusted over every part; the runs must share sizes, seeds, draws, paths "
        "and versions, each part in one run; runs nothing else",
    )
    p.add_argument("--table", default=None, metavar="FILE", help="print the table of an existing claims.json and exit")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    p.add_argument("--out", default="results", help="output directory (default results/)")
    p.add_argument("--no-plot", action="store_true", help="draw no figures")


def _parts(text: str) -> tuple[str, ...]:
    """``--only``: comma-separated parts, each the name of an experiment of the registry."""
    from mfacjax.studies.claims import PARTS

    parts = tuple(p.strip() for p in text.split(",") if p.strip())
    if not parts or any(p not in PARTS for p in parts):
        raise argparse.ArgumentTypeError(f"{text!r}: parts must be among {', '.join(PARTS)}")
    return parts


def _path(text: str) -> str:
    """``--path``: a built-in path name (:data:`mfacjax.scenarios.lv2.PATH_NAMES`)."""
    from mfacjax.scenarios.lv2 import PATH_NAMES, builtin_name

    if builtin_name(text) is None:
        raise argparse.ArgumentTypeError(f"{text!r}: --path must name a built-in path among {', '.join(PATH_NAMES)}")
    return text


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    if args.table is not None:
        path = Path(args.table)
        if not path.is_file():
            parser.error(f"--table {args.table!r}: no such file")
        from mfacjax.studies.claims import Summary, report_markdown, table

        summary = json.loads(path.read_text())
        if not isinstance(summary, dict) or Summary.read(summary).claims == ():
            parser.error(f"--table {args.table!r}: not a claims.json (no 'claims' list)")

        print(report_markdown(summary) if args.markdown else table(summary))
        return 0
    if args.merge is not None:
        return _merge(parser, args)
    paths = tuple(args.path or ())
    if len(set(paths)) != len(paths):
        parser.error(f"--path: each path at most once, got {', '.join(paths)}")
    out = A.check_out_dir(parser, args.out)
    from mfacjax.studies.claims import FULL, PARTS, QUICK, Summary, report_markdown, run_claims

    parts = PARTS if args.only is None else args.only
    sizes = QUICK if args.quick else FULL
    if args.seeds is not None:
        half = max(2, args.seeds // 2)
        sizes = dataclasses.replace(sizes, held_out=args.seeds, train=half, validation=half)
    if args.auv_iterations is not None:
        sizes = dataclasses.replace(sizes, auv_iterations=args.auv_iterations)

    def tick(part, wall):
        print(f"claims: {part} done ({wall:.0f} s)", file=sys.stderr, flush=True)

    auv = f"{sizes.budget_s:g} s and at most {sizes.budget} iterations" if sizes.auv_iterations is None else \
        f"{sizes.auv_iterations} iteration{'s' if sizes.auv_iterations > 1 else ''}"
    draws = "" if args.no_tune or args.draws == 1 else f", {args.draws} tuning draws"
    draws += f"; Lv.2 rows on the paths {', '.join(paths)}" if paths else ""
    how = (
        "tuning off"
        if args.no_tune
        else f"tuning {'/'.join(sizes.methods)}: benchmark {sizes.budget_s:g} s and at most {sizes.budget} iterations "
        f"each, AUV {auv} each{draws}"
    )
    print(
        f"claims: {', '.join(parts)}; seeds train {sizes.train}, validation {sizes.validation}, "
        f"held-out {sizes.held_out}; "
        f"trials {sizes.trials}; {how} ...",
        file=sys.stderr,
        flush=True,
    )
    result = run_claims(sizes, seed=args.seed, tune=not args.no_tune, parts=parts, progress=tick, draws=args.draws,
                        paths=paths)
    paths = result.save(out, plot=not args.no_plot, progress=A.figure_line("claims"))
    from mfacjax._io import atomic_write

    md = report_markdown(result.summary)
    atomic_write(out / "claims.md", lambda f: f.write(md + "\n"), binary=False)
    summary = Summary.read(result.summary)
    print(f"claims: wrote {', '.join(str(p) for p in paths.values())}, {out / 'claims.md'} ({summary.wall_s:.0f} s)")
    print(report_markdown(result.summary) if args.markdown else result.table())
    if summary.errors:
        print(f"claims: the experiments of {', '.join(summary.errors)} raised (verdict error, notes in claims.json)",
              file=sys.stderr)
        return 1
    return 0


def _merge(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``--merge DIR …``: the study combined from runs of its parts, saved to ``--out``."""
    from mfacjax._io import atomic_write
    from mfacjax.studies.claims import Summary, report_markdown, merge_claims

    out = A.check_out_dir(parser, args.out)
    if any(Path(d).resolve() == out.resolve() for d in args.merge):
        parser.error(f"--out {args.out!r} must not be one of the --merge folders")
    try:
        result = merge_claims(args.merge, figures=not args.no_plot)
    except ValueError as e:
        parser.error(str(e))
    paths = result.save(out)
    md = report_markdown(result.summary)
    atomic_write(out / "claims.md", lambda f: f.write(md + "\n"), binary=False)
    summary = Summary.read(result.summary)
    print(f"claims: merged {len(args.merge)} runs ({', '.join(summary.config['parts'])}) into "
          f"{paths['json']}, {out / 'claims.md'} (their wall time {summary.wall_s:.0f} s)")
    print(md if args.markdown else result.table())
    return 1 if summary.errors else 0
