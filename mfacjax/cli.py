"""Command line: ``mfacjax reproduce scenario1|scenario2|observer [--seeds N] [--steps K] [--out DIR]``."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mfacjax", description="MFAC / IESO studies in JAX")
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("reproduce", help="run a study and write DIR/<scenario>.{json,npz,png}")
    rep.add_argument("scenario", choices=["scenario1", "scenario2", "observer"])
    rep.add_argument("--seeds", type=_positive_int, default=None, help="Monte Carlo seeds (default: 5, observer 16)")
    rep.add_argument("--steps", type=_positive_int, default=None, help="horizon K (default 700)")
    rep.add_argument("--trials", type=_positive_int, default=None, help="trials J (observer study, default 10)")
    rep.add_argument("--out", default="results", help="output directory (default: results)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.trials is not None and args.scenario != "observer":
        parser.error(f"--trials applies to the observer study only, not {args.scenario}")
    from mfacjax.studies import make_study, write

    study = make_study(args.scenario, seeds=args.seeds, steps=args.steps, trials=args.trials)
    paths = write(study, args.out)
    summary = json.loads(paths["json"].read_text())
    print(f"{args.scenario}: wrote {', '.join(str(p) for p in paths.values())}")
    if args.scenario == "observer":
        for dist, rows in summary["results"].items():
            for name, res in rows.items():
                m = res["metrics_last_trial"]["rmse"]["mean"]
                print(f"  {dist:12s} {name:10s} RMSE(last trial) = {m if m is None else f'{m:.5f}'}")
    else:
        for name, res in summary["schemes"].items():
            m = res["metrics"]
            rmse = "None (every seed diverged)" if m["rmse"]["mean"] is None else f"{m['rmse']['mean']:.5f} ± {m['rmse']['std']:.5f}"
            print(f"  {name:5s} RMSE = {rmse}  diverged {m['diverged']}/{summary['config']['seeds']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
