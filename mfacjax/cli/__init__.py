"""The ``mfacjax`` command: one module per command (:data:`COMMANDS`), each with
``add_arguments(parser)`` and ``run(parser, args) -> int``. Every option is checked before any
work starts, and errors name the option (:mod:`mfacjax.cli._args`).

Commands import JAX only when they run, so ``mfacjax --help`` is fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

#: command → (module, one-line help)
COMMANDS = {
    "reproduce": ("mfacjax.cli.reproduce", "run a scenario's study and write DIR/<scenario>.{json,npz,png}"),
    "demo": ("mfacjax.cli.demo", "the AUV mission Lv.2: four controllers, figure 6, DIR/lv2.{json,npz,png}"),
    "montecarlo": (
        "mfacjax.cli.montecarlo",
        "streamed Monte Carlo (sweeps, robustness maps, worst case): DIR/montecarlo.{json,npz}",
    ),
    "replay": ("mfacjax.cli.replay", "rerun one seed of DIR/montecarlo.json with full trajectories"),
    "tune": ("mfacjax.cli.tune", "tune gains through the closed loop; DIR/tune.{json,npz,png}, DIR/gains.json"),
    "maneuver": ("mfacjax.cli.maneuver", "standard manoeuvring trials of the vehicle presets"),
    "compare": (
        "mfacjax.cli.compare",
        "two arms on the same seeds at every cell of a sweep: B - A with 95 % CIs and Holm-refereed verdicts, "
        "DIR/compare.{json,npz,png}",
    ),
    "claims": (
        "mfacjax.cli.claims",
        "the paper's claims C1-C6 as paired experiments with 95 % CIs and verdicts: DIR/claims.json",
    ),
}


def _version() -> str:
    from mfacjax import __version__

    return f"mfacjax {__version__}"


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser; only the module of the command being run (from ``argv``) is imported, every
    command when asking for help on the whole tool."""
    parser = argparse.ArgumentParser(prog="mfacjax", description="MFAC / IESO studies in JAX")
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", required=True, metavar="command")
    argv = list(sys.argv[1:] if argv is None else argv)
    wanted = next((a for a in argv if a in COMMANDS), None)
    for name, (module, help_) in COMMANDS.items():
        p = sub.add_parser(name, help=help_.replace("%", "%%"), description=help_)  # help is %-formatted
        p.set_defaults(command_parser=p)  # the command's own parser: its errors name the command
        if wanted is None or name == wanted:
            importlib.import_module(module).add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    from mfacjax._io import recording_command

    with recording_command(argv):  # every result records this command line, whoever called main
        return importlib.import_module(COMMANDS[args.command][0]).run(args.command_parser, args)


if __name__ == "__main__":
    sys.exit(main())
