"""A user's first hour (issue 7): large runs in bounded memory, outputs checked before work,
atomic writes, ``--gains`` round trip, and bad input refused by name (one test per family)."""

from __future__ import annotations

import json
import math
import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.cli import main
from mfacjax.controllers import cfdl, ffdl
from mfacjax.environment import Environment
from mfacjax.loops import siso
from mfacjax.plants import PaperBenchmark
from mfacjax.references import paper_reference
from mfacjax.sim import save_npz, seed_keys, simulate, write_text_atomic

EXE = Path(sys.executable).parent / "mfacjax"


# ----------------------------------------------------------------------------- scale
@pytest.mark.slow  # ~10–35 s: the default run stays near 10 min on 2 cores
def test_100k_seeds_metrics_only_under_1_gib(tmp_path):
    """``reproduce scenario2 --seeds 100000 --record metrics``: peak RSS of the process < 1 GiB."""
    # VmHWM of the child's own address space: getrusage's ru_maxrss survives execve, so it would
    # report the (larger) peak of the pytest process that forked it.
    script = (
        "import sys; from mfacjax.cli import main; rc = main(sys.argv[1:]); "
        "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0].split()[1]; "
        "print('PEAK_MIB', int(hwm) / 1024); sys.exit(rc)"
    )
    out = tmp_path / "big"
    t0 = time.perf_counter()
    p = subprocess.run(
        [
            sys.executable,
            "-c",
            script,
            "reproduce",
            "scenario2",
            "--seeds",
            "100000",
            "--record",
            "metrics",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    wall = time.perf_counter() - t0
    assert p.returncode == 0, p.stderr
    peak = float(p.stdout.split("PEAK_MIB")[1].split()[0])
    assert peak < 1024, f"peak RSS {peak:.0f} MiB"
    summary = json.loads((out / "scenario2.json").read_text())
    assert summary["config"]["seeds"] == 100000 and summary["config"]["record"] == "metrics"
    z = np.load(out / "scenario2.npz")
    assert z["ffdl/metrics/rmse"].shape == (100000,) and "ffdl/y" not in z
    assert not (out / "scenario2.png").exists()
    print(f"100k seeds: {wall:.1f} s, peak RSS {peak:.0f} MiB")


@pytest.mark.slow
def test_figure_cost_does_not_grow_with_seeds(tmp_path):
    """``--record full``: 10 000 seeds take at most 2x the time of 1 000 (figures draw ≤ 64)."""
    times = {}
    for n in (1000, 10000):
        t0 = time.perf_counter()
        assert main(["reproduce", "scenario1", "--seeds", str(n), "--no-npz", "--out", str(tmp_path / str(n))]) == 0
        times[n] = time.perf_counter() - t0
    assert times[10000] < 2.0 * times[1000], times


# ----------------------------------------------------------------------------- outputs
@pytest.mark.parametrize("kind", ["file", "under_file"])
def test_bad_out_fails_before_simulating(tmp_path, capsys, monkeypatch, kind):
    f = tmp_path / "a_file"
    f.write_text("x")
    out = f if kind == "file" else f / "sub"
    import mfacjax.studies as studies

    def boom(*a, **k):  # a simulation must never start
        raise AssertionError("simulated before checking --out")

    monkeypatch.setattr(studies, "run", boom)
    with pytest.raises(SystemExit) as exc:
        main(["reproduce", "scenario1", "--seeds", "1", "--out", str(out)])
    assert exc.value.code == 2
    assert "--out" in capsys.readouterr().err


def test_interrupted_write_leaves_previous_file(tmp_path, monkeypatch):
    path = tmp_path / "r.npz"
    save_npz(path, {"a": np.arange(3)})
    before = path.read_bytes()

    def failing_savez(f, **arrays):
        f.write(b"half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez", failing_savez)
    with pytest.raises(KeyboardInterrupt):
        save_npz(path, {"a": np.arange(5)})
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.npz"]  # no temp file left


def test_written_files_have_ordinary_permissions(tmp_path):
    p = write_text_atomic(tmp_path / "x.json", "{}")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask


def _reproduce_with(*, gains_file, out) -> int:
    """``mfacjax reproduce scenario1`` on 2 seeds × 100 steps with a gains file, no figure."""
    argv = ["reproduce", "scenario1", "--seeds", "2", "--steps", "100", "--gains", str(gains_file), "--no-plot"]
    return main([*argv, "--out", str(out)])


def test_gains_round_trip(tmp_path):
    """A gains.json read with --gains reaches every controller; the params a run records, written
    back as a gains file, reproduce it exactly."""
    from mfacjax.studies.settings import write_gains

    gains = write_gains(
        tmp_path / "gains.json",
        "scenario1",
        None,
        {"controller.lam": 2.0, "controller.rho.*": 0.45, "controller.pg.mu": 0.7, "controller.pg.eta": 0.9},
    )
    a, b = tmp_path / "a", tmp_path / "b"
    assert _reproduce_with(gains_file=gains, out=a) == 0
    ja = json.loads((a / "scenario1.json").read_text())
    assert ja["config"]["gains_file"] == str(gains)
    # as given, no float32 artefact
    assert ja["config"]["settings"] == [
        "controller.lam=2",
        "controller.rho.*=0.45",
        "controller.pg.mu=0.7",
        "controller.pg.eta=0.9",
    ]
    for key in ("cfdl", "pfdl", "ffdl"):
        rec = ja["schemes"][key]["controller"]
        assert rec["lambda"] == 2.0
        np.testing.assert_allclose(rec["rho"], 0.45, rtol=1e-7)
        assert rec["mu"] == pytest.approx(0.7, rel=1e-7) and rec["eta"] == pytest.approx(0.9, rel=1e-7)
    ran = ja["config"]["params"]["ffdl"]  # what ran, by dotted path
    paths = ["controller.lam", "controller.pg.mu", "controller.pg.eta", *(f"controller.rho.{i}" for i in range(6))]
    back = write_gains(tmp_path / "ran.json", "scenario1", "ffdl", {p: ran[p] for p in paths})
    assert _reproduce_with(gains_file=back, out=b) == 0
    jb = json.loads((b / "scenario1.json").read_text())
    assert jb["config"]["params"]["ffdl"] == ran
    assert ja["schemes"]["ffdl"] == jb["schemes"]["ffdl"]
    za, zb = np.load(a / "scenario1.npz"), np.load(b / "scenario1.npz")
    np.testing.assert_array_equal(za["ffdl/y"], zb["ffdl/y"])


def _gains_file(gains: dict) -> dict:
    return {"scenario": "scenario1", "controller": None, "gains": gains}


@pytest.mark.parametrize(
    "content, message",
    [
        (_gains_file({"controller.lamda": 1.0}), "controller.lamda: unknown parameter path 'controller.lamda'"),
        (_gains_file({"controller.lam": -1.0}), "controller.lam must lie in"),
        (_gains_file({"controller.rho.*": 2.0}), "controller.rho.* must lie in"),
        ({"lam": 1.0}, "not a gains.json"),
        (
            {**_gains_file({"controller.lam": 1.0}), "scenario": "mimo"},
            "the gains are for scenario 'mimo', not 'scenario1'",
        ),
    ],
)
def test_bad_gains_file_named(tmp_path, capsys, content, message):
    g = tmp_path / "g.json"
    g.write_text(json.dumps(content))
    with pytest.raises(SystemExit):
        main(["reproduce", "scenario1", "--gains", str(g), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert f"--gains {str(g)!r}" in err and message in err
    assert not (tmp_path / "o").exists()


def test_version_flag(capsys):
    import mfacjax

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and mfacjax.__version__ in capsys.readouterr().out


# ----------------------------------------------------------------------------- bad input, by name
LOOP = siso(PaperBenchmark(), cfdl())


@pytest.mark.parametrize(
    "y_ref, message",
    [
        ([0.0, 0.1, 0.2], "y_ref must be a 1-D array"),
        (0.5, "y_ref must be a 1-D array"),
        (np.zeros((3, 2)), "y_ref must be a 1-D array"),
        (np.arange(4), "y_ref must be a floating-point array"),
        (np.array([0.0]), "at least 2 samples"),
        (np.array([0.0, np.nan, 0.1]), "y_ref must be finite"),
    ],
)
def test_y_ref_refused_by_name(y_ref, message):
    with pytest.raises(ValueError, match=message):
        LOOP.inputs(y_ref)


@pytest.mark.parametrize(
    "keys, message",
    [
        (lambda: jax.random.key(0), r"keys must have shape \(B,\)"),
        (lambda: jax.random.PRNGKey(0)[None], "typed PRNG key array"),
        (lambda: np.zeros(3), "typed PRNG key array"),
    ],
)
def test_keys_refused_by_name(keys, message):
    p = LOOP.params()
    with pytest.raises(ValueError, match=message):
        simulate(LOOP, p, keys(), LOOP.inputs(jnp.asarray(paper_reference(10))))


@pytest.mark.parametrize("chunk", [0, -4])
def test_chunk_size_refused_by_name(chunk):
    with pytest.raises(ValueError, match="chunk_size must be an integer >= 1"):
        simulate(LOOP, LOOP.params(), seed_keys(0, 4), LOOP.inputs(jnp.asarray(paper_reference(10))), chunk_size=chunk)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: PaperBenchmark().params(a_period=0.0), "a_period must lie in"),
        (lambda: PaperBenchmark().params(a_bias=math.nan), "a_bias must lie in"),
        (lambda: PaperBenchmark().params(a_amp=math.inf), "a_amp must lie in"),
        (lambda: Environment("sine").params(amplitude=math.nan), "amplitude must lie in"),
        (lambda: Environment("sine").params(period=-1.0), "period must lie in"),
        (lambda: Environment("none").params(noise_std=1e-3), "noise_std=0.001 has no effect"),
        (lambda: Environment("step", noise=True).params(walk_std=0.1), "walk_std=0.1 has no effect"),
        (lambda: Environment("random_walk").params(walk_std=-1.0), "walk_std must lie in"),
        (lambda: ffdl(1, 1).params(phi_p1=math.nan), "phi_p1 must lie in"),
        (lambda: ffdl(1, 1).params(phi_p1=0.0), "pivot element phi1"),
        (lambda: ffdl(1, 1).params(rho=[0.5, 0.5, 0.5]), "rho must be a scalar or have length"),
    ],
)
def test_plant_env_controller_parameters_refused_by_name(make, message):
    with pytest.raises(ValueError, match=message):
        make()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["reproduce", "scenario1", "--seeds", "0"], "--seeds must be an integer >= 1, got 0"),
        (["reproduce", "scenario1", "--seed", "-1"], "--seed must be an integer >= 0, got -1"),
        (["reproduce", "observer", "--record", "metrics"], "--record metrics applies"),
        (["reproduce", "scenario1", "--gains", "/nonexistent/g.json"], "--gains"),
    ],
)
def test_cli_messages_name_the_option(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
