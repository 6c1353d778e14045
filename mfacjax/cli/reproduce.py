"""``mfacjax reproduce SCENARIO``: the study of a scenario (``scenario1``, ``scenario2``,
``observer``, ``mimo``, ``lv2`` or ``package.module:factory``) into ``DIR/<scenario>.{json,npz,png}``."""

from __future__ import annotations

import argparse

from mfacjax.cli import _args as A

#: studies that repeat trials (``--trials`` does something there only)
TRIAL_STUDIES = ("trials", "mission")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario1, scenario2, observer, mimo, lv2, or package.module:factory")
    p.add_argument(
        "--seeds", type=A.int_at_least(1, "--seeds"), default=None, help="Monte Carlo seeds (default: 5, observer 16)"
    )
    p.add_argument(
        "--steps", type=A.int_at_least(1, "--steps"), default=None, help="horizon K (default: the scenario's)"
    )
    p.add_argument("--trials", type=A.int_at_least(1, "--trials"), default=None, help="trials J (studies with trials)")
    p.add_argument(
        "--seed",
        type=A.int_at_least(0, "--seed"),
        default=0,
        help="base seed: run i uses fold_in(key(seed), i) (default 0)",
    )
    p.add_argument(
        "--record",
        choices=["full", "metrics"],
        default="full",
        help="keep trajectories (full) or per-seed metrics only",
    )
    p.add_argument("--no-npz", action="store_true", help="write no NPZ arrays")
    A.add_allow_short(p)
    A.add_common(p, scenario=None)


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    out = A.check_out_dir(parser, args.out)
    A.set_dtype(args)
    sc = A.scenario_of(parser, args.scenario)
    if args.trials is not None and sc.study not in TRIAL_STUDIES:
        parser.error(
            f"--trials applies to studies with trials ({', '.join(TRIAL_STUDIES)}), not scenario {sc.name!r} (study "
            f"{sc.study})"
        )
    if args.record == "metrics" and sc.study in TRIAL_STUDIES:
        parser.error(f"--record metrics applies to single-trial studies, not scenario {sc.name!r} (study {sc.study})")
    ov = A.overrides(parser, args, sc, sc.controller_names, steps=args.steps)
    A.check_horizon(parser, args, sc, args.steps)
    from mfacjax import studies

    kw = dict(seeds=args.seeds, steps=args.steps, seed=args.seed, dtype=args.dtype, overrides=ov)
    if sc.study in TRIAL_STUDIES:
        kw["trials"] = args.trials
    else:
        kw["record"] = args.record
    kw = {k: v for k, v in kw.items() if v is not None}
    tick, close = A.progress(_items(sc), sc.name)
    try:
        result = studies.run(sc, progress=tick, **kw)
    finally:
        close()
    paths = result.save(out, npz=not args.no_npz, plot=not args.no_plot, progress=A.figure_line(sc.name))
    print(f"{sc.name}: wrote {', '.join(str(p) for p in paths.values())}")
    print(result.table())
    return 0


def _items(sc) -> int:
    n = len(sc.controllers)
    from mfacjax.scenarios import MimoOptions

    twins = isinstance(sc.options, MimoOptions) and sc.options.decentralized  # the decentralised twins run too
    return n * max(1, len(sc.variants)) * (2 if twins else 1)
