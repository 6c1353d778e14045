"""Every command checks its options and input files before any work (``mfacjax <command>``
in-process through :func:`mfacjax.cli.main`):

* an ``--out`` that cannot be created fails within seconds, by name, with exit code 2 and no
  traceback, in every command;
* ``--gains`` with a NaN value or with the gains of another scenario fails by name, and nothing
  is written in ``--out``;
* an option combination that does nothing (``--lhs`` without ``--sweep``) is refused;
* ``maneuver`` refuses an unwritable ``--out`` before it simulates.
"""

from __future__ import annotations

import contextlib
import io
import json
import time
from pathlib import Path

import pytest

from mfacjax.cli import main

FORBIDDEN = "/proc/forbidden"
#: seconds a refusal may take (under a loaded 2-core machine: imports and a params build, no simulation)
WITHIN_S = 20.0
MANEUVER_WITHIN_S = 5.0


def refuse(argv: list[str]) -> tuple[str, float]:
    """Run ``mfacjax argv`` expecting a refusal: ``(stderr, seconds)``; asserts exit code 2, no
    traceback, nothing on stdout."""
    err, out = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out), pytest.raises(SystemExit) as exc:
        main(argv)
    wall = time.perf_counter() - t0
    text = err.getvalue()
    assert exc.value.code == 2, f"exit code {exc.value.code}; stderr:\n{text}"
    assert "Traceback" not in text and "Traceback" not in out.getvalue(), text
    return text, wall


def nothing_written(out: Path) -> None:
    assert not out.exists() or not any(out.iterdir()), f"{out} holds {sorted(p.name for p in out.iterdir())}"


@pytest.fixture(scope="module")
def montecarlo_json(tmp_path_factory) -> Path:
    """A small finished Monte Carlo run (the input of ``replay``)."""
    d = tmp_path_factory.mktemp("mc")
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["montecarlo", "--seeds", "2", "--steps", "20", "--no-plot", "--out", str(d)]) == 0
    return d / "montecarlo.json"


def _write(path: Path, data: dict) -> Path:
    path.write_text(json.dumps(data))
    return path


def nan_gains(directory: Path, command: str) -> Path:
    """A gains file of the command's own scenario with a NaN (``json.dumps`` writes ``NaN``, not
    strict JSON: what a hand edit or a broken run leaves)."""
    scenario, path = ("lv2", "heading.controller.lam") if command == "demo" else ("benchmark", "controller.lam")
    return _write(
        directory / "nan_gains.json", {"scenario": scenario, "controller": None, "gains": {path: float("nan")}}
    )


@pytest.fixture
def lv2_gains(tmp_path) -> Path:
    return _write(
        tmp_path / "lv2_gains.json",
        {"scenario": "lv2", "controller": "ieso_ffdl", "gains": {"heading.controller.lam": 0.5}},
    )


@pytest.fixture
def bench_gains(tmp_path) -> Path:
    return _write(
        tmp_path / "bench_gains.json", {"scenario": "benchmark", "controller": "ffdl", "gains": {"controller.lam": 0.5}}
    )


COMMANDS = {
    "reproduce": ["reproduce", "scenario1", "--seeds", "2", "--steps", "20"],
    "demo": ["demo", "--seeds", "2", "--trials", "1", "--steps", "100"],
    "montecarlo": ["montecarlo", "--seeds", "2", "--steps", "20"],
    "tune": ["tune", "--steps", "1", "--seeds", "4", "--test-seeds", "4", "--horizon", "20"],
    "maneuver": ["maneuver", "speed", "--seconds", "1"],
}


@pytest.mark.parametrize("command", [*COMMANDS, "replay"])
@pytest.mark.parametrize("where", ["proc", "under_a_file"])
def test_an_out_that_cannot_be_created_is_refused_by_name(command, where, tmp_path, request):
    if where == "proc":
        out = FORBIDDEN
    else:
        (tmp_path / "afile").write_text("x")
        out = str(tmp_path / "afile" / "out")
    argv = (
        [command, str(request.getfixturevalue("montecarlo_json"))] if command == "replay" else COMMANDS[command]
    ) + ["--out", out]
    err, wall = refuse(argv)
    assert "--out" in err and out in err, err
    assert wall < WITHIN_S, f"{command}: refused after {wall:.1f} s"
    assert not Path(out).exists()


@pytest.mark.parametrize("command", ["reproduce", "demo", "montecarlo", "tune"])
def test_gains_with_a_nan_are_refused_and_nothing_is_written(command, tmp_path):
    out = tmp_path / "out"
    err, wall = refuse(COMMANDS[command] + ["--gains", str(nan_gains(tmp_path, command)), "--out", str(out)])
    assert "--gains" in err and "controller.lam" in err and "finite" in err, err
    assert wall < WITHIN_S
    nothing_written(out)


@pytest.mark.parametrize("command", ["reproduce", "demo", "montecarlo", "tune"])
def test_gains_of_another_scenario_are_refused_and_nothing_is_written(command, lv2_gains, bench_gains, tmp_path):
    out = tmp_path / "out"
    gains, theirs = (bench_gains, "benchmark") if command == "demo" else (lv2_gains, "lv2")
    err, wall = refuse(COMMANDS[command] + ["--gains", str(gains), "--out", str(out)])
    assert "--gains" in err and repr(theirs) in err, err
    assert wall < WITHIN_S
    nothing_written(out)


def test_gains_that_are_not_a_gains_file_are_refused(tmp_path):
    bad = _write(tmp_path / "other.json", {"lam": 0.5})
    out = tmp_path / "out"
    err, _ = refuse(COMMANDS["montecarlo"] + ["--gains", str(bad), "--out", str(out)])
    assert "--gains" in err and "gains.json" in err, err
    err, _ = refuse(COMMANDS["montecarlo"] + ["--gains", str(tmp_path / "missing.json"), "--out", str(out)])
    assert "--gains" in err and "missing.json" in err, err
    nothing_written(out)


def test_lhs_without_a_sweep_is_refused(tmp_path):
    out = tmp_path / "out"
    err, _ = refuse(COMMANDS["montecarlo"] + ["--lhs", "4", "--out", str(out)])
    assert "--lhs" in err and "--sweep" in err, err
    nothing_written(out)


def test_maneuver_refuses_an_unwritable_out_before_it_simulates(tmp_path, monkeypatch):
    from mfacjax.studies import maneuvers

    def no_simulation(*a, **k):
        raise AssertionError("maneuver simulated before checking --out")

    monkeypatch.setattr(maneuvers, "run_trial", no_simulation)
    (tmp_path / "afile").write_text("x")
    for out in (FORBIDDEN, str(tmp_path / "afile" / "out"), str(tmp_path / "afile")):
        # the full default trial: a late check would cost the whole simulation
        err, wall = refuse(["maneuver", "speed", "--out", out])
        assert "--out" in err and out in err, err
        assert wall < MANEUVER_WITHIN_S, f"refused after {wall:.1f} s"
