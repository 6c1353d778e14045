"""The typed records of the mission (lv2) and MIMO studies: what they save (JSON = the record
plus its definitions; NPZ by tree path) is what ``StudyResult.load`` gives back, typed, and the
table reads the record."""

from __future__ import annotations

import json

import numpy as np

from mfacjax.studies.result import StudyResult


def _lv2_result():
    """A small made-up lv2 result (no simulation): two controllers, B = 3 seeds, J = 2 trials."""
    from mfacjax.studies import lv2 as L

    B, J, K = 3, 2, 5
    rng = np.random.default_rng(0)
    stats = lambda m: L.Stats(m, 0.1, m - 0.2, m, m + 0.2, B)  # noqa: E731
    rows, runs = {}, {}
    for i, name in enumerate(("ieso_ffdl", "pid")):
        rows[name] = L.ControllerSummary(
            label=name.upper(),
            data_model="FFDL" if i == 0 else None,
            gains={"heading": {"lam": 1.0}},
            tuned_gains=None,
            metrics={"cross_track_rmse_m": stats(2.0 + i)},
            metrics_last_trial={"cross_track_rmse_m": stats(1.5 + i)},
            failures=i,
            failures_by_status={"not_completed": i},
            failures_last_trial=0,
            per_trial={
                "cross_track_rmse_m": [2.0 + i, 1.5 + i],
                "seeds_valid_in_every_trial": B - i,
                "failures": [i, 0],
            },
            per_seed_status=["ok"] * B,
            pg_motion=0.1 if i == 0 else None,
            fixed_gain=i == 1,
            wall_s=1.0,
        )
        runs[name] = L.Lv2Run({"cross_track_rmse": rng.random((B, J))}, np.zeros((B, J), np.int32),
                              np.full((B, J), 99, np.int32), L.Trajectory(*(rng.random((B, K)) for _ in L.RECORD)))
    rec = L.Lv2Record(
        {"scenario": "lv2", "seeds": B, "trials": J, "main_metric": "cross_track_rmse_m"}, rows, {"numpy": "x"}, 3.0
    )
    data = L.Lv2Arrays(runs, np.zeros((3, 3)))
    return StudyResult.of("lv2", rec, data, definitions=L.DEFINITIONS, table_fn=L.table), rec, data


def test_lv2_saves_the_record_with_definitions_and_loads_it_typed(tmp_path):
    from mfacjax.studies import lv2 as L

    res, rec, data = _lv2_result()
    res.save(tmp_path, plot=False)
    d = json.loads((tmp_path / "lv2.json").read_text())
    assert set(d["definitions"]) == set(L.Lv2Record._fields)
    assert d["controllers"]["pid"]["metrics"]["cross_track_rmse_m"] == {"mean": 3.0, "std": 0.1, "p05": 2.8, "p50": 3.0,
                                                                        "p95": 3.2, "n": 3}
    with np.load(tmp_path / "lv2.npz") as z:
        assert {
            "ieso_ffdl/north",
            "ieso_ffdl/metrics/cross_track_rmse",
            "pid/status",
            "pid/k_fail",
            "waypoints",
        } <= set(z.files)
    back = StudyResult.load(tmp_path)
    assert isinstance(back.record, L.Lv2Record) and back.record == rec
    assert isinstance(back.record.controllers["pid"].metrics["cross_track_rmse_m"], L.Stats)
    assert isinstance(back.data, L.Lv2Arrays)
    np.testing.assert_array_equal(back.data.runs["pid"].trajectory.depth_error, data.runs["pid"].trajectory.depth_error)
    assert back.table() == res.table() == L.table(d)
    assert "| PID (fixed-gain) |" in back.table() and "| IESO_FFDL |" in back.table()


def test_mimo_saves_by_tree_path_and_loads_it_typed(tmp_path):
    """A made-up MIMO result (no simulation): the NPZ keys are tree paths, the loaded record and
    arrays are typed, the table reads the record; a scheme without trajectories (record=metrics)
    loads with y, u, phi None."""
    from mfacjax.studies import mimo as M

    N, K, m = 2, 4, 2
    rng = np.random.default_rng(1)
    full = M.SchemeArrays(
        np.zeros(N, np.int32),
        np.full(N, 99),
        np.array(2),
        np.array(0.1),
        np.array(0.5),
        np.array(2.0),
        {"y1_rmse": rng.random(N)},
        y=rng.random((N, K + 1, m)),
        u=rng.random((N, K, m)),
        phi=rng.random((N, K, m, 2 * m)),
    )
    bare = full._replace(y=None, u=None, phi=None)
    twin = M.TwinArrays(np.zeros(N, np.int32), {"y1_rmse": rng.random(N)}, y=rng.random((N, K + 1, m)))
    metrics = {"y1": {"rmse": {"mean": 0.25}}, "y2": {"rmse": {"mean": 0.5}}, "seeds": N, "failed": 1}
    row = M.SchemeSummary({"name": "x", "lambda": 0.01}, metrics)
    rec = M.MimoRecord("mimo", {"seeds": N}, {"cfdl": row, "ffdl": row}, {"cfdl": row})
    data = M.MimoArrays(np.zeros((K + 1, m)), {"cfdl": full, "ffdl": bare}, {"cfdl": twin})
    StudyResult.of("mimo", rec, data, definitions=M.DEFINITIONS, table_fn=M.mimo_table).save(tmp_path, plot=False)
    with np.load(tmp_path / "mimo.npz") as z:
        keys = set(z.files)
    assert {"y_ref", "cfdl/y", "cfdl/phi", "cfdl/pivot", "cfdl/metrics/y1_rmse", "ffdl/status", "decentralized/cfdl/y",
            "decentralized/cfdl/metrics/y1_rmse"} <= keys
    assert (
        "ffdl/y" not in keys
        and "decentralized/cfdl/u" not in keys
        and not any(k.startswith("y_") and k != "y_ref" for k in keys)
    )
    back = StudyResult.load(tmp_path)
    assert isinstance(back.record, M.MimoRecord) and back.record == rec
    assert isinstance(back.data, M.MimoArrays) and back.data.schemes["ffdl"].y is None
    np.testing.assert_array_equal(back.data.schemes["cfdl"].phi, full.phi)
    np.testing.assert_array_equal(back.data.decentralized["cfdl"].y, twin.y)
    assert back.table().splitlines() == ["  MIMO cfdl  RMSE y1 0.25000, y2 0.50000  failed 1/2",
                                         "  MIMO ffdl  RMSE y1 0.25000, y2 0.50000  failed 1/2",
                                         "  SISO cfdl  RMSE y1 0.25000, y2 0.50000  failed 1/2"]


def test_paper_and_observer_records_load_typed(tmp_path):
    """The benchmark and observer studies' JSON is their record plus definitions, their NPZ their
    typed arrays by tree path; StudyResult.load gives both back typed, and the tables read them."""
    from mfacjax.studies import paper as P

    metrics = {"rmse": {"mean": 0.125, "std": 0.5}, "failed": 1, "failures": {"diverged": 1, "lost_tracking": 0}}
    rec = P.PaperRecord("scenario1", {"seeds": 4}, {"cfdl": P.SchemeSummary({"Ly": 0, "Lu": 1}, metrics)})
    arm = P.BenchArrays(np.array([0, 1, 0, 0]), np.array([9, 2, 9, 9]), np.array(0), {"rmse": np.arange(4.0)},
                        y=np.ones((4, 3)), u=np.ones((4, 2)), phi=np.ones((4, 2, 1)))
    data = P.PaperArrays(np.zeros(3), {"cfdl": arm})
    StudyResult.of("scenario1", rec, data, definitions=P.PAPER_DEFINITIONS, table_fn=P.paper_table).save(
        tmp_path / "a", plot=False
    )
    back = StudyResult.load(tmp_path / "a")
    assert isinstance(back.record, P.PaperRecord) and back.record == rec
    assert set(json.loads((tmp_path / "a" / "scenario1.json").read_text())["definitions"]) == set(P.PaperRecord._fields)
    assert sorted(back.arrays) == ["cfdl/k_fail", "cfdl/metrics/rmse", "cfdl/phi", "cfdl/pivot", "cfdl/status",
                                   "cfdl/u", "cfdl/y", "y_ref"]
    assert isinstance(back.data.schemes["cfdl"], P.BenchArrays)
    np.testing.assert_array_equal(back.data.schemes["cfdl"].y, arm.y)
    np.testing.assert_array_equal(back.data.schemes["cfdl"].metrics["rmse"], arm.metrics["rmse"])
    assert back.table() == "  cfdl  RMSE = 0.12500 ± 0.50000  failed 1/4 (diverged 1)"
    run = P.ObserverRun(
        {"Ly": 0},
        None,
        {"rmse": {"mean": 0.25}, "failed": 0},
        {"rmse": {"mean": 0.5}, "failed": 0},
        [0.5, 0.25],
        [0.0, 0.0],
    )
    orec = P.ObserverRecord("observer", {"seeds": 2}, {"step": {"ffdl": run}})
    n, k = np.ones((2, 2)), np.ones((2, 3))
    trial = P.TrialArrays(k, n, np.ones((2, 2, 2)), 2 * n, 3 * n, 4 * n, np.zeros(2), np.zeros(2), np.zeros((2, 2)),
                          {"rmse": np.full((2, 2), 0.5)})
    odata = P.ObserverArrays(np.zeros(3), {"step": P.VariantArrays(5 * n, {"ffdl": trial})})
    StudyResult.of("observer", orec, odata, definitions=P.OBSERVER_DEFINITIONS,
                   table_fn=P.observer_table).save(tmp_path / "b", plot=False)
    oback = StudyResult.load(tmp_path / "b")
    assert isinstance(oback.record.results["step"]["ffdl"], P.ObserverRun) and oback.record == orec
    assert {"step/d", "step/ffdl/y", "step/ffdl/metrics/rmse", "step/ffdl/status_trials"} <= set(oback.arrays)
    got = oback.data.variants["step"]
    np.testing.assert_array_equal(got.d, 5 * n)
    np.testing.assert_array_equal(got.runs["ffdl"].f_ff, 4 * n)
    np.testing.assert_array_equal(got.runs["ffdl"].metrics["rmse"], trial.metrics["rmse"])
    assert oback.table() == "  step         ffdl       RMSE(last trial) = 0.25000  failed 0/2"


def test_results_saved_before_tree_paths_load_with_their_arrays_untyped():
    """A lv2 / mimo folder written before the tree paths (``<c>/metric_<m>``, ``y_cfdl``) loads:
    the record typed, the arrays as saved, ``data`` None (nothing guessed)."""
    from mfacjax.studies import lv2 as L
    from mfacjax.studies import mimo as M

    res, rec, _ = _lv2_result()
    old = {
        "pid/metric_cross_track_rmse": np.zeros((3, 2)),
        "pid/north": np.zeros((3, 5)),
        "waypoints": np.zeros((3, 3)),
    }
    back = L._load(res.summary, old)
    assert back.record == rec and back.data is None and back.arrays is old
    mrec = M.MimoRecord("mimo", {"seeds": 1}, {"cfdl": M.SchemeSummary({}, {"failed": 0})})
    mback = M._load(StudyResult.of("mimo", mrec).summary, {"y_ref": np.zeros((3, 2)), "y_cfdl": np.zeros((1, 3, 2))})
    assert mback.record == mrec and mback.data is None
    from mfacjax.studies import paper as P
    from mfacjax.studies.result import _LOADERS

    prec = P.PaperRecord("scenario1", {"seeds": 1}, {"cfdl": P.SchemeSummary({}, {"failed": 0})})
    flat = {"y_ref": np.zeros(3), "y_cfdl": np.zeros((1, 3)), "status_cfdl": np.zeros(1)}
    pback = _LOADERS["scenario1"](StudyResult.of("scenario1", prec).summary, flat)
    assert pback.record == prec and pback.data is None and pback.arrays is flat


def test_a_result_records_the_mfacjax_command_it_was_called_with_not_the_host_process():
    """``mfacjax.cli.main(argv)`` from a test, a notebook or a script: the results record
    ``mfacjax <argv>`` (shell-quoted), not ``sys.argv`` of the process that called it."""
    import sys

    from mfacjax import _io

    with _io.recording_command(["tune", "--set", "controller.lam=0.5 x"]):
        assert _io.command() == "mfacjax tune --set 'controller.lam=0.5 x'"
    assert _io.command() == " ".join(sys.argv)
