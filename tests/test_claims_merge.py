"""``mfacjax claims --merge``: a study run part by part (``--only``), combined into the study one run
of every part gives — the same rows, the primary rows Holm-adjusted over every part's primary rows —
and refused when the runs are not one study."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from mfacjax.cli import main
from mfacjax.studies import claims as C
from mfacjax.studies.claims.core import QUICK

#: per row: the mean of its per-seed differences. A's p is small enough to be supported alone, not
#: after Holm over the three primary rows (B and D are nulls); C is a secondary row of B.
MEANS = {"A": -0.2, "B": -0.02, "C": -0.5, "D": 0.01}


def _spec(id_, role="primary", of=None):
    return C.ClaimSpec(id_, f"claim {id_}", "fake", "m", "negative", 0.1, role=role, of=of)


def _experiment(name, specs):
    def run(ctx):
        n = ctx.sizes.held_out
        out = []
        for s in specs:
            d = MEANS[s.id] + _noise(s.id, n)
            out.append(C.Outcome(s, d, np.zeros_like(d), arrays={"d": d}))
        return out

    return C.Experiment(name, tuple(specs), run)


def _noise(id_, n):
    """Zero-mean noise of a fixed standard deviation (0.2), so A's p is fixed by design."""
    z = np.random.default_rng(ord(id_)).normal(0, 1, n)
    z = (z - z.mean()) / z.std(ddof=1)
    return 0.2 * z


@pytest.fixture
def fake_study(monkeypatch):
    """Two parts: ``p1`` (primary A) and ``p2`` (primary B with its secondary C, primary D)."""
    exps = (_experiment("p1", [_spec("A")]),
            _experiment("p2", [_spec("B"), _spec("C", "secondary", "B"), _spec("D")]))
    monkeypatch.setattr(C, "EXPERIMENTS", exps)
    monkeypatch.setattr(C, "SPECS", tuple(s for e in exps for s in e.specs))
    monkeypatch.setattr(C, "PARTS", tuple(e.name for e in exps))
    return exps


def _save(result, path):
    result.save(path)
    return path


KEEP = ("id", "role", "effect", "ci95", "n_seeds", "verdict", "referee", "verdict_vs_zero")


def test_merged_parts_equal_one_run_of_every_part(fake_study, tmp_path):
    whole = C.run_claims(QUICK, parts=("p1", "p2"), tune=False)
    d1 = _save(C.run_claims(QUICK, parts=("p1",), tune=False), tmp_path / "p1")
    d2 = _save(C.run_claims(QUICK, parts=("p2",), tune=False), tmp_path / "p2")
    alone = json.loads((d1 / "claims.json").read_text())["claims"][0]
    merged = C.merge_claims([d1, d2])
    w = {c["id"]: c for c in json.loads(json.dumps(whole.summary))["claims"]}
    m = {c["id"]: c for c in json.loads(json.dumps(merged.summary))["claims"]}
    assert list(m) == ["A", "B", "C", "D"]
    for i in m:
        assert {k: m[i][k] for k in KEEP} == {k: w[i][k] for k in KEEP}, i
    # Holm was redone over every part: A alone (one primary row) is supported, in the study it is not
    assert alone["verdict"] == "supported" and m["A"]["verdict"] == w["A"]["verdict"] == "inconclusive"
    assert m["A"]["referee"]["holm"]["family"] == ["A", "B", "D"]
    s = merged.summary
    assert s["config"]["parts"] == ["p1", "p2"] and [r["parts"] for r in s["merged_from"]] == [["p1"], ["p2"]]
    assert sorted(merged.arrays) == ["A/d", "B/d", "C/d", "D/d"]
    np.testing.assert_array_equal(merged.arrays["B/d"], whole.arrays["B/d"])


def test_merge_refuses_runs_that_are_not_one_study(fake_study, tmp_path):
    d1 = _save(C.run_claims(QUICK, parts=("p1",), tune=False), tmp_path / "p1")
    d2 = _save(C.run_claims(QUICK, parts=("p2",), tune=False), tmp_path / "p2")
    other_seed = _save(C.run_claims(QUICK, seed=3, parts=("p2",), tune=False), tmp_path / "seed3")
    other_size = _save(C.run_claims(dataclasses.replace(QUICK, held_out=12), parts=("p2",), tune=False),
                       tmp_path / "size")
    twice = _save(C.run_claims(QUICK, parts=("p1", "p2"), tune=False), tmp_path / "both")
    with pytest.raises(ValueError, match=r"config\.seeds differs"):
        C.merge_claims([d1, other_seed])
    with pytest.raises(ValueError, match=r"config\.sizes differs"):
        C.merge_claims([d1, other_size])
    with pytest.raises(ValueError, match="part 'p1' ran in .* too"):
        C.merge_claims([d1, twice])
    with pytest.raises(ValueError, match="no claims.json"):
        C.merge_claims([d1, tmp_path / "nowhere"])
    with pytest.raises(ValueError, match="at least two"):
        C.merge_claims([d1])
    raw = json.loads((d2 / "claims.json").read_text())
    raw["versions"]["jax"] = "0.0.0"
    (tmp_path / "v").mkdir()
    (tmp_path / "v" / "claims.json").write_text(json.dumps(raw))
    with pytest.raises(ValueError, match="versions differ"):
        C.merge_claims([d1, tmp_path / "v"])


def test_cli_merge_writes_the_study_and_its_table(fake_study, tmp_path, capsys):
    for p in ("p1", "p2"):
        assert main(["claims", "--only", p, "--no-tune", "--quick", "--no-plot", "--out", str(tmp_path / p)]) == 0
    capsys.readouterr()
    out = tmp_path / "all"
    assert main(["claims", "--merge", str(tmp_path / "p1"), "--merge", str(tmp_path / "p2"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "merged 2 runs (p1, p2)" in printed
    s = json.loads((out / "claims.json").read_text())
    assert [c["id"] for c in s["claims"]] == ["A", "B", "C", "D"] and "--merge" in s["command"]
    assert (out / "claims.md").read_text().count("\n| ") >= 4 and (out / "claims.npz").is_file()
    with pytest.raises(SystemExit) as e:
        main(["claims", "--merge", str(tmp_path / "p1"), "--merge", str(tmp_path / "p1"), "--out", str(out)])
    assert e.value.code == 2 and "ran in" in capsys.readouterr().err


def test_merge_derives_the_verdict_over_the_paths_again_by_this_codes_rule():
    """A row recorded by the former rule (every path supported, the t-interval over the three path
    effects inside delta: then ``path-dependent``) reads ``inconclusive`` once merged, and says so."""
    from mfacjax.studies.claims import merge
    from mfacjax.studies.claims.records import ClaimRecord, to_json

    rng = np.random.default_rng(0)
    outs = []
    for name, m in (("lv2", -0.3), ("survey", -0.5), ("long", -2.0)):
        d = m + 0.01 * rng.standard_normal(16)
        o = C.Outcome(_spec("A"), d, np.zeros_like(d))
        o.path = name
        outs.append(o)
    outs[0].other_paths = outs[1:]
    rec = outs[0].record()
    assert [r.verdict for r in rec.paths.per_path] == ["supported"] * 3 and rec.verdict == "inconclusive"
    old = json.loads(json.dumps(to_json(rec)))
    old["verdict"] = old["referee"]["verdict_alone"] = old["paths"]["verdict"] = "path-dependent"
    back = merge._typed(ClaimRecord.read(old))
    assert back.verdict == back.referee.verdict_alone == back.paths["verdict"] == "inconclusive"
    assert "the run recorded path-dependent" in back.notes[-1]
    same = merge._typed(ClaimRecord.read(json.loads(json.dumps(to_json(rec)))))
    assert same.verdict == "inconclusive" and same.notes == rec.notes
