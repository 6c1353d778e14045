"""Argument types and checks shared by every command: each option is checked before any work, an
error names the option and its allowed range, and a refused command leaves nothing behind.

No JAX import at module level: ``mfacjax --help`` stays fast.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Any


def int_at_least(lo: int, option: str):
    """An argparse type: an integer ``>= lo``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be an integer >= {lo}, got {text!r}") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"{option} must be an integer >= {lo}, got {value}")
        return value

    return parse


def finite_float(option: str, lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False):
    """An argparse type: a finite number in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be a number, got {text!r}") from None
        if not math.isfinite(v) or v < lo or v > hi or (lo_open and v == lo):
            if math.isinf(hi) and math.isinf(lo):
                rng = "number"
            elif math.isinf(hi):
                rng = f"number {'>' if lo_open else '>='} {lo:g}"
            else:
                rng = f"number in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
            raise argparse.ArgumentTypeError(f"{option} must be a finite {rng}, got {text!r}")
        return v

    return parse


def angle_deg(option: str):
    """An argparse type: an angle in (−90, 90) degrees."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be a number of degrees, got {text!r}") from None
        if not (-90.0 < v < 90.0):
            raise argparse.ArgumentTypeError(f"{option} must lie in (-90, 90) degrees, got {text}")
        return v

    return parse


def check_out_dir(parser: argparse.ArgumentParser, out: str, option: str = "--out") -> Path:
    """``--out`` must be a directory that exists or can be created, and be writable. Checked by
    making (and removing) a probe directory in the nearest existing ancestor, so nothing is left
    behind when it fails and nothing is created when it succeeds."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        parser.error(f"{option} must be a directory, but {out!r} is a file")
    probe = path
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        parser.error(f"{option} {out!r} cannot be created: {str(probe)!r} is not a directory")
    try:
        tmp = tempfile.mkdtemp(dir=probe, prefix=".mfacjax-probe-")
        os.rmdir(tmp)
    except OSError as exc:
        parser.error(f"{option} {out!r} is not writable ({exc.strerror or exc} in {str(probe)!r})")
    return path


class _PathFile(argparse.Action):
    """``--path FILE|NAME``: a built-in path by name (:data:`mfacjax.scenarios.lv2.PATH_NAMES`,
    unless a file of that name exists) or the path file read and checked at parse time (a parser
    error naming the file and the field); the :class:`mfacjax.guidance.Path` is stored on the
    namespace and kept on the parser, where :func:`scenario_of` hands it to the scenario's factory
    (``path=``)."""

    def __call__(self, parser, namespace, value, option_string=None):
        from mfacjax.guidance.paths import read_path
        from mfacjax.scenarios.lv2 import PATH_NAMES, builtin_name, named_path

        try:
            if builtin_name(value) is not None:
                path = named_path(value)
            elif not os.path.exists(value):
                raise ValueError(f"{value!r} is neither a built-in path ({', '.join(PATH_NAMES)}) nor a path file")
            else:
                path = read_path(value)
        except ValueError as exc:
            parser.error(f"--path: {exc}")
        setattr(namespace, self.dest, value)
        parser.mfacjax_path = (value, path)


def add_common(
    p: argparse.ArgumentParser, *, scenario: str | None, out: str = "results", set_help: str | None = None
) -> None:
    """The options every scenario command shares: ``--scenario`` (unless positional), ``--path``,
    ``--set``, ``--gains``, ``--dtype``, ``--out``, ``--no-plot`` (alias ``--no-figure``)."""
    if scenario is not None:
        p.add_argument(
            "--scenario",
            default=scenario,
            help=f"a registered scenario (default {scenario}) or package.module:factory (a scenario of your own)",
        )
    p.add_argument(
        "--path",
        metavar="FILE|NAME",
        action=_PathFile,
        default=None,
        help="the path of a guidance scenario: a built-in feasible path by name (the table "
        "mfacjax.scenarios.lv2.PATHS: lv2, the default, and the others docs/compare.md lists) or a JSON file "
        '{"waypoints": [[N, E, D], ...], "turn_radius_m": r} '
        "(NED, m; r >= 0, 0 = sharp corners, r > 0 = legs joined by arcs of radius r); recorded in the results",
    )
    p.add_argument("--set", action="append", default=[], metavar="[CONTROLLER:]PATH=VALUE", dest="settings",
                   help=set_help or "set one params leaf by its dotted path, e.g. heading.controller.lam=0.5 or "
                                    "sea.current_direction=1.0 (repeatable; CONTROLLER: limits it to one controller); "
                                    "an unknown path or an out-of-range value is refused before anything runs")
    p.add_argument("--gains", metavar="FILE", default=None,
                   help="a gains.json written by 'mfacjax tune' (DIR/gains.json): its gains by dotted path")
    p.add_argument(
        "--dtype", choices=["float32", "float64"], default="float32", help="floating-point precision (default float32)"
    )
    p.add_argument("--out", default=out, help=f"output directory (default: {out})")
    p.add_argument("--no-plot", "--no-figure", action="store_true", dest="no_plot", help="write no figure")


def factory_options(parser: argparse.ArgumentParser, **options: Any) -> dict[str, Any]:
    """The scenario factory's options of this command: ``options`` and ``path=FILE`` when
    ``--path`` was given (what :func:`scenario_of` builds with, and a record rebuilds from)."""
    given = getattr(parser, "mfacjax_path", None)
    return dict(options) if given is None else dict(options, path=given[0])


def scenario_of(parser: argparse.ArgumentParser, name: str, **options: Any):
    """The scenario ``name`` with factory ``options`` (and ``path=FILE`` when ``--path`` was
    given), or a parser error naming it."""
    from mfacjax import scenarios

    given = getattr(parser, "mfacjax_path", None)
    options = factory_options(parser, **options)
    try:
        return scenarios.get(name, **options)
    except TypeError as exc:
        if given is not None and "path" in str(exc):
            parser.error(f"--path: scenario {name!r} follows no path (its factory takes no path=)")
        parser.error(f"scenario {name!r} does not take that option ({exc})")
    except ValueError as exc:
        parser.error(str(exc))


def add_allow_short(p: argparse.ArgumentParser) -> None:
    """``--allow-short``: run a horizon too short to finish the path (smoke tests)."""
    p.add_argument("--allow-short", action="store_true",
                   help="run a --steps too short to finish the scenario's path at cruise speed (a smoke test: every "
                        "seed ends not_completed; refused without it)")


def check_horizon(parser: argparse.ArgumentParser, args: argparse.Namespace, sc: Any, steps: int | None) -> None:
    """The horizon ``--steps`` (``None``: the scenario's, planned from its path) checked against
    the scenario's path before anything runs (:meth:`mfacjax.scenarios.Scenario.check_steps`): a
    parser error naming ``--steps`` and the minimum when a ``--steps`` given cannot finish the path
    (a warning with ``--allow-short``, or for the horizon a scenario of the user's own declares), a
    warning when it is shorter than planned."""
    try:
        sc.check_steps(steps, allow_short=steps is None or bool(getattr(args, "allow_short", False)))
    except ValueError as exc:
        parser.error(str(exc))


def set_dtype(args: argparse.Namespace) -> None:
    if getattr(args, "dtype", None) == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)


def overrides(parser: argparse.ArgumentParser, args: argparse.Namespace, sc: Any, controllers: tuple[str, ...], *,
              steps: int | None = None):
    """The ``--gains`` file and the ``--set`` settings, parsed and checked against ``sc`` and
    ``controllers`` (paths, ranges, scenario of the gains file) before anything runs."""
    from mfacjax.studies.settings import GainsFile, Overrides, Setting

    try:
        settings = tuple(Setting.parse(s) for s in args.settings)
    except ValueError as exc:
        parser.error(str(exc))
    gains = None
    if args.gains is not None:
        try:
            gains = GainsFile.read(args.gains)
        except ValueError as exc:
            parser.error(f"--gains {args.gains!r}: {exc}")
    ov = Overrides(settings, gains)
    try:
        ov.check(sc, controllers, steps=steps, dtype=args.dtype)
    except ValueError as exc:
        parser.error(str(exc))
    return ov


def controllers_of(
    parser: argparse.ArgumentParser, sc: Any, text: str | None, default: tuple[str, ...]
) -> tuple[str, ...]:
    """``--controllers a,b`` checked against the scenario's table."""
    if text is None:
        return default
    ctrl = tuple(c.strip() for c in text.split(",") if c.strip())
    for c in ctrl:
        if c not in sc.controller_names:
            parser.error(
                f"--controllers: {c!r} is not a controller of scenario {sc.name!r} ({', '.join(sc.controller_names)})"
            )
    if not ctrl:
        parser.error("--controllers: no controller named")
    return ctrl


def progress(total: int, desc: str):
    """A tqdm bar on a terminal, one plain line per item otherwise: ``(tick(name), close())``."""
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total, desc=desc, unit="run")
        return lambda name, *_: (bar.set_postfix_str(name), bar.update(1)), bar.close
    count = [0]

    def line(name: str, *_: Any) -> None:
        count[0] += 1
        print(f"{desc}: {count[0]}/{total} {name} done", file=sys.stderr, flush=True)

    return line, lambda: None


def figure_line(desc: str):
    """A progress callback printing one line per figure written."""
    return lambda name: print(f"{desc}: drawing {name}", file=sys.stderr, flush=True)
