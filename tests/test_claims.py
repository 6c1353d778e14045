"""``mfacjax claims``: the schema of claims.json with every claim present, the verdict of each
record from its own interval, disjoint seed sets, the table printer; the whole study at test
size in the slow set."""

from __future__ import annotations

import contextlib
import io
import json
import math

import numpy as np
import pytest

from mfacjax import stats
from mfacjax.cli import main
from mfacjax.studies import claims as CL

KEYS = ("id", "role", "of", "statement", "experiment", "metric", "band", "delta", "effect", "ci95", "n_seeds",
        "verdict", "referee", "verdict_vs_zero")


def _cli(*argv: str) -> str:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(list(argv)) == 0
    return buf.getvalue()


def check_schema(summary: dict) -> None:
    assert {"claims", "config", "command", "versions", "wall_s", "verdict_rule", "definitions"} <= set(summary)
    assert list(summary["definitions"]) == list(CL.ClaimRecord._fields)  # every field of a claim's record defined
    ids = [c["id"] for c in summary["claims"]]
    assert ids == [s.id for s in CL.SPECS]
    assert {i[:2] for i in ids} == {f"C{n}" for n in range(1, 7)}
    family = [c["id"] for c in summary["claims"] if c["role"] == "primary" and c["n_seeds"] >= 2 and not c["error"]]
    for c in summary["claims"]:
        assert set(KEYS) <= set(c), c["id"]
        assert c["verdict"] in CL.VERDICTS
        assert c["role"] in CL.ROLES and c["delta"] > 0  # declared with the spec, before the run
        assert (c["role"] == "primary") is (c["of"] is None)
        lo, hi = c["ci95"]
        if c["n_seeds"] >= 2:
            assert math.isfinite(lo) and math.isfinite(hi) and lo <= c["effect"] <= hi
            assert c["verdict_vs_zero"] == stats.verdict((lo, hi), c["claimed_sign"])
        else:
            assert c["verdict"] in ("inconclusive", "error") and c["notes"]
        ref = c["referee"]
        if c["id"] in family:  # the verdict read from the Holm-adjusted p-values over the primary rows that ran
            h = ref["holm"]
            assert h["family"] == family
            want = ("supported" if h["p_claimed"] < h["alpha"] else "contradicted" if h["p_opposite"] < h["alpha"]
                    else "equivalent" if h["p_equivalent"] < h["alpha"] else "inconclusive")
            assert c["verdict"] == want, c["id"]
        elif c["verdict"] != "error":  # secondary and control rows: refereed alone
            assert ref["holm"] is None and c["verdict"] == ref["verdict_alone"], c["id"]
        assert (c["verdict"] == "error") is (c["id"] in summary["errors"]) is (c["error"] is not None)


@pytest.fixture(scope="module")
def c1_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("claims")
    text = _cli("claims", "--quick", "--only", "c1", "--seeds", "4", "--no-plot", "--out", str(out))
    return out, text


def test_claims_writes_the_schema_with_every_claim(c1_run):
    out, text = c1_run
    summary = json.loads((out / "claims.json").read_text())
    check_schema(summary)
    c1 = {c["id"]: c for c in summary["claims"] if c["id"].startswith("C1")}
    for c in c1.values():
        assert c["n_seeds"] == 4
        assert c["tuning"]["ffdl"]["chosen"] in c["tuning"]["ffdl"]["candidates"]
        t = c["tuning"]["ffdl"]
        assert t["methods"] == list(CL.QUICK.methods)
        assert t["budget"] == {"kind": "wall_clock", "budget_s_per_method": CL.QUICK.budget_s,
                               "max_iterations_per_method": CL.QUICK.budget}
        for m in CL.QUICK.methods:  # what each method spent, recorded
            r = t["candidates"][m]
            assert 1 <= r["iterations"] <= r["iteration_cap"] == CL.QUICK.budget
            assert r["budget_overrun"] is (r["wall_s"] > 1.5 * CL.QUICK.budget_s)
    assert summary["errors"] == []
    # C1c: the gap at every SNR of the sweep, the noise sigma rising as the SNR falls, 90 dB against no noise
    sweep = c1["C1c"]["arms"]
    names = [CL.benchmark.snr_name(x) for x in CL.benchmark.SNR_SWEEP_DB]
    assert list(sweep["noise_std"]) == names and sweep["noise_std"]["no noise"] == 0.0
    assert np.all(np.diff(list(sweep["noise_std"].values())) > 0)
    assert set(sweep["gaps"]) == {"cfdl", "pfdl"} and list(sweep["gaps"]["cfdl"]) == names
    g = sweep["gaps"]["cfdl"]
    assert c1["C1c"]["effect"] == pytest.approx(g["90 dB"]["gap_minus_gap_no_noise"]["effect"])
    assert g["20 dB"]["gap"]["effect"] != g["no noise"]["gap"]["effect"]
    assert summary["config"]["sizes"]["held_out"] == 4
    assert "C1a" in text and "supported" in text and "primary" in text and "C1c" in text
    assert (out / "claims.md").read_text().startswith("| claim |")
    # the printer reads the file back; Markdown on request
    assert _cli("claims", "--table", str(out / "claims.json")).splitlines()[0].startswith("claim")
    assert "| C6 |" in _cli("claims", "--table", str(out / "claims.json"), "--markdown")
    # the claims of the parts not run read "not run" in the table, not the rule's "inconclusive"
    c6 = next(ln for ln in text.splitlines() if ln.startswith("C6 "))
    assert c6.split()[-1] == "run" and c6.rstrip().endswith("not run") and c6.split()[-2] == "not"


def test_seed_sets_are_disjoint():
    s = CL.SeedSets(0, CL.Sizes(train=8, validation=8, held_out=8))
    import jax

    sets = [np.asarray(jax.random.key_data(k())).reshape(8, -1) for k in (s.train, s.validation, s.held_out)]
    rows = {tuple(r) for x in sets for r in x}
    assert len(rows) == 24


def test_claims_refuses_bad_options(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["claims", "--only", "nothing", "--out", str(tmp_path)])
    assert "--only" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["claims", "--table", str(tmp_path / "missing.json")])


@pytest.mark.slow
def test_every_experiment_at_test_size(tmp_path):
    sizes = CL.Sizes(
        train=2,
        validation=2,
        held_out=3,
        trials=2,
        budget=1,
        budget_s=1.0,
        methods=("random",),
        tune_horizon=200,
        learning_arms=("ieso_ffdl/ieso", "pid/ilc"),
    )
    res = CL.run_claims(sizes, tune=False)  # the tuning step is covered by the C1 test above
    paths = res.save(tmp_path)
    check_schema(res.summary)
    ran = [c for c in res.summary["claims"] if c["n_seeds"] >= 2]
    assert {c["id"] for c in ran} == {s.id for s in CL.SPECS}  # every experiment ran: no part missing or raising
    for c in ran:
        assert f"claim_{c['id']}" in paths


@pytest.mark.slow  # ~20 s idle (one controller compiled), ~60 s under load
def test_demo_records_pg_motion_and_prints_fixed_gain(tmp_path):
    """lv2.json records pg_motion per controller (max over seeds); the fixed-gain label follows it
    (PG moved < 2 %) in the record, the printed list and the table, and PID (no data model) is
    fixed-gain by construction."""
    text = _cli(
        "demo",
        "--controllers",
        "ieso_ffdl,pid",
        "--seeds",
        "2",
        "--trials",
        "1",
        "--steps",
        "200",
        "--no-plot",
        "--out",
        str(tmp_path),
    )
    rows = json.loads((tmp_path / "lv2.json").read_text())["controllers"]
    c = rows["ieso_ffdl"]
    assert c["pg_motion"] >= 0.0 and c["fixed_gain"] is (c["pg_motion"] < 0.02)
    assert ("IESO-FFDL-MFAC (PG moved" in text) is c["fixed_gain"]
    assert ("IESO-FFDL-MFAC (fixed-gain)" in text) is c["fixed_gain"]
    assert rows["pid"]["fixed_gain"] is True and "PID (no data model)" in text and "PID (fixed-gain)" in text


# ----------------------------------------------------------------------------- unit checks of the protocol
def test_an_experiment_that_raises_is_an_error_and_exits_non_zero(tmp_path, monkeypatch):
    def boom(*args, **kw):
        raise RuntimeError("boom in the benchmark")

    monkeypatch.setattr(CL.benchmark, "scheme_run", boom)
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["claims", "--only", "c1", "--no-plot", "--out", str(tmp_path)]) == 1
    summary = json.loads((tmp_path / "claims.json").read_text())  # written before the exit status
    check_schema(summary)
    by = {c["id"]: c for c in summary["claims"]}
    assert summary["errors"] == ["C1a", "C1b", "C1c"]
    for i in ("C1a", "C1b", "C1c"):
        assert by[i]["verdict"] == "error" and by[i]["error"] == "RuntimeError: boom in the benchmark"
    assert by["C6"]["verdict"] == "inconclusive" and by["C6"]["error"] is None  # left out by --only, not an error
    assert "error: the experiment raised RuntimeError" in CL.table(summary)


def test_auv_tuning_is_budgeted_in_iterations_and_scored_by_the_claims_validity(monkeypatch):
    from mfacjax.base import Status
    from mfacjax.studies import tune
    from mfacjax.studies.claims import auv, fair

    seen = {}

    def fake_fair_gains(sc, ctrl, seeds, **kw):
        seen.update(kw)
        return {}, {}

    monkeypatch.setattr(auv, "fair_gains", fake_fair_gains)
    sc = auv.sharp_scenario()
    ctx = CL.Context(CL.SeedSets(0, CL.QUICK))
    auv.tuned(ctx, sc, "cfdl")
    assert seen == {"iterations": CL.QUICK.auv_iterations}
    seen.clear()
    auv.tuned(ctx, sc, "cfdl")  # once per run: the context's cache
    assert seen == {} and len(ctx.cache) == 1

    class Stop(Exception):
        pass

    def fake_problem(scenario, **kw):
        seen["ok_status"] = tuple(scenario.tuning.ok_status)
        raise Stop

    monkeypatch.setattr(tune, "problem", fake_problem)
    assert (
        int(Status.NOT_COMPLETED) in sc.tuning.ok_status
    )  # the scenario's own tuning counts an unfinished mission valid
    with pytest.raises(Stop):
        fair.fair_gains(sc, "cfdl", CL.SeedSets(0, CL.QUICK))
    assert seen["ok_status"] == CL.VALID_STATUSES == (int(Status.OK),)  # the claims' tuning does not
    assert CL.core.valid(np.array([0, int(Status.NOT_COMPLETED), int(Status.LEFT_CORRIDOR)])).tolist() == [
        True,
        False,
        False,
    ]


def test_ieso_with_the_current_redrawn_redraws_it():
    from mfacjax.studies.claims import learning

    from mfacjax.studies.claims.experiment import feasible_scenario

    sc = feasible_scenario()
    _, params, xs = sc.build("ieso_ffdl", steps=20, dtype="float32")
    params = dict(params, sea=params["sea"]._replace(current_direction=np.float32(1.25)))
    for keep in (True, False):
        arm = CL.LearningArm("ieso_ffdl", "ieso", redrawn=not keep).check(sc)
        ln = learning.learner_of(arm, sc)
        p, _ = ln.apply(ln.init(params, xs), params, xs)
        d = float(p["sea"].current_direction)
        assert (d == 1.25) if keep else math.isnan(d)  # NaN: the trial draws the direction from its own key


def test_training_keys_are_those_of_each_tuning_iteration():
    from mfacjax.tuning import train_keys

    import jax

    s = CL.SeedSets(3, CL.Sizes(train=4))
    data = jax.random.key_data
    assert np.array_equal(data(s.train(2)), data(train_keys(3, 2, 4)))
    assert not np.array_equal(data(s.train(2)), data(s.train(0)))
    assert "iteration t" in s.record().keys.train


def test_quick_help_states_the_quick_sizes():
    import argparse

    from mfacjax.cli import claims as cli

    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    text = " ".join(p.format_help().split())
    q = CL.QUICK
    assert f"{q.budget_s:g} s and at most {q.budget} iterations each" in text
    assert f"on the AUV {q.auv_iterations} iteration each" in text


# ----------------------------------------------------------------------------- the one registry
def test_every_list_of_the_study_is_derived_from_the_registry():
    import argparse

    from mfacjax.cli import claims as cli

    assert CL.PARTS == tuple(e.name for e in CL.EXPERIMENTS)
    assert CL.SPECS == tuple(s for e in CL.EXPERIMENTS for s in e.specs)
    ids = [s.id for s in CL.SPECS]
    assert len(ids) == len(set(ids)) and len(CL.PARTS) == len(set(CL.PARTS))  # every id and part unique
    # the CLI's --only accepts exactly the experiments' names, and its help lists each with its claims
    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    for e in CL.EXPERIMENTS:
        assert p.parse_args(["--only", e.name]).only == (e.name,)
    assert p.parse_args(["--only", ",".join(CL.PARTS)]).only == CL.PARTS
    help_ = " ".join(p.format_help().split())
    for e in CL.EXPERIMENTS:
        assert f"{e.name} ({', '.join(s.id for s in e.specs)})" in help_
    # the registry table of docs/claims.md is the one the registry writes
    from pathlib import Path

    docs = (Path(__file__).resolve().parents[1] / "docs" / "claims.md").read_text()
    assert CL.registry_table() in docs
    for s in CL.SPECS:
        assert f"| {s.id} |" in CL.registry_table()


def test_an_experiment_must_return_its_own_claims():
    spec = CL.SPECS[0]
    e = CL.Experiment("fake", (spec,), lambda ctx: [CL.Outcome(CL.SPECS[1], np.zeros(2), None)])
    with pytest.raises(ValueError, match="must return the outcomes of \\['C1a'\\]"):
        e.outcomes(CL.Context(CL.SeedSets(0, CL.QUICK)))
    with pytest.raises(ValueError, match="Experiment name"):
        CL.Experiment("not a name", (spec,), lambda ctx: [])
    with pytest.raises(ValueError, match="parts must be among"):
        CL.run_claims(CL.QUICK, parts=("nothing",))


def test_the_json_and_the_arrays_come_from_the_records():
    from mfacjax.studies.claims import records as R
    from mfacjax.studies.claims.benchmark import SchemeArm, SchemeRun

    runs = {"ffdl": SchemeRun(np.ones(3), np.ones(3, bool), np.zeros((3, 5)))}
    arr = R.arrays_of("C1a", runs)
    assert set(arr) == {"C1a/ffdl/rmse", "C1a/ffdl/valid", "C1a/ffdl/abs_e"} and arr["C1a/ffdl/abs_e"].shape == (3, 5)
    assert R.to_json({"ffdl": SchemeArm("FFDL", 0, 0.5)}) == {"ffdl": {"label": "FFDL", "failed": 0, "rmse_mean": 0.5}}
    o = CL.Outcome(CL.SPECS[0], np.array([1.0, 2.0, 3.0]), np.zeros(3), arms={"ffdl": SchemeArm("FFDL", 0, 0.5)})
    rec = R.to_json(o.record())
    assert list(rec) == list(CL.ClaimRecord._fields) and rec["effect"] == pytest.approx(2.0)
    assert CL.ClaimRecord.read(rec).ci95 == rec["ci95"]


# ----------------------------------------------------------------------------- the refereed rule in the table
def _spec(id_, role="primary", of=None, delta=0.1, direction="negative"):
    return CL.ClaimSpec(id_, f"statement {id_}", "test", "metric [m]", direction, delta, role=role, of=of)


def test_rows_carry_their_role_and_delta_and_holm_runs_over_the_primary_rows_only():
    rng = np.random.default_rng(1)
    n = 40
    # a null inside the margin: the rule can say "no effect" (C3's form: 0.000 [-0.004, +0.004] against delta 0.045)
    null = CL.Outcome(_spec("C3", delta=0.045), 2.23 + rng.normal(0, 0.01, n), np.full(n, 2.23))
    # an effect whose one-sided p against delta lies between 0.05/3 and 0.05: supported alone, not after Holm
    x = rng.normal(0, 1, n)
    d = -0.2 + (x - x.mean()) / x.std(ddof=1) * (0.1 / 1.95) * np.sqrt(n)  # mean -0.2: t = 1.95 beyond delta 0.1
    weak = CL.Outcome(_spec("C5"), d, np.zeros(n))
    strong = CL.Outcome(_spec("C1a"), -1.0 + rng.normal(0, 0.01, n), np.zeros(n))
    second = CL.Outcome(_spec("C5-x", role="secondary", of="C5"), d, np.zeros(n))
    alone = weak.refereed()
    assert alone.verdict == "supported" and 0.05 / 3 < alone.p_claimed < 0.05, alone
    recs = CL.referee_study([o.record() for o in (strong, null, weak, second)])
    by = {r.id: r for r in recs}
    assert by["C3"].verdict == "equivalent" and by["C1a"].verdict == "supported"
    assert by["C5"].verdict == "inconclusive"  # Holm over the three primary rows
    assert by["C5-x"].verdict == "supported" and by["C5-x"].referee.holm is None  # a secondary row: alone
    assert by["C5"].referee.holm.family == ("C1a", "C3", "C5")
    assert by["C5"].referee.verdict_alone == "supported"
    assert [(r.role, r.delta) for r in recs] == [("primary", 0.1), ("primary", 0.045), ("primary", 0.1),
                                                 ("secondary", 0.1)]
    summary = R_json(recs)
    text = CL.table(summary)
    assert "equivalent" in text and "secondary" in text
    row = next(r for r in CL.rows(summary) if r[0] == "C3")
    assert row[1] == "primary" and row[6] == "0.045" and row[-1] == "equivalent"
    md = CL.markdown_table(summary)
    assert "| C5-x | secondary |" in md and "| δ |" in md


def R_json(recs):
    from mfacjax.studies.claims.records import Summary, to_json

    return to_json(Summary(tuple(recs), CL.VERDICT_RULE, None, (), None, None, 0.0))


def test_every_row_declares_its_delta_and_role_in_the_docs():
    from pathlib import Path

    docs = (Path(__file__).resolve().parents[1] / "docs" / "claims.md").read_text()
    assert CL.declared_table() in docs  # the table "declared before the run" is the registry's
    ids = {s.id for s in CL.SPECS}
    for s in CL.SPECS:
        assert s.role in CL.ROLES and s.delta > 0
        assert (s.of in ids and s.role != "primary") or (s.of is None and s.role == "primary"), s.id
    assert {"C2a-control", "C4b", "C6-observer", "C1c", "C2b-k1"} <= ids
    assert next(s for s in CL.SPECS if s.id == "C2a-control").role == "control"
    with pytest.raises(ValueError, match="delta"):
        _spec("X", delta=0.0)
    with pytest.raises(ValueError, match="names its primary row"):
        _spec("X", role="secondary")
