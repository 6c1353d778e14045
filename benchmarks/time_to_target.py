"""Time to target at several targets, recomputed from the traces a finished ``mfacjax tune
--replicates`` run stored in its ``tune.json`` (nothing is run again).

    python benchmarks/time_to_target.py tuning/benchmark_ttt [--targets 0.02,0.05,0.1,0.2] [--markdown]

Same definition as ``methods.<m>.time_to_target_s`` (:mod:`mfacjax.tuning.replicates`): per
run, the first sampled wall-clock second at which the best-so-far validation cost is within the
target of the reference, the lowest final validation cost over all methods and runs; median
[q25, q75] over the runs, a run that never reaches it counted as +inf. Only the target changes.
Besides the reference of the run it prints the time to within each target of the median final
validation cost of each other method ("to <m>'s level"), the cost level that method reaches,
and each method's held-out cost minus CMA-ES's paired by run (the spread over tunings).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mfacjax.tuning import replicates as RP


def _fmt(q: dict) -> str:
    f = lambda x: "never" if x is None else f"{x:.3g}"  # noqa: E731
    return f"{f(q['median'])} [{f(q['q25'])}, {f(q['q75'])}] ({q['reached']}/{q['runs']})"


def table(summary: dict, targets: list[float], starts: str = "all") -> dict:
    """``starts``: ``"all"`` (every run), ``"design"`` (start 0 only) or ``"poor"`` (starts ≥ 1)."""
    methods = summary["config"]["methods"]
    keep = {"all": lambda s: True, "design": lambda s: s == 0, "poor": lambda s: s >= 1}[starts]
    runs = {m: [q for q in summary["methods"][m]["replicates"] if keep(q["start"])] for m in methods}
    reference = min(q["validation_cost"] for m in methods for q in runs[m])
    levels = {
        "all runs' best": reference,
        **{f"{m}'s median final": float(np.median([q["validation_cost"] for q in runs[m]])) for m in methods},
    }
    out: dict = {"reference": reference, "levels": levels, "rows": []}
    for name, ref in levels.items():
        for t in targets:
            row = {"level": name, "reference": ref, "target": t}
            for m in methods:
                times = [RP.time_to_target(*zip(*q["trace"]), ref, t) if q["trace"] else None for q in runs[m]]
                row[m] = RP.quantiles(times).as_json()
            out["rows"].append(row)
    return out


def paired_over_replicates(summary: dict, base: str = "cmaes") -> dict:
    """Per method ``m`` ≠ ``base``: the held-out cost of ``m`` minus ``base``'s, paired by run
    (replicate r and start s of both methods trained on the same keys from the same start), with
    the Student-t 95 % interval of the mean over the runs (n = runs: the spread over independent
    tunings, not over seeds) and how many runs' differences are below / above 0."""
    from mfacjax.stats import t_interval

    methods = summary["config"]["methods"]
    if base not in methods:
        return {}
    key = lambda q: (q["replicate"], q["start"])  # noqa: E731
    ref = {key(q): q["heldout_cost"] for q in summary["methods"][base]["replicates"]}
    out = {}
    for m in methods:
        if m == base:
            continue
        d = [q["heldout_cost"] - ref[key(q)] for q in summary["methods"][m]["replicates"] if key(q) in ref]
        mean, lo, hi = t_interval(d, warn_few=False)
        out[m] = {"mean": mean, "ci95": [lo, hi], "n": len(d), "below_0": int(sum(x < 0 for x in d)),
                  "above_0": int(sum(x > 0 for x in d))}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="folder with tune.json of a --replicates run")
    ap.add_argument("--targets", default="0.02,0.05,0.1,0.2")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--starts", choices=("all", "design", "poor"), default="all",
                    help="the runs counted: every start, the design start only, or the poor starts (tune --starts N)")
    a = ap.parse_args()
    summary = json.loads((Path(a.run) / "tune.json").read_text())
    t = table(summary, [float(x) for x in a.targets.split(",")], a.starts)
    methods = summary["config"]["methods"]
    if a.markdown:
        print("| level (reference cost) | target | " + " | ".join(methods) + " |")
        print("|---|---|" + "---|" * len(methods))
    for row in t["rows"]:
        cells = [_fmt(row[m]) for m in methods]
        if a.markdown:
            print(f"| {row['level']} ({row['reference']:.4g}) | {row['target']:.0%} | " + " | ".join(cells) + " |")
        else:
            print(
                f"{row['level']:>24} {row['reference']:.5g} {row['target']:>5.0%}  "
                + "  ".join(f"{m} {c}" for m, c in zip(methods, cells))
            )
    for m, p in paired_over_replicates(summary).items():
        print(f"held-out, {m} - cmaes paired by run: {p['mean']:+.4g} [{p['ci95'][0]:+.4g}, {p['ci95'][1]:+.4g}] "
              f"(n = {p['n']} runs; {p['below_0']} below 0, {p['above_0']} above)")


if __name__ == "__main__":
    main()
