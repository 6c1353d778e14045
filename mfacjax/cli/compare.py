"""``mfacjax compare``: two arms of a scenario (two controller rows, or one row under two settings)
on the same seeds at every cell of a sweep grid or Latin hypercube; per cell the paired
difference B − A with its 95 % t-interval and a refereed verdict, Holm across the cells:
``DIR/compare.{json,npz,png}`` (:mod:`mfacjax.studies.compare`). Every option is checked before
anything runs."""

from __future__ import annotations

import argparse

from mfacjax.cli import _args as A


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controllers", required=True, metavar="A,B",
                   help="the arms' controller rows: A,B (two rows), or one row A for both arms, told apart by "
                        "--arm-set")
    p.add_argument("--arm-set", action="append", default=[], metavar="ARM:PATH=VALUE", dest="arm_settings",
                   help="a setting of one arm only (ARM is A or B), applied after --gains and --set, e.g. "
                        "B:heading.observer.omega0=4 (repeatable)")
    p.add_argument("--sweep", action="append", default=[], metavar="SPEC",
                   help="PATH=LO:HI:N | PATH=V1,V2 | PATH*=… (factors on the nominal); two sweeps: a 2-D map")
    p.add_argument("--lhs", type=A.int_at_least(2, "--lhs"), default=None, metavar="M",
                   help="a Latin hypercube of M points over the sweeps' LO:HI ranges instead of the grid")
    p.add_argument("--seeds", type=A.int_at_least(2, "--seeds"), default=64,
                   help="seeds N per cell, the same in both arms (default 64)")
    p.add_argument("--seed", type=A.int_at_least(0, "--seed"), default=0, help="base seed (default 0)")
    p.add_argument("--steps", type=A.int_at_least(1, "--steps"), default=None,
                   help="horizon K (default: the scenario's, planned from its path for a guidance scenario)")
    p.add_argument("--metric", default=None, help="the compared metric (default: the scenario's main metric)")
    p.add_argument("--delta", type=A.finite_float("--delta", 0.0), default=0.0,
                   help="the smallest effect of interest δ >= 0 in the metric's unit (default 0: the tests against 0, "
                        "no cell can be 'equivalent')")
    p.add_argument("--direction", choices=["negative", "positive"], default="negative",
                   help="the claimed sign of B − A (default negative: B lower, e.g. a smaller error)")
    p.add_argument("--chunk", type=A.int_at_least(1, "--chunk"), default=None,
                   help="runs per jitted chunk (default: the scenario's); results do not depend on it")
    A.add_allow_short(p)
    A.add_common(p, scenario="benchmark")


def _arms(parser: argparse.ArgumentParser, args: argparse.Namespace, sc, ctrl: tuple[str, ...]):
    from mfacjax.studies.compare import ARM_NAMES, Arm
    from mfacjax.studies.settings import Setting

    if len(ctrl) not in (1, 2):
        parser.error(f"--controllers: name one row (both arms) or two rows A,B, got {len(ctrl)}: {','.join(ctrl)}")
    rows = ctrl if len(ctrl) == 2 else ctrl * 2
    own: dict[str, list[Setting]] = {n: [] for n in ARM_NAMES}
    for text in args.arm_settings:
        arm, sep, rest = text.partition(":")
        if not sep or arm.strip() not in ARM_NAMES:
            parser.error(f"--arm-set {text!r}: expected ARM:PATH=VALUE with ARM one of {', '.join(ARM_NAMES)}")
        try:
            s = Setting.parse(rest)
        except ValueError as exc:
            parser.error(str(exc).replace("--set", "--arm-set", 1))
        if s.controller is not None:
            parser.error(f"--arm-set {text!r}: the arm names its controller; no CONTROLLER: prefix")
        name = arm.strip()
        own[name].append(Setting(s.path, s.value, rows[ARM_NAMES.index(name)], origin=f"--arm-set {name}"))
    arms = tuple(Arm(n, rows[i], tuple(own[n])) for i, n in enumerate(ARM_NAMES))
    if arms[0].controller == arms[1].controller and arms[0].settings == arms[1].settings:
        parser.error("--controllers: one row for both arms needs --arm-set to tell them apart "
                     "(e.g. --arm-set B:PATH=VALUE), or name two rows A,B")
    for arm in arms:  # each arm's own settings checked against its row, before anything runs
        if arm.settings:
            from mfacjax.studies.settings import Overrides

            try:
                Overrides(arm.settings).check(sc, (arm.controller,), steps=args.steps, dtype=args.dtype)
            except ValueError as exc:
                parser.error(str(exc))
    return arms


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    out = A.check_out_dir(parser, args.out)
    A.set_dtype(args)
    sc = A.scenario_of(parser, args.scenario)
    ctrl = A.controllers_of(parser, sc, args.controllers, sc.defaults)
    if args.lhs is not None and not args.sweep:
        parser.error("--lhs needs at least one --sweep PATH=LO:HI (it draws points over their ranges)")
    ov = A.overrides(parser, args, sc, tuple(dict.fromkeys(ctrl)), steps=args.steps)
    arms = _arms(parser, args, sc, ctrl)
    A.check_horizon(parser, args, sc, args.steps)
    from mfacjax.studies import compare as C
    from mfacjax.studies.montecarlo import parse_sweep

    try:
        sweeps = tuple(parse_sweep(s) for s in args.sweep)
        study = C.CompareStudy(args.scenario, arms, args.seeds, args.seed, sweeps, args.lhs, args.steps, args.dtype,
                               tuple(A.factory_options(parser).items()), ov, args.metric, args.delta, args.direction,
                               args.chunk)
        study.prepare()  # unknown paths / out-of-range values refused here, before anything runs
    except ValueError as exc:
        parser.error(str(exc).replace("metric must", "--metric must", 1))
    res = C.run(study, plot=not args.no_plot)
    paths = res.save(out, plot=not args.no_plot)
    print(f"compare: wrote {', '.join(str(p) for p in paths.values())}")
    print(res.table())
    return 0
