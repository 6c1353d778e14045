"""Scenarios as one concept, end to end through the command line (``mfacjax.cli.main``, in-process):

* a scenario defined in *this* module (:func:`short_bench`, :func:`short_lv2`: existing scenarios
  with another name and horizon) runs through ``montecarlo``, ``tune``, ``reproduce`` and ``demo``
  as ``--scenario tests.test_scenarios:FACTORY``, with no package edit;
* ``--set PATH=VALUE`` is recorded in the result; an unknown path or an out-of-range value is
  refused before anything runs, naming the path and the range;
* ``mfacjax tune … --out D`` writes ``D/gains.json``, and ``reproduce``/``montecarlo``/``demo
  --gains`` run with those gains and record them;
* ``mfacjax.__version__`` is the installed distribution's version;
* a seeded fuzz over the registry: every scenario × every controller × parameter values in range,
  at the bounds, out of range, NaN and inf, set by path — each configuration is refused by name
  before any simulation, or runs with finite metrics where the status is OK (never NaN with status
  OK) and a declared status otherwise.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.metadata
import io
import json
import math
from pathlib import Path

import jax
import numpy as np
import pytest

from mfacjax import scenarios
from helpers import refused

from mfacjax.cli import main

ROOT = Path(__file__).resolve().parents[1]
SHORT_BENCH_STEPS = 100
SHORT_LV2_STEPS = 200
SB = "tests.test_scenarios:short_bench"
SL = "tests.test_scenarios:short_lv2"


# --------------------------------------------------------------------------- scenarios of this module


def short_bench(**kw) -> scenarios.Scenario:
    """The benchmark of ``montecarlo``/``tune`` over a shorter horizon, under another name."""
    sc = scenarios.get("benchmark", **kw)
    return sc.replace(
        name="bench_short", steps=SHORT_BENCH_STEPS, tuning=dataclasses.replace(sc.tuning, horizon=SHORT_BENCH_STEPS)
    )


def short_lv2(**kw) -> scenarios.Scenario:
    """The Lv.2 mission over 20 s, under another name."""
    return scenarios.get("lv2", **kw).replace(name="lv2_short", steps=SHORT_LV2_STEPS)


# --------------------------------------------------------------------------- helpers


@pytest.fixture(autouse=True)
def _importable(monkeypatch):
    """``tests.test_scenarios`` importable by the registry (``module:factory``)."""
    monkeypatch.syspath_prepend(str(ROOT))


def cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def load(path: Path) -> dict:
    def strict(name):
        raise ValueError(f"non-strict JSON constant {name!r} in {path}")

    return json.loads(path.read_text(), parse_constant=strict)


def default_params(name: str, controller: str) -> dict:
    """The nominal params of ``controller`` in scenario ``name`` by dotted path."""
    from mfacjax.studies.settings import params_record

    return params_record(scenarios.get(name).build(controller, steps=2).params)


# --------------------------------------------------------------------------- (a) a scenario of this module


def test_the_module_factories_resolve():
    sc = scenarios.get(SB)
    assert (sc.name, sc.steps, sc.tuning.horizon, sc.kin) == (
        "bench_short",
        SHORT_BENCH_STEPS,
        SHORT_BENCH_STEPS,
        "paper-benchmark",
    )
    assert scenarios.get(SL).name == "lv2_short"
    assert "bench_short" not in scenarios.names()  # used by module:factory, never registered


def test_own_scenario_runs_through_montecarlo(tmp_path):
    rc, out, _ = cli(["montecarlo", "--scenario", SB, "--seeds", "8", "--no-plot", "--out", str(tmp_path)])
    assert rc == 0 and "ffdl" in out
    s = load(tmp_path / "montecarlo.json")
    assert (s["config"]["scenario"], s["config"]["steps"], s["config"]["seeds"]) == (
        "bench_short",
        SHORT_BENCH_STEPS,
        8,
    )
    assert (tmp_path / "montecarlo.npz").is_file()
    with np.load(tmp_path / "montecarlo.npz") as z:
        rmse = z["ffdl/metrics/rmse"]
    assert rmse.shape == (1, 8) and np.all(np.isfinite(rmse))


def test_own_scenario_runs_through_reproduce(tmp_path):
    rc, out, _ = cli(["reproduce", SB, "--seeds", "2", "--no-plot", "--out", str(tmp_path)])
    assert rc == 0
    cfg = load(tmp_path / "bench_short.json")["config"]
    assert (cfg["scenario"], cfg["steps"], cfg["seeds"]) == ("bench_short", SHORT_BENCH_STEPS, 2)
    with np.load(tmp_path / "bench_short.npz") as z:
        assert z["ffdl/y"].shape == (2, SHORT_BENCH_STEPS + 1)  # y(0…K)
    for c in ("cfdl", "pfdl", "ffdl"):
        assert c in out


@pytest.mark.slow
def test_own_scenario_runs_through_tune_and_reproduce_with_its_gains(tmp_path):
    d = tmp_path / "tune"
    rc, _, _ = cli(
        ["tune", "--scenario", SB, "--steps", "1", "--seeds", "4", "--test-seeds", "4", "--no-plot", "--out", str(d)]
    )
    assert rc == 0
    g = load(d / "gains.json")
    assert g["scenario"] == "bench_short" and g["controller"] == "ffdl"
    assert set(g["gains"]) == set(short_bench().tuning.gains)
    assert all(math.isfinite(v) for v in g["gains"].values())
    t = load(d / "tune.json")
    assert t["scenario"] == "bench_short" and t["config"]["scenario"]["steps"] == SHORT_BENCH_STEPS
    e = tmp_path / "reproduce"
    rc, _, _ = cli(["reproduce", SB, "--seeds", "2", "--no-plot", "--gains", str(d / "gains.json"), "--out", str(e)])
    assert rc == 0
    cfg = load(e / "bench_short.json")["config"]
    assert (cfg["scenario"], cfg["steps"]) == ("bench_short", SHORT_BENCH_STEPS)
    assert cfg["params"]["ffdl"]["controller.lam"] == pytest.approx(g["gains"]["controller.lam"], rel=1e-6)


@pytest.mark.slow
def test_own_lv2_scenario_runs_through_demo(tmp_path):
    rc, out, _ = cli(["demo", "--scenario", SL, "--seeds", "2", "--trials", "1", "--no-plot", "--out", str(tmp_path)])
    assert rc == 0
    s = load(tmp_path / "lv2.json")
    assert (s["config"]["scenario"], s["config"]["steps"]) == ("lv2_short", SHORT_LV2_STEPS)
    # the demo compares the scenario's default demo controllers (every row stays reachable by --controllers)
    assert set(s["controllers"]) == set(scenarios.get("lv2").options.controllers)


# --------------------------------------------------------------------------- (b) --set on the demo


@pytest.mark.slow
def test_demo_records_a_set_value_and_the_gains_file(tmp_path):
    gains = tmp_path / "gains.json"
    gains.write_text(json.dumps({"scenario": "lv2", "controller": "ieso_ffdl", "gains": {"pitch.controller.lam": 0.7}}))
    out = tmp_path / "out"
    rc, _, _ = cli(
        [
            "demo",
            "--seeds",
            "2",
            "--trials",
            "1",
            "--steps",
            "200",
            "--allow-short",
            "--no-plot",
            "--set",
            "heading.controller.lam=0.5",
            "--gains",
            str(gains),
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    cfg = load(out / "lv2.json")["config"]
    assert "heading.controller.lam=0.5" in cfg["settings"] and "ieso_ffdl:pitch.controller.lam=0.7" in cfg["settings"]
    assert cfg["gains_file"] == str(gains)
    with_lam = [c for c in cfg["params"] if "heading.controller.lam" in default_params("lv2", c)]
    assert set(with_lam) == set(cfg["params"]) - {"pid"}  # the PID has no λ: skipped, not an error
    for c in with_lam:
        assert default_params("lv2", c)["heading.controller.lam"] != 0.5
        assert cfg["params"][c]["heading.controller.lam"] == 0.5
    assert cfg["params"]["pid"] == default_params("lv2", "pid")
    assert cfg["params"]["ieso_ffdl"]["pitch.controller.lam"] == pytest.approx(0.7, rel=1e-6)
    assert cfg["params"]["cfdl"]["pitch.controller.lam"] == default_params("lv2", "cfdl")["pitch.controller.lam"]


@pytest.fixture
def no_lv2_run(monkeypatch):
    """The demo's study raises if it is reached: a refusal must come before any work."""
    import mfacjax.studies.lv2 as L

    def ran(*a, **k):
        raise AssertionError("the study ran before the options were refused")

    monkeypatch.setattr(L, "run_lv2", ran)


@pytest.mark.parametrize("setting, names", [
    ("no.such.path=1", ("no.such.path", "unknown")),
    ("heading.controller.lam=-1", ("heading.controller.lam", "(0, inf)")),
    ("heading.controller.rho.*=1.5", ("heading.controller.rho.*", "(0, 1]")),
    ("heading.controller.lam=nan", ("heading.controller.lam", "finite")),
])
def test_demo_refuses_a_bad_set_before_anything_runs(setting, names, tmp_path, no_lv2_run):
    out = tmp_path / "out"
    err = refused(["demo", "--seeds", "2", "--trials", "1", "--steps", "200", "--set", setting, "--out", str(out)])
    for n in names:
        assert n in err, err
    assert not out.exists()


# --------------------------------------------------------------------------- (c) tune → gains.json → other commands


@pytest.fixture(scope="module")
def bench_tuned(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("tune_bench")
    rc, _, _ = cli(
        [
            "tune",
            "--scenario",
            "benchmark",
            "--method",  # one method: the chain tune -> gains.json -> other commands, not the methods (test_tuning_*)
            "gradient",
            "--steps",
            "1",
            "--seeds",
            "4",
            "--test-seeds",
            "8",
            "--horizon",
            "50",
            "--no-plot",
            "--out",
            str(d),
        ]
    )
    assert rc == 0
    return d / "gains.json"


def _check_recorded(cfg: dict, gains_path: Path, controller: str) -> None:
    g = load(gains_path)
    assert cfg["gains_file"] == str(gains_path)
    params = cfg["params"][controller]
    nominal = default_params("benchmark", controller)
    moved = 0
    for path, value in g["gains"].items():
        assert f"{controller}:{path}={value:g}" in cfg["settings"]
        targets = [p for p in params if p.startswith(path[:-1])] if path.endswith(".*") else [path]
        assert targets
        for t in targets:
            assert params[t] == pytest.approx(value, rel=1e-6), t
            moved += params[t] != pytest.approx(nominal[t], rel=1e-6)
    assert moved, "the tuned gains equal the nominal ones: nothing shows they were applied"


def test_tune_writes_gains_json(bench_tuned):
    g = load(bench_tuned)
    assert g["scenario"] == "benchmark" and g["controller"] == "ffdl"
    assert set(g["gains"]) == set(scenarios.get("benchmark").tuning.gains)


def test_reproduce_runs_with_the_tuned_gains_and_records_them(bench_tuned, tmp_path):
    rc, _, _ = cli(
        [
            "reproduce",
            "scenario2",
            "--gains",
            str(bench_tuned),
            "--seeds",
            "2",
            "--steps",
            "50",
            "--no-plot",
            "--out",
            str(tmp_path),
        ]
    )
    assert rc == 0
    cfg = load(tmp_path / "scenario2.json")["config"]
    _check_recorded(cfg, bench_tuned, "ffdl")
    assert (
        cfg["params"]["cfdl"]["controller.lam"] == default_params("scenario2", "cfdl")["controller.lam"]
    )  # gains of FFDL only


def test_montecarlo_runs_with_the_tuned_gains_and_records_them(bench_tuned, tmp_path):
    rc, _, _ = cli(
        [
            "montecarlo",
            "--scenario",
            "benchmark",
            "--gains",
            str(bench_tuned),
            "--seeds",
            "8",
            "--steps",
            "50",
            "--no-plot",
            "--out",
            str(tmp_path),
        ]
    )
    assert rc == 0
    _check_recorded(load(tmp_path / "montecarlo.json")["config"], bench_tuned, "ffdl")


# --------------------------------------------------------------------------- (d) one version


def test_version_is_the_installed_distributions():
    import mfacjax

    assert mfacjax.__version__ == importlib.metadata.version("mfacjax")


# --------------------------------------------------------------------------- (e) fuzz over the registry

FUZZ_STEPS = 20
FUZZ_SEEDS = 2
KINDS = ("in",) * 6 + ("lo", "hi", "below", "above", "nan", "inf", "-inf")


#: scenarios whose loop takes long to compile (the Lv.2 autopilot: about 8 s of CPU per controller):
#: the default run fuzzes their default controller, the slow run every controller
HEAVY = ("lv2",)


def _combos(every: bool = True) -> list[tuple[str, str]]:
    """(scenario, controller) pairs of the registry: every controller of every scenario, or with
    ``every=False`` only the default controller of the :data:`HEAVY` ones."""
    out = []
    for n in scenarios.names():
        sc = scenarios.get(n)
        out += [(n, c) for c in (sc.controller_names if every or n not in HEAVY else sc.defaults[:1])]
    return out


def _scalar_targets(params) -> list[str]:
    """Dotted tunable paths that name one scalar (``….*`` for a sequence of scalars)."""
    from mfacjax.tuning import paths as P

    out = []
    for p in P.tunable_paths(params):
        node = P.get(params, p)
        name = P.path_name(p)
        if hasattr(node, "dtype") and np.ndim(node) == 0:
            out.append(name)
        elif isinstance(node, (tuple, list)) and node and all(hasattr(x, "dtype") and np.ndim(x) == 0 for x in node):
            out.append(name + ".*")
    return out


def _bounds(params, path: str):
    from mfacjax.constraints import concrete_float
    from mfacjax.tuning import paths as P

    iv = P.constraint(params, path[:-2] if path.endswith(".*") else path)
    return concrete_float(iv.lo), concrete_float(iv.hi), iv.lo_open, iv.hi_open


def _draw(rng: np.random.Generator, params, path: str, kind: str) -> float:
    from mfacjax.tuning import paths as P

    lo, hi, _, _ = _bounds(params, path)
    v0 = float(np.ravel(np.asarray(jax.tree.leaves(P.get(params, path[:-2] if path.endswith(".*") else path))[0]))[0])
    span = 10.0 ** rng.uniform(-3, 1)
    if kind == "lo" and math.isfinite(lo):
        return lo
    if kind == "hi" and math.isfinite(hi):
        return hi
    if kind == "below" and math.isfinite(lo):
        return lo - max(abs(lo), 1.0) * span
    if kind == "above" and math.isfinite(hi):
        return hi + max(abs(hi), 1.0) * span
    if kind in ("nan", "inf", "-inf"):
        return float(kind)
    # in range (also where the drawn bound is infinite)
    if math.isfinite(lo) and math.isfinite(hi):
        return lo + (hi - lo) * rng.uniform(0.01, 0.99)
    scale = max(abs(v0), 1e-3) * 10.0 ** rng.uniform(-2, 2)
    if math.isfinite(lo):
        return lo + scale
    if math.isfinite(hi):
        return hi - scale
    return float(rng.choice([-1.0, 1.0])) * scale


def _admissible(value: float, bounds) -> bool:
    lo, hi, lo_open, hi_open = bounds
    if not math.isfinite(value):
        return False
    above = value > lo or (value == lo and not lo_open)
    below = value < hi or (value == hi and not hi_open)
    return above and below


def fuzz(n_configs: int, seed: int = 0, combos: list[tuple[str, str]] | None = None) -> dict[str, int]:
    """Run ``n_configs`` random configurations spread evenly over ``combos`` (default: every
    scenario × every controller); returns the counts by outcome."""
    from mfacjax.base import statuses_of
    from mfacjax.sim import seed_keys, simulate
    from mfacjax.sim import montecarlo as MC
    from mfacjax.sim.result import NEVER
    from mfacjax.studies.settings import set_value

    combos = _combos() if combos is None else combos
    rng = np.random.default_rng(seed)
    keys = seed_keys(seed, FUZZ_SEEDS)
    counts = {"refused": 0, "ran": 0, "runs_ok": 0, "runs_flagged": 0}
    per = [n_configs // len(combos) + (i < n_configs % len(combos)) for i in range(len(combos))]
    for (name, ctrl), n in zip(combos, per):
        sc = scenarios.get(name)
        loop, nominal, xs = sc.build(ctrl, steps=FUZZ_STEPS, dtype="float32")
        targets = _scalar_targets(nominal)
        # the statuses the loop declares (its guard's)
        declared = {0} | {int(s) for s in statuses_of(loop)}
        compiled = MC._simulate._cache_size()
        for _ in range(n):
            params, expect_ok, done = nominal, True, []
            for path in rng.choice(targets, size=min(len(targets), int(rng.integers(1, 4))), replace=False):
                kind = KINDS[rng.integers(len(KINDS))]
                value = _draw(rng, nominal, path, kind)
                expect_ok &= _admissible(value, _bounds(nominal, path))
                done.append((str(path), value))
                try:
                    params = set_value(params, path, value)
                except ValueError as exc:
                    assert not _admissible(value, _bounds(nominal, path)), (
                        f"{name}/{ctrl}: {path}={value!r} refused: {exc}"
                    )
                    assert path in str(exc), f"{name}/{ctrl}: the refusal of {path}={value!r} does not name it: {exc}"
                    params = None
                    break
                assert _admissible(value, _bounds(nominal, path)), (
                    f"{name}/{ctrl}: {path}={value!r} accepted, outside {_bounds(nominal, path)}"
                )
            if params is not None and sc.check is not None:
                try:
                    sc.check(params)
                except ValueError as exc:
                    fields = {p.removesuffix(".*").split(".")[-1] for p, _ in done}
                    assert any(f in str(exc) for f in fields), f"{name}/{ctrl}: the refusal names none of {done}: {exc}"
                    params = None
            if params is None:
                counts["refused"] += 1
                continue
            assert expect_ok
            r = jax.device_get(simulate(loop, params, keys, xs))
            status = np.asarray(r.status)
            assert set(status.tolist()) <= declared, f"{name}/{ctrl}: status {status} not declared {sorted(declared)}"
            ok = status == 0
            k_fail = np.asarray(r.k_fail)
            assert np.all(k_fail[ok] == NEVER) and np.all(k_fail[~ok] <= FUZZ_STEPS), (
                f"{name}/{ctrl}: k_fail {k_fail} with status {status}"
            )
            for k, v in r.metrics.items():
                v = np.asarray(v)
                assert np.all(np.isfinite(v[ok])), f"{name}/{ctrl}: metric {k} = {v} with status {status} (set {done})"
            # a run reported valid did not blow up unseen: its final state is finite too
            for kp, leaf in jax.tree_util.tree_flatten_with_path(r.final)[0]:
                leaf = np.asarray(leaf)
                if np.issubdtype(leaf.dtype, np.floating):
                    assert np.all(np.isfinite(leaf[ok])), (
                        f"{name}/{ctrl}: final state {jax.tree_util.keystr(kp)} non-finite with status {status} (set "
                        f"{done})"
                    )
            counts["ran"] += 1
            counts["runs_ok"] += int(ok.sum())
            counts["runs_flagged"] += int((~ok).sum())
        # values are traced: one compilation per loop, whatever the values
        assert MC._simulate._cache_size() - compiled <= 1, f"{name}/{ctrl}: recompiled for new parameter values"
    return counts


@pytest.mark.parametrize("n_configs, every", [(200, False), pytest.param(1000, True, marks=pytest.mark.slow)])
def test_fuzz_over_the_registry_refuses_by_name_or_flags_every_failure(n_configs, every):
    combos = _combos(every)
    assert (
        {n for n, _ in combos}
        == set(scenarios.names())
        >= {"scenario1", "scenario2", "observer", "benchmark", "mimo", "lv2"}
    )
    counts = fuzz(n_configs, seed=n_configs, combos=combos)
    assert counts["refused"] + counts["ran"] == n_configs
    # the draw exercises both outcomes and both kinds of run
    assert counts["refused"] > n_configs // 10 and counts["ran"] > n_configs // 10, counts
    assert counts["runs_ok"] > 0 and counts["runs_flagged"] > 0, counts


def test_study_options_are_typed_with_one_default_and_refuse_by_field():
    """Each study kind has one options type (mfacjax.scenarios.options) with its defaults; a bad
    value is refused at construction, naming the field and its range; a scenario carries its kind's."""
    from mfacjax.scenarios import MimoOptions, MissionOptions, SisoOptions, TrialsOptions, options_of

    assert isinstance(scenarios.get("observer").options, TrialsOptions) and isinstance(
        scenarios.get("mimo").options, MimoOptions
    )
    assert isinstance(scenarios.get("scenario1").options, SisoOptions) and isinstance(
        scenarios.get("lv2").options, MissionOptions
    )
    assert (MissionOptions().seeds, MissionOptions().trials, TrialsOptions().trials) == (32, 3, 10)
    for make, message in ((lambda: MissionOptions(seeds=0), "seeds must be an integer >= 1, got 0"),
                          (lambda: TrialsOptions(q_window=0), "q_window must be an integer >= 1"),
                          (lambda: SisoOptions(y_bound=-1.0), "y_bound must be a finite number > 0"),
                          (lambda: MimoOptions(noise_std=float("nan")), "noise_std must be a finite number >= 0")):
        with pytest.raises(ValueError, match=message):
            make()
    bare = scenarios.get("scenario1").replace(options=None)
    assert options_of(bare, SisoOptions) == SisoOptions()  # a scenario without options: the kind's defaults
    with pytest.raises(ValueError, match="options must be MimoOptions, got SisoOptions"):
        options_of(scenarios.get("scenario1"), MimoOptions)
