"""``mfacjax montecarlo``: streamed Monte Carlo of a scenario's controllers (sweeps, robustness
maps, ``--worst-case``), every option checked before anything runs or is written."""

from __future__ import annotations

import argparse

from mfacjax.cli import _args as A

#: the worst-case bound that ``--current-max`` sets (an alias of a box bound)
CURRENT_PATH = "ocean.current.speed"


def add_arguments(mc: argparse.ArgumentParser) -> None:
    mc.add_argument(
        "--seeds",
        type=A.int_at_least(1, "--seeds"),
        default=1000,
        help="seeds N per controller and sweep point (default 1000)",
    )
    mc.add_argument(
        "--chunk",
        type=A.int_at_least(1, "--chunk"),
        default=None,
        help="runs per jitted chunk (default: the scenario's, about 65536 benchmark, 4096 lv2, balanced so the last "
        "chunk is full); results do not depend on it",
    )
    mc.add_argument("--sweep", action="append", default=[], metavar="SPEC",
                    help="PATH=LO:HI:N | PATH=V1,V2 | PATH*=… (factors on the nominal); repeat for a grid")
    mc.add_argument(
        "--lhs",
        type=A.int_at_least(1, "--lhs"),
        default=None,
        metavar="M",
        help="Latin hypercube of M points over the sweeps' LO:HI ranges",
    )
    mc.add_argument("--controllers", default=None, help="comma-separated (default: the scenario's default controllers)")
    mc.add_argument(
        "--steps", type=A.int_at_least(1, "--steps"), default=None, help="horizon K (default: the scenario's)"
    )
    mc.add_argument("--seed", type=A.int_at_least(0, "--seed"), default=0, help="base seed (default 0)")
    mc.add_argument(
        "--snr-db",
        type=A.finite_float("--snr-db"),
        default=None,
        help="measurement noise SNR in dB, for scenarios whose factory takes snr_db (benchmark: default 90)",
    )
    mc.add_argument(
        "--resume", action="store_true", help="continue an interrupted run in DIR from its last finished chunk"
    )
    mc.add_argument(
        "--worst-case",
        action="store_true",
        help="also search the worst case for each controller in the scenario's worst-case space, against as many "
        "random draws at equal budget (benchmark: an input disturbance of energy <= --energy; lv2: the "
        "current speed and direction)",
    )
    mc.add_argument("--energy", type=A.finite_float("--energy", 0.0, lo_open=True), default=None,
                    help="--worst-case energy bound E on sum_k d_u(k)^2 (input search; default 1)")
    mc.add_argument("--worst-case-steps", type=A.int_at_least(1, "--worst-case-steps"), default=None,
                    help="--worst-case ascent steps (default: the scenario's, 40 benchmark, 12 lv2)")
    mc.add_argument(
        "--current-max",
        type=A.finite_float("--current-max", 0.0, 0.5, lo_open=True),
        default=None,
        help=f"--worst-case upper bound of {CURRENT_PATH} [m/s] in (0, 0.5] (scenarios that search it; lv2 default "
             "0.4)",
    )
    A.add_allow_short(mc)
    A.add_common(mc, scenario="benchmark")


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    out = A.check_out_dir(parser, args.out)
    A.set_dtype(args)
    options = {} if args.snr_db is None else {"snr_db": args.snr_db}
    if args.snr_db is not None:
        try:
            A.scenario_of(parser, args.scenario)  # the scenario itself must exist
            from mfacjax import scenarios

            scenarios.get(args.scenario, **options)
        except TypeError:
            parser.error(f"--snr-db applies to scenarios whose factory takes snr_db, not {args.scenario!r}")
    sc = A.scenario_of(parser, args.scenario, **options)
    space = sc.worst_case
    extra = [
        o
        for o, v in (
            ("--energy", args.energy),
            ("--current-max", args.current_max),
            ("--worst-case-steps", args.worst_case_steps),
        )
        if v is not None
    ]
    if extra and not args.worst_case:
        parser.error(f"{extra[0]} applies with --worst-case only")
    if args.worst_case and space is None:
        parser.error(f"--worst-case: scenario {sc.name!r} declares no worst-case search space")
    if args.energy is not None and space.kind != "input":
        parser.error(
            f"--energy applies to an input-disturbance search, not scenario {sc.name!r} (it searches {space.kind})"
        )
    bounds = None
    if args.current_max is not None:
        box = {p: (lo, hi) for p, lo, hi in space.bounds}
        if CURRENT_PATH not in box:
            parser.error(f"--current-max applies to scenarios that search {CURRENT_PATH}, not {sc.name!r}")
        bounds = {**box, CURRENT_PATH: (box[CURRENT_PATH][0], args.current_max)}
    if args.lhs is not None and not args.sweep:
        parser.error("--lhs needs at least one --sweep PATH=LO:HI (it draws points over their ranges)")
    ctrl = A.controllers_of(parser, sc, args.controllers, sc.defaults)
    ov = A.overrides(parser, args, sc, ctrl, steps=args.steps)
    A.check_horizon(parser, args, sc, args.steps)
    from mfacjax.studies import montecarlo as M

    try:
        sweeps = tuple(M.parse_sweep(s) for s in args.sweep)
        # the factory options the run is rebuilt with (replay): --snr-db and --path
        study = M.MonteCarloStudy(
            args.scenario,
            ctrl,
            args.seeds,
            args.seed,
            args.chunk,
            sweeps,
            args.lhs,
            args.steps,
            args.dtype,
            tuple(A.factory_options(parser, **options).items()),
            ov,
        )
        study.prepare()  # unknown paths / out-of-range values refused here, before anything is written
    except ValueError as exc:
        parser.error(str(exc))
    try:
        res = M.run(study, out, resume=args.resume, plot=not args.no_plot)
    except ValueError as exc:
        if str(exc).startswith("resume:"):  # chunks of another configuration: refused, kept
            parser.error(f"--resume: {exc}")
        raise
    if args.worst_case:
        res = M.worst_case(
            study, res, energy=args.energy, steps=args.worst_case_steps, plot=not args.no_plot, bounds=bounds
        )
    paths = res.save(out)  # the one place the files are written; the resumable chunks go after
    print(f"montecarlo: wrote {', '.join(str(p) for p in paths.values())}")
    print(res.table())
    return 0
