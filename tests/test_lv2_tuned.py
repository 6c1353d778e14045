"""The shipped tuned gains of the Lv.2 rows (mfacjax/scenarios/lv2_tuned.json): where they apply,
where the design rule stays, and that every shipped value lies on a path and in the range of the
params tree (no simulation: params only)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mfacjax import scenarios
from mfacjax.guidance import waypoints
from mfacjax.scenarios import lv2_controllers as L
from mfacjax.studies.settings import set_value
from mfacjax.tuning import paths as P

ROOT = Path(__file__).resolve().parents[1]


def test_the_record_names_known_rows_settings_and_the_protocol():
    data = json.loads(L.TUNED_FILE.read_text())
    assert data["settings"] == {"pg": L.DEFAULT_PG, "rate_loops": L.DEFAULT_RATE_LOOPS}
    for name, rec in data["controllers"].items():
        L.controller(name)  # a row of the table
        assert rec["method"] in ("gradient", "random", "cmaes")
        # the validation seeds chose it
        assert rec["method"] == min(rec["methods_validation_cost"], key=rec["methods_validation_cost"].get)
        assert rec["command"].split()[1:3] == ["tune", "--scenario"] and f"--controller {name}" in rec["command"]
        lo, hi = rec["heldout_ci95"]
        assert lo <= rec["heldout_cost"] <= hi


@pytest.mark.parametrize("name", sorted(json.loads(L.TUNED_FILE.read_text())["controllers"]) or ["pid"])
def test_tuned_rows_take_the_shipped_values_and_design_restores_the_rule(name):
    rec = L.tuned_record(name)
    if rec is None:
        pytest.fail(f"no shipped record for {name}")
    tuned, design = L.default_gains(name), L.default_gains(name, gains="design")
    assert L.gains_source(name) == "tuned" and L.gains_source(name, gains="design") == "design"
    for path, v in rec["gains"].items():
        assert L.gain_value(tuned, path) == pytest.approx(v)
        assert L.gain_value(design, path) == pytest.approx(rec["initial_gains"][path])
    # under other settings than it was tuned with, a row keeps the design rule
    assert L.gains_source(name, rate_loops="shipped") == "design"
    assert L.default_gains(name, pg="raw") == L.default_gains(name, pg="raw", gains="design")
    # the values are valid gains of the params tree: set by path through the declared ranges
    loop = L.build_autopilot(name)
    p = loop.params(waypoints(), sample_time=0.1)
    for path, v in rec["gains"].items():
        # CFDL's rho is a one-element window in the params tree: its scalar gain is every element
        leaf = P.get(p, P.as_path(path))
        path = f"{path}.*" if isinstance(leaf, (tuple, list)) else path
        q = set_value(p, path, v, what="lv2_tuned.json")
        for x in (q, p):  # set through the declared range, and carried by the default params
            got = P.get(x, P.as_path(path[:-2] if path.endswith(".*") else path))
            assert [float(g) for g in (got if isinstance(got, (tuple, list)) else [got])] == pytest.approx(
                [v], rel=1e-6
            )


def test_rows_without_a_record_and_bad_settings():
    untuned = [c for c in L.CONTROLLERS if L.tuned_record(c) is None]
    for c in untuned:
        assert L.gains_source(c) == "design" and L.default_gains(c) == L.default_gains(c, gains="design")
    with pytest.raises(ValueError, match=r"gains must be one of \('tuned', 'design'\)"):
        L.default_gains("pid", gains="best")
    with pytest.raises(ValueError, match="gains must be one of"):
        scenarios.get("lv2", gains="tuneed")


def test_the_scenario_records_which_gains_each_row_runs():
    rec = dict(scenarios.get("lv2").record)["default_gains"]
    assert rec == {c: L.gains_source(c) for c in L.CONTROLLERS}
    assert set(dict(scenarios.get("mfacjax.scenarios.lv2:lv2_design").record)["default_gains"].values()) == {"design"}


@pytest.mark.slow  # 13-40 s, one Lv.2 or tuner compile: `make test-slow` (default run under 10 min, 2 cores)
def test_ship_script_refuses_runs_of_different_protocols(tmp_path):
    def fake(folder, controller, command):
        g = L.default_gains(controller, gains="design")
        ini = {"heading.controller.lam": g["heading"]["controller"]["lam"]}
        m = {
            "gains": {"heading.controller.lam": 0.2},
            "heldout_cost": 1.0,
            "heldout_ci95": [0.9, 1.1],
            "validation_cost": 1.0,
            "paired_vs_initial_ci95": [-1, -0.5],
        }
        d = {
            "scenario": "lv2",
            "controller": controller,
            "best": "random",
            "initial": {"gains": ini, "heldout_cost": 2.0},
            "methods": {"random": m},
            "config": {
                "search": {"budget_s": 1.0},
                "test_seeds": 4,
                "objective": {"terms": []},
                "command": command,
                "versions": {"git_commit": "x"},
            },
        }
        folder.mkdir()
        (folder / "tune.json").write_text(json.dumps(d))
        return folder

    a = fake(tmp_path / "a", "ieso_ffdl", "mfacjax tune --scenario lv2 --controller ieso_ffdl --budget 120 --out a")
    b = fake(tmp_path / "b", "cfdl", "mfacjax tune --scenario lv2 --controller cfdl --budget 60 --out b")
    out = tmp_path / "lv2_tuned.json"
    r = subprocess.run(
        [sys.executable, str(ROOT / "tuning" / "ship_lv2_defaults.py"), str(a), str(b), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert r.returncode != 0 and "differ in more than the controller" in r.stderr and not out.exists()
    r = subprocess.run([sys.executable, str(ROOT / "tuning" / "ship_lv2_defaults.py"), str(a), "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["controllers"]["ieso_ffdl"]["gains"] == {"heading.controller.lam": 0.2}
    # a record with its problem: the protocol is read from it (the controller and the command's --out aside)
    problem = {
        "scenario": "lv2",
        "options": {},
        "controller": "ieso_ffdl",
        "horizon": 4200,
        "risk": "mean",
        "dtype": "float32",
        "robust": False,
        "truncate": None,
        "settings": [],
        "gains_file": None,
        "schedule_paths": [],
        "schedule_knots": None,
        "schedule_variable": None,
    }

    def with_problem(folder, controller, **change):
        d = json.loads((folder / "tune.json").read_text())
        d["config"]["problem"] = {**problem, "controller": controller, **change}
        (folder / "tune.json").write_text(json.dumps(d))

    with_problem(a, "ieso_ffdl")
    with_problem(b, "cfdl")
    d = json.loads((b / "tune.json").read_text())
    d["config"]["search"]["budget_s"] = 1.0  # the same budget: the commands differ, the records do not
    (b / "tune.json").write_text(json.dumps(d))
    r = subprocess.run(
        [sys.executable, str(ROOT / "tuning" / "ship_lv2_defaults.py"), str(a), str(b), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    with_problem(b, "cfdl", risk="cvar:0.9")
    r = subprocess.run(
        [sys.executable, str(ROOT / "tuning" / "ship_lv2_defaults.py"), str(a), str(b), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert r.returncode != 0 and "differ in more than the controller" in r.stderr


@pytest.mark.parametrize(
    "folder", sorted(p.name for p in (ROOT / "tuning").glob("lv2_*") if (p / "gains.json").exists())
)
def test_every_lv2_gains_file_applies_with_gains(folder):
    """A gains.json that ``mfacjax tune`` wrote is accepted by ``--gains`` (paths that name one
    parameter each: CFDL's one-element ρ window as …rho.0)."""
    from mfacjax.studies.settings import GainsFile, Overrides

    g = GainsFile.read(ROOT / "tuning" / folder / "gains.json")
    Overrides((), g).check(scenarios.get("lv2"), (g.controller,))


def test_gains_of_keeps_a_one_element_window_a_list():
    from mfacjax.studies.settings import scalar_gains
    from mfacjax.tuning.optimize import gains_of

    p = L.build_autopilot("cfdl").params(waypoints())
    g = gains_of(p, ["heading.controller.rho", "heading.controller.lam"])
    assert isinstance(g["heading.controller.rho"], list) and isinstance(g["heading.controller.lam"], float)
    assert set(scalar_gains(g)) == {"heading.controller.rho.0", "heading.controller.lam"}


def test_the_table_of_the_shipped_rows_pairs_their_held_out_seeds():
    """``ship_lv2_defaults.py --table``: one row per shipped controller with its recorded held-out
    cost, and the paired differences computed from the folders' per-seed held-out costs."""
    import importlib.util

    import numpy as np

    spec = importlib.util.spec_from_file_location("ship", ROOT / "tuning" / "ship_lv2_defaults.py")
    ship = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ship)
    text = ship.table()
    rec = json.loads(L.TUNED_FILE.read_text())["controllers"]
    for c, r in rec.items():
        assert f"| {c} ({r['method']}) | {r['heldout_cost']:.3f} " in text
        per = np.load(ROOT / r["folder"] / "tune.npz")[f"{r['method']}/heldout_per_seed"]
        assert np.mean(per) == pytest.approx(r["heldout_cost"], rel=1e-6)  # the folder holds the shipped run
    a, b = next((a, b) for a, b in ship.PAIRS if a in rec and b in rec)
    d = (np.load(ROOT / rec[a]["folder"] / "tune.npz")[f"{rec[a]['method']}/heldout_per_seed"]
         - np.load(ROOT / rec[b]["folder"] / "tune.npz")[f"{rec[b]['method']}/heldout_per_seed"])
    assert f"| {a} − {b} | {np.mean(d):+.4f} [" in text
