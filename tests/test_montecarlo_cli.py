"""``mfacjax montecarlo`` / ``mfacjax replay``: files, schema, resume, refusals, replay."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mfacjax import cli
from mfacjax._io import jsonable
from mfacjax.studies.montecarlo import MonteCarloArrays, MonteCarloRecord, summarize
from mfacjax.studies.result import StudyResult
from mfacjax.studies.sweeps import parse_sweep, sweep_points

SMALL = ["--seeds", "24", "--chunk", "16", "--steps", "80", "--dtype", "float64", "--snr-db", "20"]
SWEEP = ["--sweep", "plant.a_bias=-0.5:1.0:2", "--sweep", "controller.lam=0.5,1.0"]


def _run(tmp_path, *extra, name="out"):
    out = tmp_path / name
    assert cli.main(["montecarlo", *SMALL, *SWEEP, "--no-plot", "--out", str(out), *extra]) == 0
    return out


def _npz(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _stable(summary):
    """The JSON without what legitimately differs between two runs (timings, memory, command)."""
    s = json.loads(json.dumps(summary))
    for k in ("wall_s", "peak_rss_mib", "throughput_seed_steps_per_s"):
        s.pop(k)
    s["config"].pop("command")
    for c in s["controllers"].values():
        for k in ("wall_s", "first_chunk_s", "chunks_run", "chunks_resumed", "throughput_seed_steps_per_s"):
            c.pop(k)
    return s


def test_montecarlo_writes_summary_per_point_npz_and_figures(tmp_path, capsys):
    out = tmp_path / "mc"
    assert cli.main(["montecarlo", *SMALL, *SWEEP, "--controllers", "ffdl,cfdl", "--out", str(out)]) == 0
    d = json.loads((out / "montecarlo.json").read_text())
    z = _npz(out / "montecarlo.npz")
    assert {p.name for p in out.iterdir()} == {
        "montecarlo.json",
        "montecarlo.npz",
        "montecarlo_hist.png",
        "montecarlo_map.png",
    }
    loaded = StudyResult.load(out)  # the JSON and NPZ read back into the typed record and arrays
    assert isinstance(loaded.record, MonteCarloRecord) and isinstance(loaded.data, MonteCarloArrays)
    assert set(z) == {"sweep/values", "sweep/paths", "sweep/nominal"} | {
        f"{c}/{f}"
        for c in ("ffdl", "cfdl")
        for f in (
            "status",
            "k_fail",
            "metrics/rmse",
            "metrics/iae",
            "metrics/ise",
            "metrics/max_abs_e",
            "metrics/effort",
            "metrics/pg_motion",  # the PG diagnostics: in every result whose loop streams them
            "metrics/pg_drift",
        )
    }
    assert np.all(z["ffdl/metrics/pg_drift"][z["ffdl/status"] == 0] >= 1.0)
    assert d["definitions"]["peak_rss_mib"] == {
        "meaning": "peak resident set size of the process (VmHWM)",
        "units": "MiB",
    }
    assert d["config"]["seeds"] == 24 and d["config"]["points"] == [[-0.5, 0.5], [-0.5, 1.0], [1.0, 0.5], [1.0, 1.0]]
    assert d["throughput_seed_steps_per_s"] > 0 and d["peak_rss_mib"] > 0 and "versions" in d["config"]
    for c in ("ffdl", "cfdl"):
        b = loaded.data.runs[c]
        assert b.metrics["rmse"].shape == (4, 24) and b.status.shape == (4, 24)
        np.testing.assert_array_equal(b.status, z[f"{c}/status"])
        for p, pt in enumerate(d["controllers"][c]["points"]):
            s = pt["summary"]
            assert set(s["rmse"]) == {"n", "mean", "std", "p05", "p50", "p95", "p99", "cvar95", "max"}
            want = summarize({k: v[p] for k, v in b.metrics.items()}, b.status[p], b.k_fail[p], "rmse")
            assert s == json.loads(json.dumps(jsonable(want)))
            assert s == loaded.record.controllers[c].points[p].summary
            assert s["failure_probability"]["any"]["k"] == int(np.sum(b.status[p] != 0))
    bad = d["controllers"]["ffdl"]["points"][0]["summary"]  # a_bias = -0.5: a wrong-signed gain, every seed fails
    assert bad["failure_probability"]["any"]["p"] == 1.0 and bad["rmse"]["mean"] is None and bad["worst"]["failed"]
    good = d["controllers"]["ffdl"]["points"][3]["summary"]
    assert good["failed"] == 0 and len(good["worst"]["valid"]) == 10
    w = [e["rmse"] for e in good["worst"]["valid"]]
    assert w == sorted(w, reverse=True) and w[0] == pytest.approx(z["ffdl/metrics/rmse"][3].max())
    assert not list(out.glob(".montecarlo_*"))  # chunk stores removed once the results are written
    assert "P(fail)" in capsys.readouterr().out


class _Killed(Exception):
    pass


def test_resume_after_an_interruption_gives_the_same_final_file(tmp_path, monkeypatch, capsys):
    ref = _run(tmp_path, name="ref")
    import mfacjax.sim.streaming as streaming

    real, calls = streaming.save_npz, []

    def dies_on_third_chunk(path, arrays, **kw):
        calls.append(path)
        if len(calls) == 3:
            raise _Killed  # the process dies while writing chunk 3 (nothing of it lands: atomic)
        return real(path, arrays, **kw)

    monkeypatch.setattr(streaming, "save_npz", dies_on_third_chunk)
    with pytest.raises(_Killed):
        _run(tmp_path, name="cut")
    monkeypatch.setattr(streaming, "save_npz", real)
    store = tmp_path / "cut" / ".montecarlo_ffdl"
    assert len(list(store.glob("chunk_*.npz"))) == 2 and not (tmp_path / "cut" / "montecarlo.json").exists()
    with pytest.raises(SystemExit):  # another configuration does not take these chunks, nor delete them
        cli.main(
            [
                "montecarlo",
                *SMALL[:1],
                "25",
                *SMALL[2:],
                *SWEEP,
                "--no-plot",
                "--out",
                str(tmp_path / "cut"),
                "--resume",
            ]
        )
    assert "--resume: resume:" in capsys.readouterr().err and len(list(store.glob("chunk_*.npz"))) == 2
    _run(tmp_path, "--resume", name="cut")
    d_ref = json.loads((ref / "montecarlo.json").read_text())
    d_cut = json.loads((tmp_path / "cut" / "montecarlo.json").read_text())
    assert d_cut["controllers"]["ffdl"]["chunks_resumed"] == 2 and d_cut["controllers"]["ffdl"]["chunks_run"] == 4
    assert _stable(d_cut) == _stable(d_ref)
    a, b = _npz(ref / "montecarlo.npz"), _npz(tmp_path / "cut" / "montecarlo.npz")
    assert set(a) == set(b)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.parametrize(
    "args,message",
    [
        (["--seeds", "0"], "--seeds must be an integer >= 1"),
        (["--chunk", "0"], "--chunk must be an integer >= 1"),
        (["--chunk", "-3"], "--chunk must be an integer >= 1"),
        (["--sweep", "plant.mass=1:2:3"], "--sweep plant.mass: unknown parameter"),
        (["--sweep", "plant.a_bias=1.3:0.7:3"], "bounds reversed"),
        (["--sweep", "plant.a_bias=0.7:1.3:x"], "N must be an integer"),
        (["--sweep", "env.noise_std=-1:0:2"], "--sweep env.noise_std"),
        (["--sweep", "env.amplitude=0:1:2"], "has no effect"),
        (["--controllers", "lqr"], "--controllers: 'lqr' is not a controller of scenario 'benchmark'"),
        (["--lhs", "4", "--sweep", "plant.a_bias=1,2"], "--lhs needs a range"),
    ],
)
def test_bad_input_is_refused_naming_it_and_nothing_written_is_lost(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    out.mkdir()
    (out / "montecarlo.json").write_text("previous result")
    with pytest.raises(SystemExit) as exc:
        cli.main(["montecarlo", "--steps", "20", "--seeds", "4", "--out", str(out), *args])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert (out / "montecarlo.json").read_text() == "previous result"
    assert sorted(p.name for p in out.iterdir()) == ["montecarlo.json"]


def test_an_output_directory_that_is_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "results"
    f.write_text("keep")
    with pytest.raises(SystemExit):
        cli.main(["montecarlo", "--seeds", "4", "--steps", "20", "--out", str(f)])
    assert "--out must be a directory" in capsys.readouterr().err and f.read_text() == "keep"


def test_sweep_specs_and_latin_hypercube():
    s = parse_sweep("vehicle.mass*=0.7:1.3:3")
    assert s.path == ("vehicle", "mass") and s.relative and s.values == pytest.approx((0.7, 1.0, 1.3))
    assert parse_sweep("ocean.current.speed=0,0.25,0.5").values == (0.0, 0.25, 0.5)
    grid = sweep_points((parse_sweep("a=0:1:2"), parse_sweep("b=5,6,7")))
    assert grid.shape == (6, 2) and {tuple(r) for r in grid} == {(a, b) for a in (0.0, 1.0) for b in (5.0, 6.0, 7.0)}
    lhs = sweep_points((parse_sweep("a=0:1"), parse_sweep("b=-2:2")), lhs=50, seed=3)
    assert lhs.shape == (50, 2)
    for d, (lo, hi) in enumerate(((0, 1), (-2, 2))):  # one point in each of the 50 strata of each axis
        strata = np.floor((lhs[:, d] - lo) / (hi - lo) * 50).astype(int)
        assert sorted(strata) == list(range(50))
    for bad in ("a", "=1:2:3", "a=1:2:3:4", "a=nan:1:2", "a=0:1:1"):
        with pytest.raises(ValueError, match="--sweep"):
            parse_sweep(bad)


def test_replay_reruns_one_seed_with_trajectories_and_its_stored_metrics(tmp_path, capsys):
    out = _run(tmp_path)
    z = _npz(out / "montecarlo.npz")
    assert cli.main(["replay", str(out), "--seed-index", "5", "--point", "2"]) == 0
    r = _npz(out / "replay_ffdl_p2_s5.npz")
    for m in ("rmse", "iae", "max_abs_e", "effort"):
        # same key, same parameters; keeping the trajectories changes XLA's fusion of the metric
        # accumulators, measured here at 1 ulp of float64
        assert float(r[m]) == pytest.approx(z[f"ffdl/metrics/{m}"][2, 5], rel=1e-13, abs=0), m
    assert r["traj/y"].shape == (80,) and int(r["status"]) == z["ffdl/status"][2, 5]
    assert (out / "replay_ffdl_p2_s5.png").exists()
    capsys.readouterr()
    assert cli.main(["replay", str(out / "montecarlo.json"), "--point", "3"]) == 0  # default: the worst valid seed
    d = json.loads((out / "montecarlo.json").read_text())
    worst = d["controllers"]["ffdl"]["points"][3]["summary"]["worst"]["valid"][0]["seed_index"]
    assert (out / f"replay_ffdl_p3_s{worst}.npz").exists()
    with pytest.raises(SystemExit):
        cli.main(["replay", str(out), "--seed-index", "24"])
    assert "--seed-index must be in [0, 23]" in capsys.readouterr().err


@pytest.mark.slow
def test_lv2_montecarlo_sweeps_vehicle_and_ocean(tmp_path):
    """The AUV scenario through the same driver: a sweep of the vehicle mass (factors) and the
    current speed; ~2 min, nearly all compilation of the autopilot step."""
    out = tmp_path / "lv2"
    assert cli.main(["montecarlo", "--scenario", "lv2", "--seeds", "3", "--steps", "60", "--allow-short", "--no-plot",
                     "--out", str(out),
                     "--sweep", "vehicle.mass*=0.7,1.3", "--sweep", "ocean.current.speed=0,0.5"]) == 0
    d = json.loads((out / "montecarlo.json").read_text())
    z = _npz(out / "montecarlo.npz")
    assert z["ieso_ffdl/status"].shape == (4, 3) and z["ieso_ffdl/metrics/cross_track_rmse_m"].shape == (4, 3)
    pts = d["controllers"]["ieso_ffdl"]["points"]
    assert [p["values"] for p in pts][1] == {"vehicle.mass*": 0.7, "ocean.current.speed": 0.5}
    assert set(pts[0]["summary"]) >= {"cross_track_rmse_m", "failure_probability", "worst"}
    # the swept leaves reach the vehicle and the ocean (points: mass 0.7/1.3 × current 0/0.5 m/s)
    pitch, xt = z["ieso_ffdl/metrics/pitch_rmse_deg"], z["ieso_ffdl/metrics/cross_track_rmse_m"]
    assert np.all(np.isfinite(pitch)) and np.all(np.abs(pitch[0] - pitch[2]) > 0.5)  # mass: measured ~2.4°
    assert np.all(xt[1] > xt[0])  # a 0.5 m/s current pushes the vehicle off the path


def test_a_sweep_point_equals_the_same_configuration_run_alone(tmp_path):
    swept = _run(tmp_path, name="swept")  # point 3: a_bias = 1.0, lam = 1.0, the nominal values
    out = tmp_path / "alone"
    assert cli.main(["montecarlo", *SMALL, "--no-plot", "--out", str(out)]) == 0
    a, b = _npz(swept / "montecarlo.npz"), _npz(out / "montecarlo.npz")
    assert a["ffdl/metrics/rmse"].shape == (4, 24) and b["ffdl/metrics/rmse"].shape == (1, 24)
    for k in ("metrics/rmse", "metrics/iae", "metrics/max_abs_e", "metrics/effort", "status", "k_fail"):
        np.testing.assert_array_equal(a[f"ffdl/{k}"][3], b[f"ffdl/{k}"][0], err_msg=k)
    assert not np.array_equal(a["ffdl/metrics/rmse"][2], b["ffdl/metrics/rmse"][0])  # lam = 0.5 differs


@pytest.mark.slow  # ~10–35 s: the default run stays near 10 min on 2 cores
def test_worst_case_option_writes_the_search_beside_the_monte_carlo(tmp_path, capsys):
    """``--worst-case``: per controller the ascent's cost, at the energy bound, above the nominal
    and above the worst of the random draws of the same budget; lv2 and a bad bound are refused."""
    out = tmp_path / "wc"
    assert cli.main(["montecarlo", "--seeds", "8", "--steps", "150", "--controllers", "ffdl", "--worst-case",
                     "--worst-case-steps", "15", "--energy", "0.5", "--no-plot", "--out", str(out)]) == 0
    w = json.loads((out / "montecarlo.json").read_text())["worst_case"]
    r = w["controllers"]["ffdl"]
    assert w["energy_bound"] == 0.5 and r["worst_case"]["status"] == "ok"
    assert r["worst_case"]["energy"] <= 0.5 * (1 + 1e-5)
    assert r["worst_case"]["cost"] > r["random"]["worst"] > r["nominal_cost"], r
    assert len(r["disturbance"]) == 150
    for bad, msg in (
        (
            ["--scenario", "lv2", "--worst-case", "--energy", "2"],
            "--energy applies to an input-disturbance search, not scenario 'lv2'",
        ),
        (["--worst-case", "--energy", "0"], "--energy"),
        (
            ["--scenario", "lv2", "--worst-case", "--current-max", "0.6"],
            "--current-max must be a finite number in (0, 0.5]",
        ),
        (
            ["--worst-case", "--current-max", "0.3"],
            "--current-max applies to scenarios that search ocean.current.speed, not 'benchmark'",
        ),
    ):
        with pytest.raises(SystemExit):
            cli.main(["montecarlo", "--seeds", "4", "--out", str(tmp_path / "x"), *bad])
        assert msg in capsys.readouterr().err


@pytest.mark.slow
def test_lv2_worst_case_searches_the_current(tmp_path):
    """``--scenario lv2 --worst-case``: the current speed and direction in their box, the full
    mission (a shorter horizon leaves every run not completed), the report with the parameters
    and the random comparison; ~2 min, mostly compilation."""
    out = tmp_path / "wc_lv2"
    assert cli.main(["montecarlo", "--scenario", "lv2", "--seeds", "2", "--worst-case", "--worst-case-steps", "2",
                     "--current-max", "0.3", "--out", str(out)]) == 0
    w = json.loads((out / "montecarlo.json").read_text())["worst_case"]
    assert w["searched"] == {"ocean.current.speed": [0.0, 0.3], "sea.current_direction": [0.0, 2 * np.pi]}
    r = w["controllers"]["ieso_ffdl"]
    v, d = r["worst_case"]["parameters"]["ocean.current.speed"], r["worst_case"]["parameters"]["sea.current_direction"]
    # inside the box (float32: the upper edge 0.3 reads 0.30000001)
    assert 0.0 <= v <= 0.3 + 1e-6 and 0.0 <= d <= 2 * np.pi + 1e-6
    assert r["random"]["n"] >= 8 and r["budget"]["starts"] == 8 and r["budget"]["grad_mode"] == "forward"
    from mfacjax.base import STATUS_NAMES

    assert r["worst_case"]["status"] in STATUS_NAMES.values() and r["nominal_cost"] > 0
    assert (out / "montecarlo_worst_case_ieso_ffdl.png").exists()


def test_the_study_is_built_and_replayed_with_its_path_file(tmp_path, monkeypatch):
    """``--path FILE`` is a factory option of the run: the study's scenario follows it, and the
    replay record carries it (before, the Monte Carlo study dropped it and ran the default path)."""
    import argparse

    from mfacjax.cli import _args as A
    from mfacjax.guidance import Path as GuidancePath
    from mfacjax.studies.montecarlo import MonteCarloStudy

    corner = [[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [100.0, 100.0, 0.0]]
    f = tmp_path / "p.json"
    f.write_text(json.dumps({"waypoints": corner, "turn_radius_m": 20}))
    parser = argparse.ArgumentParser()
    A.add_common(parser, scenario="lv2")
    parser.parse_args(["--path", str(f)])
    options = A.factory_options(parser)
    assert options == {"path": str(f)}
    study = MonteCarloStudy("lv2", ("ieso_ffdl",), seeds=2, options=tuple(options.items()))
    assert study.sc.waypoints == GuidancePath(tuple(map(tuple, corner)), 20.0)
    again = MonteCarloStudy.from_json(json.loads(json.dumps(study.to_json())))
    assert again.sc.waypoints == study.sc.waypoints and study.to_json()["options"] == [["path", str(f)]]
    # the command builds its study so: stop it where the run would start
    from mfacjax.studies import montecarlo as M

    seen = []

    def stop(study, *a, **k):
        seen.append(study)
        raise _Killed

    monkeypatch.setattr(M, "run", stop)
    with pytest.raises(_Killed):
        cli.main(
            [
                "montecarlo",
                "--scenario",
                "lv2",
                "--seeds",
                "2",
                "--path",
                str(f),
                "--no-plot",
                "--out",
                str(tmp_path / "o"),
            ]
        )
    assert seen[0].sc.waypoints == study.sc.waypoints
