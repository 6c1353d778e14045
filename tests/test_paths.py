"""Paths of lines and arcs (mfacjax.guidance.paths): fillet geometry by hand, the cross-track
error and arc length on an arc, r = 0 identical to the polyline, LOS converging on an arc, the
alignment of trials by arc length, and path files."""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.guidance import (
    LOS,
    LV2_WAYPOINTS,
    LOSInputs,
    Path,
    arc_length_grid,
    as_path,
    feasible_radius,
    from_grid,
    path_errors,
    path_projection,
    read_path,
    to_grid,
    waypoints,
)

#: a 90° starboard turn: north 100 m, then east 100 m
CORNER = ((0.0, 0.0, 0.0), (100.0, 0.0, 0.0), (100.0, 100.0, 10.0))


def test_a_fillet_is_tangent_to_both_legs_with_the_radius_and_length_by_hand():
    el = Path(CORNER, 40.0).elements()
    # line (0,0)→(60,0), arc centre (60, 40) radius 40 through (100, 40), line (100,40)→(100,100)
    assert el["turn"].tolist() == [0.0, 1.0, 0.0]
    np.testing.assert_allclose(el["end"][0][:2], [60.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(el["center"][1], [60.0, 40.0], atol=1e-12)
    np.testing.assert_allclose(el["start"][2][:2], [100.0, 40.0], atol=1e-12)
    np.testing.assert_allclose(el["length"], [60.0, 40.0 * math.pi / 2, 60.0], atol=1e-12)
    assert el["end"][1][2] == pytest.approx(4.0)  # depth linear along the second leg: 40 m of 100
    assert Path(CORNER, 40.0).length == pytest.approx(120.0 + 20.0 * math.pi)
    assert Path(CORNER, 40.0).max_curvature == pytest.approx(1 / 40.0) and Path(CORNER).max_curvature == math.inf


def test_cross_track_and_arc_length_on_an_arc_by_hand():
    g = Path(CORNER, 40.0).geometry(jnp.float32)
    # 5 m outside the arc at its middle (45° about the centre (60, 40)): port of the path, y = 5 m
    ang = -math.pi / 4
    n, e = 60.0 + 45.0 * math.cos(ang), 40.0 + 45.0 * math.sin(ang)
    h, dz, dist, s = jax.jit(path_projection)(g, jnp.float32(n), jnp.float32(e), jnp.float32(3.0))
    assert float(h) == pytest.approx(5.0, abs=1e-4)
    assert float(s) == pytest.approx(60.0 + 10.0 * math.pi, abs=1e-3)
    assert float(dz) == pytest.approx(3.0 - 2.0, abs=1e-4)  # path depth at the arc's middle: 2 m
    assert float(dist) == pytest.approx(math.hypot(5.0, 1.0), abs=1e-4)
    # on the circle's far side, away from the arc: the nearest path points are on the legs
    far = (60.0 - 40.0 * math.cos(ang), 40.0 - 40.0 * math.sin(ang))
    h_far = jax.jit(path_projection)(g, jnp.float32(far[0]), jnp.float32(far[1]), jnp.float32(0.0))[0]
    assert float(h_far) == pytest.approx(40.0 + 40.0 * math.sin(math.pi / 4), abs=1e-3)
    # the end of the arc is reached past its end radius only (not behind its start, nor before its end)
    p_arc = LOS("los").params(Path(CORNER, 40.0), dtype=jnp.float32)
    for d, want in ((math.pi / 4 + 0.05, True), (math.pi / 4 - 0.05, False), (-math.pi + 0.05, False), (0.0, False)):
        a_ = ang + d  # polar angle about the centre, from the arc's middle
        pos = LOSInputs(
            jnp.float32(60.0 + 45.0 * math.cos(a_)), jnp.float32(40.0 + 45.0 * math.sin(a_)), jnp.float32(0.0)
        )
        assert bool(jax.jit(LOS.reached)(p_arc, jnp.int32(1), pos)) is want, d
    # the guidance on the arc element: signed y_e (outside a starboard turn is port: negative), π_h 45°
    los = LOS("los")
    p = los.params(Path(CORNER, 40.0), dtype=jnp.float32)
    st = los.init(p)._replace(segment=jnp.int32(1))
    _, out = jax.jit(los.step)(p, st, LOSInputs(jnp.float32(n), jnp.float32(e), jnp.float32(3.0)))
    assert int(out.segment) == 1
    assert float(out.cross_track) == pytest.approx(-5.0, abs=1e-4)
    assert float(out.path_angle) == pytest.approx(math.pi / 4, abs=1e-5)
    assert float(out.path_s) == pytest.approx(60.0 + 10.0 * math.pi, abs=1e-3)


def test_path_s_grows_along_the_path_and_reaches_its_length():
    path = Path(LV2_WAYPOINTS, 50.0)
    pts = path.polyline(0.5)
    g = path.geometry(jnp.float32)
    h, _, _, s = jax.jit(jax.vmap(lambda n, e, d: path_projection(g, n, e, d)))(*jnp.asarray(pts.T, jnp.float32))
    s = np.asarray(s)
    assert float(np.max(np.asarray(h))) < 1e-2
    assert np.all(np.diff(s) > 0.0)
    assert s[-1] == pytest.approx(path.length, rel=1e-5)
    # the guidance's path_s along the same points, element switching by arc length included
    los = LOS("los")
    p = los.params(path, dtype=jnp.float32)

    def body(st, x):
        st, o = los.step(p, st, LOSInputs(x[0], x[1], x[2]))
        return st, (o.path_s, o.segment, o.done, o.cross_track)

    _, (ps, seg, done, ye) = jax.jit(lambda xs: jax.lax.scan(body, los.init(p), xs))(jnp.asarray(pts, jnp.float32))
    ps, seg = np.asarray(ps), np.asarray(seg)
    assert np.all(np.diff(ps) >= -1e-3) and np.all(np.diff(seg) >= 0) and seg[-1] == 7
    assert float(np.max(np.abs(np.asarray(ye)))) < 1e-2
    assert bool(np.asarray(done)[-1]) and not np.asarray(done)[: len(pts) // 2].any()


def test_zero_radius_is_the_polyline_bit_for_bit():
    rng = np.random.default_rng(1)
    q = jnp.asarray(rng.uniform(-20, 250, (3, 400)) * np.array([[1.0], [1.0], [0.05]]), jnp.float32)
    wp = jnp.asarray(waypoints(), jnp.float32)
    g = Path(LV2_WAYPOINTS).geometry(jnp.float32)
    a = jax.jit(jax.vmap(lambda n, e, d: path_errors(wp, n, e, d)))(*q)
    b = jax.jit(jax.vmap(lambda n, e, d: path_projection(g, n, e, d)[:3]))(*q)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    # the same guidance outputs from the array and from Path(r = 0), and no arc arithmetic in either
    los = LOS("alos")
    pa, pb = los.params(waypoints(), dtype=jnp.float32), los.params(Path(LV2_WAYPOINTS, 0.0), dtype=jnp.float32)
    assert pa.path.arc.shape == (0, 9) and pa.path.start.shape == (5, 3)

    @jax.jit
    def run(p):
        return jax.lax.scan(lambda s, x: los.step(p, s, LOSInputs(*x)), los.init(p), q.T)[1]

    for x, y in zip(run(pa), run(pb)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.parametrize("mode", ["los", "ilos", "alos"])
def test_los_on_an_arc_converges(mode):
    """A kinematic vehicle (speed 1.3 m/s, heading = ψ_R, T = 0.1 s) starting 10 m outside a
    circle of radius 60 m: the cross-track error decays to < 5 cm within 300 s and stays there."""
    circle = Path(((0.0, 0.0, 5.0), (60.0, 0.0, 5.0), (60.0, 120.0, 5.0), (-60.0, 120.0, 5.0), (-60.0, 0.0, 5.0),
                   (0.0, 0.0, 5.0)), 60.0)
    los = LOS(mode)
    p = los.params(circle, lookahead=20.0, acceptance=5.0, dtype=jnp.float32)
    U, T = 1.3, 0.1

    def body(c, _):
        st, n, e = c
        st, o = los.step(p, st, LOSInputs(n, e, jnp.float32(5.0)))
        return (st, n + T * U * jnp.cos(o.psi_ref), e + T * U * jnp.sin(o.psi_ref)), (o.cross_track, o.segment)

    _, (ye, seg) = jax.lax.scan(body, (los.init(p), jnp.float32(0.0), jnp.float32(-10.0)), None, length=3000)
    ye, seg = np.abs(np.asarray(ye)), np.asarray(seg)
    assert ye[0] > 9.0 and np.max(ye[2400:]) < 0.05, (ye[0], np.max(ye[2400:]))
    assert 1 in seg[2400:] or 3 in seg[2400:] or 2 in seg[2400:]  # it reached the arcs


def test_radius_validation_names_the_field_and_the_range():
    with pytest.raises(ValueError, match=r"turn_radius_m = 120 m does not fit.*\[0, 100\]"):
        Path(CORNER, 120.0)
    with pytest.raises(ValueError, match="turn_radius_m must be a finite number >= 0"):
        Path(CORNER, -1.0)
    assert feasible_radius(math.radians(2.0), 1.29) == pytest.approx(49.27, abs=0.01)


def test_path_files_are_read_and_refused_by_field(tmp_path):
    f = tmp_path / "p.json"
    f.write_text(json.dumps({"waypoints": [list(p) for p in CORNER], "turn_radius_m": 40}))
    assert read_path(f) == Path(CORNER, 40.0) == as_path(str(f))
    assert as_path(CORNER, 40.0) == Path(CORNER, 40.0)
    for data, msg in (
        ({"waypoints": [[0, 0, 0]]}, "field 'waypoints' must be a list of at least 2"),
        ({"turn_radius_m": 3}, "field 'waypoints' is missing"),
        (
            {"waypoints": [list(p) for p in CORNER], "turn_radius_m": "big"},
            "field 'turn_radius_m' must be a finite number >= 0",
        ),
        ({"waypoints": [list(p) for p in CORNER], "radius": 3}, r"unknown field\(s\) \['radius'\]"),
        ([1, 2], "must be a JSON object"),
    ):
        f.write_text(json.dumps(data))
        with pytest.raises(ValueError, match=msg):
            read_path(f)
    f.write_text("{not json")
    with pytest.raises(ValueError, match="is not JSON"):
        read_path(f)
    with pytest.raises(ValueError, match="cannot be read"):
        read_path(tmp_path / "missing.json")


def test_trials_align_by_arc_length():
    """Two trials at different speeds along the same path give the same profile on the grid, and
    a profile read back at the samples' arc length reproduces the signal."""
    path = Path(CORNER, 40.0)
    grid = jnp.asarray(arc_length_grid(path.length, 1.0))
    sig = lambda s: jnp.sin(s / 15.0)  # noqa: E731 — a signal fixed along the path
    for speed in (1.0, 1.7):
        s = jnp.minimum(jnp.arange(200.0) * speed, path.length)
        valid = jnp.arange(200) < 150
        on_grid = jax.jit(to_grid)(s, sig(s), grid, valid)
        reach = float(s[149])
        sel = np.asarray(grid) <= reach
        np.testing.assert_allclose(np.asarray(on_grid)[sel], np.asarray(sig(grid))[sel], atol=2e-3)
        assert np.all(np.asarray(on_grid)[~sel] == pytest.approx(float(sig(s[149]))))  # held past the last valid sample
    back = from_grid(grid, sig(grid), jnp.asarray([10.0, 50.5]), lead_m=2.0)
    np.testing.assert_allclose(np.asarray(back), np.asarray(sig(jnp.asarray([12.0, 52.5]))), atol=1e-3)


@pytest.mark.slow  # ~2 min on two loaded cores: two Lv.2 controllers, 8 seeds, 4200 steps
def test_the_feasible_lv2_mission_completes_on_8_seeds():
    """Scenario lv2 with turn_radius_m = 50 (three 50 m arcs), seeds 0–7, float32, default gains:
    every seed completes for ieso_ffdl and pid. Measured (mean [min, max] cross-track RMSE, the
    defaults of commit 1b0ece9): PID 2.84 [2.49, 3.72] m, IESO-FFDL 7.42 [5.21, 11.25] m (the
    polygon: 5.23 and 7.45 m; with the earlier shipped loops 5.64 and 10.74 m on this path)."""
    from mfacjax import scenarios
    from mfacjax.base import Status
    from mfacjax.sim import METRICS_ONLY, seed_keys, simulate

    sc = scenarios.get("lv2", turn_radius_m=50.0)
    assert sc.waypoints.turn_radius_m == 50.0 and dict(sc.record)["turn_radius_m"] == 50.0
    for name, bound in (("pid", 8.0), ("ieso_ffdl", 14.0)):
        s = sc.build(name)
        r = simulate(s.loop, s.params, seed_keys(0, 8), s.xs, save=METRICS_ONLY)
        assert np.all(np.asarray(r.status) == Status.OK), (name, np.asarray(r.status))
        rmse = np.asarray(r.metrics["cross_track_rmse"])
        assert np.all(np.isfinite(rmse)) and float(np.mean(rmse)) < bound, (name, rmse)
        done = np.asarray(r.metrics["completion_time"])
        assert np.all(done < 400.0), (name, done)


@pytest.mark.parametrize("command", [["demo"], ["montecarlo", "--scenario", "lv2"], ["tune", "--scenario", "lv2"]])
def test_every_scenario_command_takes_a_checked_path_file(command, tmp_path, capsys):
    from mfacjax.cli import main

    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"waypoints": [list(p) for p in CORNER], "turn_radius_m": -3}))
    with pytest.raises(SystemExit) as exc:
        main([*command, "--path", str(bad), "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--path: path file" in err and "field 'turn_radius_m' must be a finite number >= 0" in err, err
    assert not (tmp_path / "out").exists()


def test_a_path_file_reaches_the_scenario_and_its_record(tmp_path):
    import argparse

    from mfacjax.cli import _args as A

    f = tmp_path / "p.json"
    f.write_text(json.dumps({"waypoints": [list(p) for p in CORNER], "turn_radius_m": 40}))
    parser = argparse.ArgumentParser()
    A.add_common(parser, scenario="lv2")
    args = parser.parse_args(["--path", str(f)])
    sc = A.scenario_of(parser, args.scenario)
    assert sc.waypoints == Path(CORNER, 40.0)
    rec = dict(sc.record)
    assert (
        rec["turn_radius_m"] == 40.0 and rec["path_file"] == str(f) and rec["waypoints_ned_m"][1] == [100.0, 0.0, 0.0]
    )
    assert rec["path_arc_length_m"] == pytest.approx(120.0 + 20.0 * math.pi)
    with pytest.raises(SystemExit):
        A.scenario_of(parser, "benchmark")  # a scenario without a path refuses --path
