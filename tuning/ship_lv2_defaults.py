"""Ship the winners of ``mfacjax tune`` runs as the Lv.2 rows' default gains.

    python tuning/ship_lv2_defaults.py tuning/lv2_ieso_ffdl tuning/lv2_cfdl tuning/lv2_gao_eso_ffdl tuning/lv2_pid
    python tuning/ship_lv2_defaults.py --table            # the Markdown table of the shipped file

reads each folder's ``tune.json`` and writes ``mfacjax/scenarios/lv2_tuned.json``: per controller
the gains of the method that won on the validation seeds (``best``), its held-out cost with its
95 % CI, the initial (design-rule) gains' held-out cost, the paired CI of the difference, the
budget, the command and the commit that made it. The protocol (docs/tuning.md "Shipped Lv.2
gains"): one ``mfacjax tune`` command per row with the same flags and budget, seeds from disjoint
streams (training / validation / held-out), gradient, random search and CMA-ES each with that
budget, the validation seeds choosing the winner, the held-out seeds reporting it.

Refuses (``SystemExit`` naming the folder) a run of another scenario, a run whose initial gains
were not the design rule's (it would compound an earlier tuning), or runs whose commands differ
in anything but the controller and the output folder (not the same protocol). The protocol is
read from the run's record (``config.problem``, the search configuration, the methods and the
held-out seeds; the controller left out); a ``tune.json`` made before the record carried its
problem falls back to its command line, without the controller and the output folder.
"""

from __future__ import annotations

import argparse
import datetime
import json
import re
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "mfacjax" / "scenarios" / "lv2_tuned.json"


def _protocol(config: dict) -> str:
    """What must be equal across the rows of one protocol: the recorded problem without its
    controller, the search configuration, methods and held-out seeds (``config.problem``); for
    a record without a problem, the command without the controller and the output folder."""
    problem = config.get("problem")
    if problem is not None:
        same = {"problem": {k: v for k, v in problem.items() if k != "controller"},
                **{k: config.get(k) for k in ("search", "methods", "test_seeds", "gains", "replicates", "starts")}}
        return json.dumps(same, sort_keys=True)
    # records of earlier versions carry only their command line
    cmd = re.sub(r"--controller \S+", "", config["command"])
    cmd = re.sub(r"--out \S+", "", cmd)
    return " ".join(cmd.split()[1:])  # the executable's path is not part of the protocol


def record(folder: Path) -> tuple[str, dict, str]:
    from mfacjax.studies.settings import scalar_gains  # the gains.json layout: a vector gain per element

    d = json.loads((folder / "tune.json").read_text())
    if d.get("scenario") != "lv2":
        raise SystemExit(f"{folder}: scenario {d.get('scenario')!r}, not 'lv2'")
    cfg = d["config"]
    best = min(d["methods"], key=lambda k: d["methods"][k]["validation_cost"])  # chosen on validation, as mfacjax tune
    m, ini = d["methods"][best], d["initial"]
    rec = {
        "gains": scalar_gains(m["gains"]),
        "method": best,
        "heldout_cost": m["heldout_cost"],
        "heldout_ci95": m["heldout_ci95"],
        "validation_cost": m["validation_cost"],
        "initial_gains": scalar_gains(ini["gains"]),
        "initial_heldout_cost": ini["heldout_cost"],
        "paired_vs_initial_ci95": m["paired_vs_initial_ci95"],
        "methods_heldout_cost": {k: v["heldout_cost"] for k, v in d["methods"].items()},
        "methods_validation_cost": {k: v["validation_cost"] for k, v in d["methods"].items()},
        "budget_s": cfg["search"]["budget_s"],
        "test_seeds": cfg["test_seeds"],
        "objective": cfg["objective"]["terms"],
        "command": cfg["command"],
        "git_commit": cfg["versions"]["git_commit"],
        "load_average": d.get("load_average"),
        "folder": str(folder),
    }
    return d["controller"], rec, _protocol(cfg)


#: pairs of rows compared seed by seed in the table (same held-out keys in every run of the protocol):
#: observer, data model and structure (multi against single loop), setpoint weight
PAIRS = (
    ("ieso_ffdl", "cfdl"),
    ("ieso_ffdl", "gao_eso_ffdl"),
    ("ieso_ffdl", "eso_ffdl"),
    ("ieso_ffdl", "ffdl"),
    ("cfdl", "gao_eso_ffdl"),
    ("ieso_ffdl", "ieso_ffdl_s"),
    ("ffdl", "ffdl_s"),
    ("pid", "pid_s"),
    ("pid_b", "pid"),
    ("ieso_ffdl_s", "ffdl_s"),
    ("gao_eso_ffdl_s", "ieso_ffdl_s"),
    ("gao_eso_ffdl_s", "ffdl_s"),
    ("pid_s", "ieso_ffdl_s"),
)


def table(path: Path = OUT) -> str:
    """The shipped rows as a Markdown table: held-out cost of the tuned gains with its 95 % CI, the
    design-rule gains' cost, the paired (per held-out seed) tuned − design and row − PID intervals,
    then the paired differences of :data:`PAIRS`. Reads the per-seed held-out costs of each row's
    folder (``tune.npz``); every row of the protocol ran on the same held-out keys."""
    import numpy as np

    from mfacjax.stats import t_interval

    rec = json.loads(path.read_text())["controllers"]
    root = path.parents[2]
    per = {c: np.load(root / r["folder"] / "tune.npz") for c, r in rec.items()}
    J = {c: per[c][f"{r['method']}/heldout_per_seed"] for c, r in rec.items()}
    J0 = {c: per[c]["initial/heldout_per_seed"] for c in rec}

    def ci(d: "np.ndarray", f: str) -> str:
        _, lo, hi = t_interval(d)
        return f"{np.mean(d):{f}} [{lo:{f}}, {hi:{f}}]"

    lines = [
        "| controller (method) | held-out cost, tuned [95 % CI] | design-rule gains | paired tuned − design | paired "
        "vs PID |",
        "|---|---|---|---|---|",
    ]
    for c, r in rec.items():
        lo, hi = r["heldout_ci95"]
        vs = "—" if c == "pid" or "pid" not in J else ci(J[c] - J["pid"], "+.3f")
        lines.append(f"| {c} ({r['method']}) | {r['heldout_cost']:.3f} [{lo:.3f}, {hi:.3f}] | {np.mean(J0[c]):.2f} | "
                     f"{ci(J[c] - J0[c], '+.2f')} | {vs} |")
    lines += ["", "| paired (same held-out seeds) | mean difference [95 % CI] | n |", "|---|---|---|"]
    lines += [f"| {a} − {b} | {ci(J[a] - J[b], '+.4f')} | {J[a].size} |" for a, b in PAIRS if a in J and b in J]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="*", type=Path, help="tuning/lv2_<controller> folders of mfacjax tune")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--table", action="store_true", help="print the Markdown table of the shipped file and exit")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(OUT.parents[2]))
    if args.table:
        print(table(args.out))
        return
    if not args.folders:
        ap.error("give the tuning/lv2_<controller> folders to ship (or --table)")
    from mfacjax.scenarios import lv2_controllers as L

    out, protocols = {}, set()
    for f in args.folders:
        name, rec, proto = record(f)
        design = L.default_gains(name, gains="design")
        for path, v in rec["initial_gains"].items():
            dv = L.gain_value(design, path)
            if abs(dv - float(v)) > 1e-6 * max(1.0, abs(dv)):
                raise SystemExit(
                    f"{f}: initial gain {path} = {v} is not the design rule's {dv}: tune from the design gains"
                )
        out[name] = rec
        protocols.add(proto)
    if len(protocols) > 1:
        raise SystemExit(f"the runs differ in more than the controller: {sorted(protocols)}")
    data = {
        "about": "The shipped tuned attitude-loop gains of the Lv.2 controller rows "
                 "(mfacjax.scenarios.lv2_controllers.tuned_record).",
        "settings": {"pg": L.DEFAULT_PG, "rate_loops": L.DEFAULT_RATE_LOOPS},
        "protocol": protocols.pop(),
        "made_by": "python tuning/ship_lv2_defaults.py " + " ".join(str(f) for f in args.folders),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "controllers": out,
    }
    args.out.write_text(json.dumps(data, indent=1) + "\n")
    rows = [
        f"{k} ({v['method']}, held-out {v['heldout_cost']:.3f} vs design {v['initial_heldout_cost']:.3f})"
        for k, v in out.items()
    ]
    print(f"wrote {args.out}: " + ", ".join(rows))


if __name__ == "__main__":
    main()
