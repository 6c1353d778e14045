"""End-to-end tests of the command line ``mfacjax reproduce scenario1|scenario2|observer``.

Each study is run once per module (small sizes: 2 seeds, 120 steps, observer 2 trials) into a
temporary directory, in-process through :func:`mfacjax.cli.main`; one run goes through the
installed console script in a subprocess. The tests then check the files against the schema
(JSON summary, NPZ arrays, PNG figure) and the JSON metrics against the NPZ trajectories.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from mfacjax import __version__
from mfacjax.cli import main
from mfacjax.references import paper_reference

N_SEEDS = 2
K_STEPS = 120
N_TRIALS = 2

BENCH_SCHEMES = {"cfdl": (0, 1), "pfdl": (0, 3), "ffdl": (3, 3)}  # (Ly, Lu)
OBS_DISTURBANCES = ("step", "sine", "random_walk")
OBS_SCHEMES = ("cfdl", "ffdl", "eso_ffdl", "ieso_ffdl")
WITH_OBSERVER = ("eso_ffdl", "ieso_ffdl")
METRICS = ("rmse", "iae", "ise", "max_abs_e", "effort")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------- helpers


def _reject_constant(name):
    raise ValueError(f"non-strict JSON constant {name!r}")


def load_strict_json(path: Path) -> dict:
    """``json.loads`` that fails on NaN / Infinity / -Infinity."""
    return json.loads(path.read_text(), parse_constant=_reject_constant)


def run_main(argv: list[str]) -> tuple[int, str]:
    """Call ``mfacjax.cli.main`` in-process, returning (return value, stdout)."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(argv)
    return rc, buf.getvalue()


def per_seed_metrics(y_ref: np.ndarray, y: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
    """Metrics of e(1..K) = y*(1..K) - y(1..K) and Δu(0..K-1) (u(-1) = 0), T = 1, per seed."""
    e = y_ref[None, 1:] - np.asarray(y, float)[:, 1:]
    du = np.diff(np.concatenate([np.zeros((u.shape[0], 1)), np.asarray(u, float)], axis=1), axis=1)
    return {
        "rmse": np.sqrt(np.mean(e**2, axis=1)),
        "iae": np.sum(np.abs(e), axis=1),
        "ise": np.sum(e**2, axis=1),
        "max_abs_e": np.max(np.abs(e), axis=1),
        "effort": np.sum(np.abs(du), axis=1),
    }


def check_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path} is not a PNG"
    assert len(data) > 10_000, f"{path} is suspiciously small ({len(data)} bytes)"
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200 and img.shape[2] in (3, 4)
    assert float(np.std(img[..., :3])) > 0.01, "figure is blank"


def check_common_config(cfg: dict, dtype_of_arrays: np.dtype) -> None:
    assert cfg["plant"] == "paper"
    assert cfg["steps"] == K_STEPS and isinstance(cfg["steps"], int)
    assert cfg["seeds"] == N_SEEDS and isinstance(cfg["seeds"], int)
    assert cfg["seed"] == 0
    assert cfg["versions"]["mfacjax"] == __version__
    import jax

    assert cfg["versions"]["jax"] == jax.__version__
    assert cfg["dtype"] == str(dtype_of_arrays)


def check_controller(rec: dict, Ly: int, Lu: int) -> None:
    L = Ly + Lu
    assert {"name", "Ly", "Lu", "lambda", "rho", "mu", "eta", "epsilon", "phi1"} <= set(rec)
    assert isinstance(rec["name"], str) and rec["name"]
    assert (rec["Ly"], rec["Lu"]) == (Ly, Lu)
    assert isinstance(rec["rho"], list) and len(rec["rho"]) == L
    assert isinstance(rec["phi1"], list) and len(rec["phi1"]) == L
    # Paper §4.1 gains, the same for every scheme.
    assert rec["lambda"] == pytest.approx(1.0)
    np.testing.assert_allclose(rec["rho"], 0.6, rtol=1e-6)
    for key in ("mu", "eta", "epsilon"):
        assert isinstance(rec[key], float) and math.isfinite(rec[key]) and rec[key] > 0
    assert all(isinstance(v, float) for v in rec["rho"] + rec["phi1"])


def check_metric_block(m: dict, seeds: int) -> None:
    assert set(METRICS) <= set(m) and "failed" in m and "failures" in m
    assert type(m["failed"]) is int and 0 <= m["failed"] <= seeds and m["seeds"] == seeds
    assert sum(m["failures"].values()) == m["failed"]
    for name in METRICS:
        assert set(m[name]) == {"n", "mean", "std", "p05", "p50", "p95", "cvar95", "max"}, name
        assert m[name]["n"] == seeds - m["failed"]
        assert isinstance(m[name]["mean"], float) and isinstance(m[name]["std"], float), name
        assert m[name]["std"] >= 0.0


def check_metrics_against_npz(m: dict, y_ref, y, u, diverged, rtol: float) -> None:
    """JSON mean/std over the non-diverged seeds == metrics recomputed from the trajectories."""
    ok = ~np.asarray(diverged, bool)
    assert m["failed"] == int(np.sum(~ok))
    assert ok.any(), "every seed diverged in a small, well-posed run"
    ref = per_seed_metrics(y_ref, y, u)
    for name in METRICS:
        v = ref[name][ok]
        # abs: e = y* − y of float32 trajectories carries the rounding of y (ulp(0.5) ≈ 6e-8 per sample)
        assert m[name]["mean"] == pytest.approx(float(v.mean()), rel=rtol, abs=1e-6 if rtol > 1e-6 else 0.0), name
        assert m[name]["std"] == pytest.approx(float(v.std()), rel=1e-3, abs=1e-6 if rtol > 1e-6 else 1e-9), name


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def bench_runs(tmp_path_factory):
    """Both benchmark scenarios, written in-process by ``main``: name -> (dir, stdout, rc)."""
    out = {}
    for scenario in ("scenario1", "scenario2"):
        d = tmp_path_factory.mktemp(scenario) / "out"
        rc, stdout = run_main(
            ["reproduce", scenario, "--seeds", str(N_SEEDS), "--steps", str(K_STEPS), "--out", str(d)]
        )
        out[scenario] = (d, stdout, rc)
    return out


@pytest.fixture(scope="module")
def observer_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("observer") / "nested" / "out"
    argv = [
        "reproduce",
        "observer",
        "--seeds",
        str(N_SEEDS),
        "--steps",
        str(K_STEPS),
        "--trials",
        str(N_TRIALS),
        "--out",
        str(d),
    ]
    rc, stdout = run_main(argv)
    return d, stdout, rc


# --------------------------------------------------------------------------- benchmark scenarios


@pytest.mark.parametrize("scenario", ["scenario1", "scenario2"])
def test_reproduce_writes_the_three_files(bench_runs, scenario):
    d, stdout, rc = bench_runs[scenario]
    assert rc == 0
    names = sorted(p.name for p in d.iterdir())
    assert names == sorted(f"{scenario}.{ext}" for ext in ("json", "npz", "png"))
    for ext in ("json", "npz", "png"):
        assert str(d / f"{scenario}.{ext}") in stdout
    check_png(d / f"{scenario}.png")


@pytest.mark.parametrize("scenario", ["scenario1", "scenario2"])
def test_benchmark_json_schema(bench_runs, scenario):
    d, _, _ = bench_runs[scenario]
    summary = load_strict_json(d / f"{scenario}.json")
    z = np.load(d / f"{scenario}.npz")
    assert {"study", "config", "schemes"} <= set(summary)
    assert summary["study"] == scenario
    check_common_config(summary["config"], z["cfdl/y"].dtype)
    assert set(summary["schemes"]) == set(BENCH_SCHEMES)
    for key, (Ly, Lu) in BENCH_SCHEMES.items():
        rec = summary["schemes"][key]
        check_controller(rec["controller"], Ly, Lu)
        check_metric_block(rec["metrics"], N_SEEDS)
        assert rec["metrics"]["failed"] == 0


def test_noise_config(bench_runs):
    s1 = load_strict_json(bench_runs["scenario1"][0] / "scenario1.json")["config"]["noise"]
    s2 = load_strict_json(bench_runs["scenario2"][0] / "scenario2.json")["config"]["noise"]
    y_ref = paper_reference(K_STEPS)
    power = float(np.mean(y_ref**2))
    assert s1["noise_std"] == 0.0
    assert s1["snr_db"] is None
    assert s2["snr_db"] == 90.0
    for noise in (s1, s2):
        assert noise["signal_power"] == pytest.approx(power, rel=1e-12)
    assert s2["noise_std"] == pytest.approx(math.sqrt(s2["signal_power"] * 10.0 ** (-9)), rel=1e-9)
    assert s2["noise_std"] > 0


@pytest.mark.parametrize("scenario", ["scenario1", "scenario2"])
def test_benchmark_npz_schema(bench_runs, scenario, paper_ref):
    d, _, _ = bench_runs[scenario]
    z = np.load(d / f"{scenario}.npz")
    summary = load_strict_json(d / f"{scenario}.json")
    y_ref = z["y_ref"]
    assert y_ref.shape == (K_STEPS + 1,)
    np.testing.assert_array_equal(y_ref, paper_reference(K_STEPS))
    # Independent formula (tests/conftest.py); y*(0) is a convention, y*(1..K) is the paper's.
    np.testing.assert_allclose(y_ref[1:], paper_ref(K_STEPS)[1:], rtol=0, atol=1e-12)
    assert summary["config"]["noise"]["signal_power"] == pytest.approx(float(np.mean(y_ref**2)), rel=1e-12)
    for key, (Ly, Lu) in BENCH_SCHEMES.items():
        L = Ly + Lu
        y, u, phi = z[f"{key}/y"], z[f"{key}/u"], z[f"{key}/phi"]
        assert y.shape == (N_SEEDS, K_STEPS + 1), key
        assert u.shape == (N_SEEDS, K_STEPS), key
        assert phi.shape == (N_SEEDS, K_STEPS, L), key
        assert np.all(np.isfinite(y)) and np.all(np.isfinite(u)) and np.all(np.isfinite(phi))
        np.testing.assert_array_equal(y[:, 0], 0.0)
        phi1 = np.asarray(summary["schemes"][key]["controller"]["phi1"])
        # The reset rule fires at k = 0 (ΔH(-1) = 0): φ̂(0) is φ̂(1), the configured initial PG.
        np.testing.assert_allclose(phi[:, 0, :], np.broadcast_to(phi1, (N_SEEDS, L)), rtol=1e-6, atol=0)
        # The controller actually tracks: bounded error well below the reference amplitude.
        assert np.max(np.abs(y_ref[1:] - y[:, 1:])) < 0.2


@pytest.mark.parametrize("scenario", ["scenario1", "scenario2"])
def test_benchmark_metrics_match_npz(bench_runs, scenario):
    d, _, _ = bench_runs[scenario]
    z = np.load(d / f"{scenario}.npz")
    summary = load_strict_json(d / f"{scenario}.json")
    assert summary["config"]["dtype"] == "float32"  # the CLI default (--dtype float64 on request)
    for key in BENCH_SCHEMES:
        m = summary["schemes"][key]["metrics"]
        check_metrics_against_npz(
            m, z["y_ref"], z[f"{key}/y"], z[f"{key}/u"], z[f"{key}/status"] != 0, rtol=1e-4
        )  # float32 trajectories


def test_scenario1_seeds_identical_scenario2_seeds_differ(bench_runs):
    z1 = np.load(bench_runs["scenario1"][0] / "scenario1.npz")
    z2 = np.load(bench_runs["scenario2"][0] / "scenario2.npz")
    j1 = load_strict_json(bench_runs["scenario1"][0] / "scenario1.json")
    j2 = load_strict_json(bench_runs["scenario2"][0] / "scenario2.json")
    for key in BENCH_SCHEMES:
        y1, y2 = z1[f"{key}/y"], z2[f"{key}/y"]
        np.testing.assert_array_equal(y1[0], y1[1])  # no randomness without noise
        np.testing.assert_array_equal(z1[f"{key}/u"][0], z1[f"{key}/u"][1])
        assert j1["schemes"][key]["metrics"]["rmse"]["std"] == 0.0
        assert not np.array_equal(y2[0], y2[1]), key  # each seed draws its own noise
        assert np.max(np.abs(y2[0] - y2[1])) > 1e-7
        assert j2["schemes"][key]["metrics"]["rmse"]["std"] > 0.0
        # ... but the noise is at 90 dB: the outputs stay close to the noiseless ones.
        np.testing.assert_allclose(y2, y1, rtol=0, atol=1e-3)


@pytest.mark.parametrize("scenario", ["scenario1", "scenario2"])
def test_benchmark_stdout_lists_rmse_per_scheme(bench_runs, scenario):
    d, stdout, _ = bench_runs[scenario]
    summary = load_strict_json(d / f"{scenario}.json")
    for key in BENCH_SCHEMES:
        m = summary["schemes"][key]["metrics"]
        match = re.search(rf"^\s*{key}\s+RMSE = ([0-9.]+) ± ([0-9.]+)\s+failed (\d+)/(\d+)", stdout, re.M)
        assert match, f"no RMSE line for {key} in:\n{stdout}"
        assert float(match.group(1)) == pytest.approx(m["rmse"]["mean"], abs=1e-5)
        assert int(match.group(3)) == m["failed"] and int(match.group(4)) == N_SEEDS


# --------------------------------------------------------------------------- observer study


@pytest.mark.slow  # ~10–35 s: the default run stays near 10 min on 2 cores
def test_observer_writes_files_and_json_schema(observer_run):
    d, stdout, rc = observer_run
    assert rc == 0
    assert sorted(p.name for p in d.iterdir()) == ["observer.json", "observer.npz", "observer.png"]
    check_png(d / "observer.png")
    summary = load_strict_json(d / "observer.json")
    z = np.load(d / "observer.npz")
    assert summary["study"] == "observer"
    cfg = summary["config"]
    check_common_config(cfg, z["step/cfdl/y"].dtype)
    assert cfg["trials"] == N_TRIALS
    learning = cfg["learning"]
    assert set(learning) >= {"gamma", "lead", "q_window"}
    assert learning["gamma"] > 0
    assert type(learning["lead"]) is int and type(learning["q_window"]) is int and learning["q_window"] >= 1
    assert cfg["noise"]["signal_power"] == pytest.approx(float(np.mean(z["y_ref"] ** 2)), rel=1e-12)
    res = summary["results"]
    assert set(res) == set(OBS_DISTURBANCES)
    for s in OBS_DISTURBANCES:
        assert set(res[s]) == set(OBS_SCHEMES), s
        for c in OBS_SCHEMES:
            r = res[s][c]
            check_metric_block(r["metrics_last_trial"], N_SEEDS)
            assert len(r["rmse_per_trial_mean"]) == N_TRIALS
            assert all(isinstance(v, float) and v > 0 for v in r["rmse_per_trial_mean"])
            Ly, Lu = (0, 1) if c == "cfdl" else (3, 3)
            check_controller(r["controller"], Ly, Lu)
    # stdout: one RMSE(last trial) line per disturbance and scheme, matching the JSON.
    for s in OBS_DISTURBANCES:
        for c in OBS_SCHEMES:
            match = re.search(rf"^\s*{s}\s+{c}\s+RMSE\(last trial\) = ([0-9.]+)\s+failed (\d+)/(\d+)\s*$", stdout, re.M)
            assert match, f"no line for {s}/{c} in:\n{stdout}"
            assert float(match.group(1)) == pytest.approx(res[s][c]["metrics_last_trial"]["rmse"]["mean"], abs=1e-5)


def test_observer_npz_schema_and_consistency(observer_run):
    d, _, _ = observer_run
    z = np.load(d / "observer.npz")
    summary = load_strict_json(d / "observer.json")
    N, K, J = N_SEEDS, K_STEPS, N_TRIALS
    y_ref = z["y_ref"]
    np.testing.assert_array_equal(y_ref, paper_reference(K))
    for s in OBS_DISTURBANCES:
        assert z[f"{s}/d"].shape == (N, K), s
        assert np.all(np.isfinite(z[f"{s}/d"]))
        for c in OBS_SCHEMES:
            t = f"{s}/{c}"
            y, dhat, rmse_tr, f_ff = z[f"{t}/y"], z[f"{t}/dhat"], z[f"{t}/metrics/rmse"], z[f"{t}/f_ff"]
            assert y.shape == (N, K + 1), t
            assert dhat.shape == (N, K), t
            assert rmse_tr.shape == (N, J), t
            assert f_ff.shape == (N, K), t
            for a in (y, dhat, rmse_tr, f_ff):
                assert np.all(np.isfinite(a)), t
            np.testing.assert_array_equal(y[:, 0], 0.0)
            if c in WITH_OBSERVER:
                assert np.max(np.abs(dhat)) > 1e-6, f"{t}: observer estimate is identically zero"
            else:
                np.testing.assert_array_equal(dhat, 0.0, err_msg=f"{t}: d̂ must be 0 without observer")
            # Only IESO-FFDL learns a feedforward across trials (gamma > 0).
            if c == "ieso_ffdl":
                assert np.max(np.abs(f_ff)) > 1e-6, t
            else:
                np.testing.assert_array_equal(f_ff, 0.0, err_msg=t)
            r = summary["results"][s][c]
            ok = ~np.asarray(z[f"{t}/status_trials"] != 0).any(axis=-1)
            assert r["metrics_last_trial"]["failed"] == int(np.sum(~ok))
            assert ok.all(), t
            # The recorded trajectory is the last trial's: its RMSE is rmse_trials[:, -1].
            rmse_last = per_seed_metrics(y_ref, y, z[f"{t}/u"])["rmse"]
            np.testing.assert_allclose(rmse_tr[:, -1], rmse_last, rtol=1e-6)
            assert r["metrics_last_trial"]["rmse"]["mean"] == pytest.approx(float(rmse_last.mean()), rel=1e-6)
            np.testing.assert_allclose(r["rmse_per_trial_mean"], rmse_tr.mean(axis=0), rtol=1e-9)


def test_observer_random_walk_differs_between_seeds(observer_run):
    d, _, _ = observer_run
    z = np.load(d / "observer.npz")
    w = z["random_walk/d"]
    assert np.max(np.abs(w)) > 0
    assert not np.allclose(w[0], w[1])


# --------------------------------------------------------------------------- argument errors


@pytest.mark.parametrize(
    "argv, message",
    [
        (["reproduce", "scenario1", "--seeds", "0"], "--seeds"),
        (["reproduce", "scenario1", "--steps", "-3"], "--steps"),
        (["reproduce", "scenario1", "--steps", "0"], "--steps"),
        (["reproduce", "observer", "--trials", "0"], "--trials"),
        (["reproduce", "scenario1", "--seeds", "two"], "--seeds"),
        (["reproduce", "scenario1", "--steps", "1.5"], "--steps"),
        (["reproduce", "scenario3"], "scenario3"),
        (["reproduce"], "scenario"),
        ([], "command"),
    ],
)
def test_bad_arguments_exit_2_with_message(argv, message, tmp_path, capsys):
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--out", str(out)] if argv else argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "error" in err and message in err, err
    assert not out.exists(), "nothing may be written when the arguments are rejected"


# --------------------------------------------------------------------------- console script


def _console_script() -> Path:
    exe = Path(sys.executable).parent / ("mfacjax.exe" if os.name == "nt" else "mfacjax")
    assert exe.exists(), f"console script not installed next to {sys.executable}"
    return exe


def test_console_script_end_to_end(tmp_path):
    out = tmp_path / "cli_out"
    env = {**os.environ, "JAX_PLATFORMS": os.environ.get("JAX_PLATFORMS", "cpu")}
    proc = subprocess.run(
        [
            str(_console_script()),
            "reproduce",
            "scenario2",
            "--seeds",
            str(N_SEEDS),
            "--steps",
            str(K_STEPS),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["scenario2.json", "scenario2.npz", "scenario2.png"]
    check_png(out / "scenario2.png")
    summary = load_strict_json(out / "scenario2.json")
    z = np.load(out / "scenario2.npz")
    # A fresh process does not inherit the test suite's x64 setting: the config records the dtype used.
    check_common_config(summary["config"], z["cfdl/y"].dtype)
    rtol = 1e-6 if z["cfdl/y"].dtype == np.float64 else 1e-4
    for key, (Ly, Lu) in BENCH_SCHEMES.items():
        rec = summary["schemes"][key]
        check_controller(rec["controller"], Ly, Lu)
        m = rec["metrics"]
        check_metric_block(m, N_SEEDS)
        rmse = per_seed_metrics(z["y_ref"], z[f"{key}/y"], z[f"{key}/u"])["rmse"]
        assert m["rmse"]["mean"] == pytest.approx(float(rmse.mean()), rel=rtol)
        match = re.search(rf"^\s*{key}\s+RMSE = ([0-9.]+) ± ([0-9.]+)\s+failed (\d+)/(\d+)", proc.stdout, re.M)
        assert match, f"no RMSE line for {key} in:\n{proc.stdout}"
        assert float(match.group(1)) == pytest.approx(m["rmse"]["mean"], abs=1e-5)
        assert float(match.group(1)) == pytest.approx(float(rmse.mean()), abs=2e-5)
        assert (int(match.group(3)), int(match.group(4))) == (m["failed"], N_SEEDS)


def test_console_script_rejects_bad_seeds(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "mfacjax.cli", "reproduce", "scenario1", "--seeds", "0", "--out", str(tmp_path / "x")],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 2
    assert "--seeds" in proc.stderr and "must be an integer >= 1" in proc.stderr
    assert not (tmp_path / "x").exists()


# --------------------------------------------------------------------------- every seed diverged


def test_main_reports_fully_diverged_schemes(tmp_path, monkeypatch):
    """When every seed of a scheme diverges the JSON metrics are ``null``; ``main`` must still
    print its per-scheme summary (as the observer branch does) instead of crashing on ``None``."""
    from mfacjax import scenarios
    from mfacjax.scenarios import paper

    # Same shapes as the module's benchmark runs (jit cache hit); a tiny divergence bound makes
    # every run leave the valid region at once.
    scenarios.names()  # the built-in registry is loaded before it is patched
    monkeypatch.setitem(scenarios._REGISTRY, "scenario1", lambda **kw: paper.scenario1(**{"y_bound": 1e-3, **kw}))
    out = tmp_path / "div"
    rc, stdout = run_main(
        ["reproduce", "scenario1", "--seeds", str(N_SEEDS), "--steps", str(K_STEPS), "--out", str(out)]
    )
    assert rc == 0
    summary = load_strict_json(out / "scenario1.json")
    for key in BENCH_SCHEMES:
        m = summary["schemes"][key]["metrics"]
        assert m["failed"] == N_SEEDS and m["failures"]["bound_exceeded"] == N_SEEDS
        assert m["rmse"]["mean"] is None and m["rmse"]["std"] is None and m["rmse"]["n"] == 0
        assert re.search(rf"^\s*{key}\s+RMSE\b.*failed {N_SEEDS}/{N_SEEDS}", stdout, re.M), stdout


def test_trials_rejected_for_benchmark_scenarios(tmp_path, capsys):
    """--trials only means something for the observer study; elsewhere it is an error, not ignored."""
    with pytest.raises(SystemExit) as exc:
        main(["reproduce", "scenario1", "--trials", "3", "--out", str(tmp_path / "x")])
    assert exc.value.code == 2
    assert "--trials" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
