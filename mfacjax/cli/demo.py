"""``mfacjax demo``: the main job — the AUV mission (scenario ``lv2`` unless ``--scenario``):
every controller in the multi closed-loop autopilot, Monte Carlo over seeds, trials on the
repeated path; ``DIR/lv2.{json,npz}`` and the figures."""

from __future__ import annotations

import argparse
import sys

from mfacjax.cli import _args as A


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--seeds",
        type=A.int_at_least(1, "--seeds"),
        default=None,
        help="Monte Carlo seeds (default: the scenario's, 32)",
    )
    p.add_argument(
        "--trials", type=A.int_at_least(1, "--trials"), default=None, help="trials J on the repeated path (default 3)"
    )
    p.add_argument("--seed", type=A.int_at_least(0, "--seed"), default=0, help="base seed (default 0)")
    p.add_argument(
        "--steps",
        type=A.int_at_least(100, "--steps"),
        default=None,
        help="horizon K (default: the scenario's, 4200 at T = 0.1 s)",
    )
    p.add_argument(
        "--controllers",
        default=None,
        help="comma-separated controllers (default: the scenario's demo set; lv2: ieso_ffdl,cfdl,gao_eso_ffdl,pid)",
    )
    from mfacjax.learning import LEARNINGS

    p.add_argument("--learning", choices=LEARNINGS, default="ieso",
                   help="learning between trials (docs/learning.md; default ieso, the IESO's own feedforward learning)")
    A.add_allow_short(p)
    A.add_common(p, scenario="lv2")


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    out = A.check_out_dir(parser, args.out)
    A.set_dtype(args)
    sc = A.scenario_of(parser, args.scenario)
    if sc.study != "mission":
        parser.error(
            f"--scenario {args.scenario!r}: demo runs guidance missions (study mission); use 'mfacjax reproduce "
            f"{args.scenario}'"
        )
    from mfacjax.scenarios import MissionOptions, options_of

    try:
        opt = options_of(sc, MissionOptions)
    except ValueError as exc:
        parser.error(f"--scenario: {exc}")
    ctrl = A.controllers_of(parser, sc, args.controllers, opt.controllers or sc.controller_names)
    ov = A.overrides(parser, args, sc, ctrl, steps=args.steps)
    A.check_horizon(parser, args, sc, args.steps)
    from mfacjax.studies.lv2 import run_lv2

    seeds = args.seeds or opt.seeds
    trials = args.trials or opt.trials
    steps = args.steps or sc.steps
    count = [0]

    def tick(name, wall):
        count[0] += 1
        print(
            f"{sc.name}: {count[0]}/{len(ctrl)} {sc.labels[name]} done ({seeds} seeds x {trials} trials, {wall:.1f} s)",
            file=sys.stderr,
            flush=True,
        )

    print(
        f"{sc.name}: {len(ctrl)} controllers, {seeds} seeds, {trials} trials, K = {steps} "
        f"({steps * sc.sample_time:.0f} s) ...",
        file=sys.stderr,
        flush=True,
    )
    result = run_lv2(sc, seeds=seeds, trials=trials, seed=args.seed, steps=steps, dtype=args.dtype, controllers=ctrl,
                     overrides=ov, progress=tick, learning=args.learning)
    paths = result.save(out, plot=not args.no_plot, progress=A.figure_line(sc.name))
    print(f"{sc.name}: wrote {', '.join(str(p) for p in paths.values())}")
    rows = result.summary["controllers"]

    def why(c: str) -> str:
        pg = rows[c]["pg_motion"]
        return "no data model" if not rows[c]["data_model"] else f"PG moved {100 * pg:.2g} %"

    fixed = [f"{sc.labels[c]} ({why(c)})" for c in ctrl if rows[c]["fixed_gain"]]
    print(f"fixed-gain (PG moved < 2 % over the mission, or no data model): {', '.join(fixed) if fixed else 'none'}")
    print(result.table())
    return 0
