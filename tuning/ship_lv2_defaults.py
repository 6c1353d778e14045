"""Ship the winners of ``mfacjax tune`` runs as the Lv.2 rows' default gains.

    python tuning/ship_lv2_defaults.py tuning/lv2_ieso_ffdl tuning/lv2_cfdl tuning/lv2_gao_eso_ffdl tuning/lv2_pid

reads each folder's ``tune.json`` and writes ``mfacjax/scenarios/lv2_tuned.json``: per controller
the gains of the method that won on the validation seeds (``best``), its held-out cost with its
95 % CI, the initial (design-rule) gains' held-out cost, the paired CI of the difference, the
budget, the command and the commit that made it. The protocol (docs/tuning.md "Shipped Lv.2
gains"): one ``mfacjax tune`` command per row with the same flags and budget, seeds from disjoint
streams (training / validation / held-out), gradient, random search and CMA-ES each with that
budget, the validation seeds choosing the winner, the held-out seeds reporting it.

Refuses (``SystemExit`` naming the folder) a run of another scenario, a run whose initial gains
were not the design rule's (it would compound an earlier tuning), or runs whose commands differ
in anything but the controller and the output folder (not the same protocol).
"""

from __future__ import annotations

import argparse
import datetime
import json
import re
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "mfacjax" / "scenarios" / "lv2_tuned.json"


def _protocol(command: str) -> str:
    """The command without the controller and the output folder: equal for one protocol."""
    cmd = re.sub(r"--controller \S+", "", command)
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
    return d["controller"], rec, _protocol(cfg["command"])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path, help="tuning/lv2_<controller> folders of mfacjax tune")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(OUT.parents[2]))
    from mfacjax.scenarios import lv2_controllers as L

    out, protocols = {}, set()
    for f in args.folders:
        name, rec, proto = record(f)
        design = L.default_gains(name, gains="design")
        for path, v in rec["initial_gains"].items():
            dv = L.gain_value(design, path)
            if abs(dv - float(v)) > 1e-6 * max(1.0, abs(dv)):
                raise SystemExit(f"{f}: initial gain {path} = {v} is not the design rule's {dv}: tune from the design gains")
        out[name] = rec
        protocols.add(proto)
    if len(protocols) > 1:
        raise SystemExit(f"the runs differ in more than the controller: {sorted(protocols)}")
    data = {
        "about": "The shipped tuned attitude-loop gains of the Lv.2 controller rows (mfacjax.scenarios.lv2_controllers.tuned_record).",
        "settings": {"pg": L.DEFAULT_PG, "rate_loops": L.DEFAULT_RATE_LOOPS},
        "protocol": protocols.pop(),
        "made_by": "python tuning/ship_lv2_defaults.py " + " ".join(str(f) for f in args.folders),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "controllers": out,
    }
    args.out.write_text(json.dumps(data, indent=1) + "\n")
    rows = [f"{k} ({v['method']}, held-out {v['heldout_cost']:.3f} vs design {v['initial_heldout_cost']:.3f})" for k, v in out.items()]
    print(f"wrote {args.out}: " + ", ".join(rows))


if __name__ == "__main__":
    main()
