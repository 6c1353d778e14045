"""``mfacjax replay RESULT``: one seed of a finished ``montecarlo.json`` again, with full
trajectories, checked against the stored metrics."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from mfacjax.cli import _args as A


def add_arguments(rp: argparse.ArgumentParser) -> None:
    rp.add_argument("result", help="a montecarlo.json (or the directory holding it)")
    rp.add_argument("--controller", default=None, help="controller of the run (default: its first)")
    rp.add_argument(
        "--seed-index",
        type=A.int_at_least(0, "--seed-index"),
        default=None,
        help="seed index i (default: the worst valid seed)",
    )
    rp.add_argument("--point", type=A.int_at_least(0, "--point"), default=0, help="sweep point index (default 0)")
    rp.add_argument("--out", default=None, help="output directory (default: the result's directory)")
    rp.add_argument("--no-plot", "--no-figure", action="store_true", dest="no_plot", help="write no figure")


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    path = Path(args.result)
    if path.is_dir():
        path = path / "montecarlo.json"
    if not path.is_file():
        parser.error(f"result {args.result!r}: no montecarlo.json there")
    from mfacjax.studies.result import StudyResult

    try:
        saved = StudyResult.load(path)
        rec = saved.record
        spec = rec.replay
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        parser.error(f"result {args.result!r} is not a montecarlo.json ({exc})")
    dtype = spec.get("dtype") or (spec["scenario"].get("dtype") if isinstance(spec["scenario"], dict) else "float32")
    out = A.check_out_dir(parser, args.out or str(path.parent))
    if dtype == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)
    c = args.controller or spec["controllers"][0]
    res = rec.controllers.get(c)
    if res is None:
        parser.error(f"--controller must be one of {list(rec.controllers)}, got {c!r}")
    if not 0 <= args.point < len(res.points):
        parser.error(f"--point must be in [0, {len(res.points) - 1}], got {args.point}")
    i = args.seed_index
    if i is None:
        worst = res.points[args.point].summary["worst"]
        pick = worst["valid"] or worst["failed"]
        if not pick:
            parser.error("the run records no worst seed; give --seed-index")
        i = pick[0]["seed_index"]
    from mfacjax.sim import save_npz
    from mfacjax.studies import montecarlo as M

    try:
        r, study = M.replay(rec, c, i, args.point)
    except ValueError as exc:
        parser.error(str(exc))
    metrics = study.sc.report({k: np.asarray(v) for k, v in r.metrics.items()})
    tag = f"replay_{c}_p{args.point}_s{i}"
    arrays = {f"traj/{k}": np.asarray(v)[0] for k, v in _named(r.trajectory).items()}
    arrays.update({f"{k}": np.asarray(v)[0] for k, v in metrics.items()})
    arrays["status"], arrays["k_fail"] = np.asarray(r.status)[0], np.asarray(r.k_fail)[0]
    written = [save_npz(out / f"{tag}.npz", arrays)]
    if not args.no_plot:
        from mfacjax.figures import save

        written.append(save(M.replay_figure(study, r, c, i, args.point), out / f"{tag}.png"))
    batch = None if saved.data is None else saved.data.runs.get(c)  # None: no NPZ (or one of an earlier layout)
    stored = None if batch is None else {k: float(v[args.point, i]) for k, v in batch.metrics.items() if k in metrics}
    print(f"replay: wrote {', '.join(str(p) for p in written)}; status {int(arrays['status'])}")
    for k, v in metrics.items():
        s = "" if stored is None else f" (stored {stored.get(k, math.nan):.6g})"
        print(f"  {k} = {float(np.asarray(v)[0]):.6g}{s}")
    return 0


def _named(tree) -> dict:
    """Trajectory leaves by path (``y``, ``channel/heading/u`` …)."""
    import jax

    from mfacjax.tree import key_parts

    return {"/".join(key_parts(kp)): v for kp, v in jax.tree_util.tree_flatten_with_path(tree)[0]}
