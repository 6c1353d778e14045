"""LOS / ILOS / ALOS guidance (docs/autopilot.md §1): look-ahead geometry by hand, waypoint
switching, and the integral/adaptive term removing the steady cross-track error in a cross current."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.guidance import LOS, LOSInputs, helix, lawnmower, path_length, waypoints

WP = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [100.0, 100.0, 0.0]])


def _one(mode, north, east, down, state=None, **kw):
    g = LOS(mode)
    p = g.params(WP, **kw)
    s = g.init(p) if state is None else state
    return g.step(p, s, LOSInputs(jnp.asarray(north), jnp.asarray(east), jnp.asarray(down)))


def test_los_points_at_the_lookahead_point_on_a_straight_segment():
    # vehicle 5 m to starboard (east) of a northbound leg, 20 m along it, 2 m below it; Δ = 10 m:
    # the look-ahead point is (30, 0); the pitch reference aims 2 m up over Δ_v = 8 m.
    _, out = _one("los", 20.0, 5.0, 2.0, lookahead=10.0, lookahead_v=8.0, acceptance=5.0)
    assert float(out.psi_ref) == pytest.approx(math.atan2(0.0 - 5.0, 30.0 - 20.0), abs=1e-12)
    assert float(out.theta_ref) == pytest.approx(math.atan2(2.0, 8.0), abs=1e-12)
    assert float(out.cross_track) == pytest.approx(5.0) and float(out.vertical_track) == pytest.approx(2.0)
    assert int(out.segment) == 0


def test_los_switches_at_the_corner_and_points_at_the_lookahead_point_of_the_next_leg():
    # 95 m along the first leg with R = 10 m: switched to the eastbound leg (100,0) → (100,100);
    # on it the vehicle is at s = 1 m, 5 m south of it (starboard of an eastbound leg: y_e = +5 m);
    # by hand the look-ahead point is (100, 11).
    _, out = _one("los", 95.0, 1.0, 0.0, lookahead=10.0, acceptance=10.0)
    assert int(out.segment) == 1
    assert float(out.psi_ref) == pytest.approx(math.atan2(11.0 - 1.0, 100.0 - 95.0), abs=1e-12)
    # just before the acceptance distance it does not switch yet
    _, out = _one("los", 89.0, 0.0, 0.0, lookahead=10.0, acceptance=10.0)
    assert int(out.segment) == 0 and float(out.psi_ref) == pytest.approx(0.0, abs=1e-12)


def test_waypoints_advance_and_the_path_completes():
    g = LOS("los")
    p = g.params(WP, acceptance=5.0)
    # a point moving along the path at 1 m per step
    pts = np.concatenate(
        [np.stack([np.arange(0, 100.0), np.zeros(100)], 1), np.stack([np.full(100, 100.0), np.arange(0, 100.0)], 1)]
    )

    def body(s, x):
        s, o = g.step(p, s, LOSInputs(x[0], x[1], jnp.zeros(())))
        return s, (o.segment, o.done)
    _, (seg, done) = jax.lax.scan(body, g.init(p), jnp.asarray(pts))
    seg, done = np.asarray(seg), np.asarray(done)
    assert seg[0] == 0 and seg[94] == 0 and seg[95] == 1 and seg[-1] == 1
    assert not done[:194].any() and done[195:].all()
    assert np.all(np.diff(seg) >= 0)


def _cross_current_run(mode, seconds=800.0, T=0.1, U=1.3, vc=0.2):
    """Kinematic vehicle with a first-order heading response (τ = 3 s) on a northbound leg in a
    0.2 m/s current towards the east: the steady crab angle is asin(vc / U) ≈ 8.8°."""
    g = LOS(mode)
    p = g.params([[0.0, 0.0, 0.0], [5000.0, 0.0, 0.0]], lookahead=25.0, T=T, gamma=2e-3)
    def body(c, _):
        s, n, e, psi = c
        s, o = g.step(p, s, LOSInputs(n, e, jnp.zeros(())))
        psi = psi + T / 3.0 * (o.psi_ref - psi)
        return (s, n + T * U * jnp.cos(psi), e + T * (U * jnp.sin(psi) + vc), psi), o.cross_track
    z = jnp.zeros(())
    _, ye = jax.lax.scan(body, (g.init(p), z, z + 10.0, z), None, length=int(seconds / T))
    return np.asarray(ye)


def test_integral_and_adaptive_terms_remove_the_steady_cross_track_error():
    ye_los = _cross_current_run("los")
    steady = 25.0 * math.tan(math.asin(0.2 / 1.3))  # LOS: tan(crab) = y_e / Δ
    assert abs(ye_los[-1]) == pytest.approx(steady, rel=0.05)
    for mode in ("ilos", "alos"):
        ye = _cross_current_run(mode)
        assert abs(ye[-1]) < 0.05 * steady, (mode, ye[-1])


def test_paths():
    assert waypoints().shape[1] == 3 and path_length(waypoints()) > 400.0
    h = helix(radius=40.0, turns=1.0)
    assert np.allclose(h[0], [0.0, 0.0, 2.0]) and h[-1, 2] == pytest.approx(7.0)
    lm = lawnmower(lanes=3)
    assert lm.shape == (6, 3) and np.all(lm[1:, 2] == 5.0)
    with pytest.raises(ValueError, match="horizontal length"):
        waypoints([[0, 0, 0], [0, 0, 5]])
    with pytest.raises(ValueError, match="lookahead"):
        LOS().params(WP, lookahead=-1.0)


def test_alos_keeps_its_crab_estimate_through_a_tangent_join_when_asked():
    """``LOS(reset_at_joins=False)`` (docs/tuning.md, "Jumps in the Lv.2 cost: cause and removal"):
    β̂ is kept when a line switches into its fillet (a tangent join) — ψ_R is then continuous
    across the switch — and still reset at a sharp vertex (a depth change on a straight leg);
    the default resets at both, ψ_R jumping by β̂ at the join."""
    from mfacjax.guidance import Path
    from mfacjax.guidance.los import LOSState

    wp = (
        (0.0, 0.0, 0.0),
        (50.0, 0.0, 5.0),
        (100.0, 0.0, 5.0),
        (100.0, 100.0, 5.0),
    )  # sharp at (50, 0), a 40 m fillet at (100, 0)
    beta = 0.1
    out = {}
    for keep in (False, True):
        g = LOS("alos", reset_at_joins=not keep)
        p = g.params(Path(wp, 40.0), gamma=0.0, acceptance=10.0)  # γ_h = 0: β̂ changes only by a reset
        st = lambda seg: LOSState(jnp.int32(seg), jnp.asarray(beta), jnp.asarray(0.0), jnp.asarray(False))
        at = lambda n: LOSInputs(jnp.asarray(n), jnp.asarray(0.0), jnp.asarray(5.0))
        s_sharp, _ = g.step(p, st(0), at(45.0))                 # within R of the sharp vertex: 0 → 1
        before = g.step(p, st(1), at(59.999))[1]                # on the line, just before the join
        s_join, after = g.step(p, st(1), at(60.001))            # just past it: 1 → 2, the arc
        assert int(s_sharp.segment) == 1 and int(before.segment) == 1 and int(s_join.segment) == 2
        assert float(s_sharp.y_int) == 0.0  # reset at a sharp vertex either way
        out[keep] = (float(s_join.y_int), float(wrap_pi_np(float(after.psi_ref) - float(before.psi_ref))))
    assert out[False][0] == 0.0 and abs(out[False][1] - beta) < 1e-3   # default: reset, ψ_R jumps by β̂
    assert out[True][0] == beta and abs(out[True][1]) < 1e-3            # kept: ψ_R continuous


def wrap_pi_np(x: float) -> float:
    return (x + math.pi) % (2 * math.pi) - math.pi
