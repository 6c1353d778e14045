"""``mfacjax claims --draws N`` (rule R15, docs/claims.md "Tuning draws"): a tuned row repeated over N
independent tuning draws, measured on the same held-out keys, refereed over the draws by
:func:`mfacjax.stats.over_draws` (pooled verdict, ``draw-dependent`` when the draws disagree) and its
pooled p-values carried into Holm over the primary rows."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
from typing import Any, NamedTuple

import numpy as np
import pytest

from mfacjax import stats
from mfacjax.cli import main
from mfacjax.studies import claims as CL
from mfacjax.studies.claims.core import FULL, QUICK, SeedSets, draw_seed
from mfacjax.studies.claims.experiment import Context, Experiment


class FakeTuning(NamedTuple):
    """A tuned arm's record as the draws read it (a tuning step: it has candidates)."""

    tuning_seed: int
    chosen: str = "random"
    candidates: dict = {}
    warnings: tuple = ()


def _spec(id_="C1a", role="primary", of=None, delta=0.1):
    return CL.ClaimSpec(id_, "s", "e", "m", "negative", delta, role=role, of=of)


def _draws(means, n=24, spread=0.05, seed=0):
    rng = np.random.default_rng(seed)
    return [m + rng.normal(0, spread, n) for m in means]


def _outcome(spec, diffs, tuned=True):
    outs = [CL.Outcome(spec, d, np.zeros_like(d), tuning={"ffdl": FakeTuning(draw_seed(0, j))} if tuned else {})
            for j, d in enumerate(diffs)]
    outs[0].other_draws = outs[1:]
    return outs[0]


@pytest.mark.parametrize("means", [(-0.5, -0.45), (-0.5, -0.4, -0.6), (-0.3, -0.5, -0.4, -0.45),
                                   (-0.5, -0.45, -0.55, -0.5, -0.6)])
def test_a_row_over_two_to_five_draws_is_refereed_by_over_draws(means):
    diffs = _draws(means)
    want = stats.over_draws(diffs, 0.1, "negative")
    rec = _outcome(_spec(), diffs).record()
    d = rec.draws
    assert d.n == len(means) and d.pooled.n_draws == len(means)
    assert d.tuning_seeds == tuple(draw_seed(0, j) for j in range(len(means)))
    assert len(set(d.tuning_seeds)) == len(means)
    p = want.pooled
    assert d.pooled.effect == pytest.approx(p.effect) and d.pooled.ci95 == pytest.approx((p.lo, p.hi))
    assert (d.pooled.p_claimed, d.pooled.p_opposite, d.pooled.p_equivalent) == pytest.approx(
        (p.p_claimed, p.p_opposite, p.p_equivalent))
    assert [r.effect for r in d.per_draw] == pytest.approx([r.effect for r in want.per_draw])
    assert [r.verdict for r in d.per_draw] == [r.verdict for r in want.per_draw]
    assert [r.within_se for r in d.per_draw] == pytest.approx(list(want.within_se))
    assert d.agreement == want.agreement and d.verdict == want.verdict
    # the row's own effect, interval and p-values are the pooled ones (over the draw means, not over seeds)
    assert rec.effect == pytest.approx(p.effect) and rec.ci95 == pytest.approx((p.lo, p.hi))
    assert rec.referee.p_claimed == pytest.approx(p.p_claimed)
    assert rec.verdict == want.verdict and rec.verdict_vs_zero == stats.verdict((p.lo, p.hi), "negative")
    assert rec.n_seeds == len(diffs[0])


def test_draws_that_disagree_read_draw_dependent_even_after_holm():
    # three draws clearly supported, two clearly contradicted: the pooled interval straddles, agreement < 80 %
    diffs = _draws((-0.5, -0.5, -0.5, 0.5, 0.5), spread=0.01)
    o = _outcome(_spec(), diffs)
    want = stats.over_draws(diffs, 0.1, "negative")
    assert want.verdict == "draw-dependent"
    rec = o.record()
    assert rec.verdict == "draw-dependent" and rec.draws.verdict == "draw-dependent"
    assert [r.verdict for r in rec.draws.per_draw] == ["supported"] * 3 + ["contradicted"] * 2
    strong = _outcome(_spec("C3"), _draws((-1.0, -1.1, -0.9), spread=0.01))
    recs = {r.id: r for r in CL.referee_study([rec, strong.record()])}
    assert recs["C1a"].verdict == "draw-dependent" and recs["C1a"].referee.holm is not None
    assert recs["C3"].verdict == "supported"
    table = CL.table(json.loads(json.dumps(_summary(list(recs.values())))))
    assert "draw-dependent" in table and "draws" in table.splitlines()[0]


def test_holm_over_the_primary_rows_uses_the_pooled_p_values():
    a = _outcome(_spec("C1a"), _draws((-0.3, -0.2, -0.25), spread=0.05, seed=1))
    b = _outcome(_spec("C3"), _draws((-0.4, -0.1, -0.3, -0.2), spread=0.05, seed=2))
    c = CL.Outcome(_spec("C5"), -0.3 + np.random.default_rng(3).normal(0, 0.2, 30), np.zeros(30))  # one draw
    recs = CL.referee_study([a.record(), b.record(), c.record()])
    raw = [a.over_draws().pooled.p_claimed, b.over_draws().pooled.p_claimed, c.refereed().p_claimed]
    assert [r.referee.holm.p_claimed for r in recs] == pytest.approx(list(stats.holm(raw)))
    rows = {r[0]: r for r in CL.rows(_summary(recs))}
    assert rows["C1a"][8] == "3" and rows["C3"][8] == "4" and rows["C5"][8] == "1"


def test_a_row_without_a_tuned_arm_has_one_draw():
    d = _draws((-0.5,))[0]
    rec = CL.Outcome(_spec(), d, np.zeros_like(d)).record()
    assert rec.draws.n == 1 and rec.draws.pooled is None and rec.draws.tuning_seeds == ()
    assert "no tuned arm" in rec.draws.note


def _summary(recs):
    from mfacjax.studies.claims.records import Summary, to_json

    return to_json(Summary(tuple(recs), CL.VERDICT_RULE, None, (), None, None, 0.0))


def _raw(keys) -> np.ndarray:
    """The key data of ``keys`` (typed PRNG keys or raw uint32)."""
    import jax

    return np.asarray(jax.random.key_data(keys) if jax.dtypes.issubdtype(keys.dtype, jax.dtypes.prng_key) else keys)


class _Seen(NamedTuple):
    tuning_seed: int
    held_out: Any


def _fake_experiment(seen: list, tuned_ids=("C1a",)):
    """An experiment whose tuned rows' effect depends on the tuning seed of its draw (a stand-in for
    gains that change with the tuning draw); it records the keys each draw was given."""
    specs = (_spec("C1a"), _spec("C1b", role="secondary", of="C1a"))

    def run(ctx: Context):
        s = ctx.seeds
        seen.append(_Seen(s.tune_seed, _raw(s.held_out())))
        shift = -0.5 if s.tune_seed == s.seed else 0.5  # draw 1 tunes to gains of the opposite effect
        rng = np.random.default_rng(7)
        out = []
        for spec in specs:
            tuned = spec.id in tuned_ids
            d = (shift if tuned else -0.5) + rng.normal(0, 0.01, s.sizes.held_out)
            out.append(CL.Outcome(spec, d, np.zeros_like(d),
                                  tuning={"x": FakeTuning(s.tune_seed)} if tuned else {}))
        return out

    return Experiment("fake", specs, run)


def test_draws_tune_on_their_own_keys_and_measure_on_the_same_held_out_keys():
    from mfacjax.studies.claims import _run_draws

    seen: list[_Seen] = []
    ctx = Context(SeedSets(5, QUICK))
    out = _run_draws(_fake_experiment(seen), ctx, 3)
    assert [o.error for o in out] == [None, None]
    assert [s.tuning_seed for s in seen] == [5, draw_seed(5, 1), draw_seed(5, 2)]
    assert len({s.tuning_seed for s in seen}) == 3
    assert all(np.array_equal(s.held_out, seen[0].held_out) for s in seen)  # the pairing: the same held-out keys
    tuned, stated = (o.record() for o in out)
    assert tuned.draws.n == 3 and tuned.draws.tuning_seeds == tuple(s.tuning_seed for s in seen)
    assert tuned.verdict == "draw-dependent"  # -0.5, +0.5, +0.5: the draws disagree
    assert stated.draws.n == 1 and "no tuned arm" in stated.draws.note and stated.verdict == "supported"
    # tuning off: one draw, said so, and the experiment run once
    seen.clear()
    out = _run_draws(_fake_experiment(seen), Context(SeedSets(5, QUICK), tune=False), 3)
    assert len(seen) == 1 and all("--no-tune" in o.record().draws.note for o in out)


def test_draw_seeds_leave_the_held_out_keys_alone():
    s = SeedSets(0, FULL)
    d = s.draw(2)
    assert d.tune_seed == draw_seed(0, 2) != s.tune_seed == 0
    assert np.array_equal(_raw(d.held_out()), _raw(s.held_out()))
    assert not np.array_equal(_raw(d.validation()), _raw(s.validation()))
    assert not np.array_equal(_raw(d.train(0)), _raw(s.train(0)))
    with pytest.raises(ValueError, match="draws"):
        CL.run_claims(QUICK, parts=(), draws=0)


def test_claims_refuses_zero_draws(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["claims", "--draws", "0", "--only", "c1", "--out", str(tmp_path)])
    assert e.value.code == 2 and "--draws" in capsys.readouterr().err


@pytest.fixture(scope="module")
def c1_two_draws(tmp_path_factory):
    out = tmp_path_factory.mktemp("claims_draws")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["claims", "--quick", "--only", "c1", "--seeds", "4", "--draws", "2", "--no-plot",
                     "--out", str(out)]) == 0
    return json.loads((out / "claims.json").read_text()), buf.getvalue()


@pytest.mark.slow  # 13-40 s, one Lv.2 or tuner compile: `make test-slow` (default run under 10 min, 2 cores)
def test_cli_two_draws_writes_the_draws_and_the_pooled_fields(c1_two_draws):
    summary, text = c1_two_draws
    assert summary["config"]["draws"] == 2 and len(set(summary["config"]["tuning_seeds"])) == 2
    by = {c["id"]: c for c in summary["claims"]}
    for cid in ("C1a", "C1b", "C1c"):
        c, d = by[cid], by[cid]["draws"]
        assert d["n"] == 2 and len(d["per_draw"]) == 2, cid
        assert d["tuning_seeds"] == summary["config"]["tuning_seeds"]
        assert [r["tuning_seed"] for r in d["per_draw"]] == d["tuning_seeds"]
        assert all(r["n_seeds"] == 4 for r in d["per_draw"])  # every draw on the same 4 held-out keys
        p = d["pooled"]
        assert p["n_draws"] == 2 and c["effect"] == pytest.approx(p["effect"])
        assert p["effect"] == pytest.approx(np.mean([r["effect"] for r in d["per_draw"]]))
        assert c["verdict"] in CL.VERDICTS and d["verdict"] in (*stats.REFEREED_VERDICTS, "draw-dependent")
        assert 0.0 <= d["agreement"] <= 1.0
        # each draw's tuning record is that of its own tuning keys
        assert set(c["tuning"]) and all(t["tuning_seed"] == d["tuning_seeds"][0] for t in c["tuning"].values())
    assert by["C6"]["draws"]["n"] == 1 and "not run" in by["C6"]["draws"]["note"]
    head = next(line for line in text.splitlines() if line.startswith("claim"))
    assert "draws" in head and math.isfinite(by["C1a"]["effect"])


def test_fair_gains_tunes_on_the_keys_of_its_draw(monkeypatch):
    from mfacjax.studies.claims import fair

    class Stop(Exception):
        pass

    seen = []

    def config(sizes, seed, **kw):
        seen.append(seed)
        raise Stop

    monkeypatch.setattr(fair, "search_config", config)
    s = SeedSets(3, QUICK)
    for j in (0, 1, 2):
        with pytest.raises(Stop):
            fair.fair_gains("benchmark", "ffdl", s.draw(j), horizon=8)
    assert seen == [3, draw_seed(3, 1), draw_seed(3, 2)]


def test_a_draw_is_one_context_shared_by_every_experiment_of_the_run():
    ctx = Context(SeedSets(0, QUICK), lv2_factory=lambda: "lv2")
    d1 = ctx.draw(1)
    assert ctx.draw(1) is d1 and ctx.draw(2) is not d1  # one tuning cache per draw, as the run's own
    assert d1.cache is not ctx.cache and d1.lv2 == "lv2" and ctx.lv2_built  # the run's scenario
    assert d1.seeds.held_out is not None and d1.seeds.seed == ctx.seeds.seed


# --------------------------------------------------------------------------- --path: the Lv.2 rows per path


def _path_outcome(spec, per_path, paths=("lv2", "survey", "long")):
    outs = []
    for name, diffs in zip(paths, per_path):
        o = _outcome(spec, diffs) if len(diffs) > 1 else CL.Outcome(spec, diffs[0], np.zeros_like(diffs[0]))
        o.path = name
        outs.append(o)
    outs[0].other_paths = outs[1:]
    return outs[0]


def test_a_row_over_paths_is_refereed_per_path_and_pooled_over_the_path_effects():
    rng = np.random.default_rng(4)
    per_path = [[-0.5 + rng.normal(0, 0.05, 16)], _draws((-0.4, -0.45), n=16, seed=5), [-0.6 + rng.normal(0, 0.05, 16)]]
    o = _path_outcome(_spec(), per_path)
    rec = o.record()
    alone = [o.record_one(), *(p.record_one() for p in o.other_paths)]
    assert [r.path for r in rec.paths.per_path] == ["lv2", "survey", "long"]
    assert [r.n_draws for r in rec.paths.per_path] == [1, 2, 1]
    assert [r.effect for r in rec.paths.per_path] == pytest.approx([r.effect for r in alone])
    assert [r.verdict for r in rec.paths.per_path] == [r.verdict for r in alone]
    want = stats.refereed([r.effect for r in alone], 0.1, "negative", warn_few=False)
    assert rec.effect == pytest.approx(want.effect) and rec.ci95 == pytest.approx((want.lo, want.hi))
    assert rec.referee.p_claimed == pytest.approx(want.p_claimed) and rec.paths.n == 3
    assert rec.verdict == rec.paths.verdict
    # Holm over the primary rows carries the pooled p-values over the paths
    other = CL.Outcome(_spec("C3"), -0.3 + rng.normal(0, 0.1, 30), np.zeros(30))
    recs = CL.referee_study([rec, other.record()])
    assert recs[0].referee.holm.p_claimed == pytest.approx(stats.holm([want.p_claimed, other.refereed().p_claimed])[0])


def test_paths_that_disagree_read_path_dependent():
    rng = np.random.default_rng(6)
    per_path = [[-0.5 + rng.normal(0, 0.01, 16)], [0.5 + rng.normal(0, 0.01, 16)]]
    rec = _path_outcome(_spec(), per_path, ("lv2", "survey")).record()
    assert [r.verdict for r in rec.paths.per_path] == ["supported", "contradicted"]
    assert rec.verdict == "path-dependent" == rec.paths.verdict and rec.paths.agreement == 0.0
    assert CL.referee_study([rec])[0].verdict == "path-dependent"
    assert "paths: lv2 supported" in CL.table(_summary([rec]))


def test_the_report_tables_show_every_path_and_every_draw():
    rng = np.random.default_rng(6)
    per_path = [_draws((-0.5, -0.45, 0.5), n=16, seed=2), [0.5 + rng.normal(0, 0.01, 16)]]
    rec = _path_outcome(_spec(), per_path, ("lv2", "survey")).record()
    plain = CL.Outcome(_spec("C3"), -0.3 + rng.normal(0, 0.1, 30), np.zeros(30)).record()
    s = _summary(CL.referee_study([rec, plain]))
    p = CL.paths_markdown(s).splitlines()
    assert p[0].startswith("| claim | role | lv2: effect") and "survey: effect" in p[0] and len(p) == 3  # C1a only
    lv2, survey = rec.paths.per_path
    assert f"{lv2.effect:.3g} [{lv2.ci95[0]:.3g}, {lv2.ci95[1]:.3g}], {lv2.verdict}" in p[2]
    assert f", {survey.verdict} |" in p[2] and p[2].endswith(f"| {rec.verdict} |")
    d = CL.draws_markdown(s).splitlines()
    assert "draw 3" in d[0] and len(d) == 3
    assert [f"{r.effect:.3g}, {r.verdict}" for r in rec.draws.per_draw] == d[2].split(" | ")[2:5]
    assert f"{rec.draws.agreement:.0%}" in d[2]
    md = CL.report_markdown(s)
    assert md.startswith(CL.markdown_table(s)) and "Per path" in md and "Per tuning draw" in md
    assert CL.report_markdown(_summary([plain])) == CL.markdown_table(_summary([plain]))


def test_run_claims_runs_the_lv2_experiments_per_path(monkeypatch):
    from mfacjax.studies import claims as C

    seen = []

    def run(ctx):
        seen.append(ctx.lv2)
        shift = {"lv2": -0.5, "survey": -0.4}[ctx.lv2]
        d = shift + np.random.default_rng(1).normal(0, 0.01, ctx.sizes.held_out)
        return [CL.Outcome(s, d, np.zeros_like(d)) for s in C.observer.EXPERIMENT.specs]

    class FakeScenario(str):
        def describe(self):
            return {"path": str(self)}

    monkeypatch.setattr(C, "path_scenario", FakeScenario)
    exps = tuple(dataclasses.replace(e, run=run) if e.name == "observer" else e for e in C.EXPERIMENTS)
    monkeypatch.setattr(C, "EXPERIMENTS", exps)
    r = C.run_claims(QUICK, parts=("observer",), paths=("lv2", "survey"))
    assert seen == ["lv2", "survey"]
    by = {c["id"]: c for c in r.summary["claims"]}
    c = by["C2a"]
    assert [p["path"] for p in c["paths"]["per_path"]] == ["lv2", "survey"] and c["paths"]["n"] == 2
    assert [p["effect"] for p in c["paths"]["per_path"]] == pytest.approx([-0.5, -0.4], abs=0.01)
    assert c["effect"] == pytest.approx(-0.45, abs=0.01) and r.summary["config"]["paths"] == ["lv2", "survey"]
    assert r.summary["config"]["lv2"] == {"lv2": {"path": "lv2"}, "survey": {"path": "survey"}}
    assert by["C1a"]["paths"] is None  # not a Lv.2 row
    with pytest.raises(ValueError, match="paths"):
        C.run_claims(QUICK, parts=("observer",), paths=("nowhere",))


def test_claims_refuses_an_unknown_or_repeated_path(tmp_path, capsys):
    for argv in (["--path", "nowhere"], ["--path", "lv2", "--path", "lv2"]):
        with pytest.raises(SystemExit) as e:
            main(["claims", *argv, "--only", "observer", "--out", str(tmp_path)])
        assert e.value.code == 2 and "--path" in capsys.readouterr().err
