"""Command line: ``mfacjax demo`` (the AUV Lv.2 study), ``mfacjax reproduce scenario1|scenario2|observer|mimo``,
``mfacjax maneuver speed|turn|pitch|zigzag`` and ``mfacjax --version``.

Every option is checked before any simulation starts, and errors name the option.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path


def _int_at_least(lo: int, option: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be an integer >= {lo}, got {text!r}") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"{option} must be an integer >= {lo}, got {value}")
        return value

    return parse


def check_out_dir(parser: argparse.ArgumentParser, out: str) -> Path:
    """``--out`` must be a directory that exists or can be created, and be writable — checked
    before any simulation, without leaving anything behind when it fails."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        parser.error(f"--out must be a directory, but {out!r} is a file")
    probe = path
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        parser.error(f"--out {out!r} is not writable (no write permission on {str(probe)!r})")
    if path.exists():
        try:
            fd, tmp = tempfile.mkstemp(dir=path, prefix=".mfacjax-probe-")
            os.close(fd)
            os.unlink(tmp)
        except OSError as exc:
            parser.error(f"--out {out!r} is not writable ({exc.strerror})")
    return path


def _version() -> str:
    from mfacjax import __version__

    return f"mfacjax {__version__}"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mfacjax", description="MFAC / IESO studies in JAX")
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", required=True, metavar="command")
    rep = sub.add_parser("reproduce", help="run a study and write DIR/<scenario>.{json,npz,png}")
    rep.add_argument("scenario", choices=["scenario1", "scenario2", "observer", "mimo"])
    rep.add_argument("--seeds", type=_int_at_least(1, "--seeds"), default=None, help="Monte Carlo seeds (default: 5, observer 16)")
    rep.add_argument("--steps", type=_int_at_least(1, "--steps"), default=None, help="horizon K (default 700, mimo 800)")
    rep.add_argument("--trials", type=_int_at_least(1, "--trials"), default=None, help="trials J (observer study, default 10)")
    rep.add_argument("--seed", type=_int_at_least(0, "--seed"), default=None, help="base seed: run i uses fold_in(key(seed), i) (default 0)")
    rep.add_argument("--gains", metavar="FILE", default=None, help="JSON file of gains {lam, rho, mu, eta, eps, phi_p1} or a result JSON")
    rep.add_argument("--dtype", choices=["float32", "float64"], default="float32", help="floating-point precision (default float32)")
    rep.add_argument("--record", choices=["full", "metrics"], default="full", help="keep trajectories (full) or per-seed metrics only")
    rep.add_argument("--no-plot", action="store_true", help="write no figure")
    rep.add_argument("--no-npz", action="store_true", help="write no NPZ arrays")
    rep.add_argument("--out", default="results", help="output directory (default: results)")
    from mfacjax import auv_study, maneuvers

    maneuvers.add_parser(sub)
    auv_study.add_parser(sub)
    from mfacjax import tune_study

    tune_study.add_parser(sub)
    from mfacjax import montecarlo_study

    montecarlo_study.add_parser(sub)
    return parser


def _progress(total: int, desc: str):
    """A tqdm bar on a terminal, one plain line per item otherwise."""
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total, desc=desc, unit="scheme")
        return lambda name: (bar.set_postfix_str(name), bar.update(1)), bar.close
    count = [0]

    def line(name: str) -> None:
        count[0] += 1
        print(f"{desc}: {count[0]}/{total} {name} done", file=sys.stderr, flush=True)

    return line, lambda: None


def _reproduce(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    if args.trials is not None and args.scenario != "observer":
        parser.error(f"--trials applies to the observer study only, not {args.scenario}")
    if args.record == "metrics" and args.scenario == "observer":
        parser.error("--record metrics applies to scenario1/scenario2 (the observer study records the last trial)")
    if args.gains is not None and args.scenario == "mimo":
        parser.error("--gains applies to the SISO studies (scenario1/scenario2/observer), not mimo (it runs the source's MIMO gains)")
    out = check_out_dir(parser, args.out)
    if args.dtype == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)
    from mfacjax.studies import Gains, make_study, write

    gains = None
    if args.gains is not None:
        try:
            gains = Gains.from_json(args.gains)
        except (OSError, ValueError, TypeError) as exc:
            parser.error(f"--gains {args.gains!r}: {exc}")
    over = {"seeds": args.seeds, "steps": args.steps, "seed": args.seed, "gains": gains, "dtype": args.dtype}
    if args.scenario == "observer":
        over["trials"] = args.trials
    else:
        over["record"] = args.record
    study = make_study(args.scenario, **over)
    n_items = {"observer": 12, "mimo": 6}.get(args.scenario, 3)
    tick, close = _progress(n_items, args.scenario)
    try:
        paths, summary = write(study, out, plot=not args.no_plot, npz=not args.no_npz, progress=tick)
    finally:
        close()
    print(f"{args.scenario}: wrote {', '.join(str(p) for p in paths.values())}")
    seeds = summary["config"]["seeds"]
    if args.scenario == "observer":
        for dist, rows in summary["results"].items():
            for name, res in rows.items():
                m = res["metrics_last_trial"]
                mean = m["rmse"]["mean"]
                print(f"  {dist:12s} {name:10s} RMSE(last trial) = {'None' if mean is None else f'{mean:.5f}'}  failed {m['failed']}/{seeds}")
    elif args.scenario == "mimo":
        for group, rows in (("MIMO", summary["schemes"]), ("SISO", summary.get("decentralized", {}))):
            for name, res in rows.items():
                m = res["metrics"]
                outs = [k for k in m if isinstance(m[k], dict) and "rmse" in m[k]]
                cells = ", ".join(f"{o} {'None' if m[o]['rmse']['mean'] is None else format(m[o]['rmse']['mean'], '.5f')}" for o in outs)
                print(f"  {group} {name:5s} RMSE {cells}  failed {m['failed']}/{seeds}")
    else:
        for name, res in summary["schemes"].items():
            m = res["metrics"]
            r = m["rmse"]
            rmse = "None (every seed failed)" if r["mean"] is None else f"{r['mean']:.5f} ± {r['std']:.5f}"
            why = ", ".join(f"{k} {v}" for k, v in m["failures"].items() if v)
            print(f"  {name:5s} RMSE = {rmse}  failed {m['failed']}/{seeds}" + (f" ({why})" if why else ""))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "reproduce":
        return _reproduce(parser, args)
    if args.command == "demo":
        from mfacjax import auv_study

        return auv_study.demo(parser, args)
    if args.command in ("montecarlo", "replay"):
        from mfacjax import montecarlo_study

        return (montecarlo_study.run_cli if args.command == "montecarlo" else montecarlo_study.replay_cli)(parser, args)
    if args.command == "tune":
        from mfacjax import tune_study

        return tune_study.main(parser, args)
    if args.command == "maneuver":
        from mfacjax import maneuvers

        return maneuvers.run(args)
    parser.error(f"unknown command {args.command!r}")  # pragma: no cover
    return 2


if __name__ == "__main__":
    sys.exit(main())
