"""``mfacjax maneuver KIND``: a standard manoeuvring trial (speed, turn, pitch, zig-zag) of a
vehicle preset, open loop; ``DIR/maneuver_<kind>.{json,png}``."""

from __future__ import annotations

import argparse
import json

from mfacjax.cli import _args as A

#: = the names of mfacjax.studies.maneuvers.TABLE, written out so that building the parser imports
#: no JAX (tests/test_maneuvers.py checks that the two agree)
KINDS = ("speed", "turn", "pitch", "zigzag")
VEHICLES = ("remus100", "tsea1")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("kind", choices=KINDS, help="trial: speed, turn, pitch or zigzag")
    p.add_argument("--vehicle", choices=VEHICLES, default="remus100", help="vehicle preset (default remus100)")
    p.add_argument(
        "--rpm", type=A.finite_float("--rpm", 0.0, lo_open=True), default=None, help="shaft speed (default: full)"
    )
    p.add_argument("--rudder", type=A.angle_deg("--rudder"), default=None,
                   help="rudder angle, deg (turn 15, zigzag 10; positive turns to starboard)")
    p.add_argument(
        "--stern",
        type=A.angle_deg("--stern"),
        default=None,
        help="stern-plane angle, deg (pitch trial; default 5; positive pitches nose down)",
    )
    p.add_argument("--heading", type=A.finite_float("--heading", 0.0, 90.0, lo_open=True), default=None,
                   help="zigzag heading-change check angle, deg (default 10)")
    p.add_argument(
        "--seconds",
        type=A.finite_float("--seconds", 0.0, lo_open=True),
        default=None,
        help="trial length after the approach, s",
    )
    p.add_argument(
        "--approach",
        type=A.finite_float("--approach", 0.0, lo_open=True),
        default=None,
        help="straight approach, s (default 60)",
    )
    p.add_argument("--out", default="results", help="output directory (default results)")
    p.add_argument("--current", action="store_true", help="add the 0.2 m/s current (direction from --seed)")
    p.add_argument("--waves", action="store_true", help="add sea-state-2 waves (Hs 0.5 m, Tp 3.5 s)")
    p.add_argument("--seed", type=A.int_at_least(0, "--seed"), default=0, help="ocean seed (with --current/--waves)")
    p.add_argument(
        "--sample-time",
        type=A.finite_float("--sample-time", 0.0, lo_open=True),
        default=0.1,
        help="sample period T, s (default 0.1)",
    )
    p.add_argument(
        "--n-sub",
        type=A.int_at_least(1, "--n-sub"),
        default=None,
        help="RK4 sub-steps per sample (default: the vehicle model's, 1, chosen against the accuracy budget, "
             "docs/vehicle.md)",
    )
    p.add_argument("--no-plot", "--no-figure", action="store_true", dest="no_plot", help="skip the PNG")


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    out = A.check_out_dir(parser, args.out)
    from mfacjax.studies import maneuvers as M

    # which trial reads which input: from the table (an option another trial reads is refused)
    for opt, val, field in (("--stern", args.stern, "stern"), ("--heading", args.heading, "heading"),
                            ("--rudder", args.rudder, "rudder"), ("--approach", args.approach, "approach")):
        if val is not None and field not in M.kind(args.kind).takes:
            kinds = [k.name for k in M.TABLE if field in k.takes]
            parser.error(f"{opt} applies to the {'/'.join(kinds)} trial, not {args.kind}")
    if args.seed and not (args.current or args.waves):
        parser.error("--seed applies with --current or --waves only (calm water has nothing random)")
    kw = {
        k: v
        for k, v in dict(
            rpm=args.rpm,
            rudder=args.rudder,
            stern=args.stern,
            heading=args.heading,
            seconds=args.seconds,
            approach=args.approach,
        ).items()
        if v is not None
    }
    res = M.run_trial(args.kind, args.vehicle, current=args.current, waves=args.waves, seed=args.seed,
                      sample_time=args.sample_time, n_sub=args.n_sub, **kw)
    print(json.dumps(res.record.results, indent=2))
    for p in res.save(out, npz=False, plot=not args.no_plot).values():  # the JSON first, then the figure
        print(f"wrote {p}")
    return 0
