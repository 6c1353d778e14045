"""Gain schedules against constant gains: gradient, CMA-ES and random search at an equal
wall-clock budget per method for N = 1, 4, 16, 64 knots per gain, with replicates
(docs/tuning.md, "Gain schedules").

Per N: the ``mfacjax tune`` problem of the scenario (its tuning defaults: objective, training and
held-out distributions, default gain paths), every tuned gain made a schedule of N knots in
``--var`` (:func:`mfacjax.studies.tune.schedule_problem`; N = 1 is the constant gain, bit for bit).
Per replicate ``r`` (``--replicates``): the methods of :func:`mfacjax.tuning.search.run_methods`
with ``SearchConfig.seed = r`` — the training keys, the validation keys, the gradient's restart
design, the random draws and CMA-ES's seed all drawn from ``r``, so replicates are independent —
each method ``--budget`` seconds of wall-clock after its compilation (compilation not counted;
compiled evaluations are shared across the replicates of one N: the keys are arguments), the
chosen candidate picked on the validation seeds of ``r``. Every method's gains of every
replicate and N are then evaluated on ONE held-out set: ``--test-seeds`` keys
``heldout_keys(--heldout-seed, n, 1)`` (base seed 1000 by default; no replicate trains or
validates on it).

Pairs (per-seed differences on the same held-out seeds, Student t 95 % CI of the mean):

* ``<m>_minus_cmaes`` (``gradient_minus_cmaes``, ``handoff_minus_cmaes``, …): per N and replicate
  (the same training keys for both methods);
  and across replicates, the t-interval of the replicate means (n = replicates).
* ``vs_constant``: schedule N minus constant gains (N = 1) of the same method and replicate;
  ``floor``: the validation-chosen method of (N, r) minus that of (1, r).

The gradient runs forward mode up to ``--forward-max`` unconstrained gains, reverse mode above
(forward-mode cost grows with the number of gains); recorded per N.

    python benchmarks/schedule_study.py --knots 1,4,16,64 --replicates 3 --budget 20 \\
        --out benchmarks/results/schedule_study.json
    python benchmarks/schedule_study.py --scenario lv2 --var arc_length --knots 1,16 --replicates 3 --budget 40 \\
        --seeds 16 --validation-seeds 16 --test-seeds 64 --horizon 600 --restarts 2 --curriculum none \\
        --out benchmarks/results/schedule_study_lv2.json          # (and --knots 64: ..._lv2_n64.json)
    python benchmarks/schedule_study.py --table RESULT.json       # the markdown tables of docs/tuning.md
    python benchmarks/schedule_study.py --figure RESULT.json OUT.png
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def _machine() -> dict:
    from closed_loop import machine_info  # benchmarks/closed_loop.py

    info = machine_info()
    try:
        ls = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        info["lscpu_model_name"] = next(
            (ln.split(":", 1)[1].strip() for ln in ls.splitlines() if ln.startswith("Model name")), None
        )
    except (OSError, subprocess.SubprocessError):
        info["lscpu_model_name"] = None
    info["machine"] = platform.machine()
    return info


def _git() -> str | None:
    try:
        root = Path(__file__).resolve().parent.parent
        h = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        ).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root, capture_output=True,
                               text=True, timeout=10).stdout.strip()
        return h + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def table(path: str | Path) -> str:
    """The markdown tables of a result JSON (docs/tuning.md, "Gain schedules")."""
    import json

    d = json.loads(Path(path).read_text())
    f = lambda x: f"{x:.4g}"  # noqa: E731
    c = lambda e: f"{f(e['mean'])} [{f(e['ci95'][0])}, {f(e['ci95'][1])}]"  # noqa: E731
    ms = d["methods"]
    rows = [
        "| N | gains | "
        + " | ".join(f"{m} held-out (mean over replicates, 95 % CI)" for m in ms)
        + " | gradient − CMA-ES (over replicates) | per replicate: CI < 0 / CI > 0 | floor: chosen N − chosen N=1 | "
        "per replicate: CI < 0 / CI > 0 | iterations per method (mean) |",
        "|---" * (7 + len(ms)) + "|",
    ]
    def count(e):
        return "—" if not e else f"{e['replicates_ci_below_0']}/{e['replicates_ci_above_0']} of {e['n']}"

    for N, run in d["runs"].items():
        p = d["pairs"].get(N, {})
        reps = run["replicates"]
        it = ", ".join(f"{m} {np.mean([e['methods'][m]['iterations'] for e in reps]):.0f}" for m in ms)
        g = p.get("gradient_minus_cmaes")
        fl = p.get("floor_vs_constant") if N != "1" else None
        rows.append(f"| {N} | {run['unconstrained_gains']} ({run['grad_mode']}) | "
                    + " | ".join(c(p["heldout_cost_mean_over_replicates"][m]) for m in ms)
                    + f" | {c(g) if g else '—'} | {count(g)} | {c(fl) if fl else '—'} | {count(fl)} | {it} |")
    per = [
        "| N | replicate | "
        + " | ".join(ms)
        + " | chosen | gradient − CMA-ES (paired over held-out seeds) | load (start) |",
        "|---" * (5 + len(ms)) + "|",
    ]
    for N, run in d["runs"].items():
        for e in run["replicates"]:
            g = e.get("gradient_minus_cmaes")
            per.append(f"| {N} | {e['replicate']} | " + " | ".join(f(e["methods"][m]["heldout_cost"]) for m in ms)
                       + f" | {e['best']} | {c(g) if g else '—'} | {e['load_average']['start'][0]:.1f} |")
    return "\n".join(rows) + "\n\n" + "\n".join(per) + "\n"


def figure(path: str | Path, png: str | Path) -> Path:
    """Held-out cost against N per method (every replicate a dot, the replicate mean a line),
    the constant gains' level (N = 1, chosen method) dashed."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = json.loads(Path(path).read_text())
    Ns = [int(n) for n in d["runs"]]
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for j, (m, col) in enumerate(zip(d["methods"], ["C0", "C2", "C3", "C4"])):
        ys = [[e["methods"][m]["heldout_cost"] for e in d["runs"][str(n)]["replicates"]] for n in Ns]
        x = np.arange(len(Ns)) + (j - 1) * 0.08
        for xi, y in zip(x, ys):
            ax.plot([xi] * len(y), y, "o", color=col, alpha=0.5, ms=4)
        ax.plot(x, [np.mean(y) for y in ys], "-", color=col, label=m)
    floor = (
        np.mean([e["methods"][e["best"]]["heldout_cost"] for e in d["runs"]["1"]["replicates"]])
        if "1" in d["runs"]
        else None
    )
    if floor is not None:
        ax.axhline(floor, color="k", ls="--", lw=0.8, label="constant gains (N = 1), chosen method")
    ax.set_xticks(np.arange(len(Ns)), [f"{n}\n({d['runs'][str(n)]['unconstrained_gains']} gains)" for n in Ns])
    ax.set_yscale("log")
    ax.set_xlabel("knots per gain N")
    ax.set_ylabel(f"held-out cost ({d['test_seeds']} seeds)")
    ax.set_title(f"{d['scenario']}: schedule in {d['variable']}, {d['budget_s_per_method']:g} s per method, "
                 f"{d['replicates']} replicates", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return Path(png)


def main(argv=None) -> int:
    if argv is None and len(sys.argv) == 3 and sys.argv[1] == "--table":
        print(table(sys.argv[2]))
        return 0
    if argv is None and len(sys.argv) == 4 and sys.argv[1] == "--figure":
        print(figure(sys.argv[2], sys.argv[3]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="benchmark")
    ap.add_argument("--controller", default=None)
    ap.add_argument("--var", default="time", help="scheduling variable (time; lv2: arc_length, curvature, speed)")
    ap.add_argument(
        "--knots", default="1,4,16,64", help="comma-separated N (1 first: the pairs against the constant gains)"
    )
    ap.add_argument("--methods", default="gradient,random,cmaes")
    ap.add_argument("--replicates", type=int, default=3)
    ap.add_argument("--budget", type=float, default=15.0, help="wall-clock seconds per method after compilation")
    ap.add_argument("--seeds", type=int, default=None, help="training seeds per iteration (default: the scenario's)")
    ap.add_argument("--validation-seeds", type=int, default=None)
    ap.add_argument("--test-seeds", type=int, default=256)
    ap.add_argument("--heldout-seed", type=int, default=1000, help="base seed of the one held-out set")
    ap.add_argument("--horizon", type=int, default=None)
    ap.add_argument("--restarts", type=int, default=None)
    ap.add_argument("--curriculum", default=None, help="K1,K2 or 'none' (default: the scenario's)")
    ap.add_argument(
        "--forward-max", type=int, default=16, help="forward-mode gradient up to this many unconstrained gains"
    )
    ap.add_argument("--dtype", default="float32")
    ap.add_argument("--out", default="benchmarks/results/schedule_study.json")
    args = ap.parse_args(argv)

    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    from mfacjax import scenarios, tuning
    from mfacjax._io import write_json
    from mfacjax.stats import t_interval
    from mfacjax.studies import tune as T
    from mfacjax.tuning import search as S
    from mfacjax.tuning import unconstrain

    def ci(x):
        m, lo, hi = t_interval(np.asarray(x, np.float64))
        return {"mean": float(m), "ci95": [float(lo), float(hi)], "n": int(np.size(x))}

    sc = scenarios.get(args.scenario)
    d = sc.tuning
    methods = S.parse_methods(args.methods)
    knots = [int(k) for k in args.knots.split(",")]
    base = T.problem(sc, horizon=args.horizon, dtype=args.dtype, controller=args.controller)
    gains = T.default_paths(base)
    cur = (
        d.curriculum
        if args.curriculum is None
        else (() if args.curriculum == "none" else tuple(int(k) for k in args.curriculum.split(",")))
    )
    cur = tuple(k for k in cur if k < base.steps)
    test = tuning.heldout_keys(args.heldout_seed, args.test_seeds, 1)
    result = {
        "scenario": sc.name,
        "controller": base.controller,
        "variable": args.var,
        "gains": list(gains),
        "horizon": base.steps,
        "curriculum": list(cur),
        "budget_s_per_method": args.budget,
        "methods": list(methods),
        "replicates": args.replicates,
        "test_seeds": args.test_seeds,
        "heldout_seed": args.heldout_seed,
        "keys": "replicate r: SearchConfig.seed = r (training, validation, restart design, random, CMA-ES); "
        "held-out: heldout_keys(heldout_seed, test_seeds, 1), the same for every N, method and replicate",
        "command": " ".join([os.path.basename(sys.executable), *sys.argv]),
        "git": _git(),
        "machine": _machine(),
        "load_average_start": list(os.getloadavg()),
        "runs": {},
        "pairs": {},
    }
    per_seed: dict[
        tuple[int, int, str], np.ndarray
    ] = {}  # (N, r, method or "best" or "initial") -> held-out per-seed cost
    t_all = time.perf_counter()
    out = Path(args.out)

    def save():
        result["wall_s"] = time.perf_counter() - t_all
        result["load_average_end"] = list(os.getloadavg())
        write_json(out, result)  # after every replicate: a cut run keeps what it measured

    for N in knots:
        prob = T.schedule_problem(base, gains, N, args.var)
        dim = sum(int(np.size(v)) for v in jax.tree.leaves(unconstrain(prob.params, gains)))
        mode = "forward" if dim <= args.forward_max else "reverse"
        J0 = np.asarray(tuning.evaluate(prob.loss, prob.params, prob.xs, test)["per_seed"], np.float64)
        runN = result["runs"][str(N)] = {"knots": N, "unconstrained_gains": dim, "grad_mode": mode,
                                         "initial_heldout_cost": float(np.mean(J0)), "replicates": []}
        compiled: dict = {}
        for r in range(args.replicates):
            config = S.SearchConfig(
                budget_s=args.budget,
                seeds=args.seeds or d.seeds,
                validation_seeds=args.validation_seeds or d.validation_seeds,
                seed=r,
                restarts=args.restarts or d.restarts,
                learning_rate=d.lr,
                grad_mode=mode,
                curriculum=cur,
            )
            eng = T.engine(prob, gains, config)
            eng._compiled = compiled  # the compiled evaluations take the keys as arguments: shared across replicates
            load0 = os.getloadavg()
            t0 = time.perf_counter()
            res = S.run_methods(eng, methods)
            rec = {"replicate": r, "load_average": {"start": list(load0)}, "methods": {}}
            for m, mr in res.items():
                J = np.asarray(tuning.evaluate(prob.loss, mr.params, prob.xs, test)["per_seed"], np.float64)
                per_seed[(N, r, m)] = J
                rec["methods"][m] = {
                    "heldout_cost": float(np.mean(J)),
                    "heldout_ci95": ci(J)["ci95"],
                    "validation_cost": mr.validation_cost,
                    "wall_s": mr.wall_s,
                    "compile_s": mr.compile_s,
                    "iterations": mr.iterations,
                    "rollouts": mr.rollouts,
                    "stopped": mr.stopped,
                    "chosen_by": mr.chosen_by,
                    "gains": {k: np.asarray(v).tolist() for k, v in mr.gains.items()},
                }
            best = min(res, key=lambda m: res[m].validation_cost)
            per_seed[(N, r, "best")] = per_seed[(N, r, best)]
            rec["best"] = best
            rec["best_gains"] = {k: np.asarray(v).tolist() for k, v in res[best].gains.items()}
            rec["wall_s"] = time.perf_counter() - t0
            rec["load_average"]["end"] = list(os.getloadavg())
            for m in res:  # every method against CMA-ES, paired on the held-out seeds
                if m != "cmaes" and "cmaes" in res:
                    rec[f"{m}_minus_cmaes"] = ci(per_seed[(N, r, m)] - per_seed[(N, r, "cmaes")])
            if (1, r, "best") in per_seed:
                rec["vs_constant"] = {m: ci(per_seed[(N, r, m)] - per_seed[(1, r, m)]) for m in methods}
                rec["floor_vs_constant"] = ci(per_seed[(N, r, "best")] - per_seed[(1, r, "best")])
            runN["replicates"].append(rec)
            print(f"N={N} r={r} (d={dim}, {mode}): " + ", ".join(f"{m} {e['heldout_cost']:.5g} ({e['iterations']} it)"
                                                                 for m, e in rec["methods"].items())
                  + f"; best {best}; {rec['wall_s']:.0f} s; load {os.getloadavg()[0]:.2f}", file=sys.stderr, flush=True)
            # across replicates (n = replicates done): replicate means of the paired differences
            reps = runN["replicates"]
            pairs = result["pairs"].setdefault(str(N), {})
            pairs["heldout_cost_mean_over_replicates"] = {
                m: ci([e["methods"][m]["heldout_cost"] for e in reps]) for m in methods
            }
            for key in [f"{m}_minus_cmaes" for m in methods if m != "cmaes"]:
                if all(key in e for e in reps):
                    g = [e[key] for e in reps]
                    pairs[key] = {**ci([x["mean"] for x in g]),
                                  "every_replicate_ci_below_0": bool(all(x["ci95"][1] < 0 for x in g)),
                                  "replicates_ci_below_0": int(sum(x["ci95"][1] < 0 for x in g)),
                                  "replicates_ci_above_0": int(sum(x["ci95"][0] > 0 for x in g))}
            if all("vs_constant" in e for e in reps):
                pairs["vs_constant"] = {m: ci([e["vs_constant"][m]["mean"] for e in reps]) for m in methods}
                f = [e["floor_vs_constant"] for e in reps]
                pairs["floor_vs_constant"] = {**ci([x["mean"] for x in f]),
                                              "replicates_ci_below_0": int(sum(x["ci95"][1] < 0 for x in f)),
                                              "replicates_ci_above_0": int(sum(x["ci95"][0] > 0 for x in f))}
            save()
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
