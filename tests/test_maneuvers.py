"""Manoeuvring trials against Fossen's REMUS 100 model, T-SEA I speed, and the CLI.

Reference values: computed by ``python tests/oracles/remus100_fossen.py`` — an independent NumPy
re-implementation of Fossen's MSS ``remus100.m`` (2024–2025 revision; see the oracle's docstring
for what it follows), RK4 at h = 0.05 s, the same trial definitions (60 s approach at 1525 rpm,
steady values = mean of the last 10 s). ``test_oracle_reference_values`` (slow) recomputes them.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from mfacjax.cli import main
from mfacjax.studies import maneuvers as M
from mfacjax.plants.auv.presets import KNOT

# Fossen's REMUS 100 model (oracle), see the module docstring.
FOSSEN = {
    "steady_speed_mps": 2.5402,           # 1525 rpm (Fossen: "2.5 m/s at 1525 rpm")
    "turning_diameter_m_15": 36.62,       # δ_r = 15°
    "turning_diameter_m_10": 48.63,       # δ_r = 10°
    "steady_pitch_deg": -20.22,           # δ_s = 5° (nose down)
}
TOL = 0.15


def _close(got, ref, tol=TOL):
    return abs(got - ref) <= tol * abs(ref)


def test_remus100_steady_speed_within_15pct_of_fossen():
    res, _ = M.speed_trial("remus100", 1525.0, 120.0)
    assert res["steady"]
    assert _close(res["steady_speed_mps"], FOSSEN["steady_speed_mps"]), res
    assert 0 < res["time_to_90pct_s"] < 20


@pytest.mark.parametrize("deg", [15, 10])
def test_remus100_turning_diameter_within_15pct_of_fossen(deg):
    res, _ = M.turn_trial("remus100", 1525.0, float(deg), 120.0)
    assert _close(res["turning_diameter_m"], FOSSEN[f"turning_diameter_m_{deg}"]), res
    assert res["steady_yaw_rate_degps"] > 0  # positive rudder: starboard turn
    assert 0 < res["transfer_m"] < res["advance_m"] < res["tactical_diameter_m"] * 1.2
    assert res["tactical_diameter_m"] > 0.7 * res["turning_diameter_m"]


def test_remus100_steady_pitch_within_15pct_of_fossen():
    res, _ = M.pitch_trial("remus100", 1525.0, 5.0, 90.0)
    assert _close(res["steady_pitch_deg"], FOSSEN["steady_pitch_deg"]), res
    assert res["steady_depth_rate_mps"] > 0  # positive stern plane: nose down, dives


def test_tsea1_reaches_2_5_knots_at_full_shaft_speed():
    res, _ = M.speed_trial("tsea1", None, 120.0)
    assert abs(res["steady_speed_mps"] - 2.5 * KNOT) <= 0.05 * 2.5 * KNOT, res


def test_zigzag_overshoots():
    res, _ = M.zigzag_trial("remus100", None, 10.0, 10.0, 30.0)
    assert 0 < res["first_overshoot_deg"] < 20 and 0 < res["second_overshoot_deg"] < 20
    assert len(res["reversal_times_s"]) >= 3


@pytest.mark.slow  # ~10–35 s: the default run stays near 10 min on 2 cores
def test_open_loop_batch_one_key_one_ocean():
    """The open loop in an ocean, batched by mfacjax.sim.simulate (chunked): each run equals its
    key's single rollout, and different keys give different oceans (different tracks)."""
    import jax
    import jax.numpy as jnp

    from mfacjax.loops.open_loop import OpenLoop
    from mfacjax.ocean import Ocean
    from mfacjax.plants.auv import AUV
    from mfacjax.sim import SaveAt, rollout, simulate

    v, o = AUV(), Ocean(noise=False, n_waves=8)
    pv = v.params()
    loop = OpenLoop(v, o)
    p = loop.params(pv, o.params(), v.init(pv, down=1.0, u=2.0, rpm=1200.0))
    xs = loop.inputs(np.full(40, 0.1), np.zeros(40), np.full(40, 1200.0))
    keys = jax.random.split(jax.random.key(1), 3)
    save = SaveAt(fn=lambda out: out.y.east)
    batch = np.asarray(simulate(loop, p, keys, xs, save=save, chunk_size=1).trajectory)
    one = np.asarray(jax.jit(lambda k: rollout(loop, p, k, xs, save=save).trajectory)(keys[2]))
    np.testing.assert_allclose(batch[2], one, rtol=0, atol=1e-12)
    assert np.all(np.abs(np.diff(batch[:, -1])) > 1e-3)
    assert jnp.all(jnp.isfinite(batch))


def test_cli_turn_writes_json_and_png(tmp_path):
    rc = main(
        ["maneuver", "turn", "--vehicle", "remus100", "--seconds", "40", "--approach", "20", "--out", str(tmp_path)]
    )
    assert rc == 0
    rec = json.loads((tmp_path / "maneuver_turn.json").read_text())
    for k in ("turning_diameter_m", "tactical_diameter_m", "advance_m", "transfer_m", "steady_yaw_rate_degps",
              "steady_speed_mps", "drift_angle_deg"):
        assert math.isfinite(rec["results"][k]), k
    assert rec["vehicle"] == "remus100" and rec["integrator"]["method"] == "RK4"
    assert rec["inputs"]["rudder_deg"] == 15.0 and rec["inputs"]["rpm"] == 1525.0
    assert "jax" in rec["versions"]
    png = tmp_path / "maneuver_turn.png"
    assert png.stat().st_size > 10000
    assert sorted(os.listdir(tmp_path)) == ["maneuver_turn.json", "maneuver_turn.png"]  # no temporary file left


def test_cli_pitch_with_ocean(tmp_path):
    rc = main(["maneuver", "pitch", "--vehicle", "tsea1", "--seconds", "20", "--approach", "10", "--current", "--waves",
                 "--out", str(tmp_path), "--no-figure"])
    assert rc == 0
    rec = json.loads((tmp_path / "maneuver_pitch.json").read_text())
    assert rec["ocean"]["current"] and rec["ocean"]["waves"]
    assert math.isfinite(rec["results"]["steady_pitch_deg"])


@pytest.mark.parametrize("argv, name", [
    (["turn", "--seconds", "-1"], "--seconds"),
    (["turn", "--rpm", "0"], "--rpm"),
    (["turn", "--rudder", "120"], "--rudder"),
    (["turn", "--vehicle", "nautilus"], "--vehicle"),
    (["spin"], "kind"),
    (["speed", "--rudder", "10"], "--rudder applies to the turn/zigzag trial, not speed"),
    (["turn", "--stern", "5"], "--stern applies to the pitch trial, not turn"),
    (["pitch", "--heading", "5"], "--heading applies to the zigzag trial, not pitch"),
    (["speed", "--approach", "10"], "--approach applies to the turn/pitch/zigzag trial, not speed"),
])
def test_cli_errors_name_the_option(argv, name, capsys, tmp_path):
    with pytest.raises(SystemExit) as e:
        main(["maneuver", *argv, "--out", str(tmp_path / "never")])
    assert e.value.code == 2
    assert name in capsys.readouterr().err
    assert not (tmp_path / "never").exists()


def test_maneuver_is_a_command():
    from mfacjax.cli import COMMANDS, build_parser
    from mfacjax.cli import maneuver

    args = build_parser(["maneuver"]).parse_args(["maneuver", "speed", "--vehicle", "tsea1"])
    assert COMMANDS[args.command][0] == maneuver.__name__ and args.kind == "speed" and args.vehicle == "tsea1"


@pytest.mark.slow
def test_oracle_reference_values():
    """Recompute the FOSSEN table with the oracle (about 10 s of NumPy)."""
    import sys

    sys.path.insert(0, os.path.dirname(__file__))
    from oracles.remus100_fossen import trials

    got = trials()
    for k, ref in FOSSEN.items():
        assert abs(got[k] - ref) < 1e-3 * abs(ref) + 0.01, (k, got[k], ref)


def test_cli_kinds_are_the_trial_table():
    """The CLI's written-out trial names (no JAX at parse time) are the table's, in its order;
    the defaults derive from the table."""
    from mfacjax.cli import maneuver

    assert maneuver.KINDS == M.KINDS == tuple(k.name for k in M.TABLE)
    assert M.DEFAULT_SECONDS == {k.name: k.seconds for k in M.TABLE}
    with pytest.raises(ValueError, match="kind must be one of"):
        M.kind("spin")
