"""Reference paths as waypoint arrays ``(M, 3)`` of NED positions ``(north, east, down)`` [m].

The guidance block (:mod:`mfacjax.guidance.los`) follows the straight segments between
consecutive waypoints; a corner is where two segments meet. Every constructor returns a NumPy
float64 array (a path is data: it goes into the guidance parameters as a traced leaf, so a new
path of the same number of waypoints never recompiles).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
from jax import Array

#: The Lv.2 path (docs/autopilot.md §3): start at the origin on the surface, a first 30 m leg
#: descending to 4 m (away from the surface quickly), three sharp 90° corners, a dive leg from 4 m to 12 m and a last leg at 12 m. Depths
#: stay shallow enough that waves matter (the RMS orbital velocity of the Lv.2 sea, measured on
#: one realisation, is 0.30 m/s at the surface, 0.05 m/s at 4 m and 0.006 m/s at 12 m) and far inside the 60 m working depth. Legs of 120 m: about
#: three turning radii of the T-SEA I at 2°/s. Total length ≈ 480 m (≈ 375 s at 1.29 m/s).
LV2_WAYPOINTS = (
    (0.0, 0.0, 0.0),
    (30.0, 0.0, 4.0),
    (120.0, 0.0, 4.0),
    (120.0, 120.0, 4.0),
    (0.0, 120.0, 12.0),
    (0.0, 240.0, 12.0),
)


def waypoints(points=LV2_WAYPOINTS) -> np.ndarray:
    """A waypoint path with sharp corners (default: the Lv.2 path), shape (M, 3), M ≥ 2."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2:
        raise ValueError(f"waypoints must have shape (M, 3) with M >= 2, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("waypoints must be finite")
    seg = np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1]))
    if np.any(seg <= 0.0):
        raise ValueError(f"every segment needs a horizontal length > 0 (segment {int(np.argmin(seg))} has none)")
    return p


def helix(radius: float = 40.0, pitch_m: float = 5.0, turns: float = 1.5, *, start=(0.0, 0.0, 2.0),
          points_per_turn: int = 16, clockwise: bool = True) -> np.ndarray:
    """A helix approximated by ``points_per_turn`` chords per turn, descending ``pitch_m`` per turn;
    it starts at ``start`` heading north (centre ``radius`` to the east for a clockwise turn)."""
    if radius <= 0 or turns <= 0 or points_per_turn < 4:
        raise ValueError("helix needs radius > 0, turns > 0 and points_per_turn >= 4")
    n = int(math.ceil(turns * points_per_turn)) + 1
    a = np.linspace(0.0, 2.0 * math.pi * turns, n)
    s = 1.0 if clockwise else -1.0
    n0, e0, d0 = start
    north = n0 + radius * np.sin(a)
    east = e0 + s * radius * (1.0 - np.cos(a))
    down = d0 + pitch_m * a / (2.0 * math.pi)
    return waypoints(np.stack([north, east, down], axis=1))


def lawnmower(length: float = 120.0, spacing: float = 40.0, lanes: int = 4, *, depth: float = 5.0,
              start=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A lawnmower survey: ``lanes`` parallel lanes of ``length`` m along north, ``spacing`` m apart
    (eastwards), joined by 90° corners, at ``depth`` (the first leg descends from ``start``)."""
    if lanes < 1 or length <= 0 or spacing <= 0:
        raise ValueError("lawnmower needs lanes >= 1, length > 0, spacing > 0")
    n0, e0, _ = start
    pts = [tuple(start)]
    for i in range(lanes):
        e = e0 + i * spacing
        a, b = (n0, n0 + length) if i % 2 == 0 else (n0 + length, n0)
        if i == 0:
            pts.append((b, e, depth))
        else:
            pts.append((a, e, depth))
            pts.append((b, e, depth))
    return waypoints(pts)


def path_length(points: np.ndarray) -> float:
    """Total 3-D length of the polyline [m]."""
    p = np.asarray(points, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def path_errors(wp: Array, north: Array, east: Array, down: Array) -> tuple[Array, Array, Array]:
    """The errors of a position with respect to the polyline ``wp`` (M, 3) (JAX, traced):
    ``(h, dz, dist)`` [m] — the horizontal distance ``h`` to the nearest point of the path in the
    horizontal plane, the depth error ``dz = down − D(nearest point)`` there, and the 3-D
    distance ``√(h² + dz²)`` to that point. Per segment ``i`` (``a → b``), the nearest point is
    ``a + t (b − a)`` with ``t = clip(((p − a)·(b − a))_NE / |b − a|²_NE, 0, 1)`` in the horizontal
    plane; the segment with the smallest ``h`` is taken. (:func:`distance_to_path` is the
    shortest 3-D distance, for figures and tests.)"""
    a, b = wp[:-1], wp[1:]
    dn, de = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    L2 = dn * dn + de * de
    t = jnp.clip(((north - a[:, 0]) * dn + (east - a[:, 1]) * de) / L2, 0.0, 1.0)
    hn, he = north - (a[:, 0] + t * dn), east - (a[:, 1] + t * de)
    h2 = hn * hn + he * he
    i = jnp.argmin(h2)
    dz = down - (a[i, 2] + t[i] * (b[i, 2] - a[i, 2]))
    h = jnp.sqrt(h2[i] + 1e-12)
    return h, dz, jnp.sqrt(h2[i] + dz * dz + 1e-12)


def distance_to_path(points: np.ndarray, north, east, down) -> np.ndarray:
    """Shortest 3-D distance from positions (any shape) to the polyline [m] (NumPy, for figures
    and tests)."""
    p = np.asarray(points, float)
    q = np.stack(np.broadcast_arrays(np.asarray(north, float), np.asarray(east, float), np.asarray(down, float)), -1)
    best = np.full(q.shape[:-1], np.inf)
    for a, b in zip(p[:-1], p[1:]):
        ab = b - a
        t = np.clip(((q - a) @ ab) / (ab @ ab), 0.0, 1.0)
        d = np.linalg.norm(q - (a + t[..., None] * ab), axis=-1)
        best = np.minimum(best, d)
    return best
