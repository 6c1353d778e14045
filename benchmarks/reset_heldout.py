"""Held-out consequence of the PG reset rule at the shipped Lv.2 gains (docs/tuning.md, "Jumps in
the Lv.2 cost: cause and removal").

For each MFAC row (``--rows``) at its shipped tuned gains (``mfacjax/scenarios/lv2_tuned.json``,
the ``lv2`` default), the scenario's tuning loss per held-out seed (the protocol's held-out keys
``heldout_keys(0, n, 1)``, the first ``n`` of the 256 that ``lv2_tuned.json`` reports) with the
paper's reset rule (``excitation_reset=True`` on both attitude controllers) and without its
excitation test (``False``, what the rows ship). Paired: the same seeds, the same gains, only the
rule differs. Also the per-seed agreement of the paper-rule costs with the protocol's stored
held-out costs (``tuning/lv2_<row>/tune.npz``, ``<best>/heldout_per_seed``), as a check that this
evaluation is the protocol's.

    python benchmarks/reset_heldout.py --seeds 64

``--compare joins`` instead compares the ALOS crab estimate reset at tangent joins (``reset``,
:class:`mfacjax.guidance.LOS` ``reset_at_joins=True``, as built) with it kept (``keep``), both
with the rows' shipped PG rule (hold), on any rows (PID included):

    python benchmarks/reset_heldout.py --compare joins --rows ieso_ffdl,pid,ieso_ffdl_s,pid_s --seeds 64
        --out benchmarks/results/joins_heldout.json

Writes ``benchmarks/results/reset_heldout.json`` (``--out``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import jax
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
MFAC_ROWS = "ieso_ffdl,cfdl,gao_eso_ffdl,eso_ffdl,ffdl,ieso_ffdl_s,ffdl_s,gao_eso_ffdl_s"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rows", default=MFAC_ROWS)
    ap.add_argument("--seeds", type=int, default=64)
    ap.add_argument("--compare", default="reset", choices=("reset", "joins"))
    ap.add_argument("--out", default=os.path.join(HERE, "results", "reset_heldout.json"))
    args = ap.parse_args()
    sys.path.insert(0, HERE)
    from closed_loop import machine_info
    from jump_slice import with_joins, with_reset

    from mfacjax import tuning
    from mfacjax.stats import t_interval
    from mfacjax.studies.tune import problem
    from mfacjax.tuning.objectives import MonteCarloLoss

    load0 = os.getloadavg()
    t_all = time.perf_counter()
    keys = tuning.heldout_keys(0, args.seeds, 1)
    rows = {}
    for row in args.rows.split(","):
        t0 = time.perf_counter()
        prob = problem("lv2", controller=row)
        L0 = prob.loss
        J = {}
        A, B = ("paper", "hold") if args.compare == "reset" else ("reset", "keep")
        for rule in (A, B):
            lp = with_reset(L0.loop, rule) if args.compare == "reset" else with_joins(L0.loop, rule)
            loss = MonteCarloLoss(lp, L0.objective, L0.perturbation, L0.chunk_size, L0.truncate)
            J[rule] = np.asarray(tuning.evaluate(loss, prob.params, prob.xs, keys)["per_seed"], np.float64)
        d = J[B] - J[A]
        _, lo, hi = t_interval(d)
        entry = {
            f"{A}_cost": float(J[A].mean()),
            f"{B}_cost": float(J[B].mean()),
            f"paired_{B}_minus_{A}": float(d.mean()),
            "paired_ci95": [float(lo), float(hi)],
            f"seeds_{B}_better": int((d < 0).sum()),
            "seeds_equal": int((d == 0).sum()),
            f"seeds_{B}_worse": int((d > 0).sum()),
            "max_abs_seed_difference": float(np.abs(d).max()),
            f"per_seed_{A}": J[A].tolist(),
            f"per_seed_{B}": J[B].tolist(),
            "wall_s": time.perf_counter() - t0,
            "load_average_1_5_15min": os.getloadavg(),
        }
        npz = os.path.join(ROOT, "tuning", f"lv2_{row}", "tune.npz")
        tj = os.path.join(ROOT, "tuning", f"lv2_{row}", "tune.json")
        if os.path.exists(npz) and os.path.exists(tj):
            with open(tj) as f:
                best = json.load(f)["best"]
            ref = np.load(npz)[f"{best}/heldout_per_seed"][: args.seeds]
            entry[f"protocol_heldout_per_seed_max_abs_diff_{A}"] = float(np.abs(ref - J[A]).max())
            entry["protocol_heldout_cost_first_n"] = float(ref.mean())
        rows[row] = entry
        print(
            f"{row}: {A} {entry[f'{A}_cost']:.4f}  {B} {entry[f'{B}_cost']:.4f}  {B}-{A} {d.mean():+.4f} "
            f"[{lo:+.4f}, {hi:+.4f}]  better/equal/worse {entry[f'seeds_{B}_better']}/{entry['seeds_equal']}/"
            f"{entry[f'seeds_{B}_worse']}  protocol check {entry.get(f'protocol_heldout_per_seed_max_abs_diff_{A}')}  "
            f"({entry['wall_s']:.0f} s, load {os.getloadavg()[0]:.2f})",
            file=sys.stderr,
            flush=True,
        )
    what = (
        "excitation_reset True (paper) vs False (hold) on both attitude controllers"
        if args.compare == "reset"
        else "ALOS crab estimate at tangent joins: reset (LOS.reset_at_joins=True, as built) vs keep (False); PG rule "
             "as shipped (hold)"
    )
    res = {
        "workload": "lv2 tuning loss per held-out seed (scenario objective), whole mission K = 4200, float32, shipped "
                    "tuned "
        "gains per row; " + what,
        "compare": args.compare,
        "keys": f"heldout_keys(0, {args.seeds}, 1)",
        "command": " ".join(["python", *sys.argv]),
        "wall_s": time.perf_counter() - t_all,
        "machine": machine_info()
        | {"load_average_1_5_15min_start": load0, "load_average_1_5_15min_end": os.getloadavg()},
        "versions": {"jax": jax.__version__, "numpy": np.__version__, "python": platform.python_version()},
        "rows": rows,
    }
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(res, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
