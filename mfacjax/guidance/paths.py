"""Reference paths: waypoint arrays ``(M, 3)`` of NED positions ``(north, east, down)`` [m], and
paths of straight legs joined by circular arcs.

A waypoint array is the polyline through its points (sharp corners). A :class:`Path` adds a turn
radius r: every inner waypoint where the heading changes becomes a circular arc of radius r
tangent to both legs (a fillet, tangent distance ``r tan(|Δχ|/2)`` from the waypoint), so the
curvature is bounded by 1/r (feasible for a vehicle whose yaw rate is limited:
:func:`feasible_radius`). Either is followed as :class:`PathGeometry` — a static number of
elements, each a line or an arc, in traced arrays — by the guidance (:mod:`mfacjax.guidance.los`)
and measured by :func:`path_projection` exactly (no chords). Every waypoint constructor returns a
NumPy float64 array (a path is data: it goes into the guidance parameters as traced leaves, so a
new path of the same number of elements never recompiles).

Trials are aligned by arc length: :func:`to_grid` maps a trial's samples onto a grid ``s_i``
along the path from each sample's nearest path point (``path_s``), :func:`from_grid` reads a
profile stored on the grid at ``s(k) + s_ℓ``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from mfacjax.trig import atan2

#: The Lv.2 path (docs/autopilot.md §3): start at the origin on the surface, a first 30 m leg
#: descending to 4 m (away from the surface quickly), three sharp 90° corners, a dive leg from 4 m to 12 m and a last
#: leg at 12 m. Depths stay shallow enough that waves matter (the RMS orbital velocity of the Lv.2 sea, measured on
#: one realisation, is 0.30 m/s at the surface, 0.05 m/s at 4 m and 0.006 m/s at 12 m) and far inside the 60 m
#: working depth. Legs of 120 m: about three turning radii of the T-SEA I at 2°/s. Total length ≈ 480 m (≈ 375 s at
#: 1.29 m/s).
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


def path_errors(wp: Any, north: Array, east: Array, down: Array) -> tuple[Array, Array, Array]:
    """The errors of a position with respect to the path ``wp`` (JAX, traced): ``(h, dz, dist)``
    [m] — the horizontal distance ``h`` to the nearest point of the path in the horizontal plane,
    the depth error ``dz = down − D(nearest point)`` there, and the 3-D distance ``√(h² + dz²)``
    to that point (:func:`path_projection` without the arc length). ``wp``: waypoints ``(M, 3)``
    (the polyline), a :class:`Path` or a :class:`PathGeometry`. (:func:`distance_to_path` is the
    shortest 3-D distance to a polyline, for figures and tests.)"""
    return path_projection(wp, north, east, down)[:3]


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


# ----------------------------------------------------------------------------- paths with arcs
class PathGeometry(NamedTuple):
    """A path as ``E`` elements, each a straight line or a circular arc (traced leaves).

    Every element ``e`` runs from ``start[e]`` to ``end[e]`` (NED [m], shape (E, 3)); ``s0[e]`` is
    the horizontal arc length of the path at its start and ``length[e]`` its horizontal length
    [m] (E,). Depth varies linearly with the horizontal arc length on every element.

    ``arc`` (E, 9) — or (0, 9) when the path has no arc (sharp corners: the guidance and
    :func:`path_projection` then run the straight-line arithmetic only, statically) — holds per
    element, in the columns :data:`ARC_COLUMNS` (one row, one gather): ``turn`` σ (+1: the path
    turns to starboard, heading increasing; −1: to port; 0: a line), ``center`` north/east [m],
    ``radius`` R [m], ``mid`` the unit vector from the centre to the arc's middle point,
    ``chi_mid`` the tangent angle there [rad], ``span`` the angle it turns [rad], and ``accept``
    (1: the element ends at a sharp vertex — switching uses the acceptance radius; 0: it ends at a
    tangent join — switching at its end). Line rows hold dummies (R = 1, centre at the start).
    """

    start: Array
    end: Array
    s0: Array
    length: Array
    arc: Array

    @property
    def turn(self) -> Array:
        return self.arc[..., 0]

    @property
    def accept(self) -> Array:
        return self.arc[..., 8]


#: the columns of :attr:`PathGeometry.arc`
ARC_COLUMNS = ("turn", "center_n", "center_e", "radius", "mid_n", "mid_e", "chi_mid", "span", "accept")


@dataclasses.dataclass(frozen=True)
class Path:
    """A path description (static, hashable): waypoints ``(M, 3)`` NED [m] and a turn radius
    ``turn_radius_m`` r [m]; r = 0 gives the polyline through the waypoints (sharp corners), r > 0
    straight legs joined at every inner waypoint where the heading changes by a circular arc of
    radius r tangent to both legs (a fillet; the path no longer passes through that waypoint).

    ``np.asarray(path)`` is the waypoint array (figures draw the waypoints); :meth:`polyline`
    samples the path itself; :meth:`geometry` is what the guidance follows."""

    waypoints: tuple
    turn_radius_m: float = 0.0

    def __post_init__(self) -> None:
        wp = waypoints(self.waypoints)
        object.__setattr__(self, "waypoints", tuple(tuple(float(c) for c in p) for p in wp))
        r = self.turn_radius_m
        if not isinstance(r, (int, float)) or not math.isfinite(r) or r < 0:
            raise ValueError(f"turn_radius_m must be a finite number >= 0 [m], got {r!r}")
        object.__setattr__(self, "turn_radius_m", float(r))
        self.elements()  # the fillets must fit on the legs (ValueError naming turn_radius_m)

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self.waypoints, dtype=dtype)

    def __len__(self) -> int:
        return len(self.waypoints)

    def __iter__(self):
        return iter(self.waypoints)

    def __getitem__(self, i):
        return self.waypoints[i]

    def elements(self) -> dict[str, np.ndarray]:
        """The elements as float64 NumPy arrays (the fields of :class:`PathGeometry`)."""
        return _fillet(np.asarray(self.waypoints, np.float64), self.turn_radius_m)

    def geometry(self, dtype=None) -> PathGeometry:
        """The elements as a :class:`PathGeometry` of JAX arrays of ``dtype``."""
        el = self.elements()
        n = el["turn"].shape[0]
        cols = {"center_n": el["center"][:, 0], "center_e": el["center"][:, 1], "mid_n": np.cos(el["phi_mid"]),
                "mid_e": np.sin(el["phi_mid"]), "chi_mid": el["phi_mid"] + el["turn"] * (0.5 * math.pi), **el}
        arc = np.stack([cols[c] for c in ARC_COLUMNS], axis=1) if n else np.zeros((0, len(ARC_COLUMNS)))
        return PathGeometry(
            *(jnp.asarray(el[f], dtype) for f in ("start", "end", "s0", "length")), jnp.asarray(arc, dtype)
        )

    @property
    def length(self) -> float:
        """Total horizontal arc length [m]."""
        el = self.elements()
        return float(el["s0"][-1] + el["length"][-1])

    @property
    def length_3d(self) -> float:
        """Total 3-D length [m] (depth is linear in the arc length on every element)."""
        el = self.elements()
        return float(np.sum(np.hypot(el["length"], el["end"][:, 2] - el["start"][:, 2])))

    @property
    def max_curvature(self) -> float:
        """Largest curvature of the path [1/m]: 0 without a corner, 1/r with fillets, inf with a
        sharp corner (r = 0)."""
        corner = np.abs(_wrap(np.diff(_leg_headings(np.asarray(self.waypoints))))) > _COLLINEAR
        if not np.any(corner):
            return 0.0
        return math.inf if self.turn_radius_m == 0.0 else 1.0 / self.turn_radius_m

    def point(self, s: float) -> np.ndarray:
        """The NED point [m] at horizontal arc length ``s`` along the path (clipped to the path)."""
        el = self.elements()
        s = min(max(float(s), 0.0), self.length)
        e = int(np.clip(np.searchsorted(el["s0"], s, side="right") - 1, 0, el["s0"].shape[0] - 1))
        return point_at(el, e, s - el["s0"][e])

    def polyline(self, step_m: float = 2.0) -> np.ndarray:
        """Points ``(P, 3)`` along the path about every ``step_m`` metres of arc length (figures)."""
        el = self.elements()
        pts = [el["start"][0]]
        for e in range(el["start"].shape[0]):
            n = max(1, int(math.ceil(el["length"][e] / step_m)))
            for j in range(1, n + 1):
                pts.append(point_at(el, e, el["length"][e] * j / n))
        return np.asarray(pts)

    def to_json(self) -> dict:
        return {"waypoints": [list(p) for p in self.waypoints], "turn_radius_m": self.turn_radius_m}


_COLLINEAR = 1e-9  # a heading change below this [rad] is no corner (no arc)


def _leg_headings(wp: np.ndarray) -> np.ndarray:
    d = np.diff(wp, axis=0)
    return np.arctan2(d[:, 1], d[:, 0])


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _fillet(wp: np.ndarray, r: float) -> dict[str, np.ndarray]:
    """Elements of the path through ``wp`` with fillets of radius ``r`` (see :class:`Path`)."""
    M = wp.shape[0]
    if r == 0.0:
        a, b = wp[:-1], wp[1:]
        L = np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1])
        z = np.zeros((0,))
        return dict(start=a.copy(), end=b.copy(), s0=np.concatenate([[0.0], np.cumsum(L)[:-1]]), length=L,
                    turn=z, center=np.zeros((0, 2)), radius=z, phi_mid=z, span=z, accept=z)
    chi = _leg_headings(wp)
    legL = np.hypot(np.diff(wp[:, 0]), np.diff(wp[:, 1]))
    u = np.stack([np.cos(chi), np.sin(chi)], 1)
    turn = np.zeros(M)  # signed heading change at each waypoint (0 at the ends)
    turn[1:-1] = _wrap(chi[1:] - chi[:-1])
    turn[np.abs(turn) < _COLLINEAR] = 0.0
    if np.any(np.abs(turn) > math.pi - 1e-6):
        i = int(np.argmax(np.abs(turn)))
        raise ValueError(
            f"turn_radius_m > 0 needs no reversal of the path at a waypoint (waypoint {i} turns by 180 deg)"
        )
    t = r * np.tan(np.abs(turn) / 2.0)  # tangent distance of each fillet from its waypoint
    for j in range(M - 1):
        if t[j] + t[j + 1] > legL[j] * (1.0 + 1e-12):
            need = legL[j] / (np.tan(abs(turn[j]) / 2.0) + np.tan(abs(turn[j + 1]) / 2.0))
            raise ValueError(f"turn_radius_m = {r:g} m does not fit: the arcs at waypoints {j} and {j + 1} need "
                             f"{t[j] + t[j + 1]:.3g} m of leg {j}, which is {legL[j]:.3g} m long "
                             f"(turn_radius_m must lie in [0, {need:.4g}] m for this path)")

    def on_leg(j, x):  # the point x metres (horizontally) along leg j, depth linear along it
        f = x / legL[j]
        return np.array([wp[j, 0] + x * u[j, 0], wp[j, 1] + x * u[j, 1], wp[j, 2] + f * (wp[j + 1, 2] - wp[j, 2])])

    rows = []  # (kind, start, end, length, turn, centre, phi_mid, span)
    for j in range(M - 1):
        a, b = on_leg(j, t[j]), on_leg(j, legL[j] - t[j + 1])
        Lj = legL[j] - t[j] - t[j + 1]
        if Lj > 1e-9:
            rows.append((a, b, Lj, 0.0, a[:2], 0.0, 1.0))
        if j + 1 < M - 1 and turn[j + 1] != 0.0:
            sg = math.copysign(1.0, turn[j + 1])
            c = b[:2] + sg * r * np.array([-math.sin(chi[j]), math.cos(chi[j])])
            phi0 = math.atan2(b[1] - c[1], b[0] - c[0])
            span = abs(turn[j + 1])
            e = on_leg(j + 1, t[j + 1])
            rows.append((b, e, r * span, sg, c, phi0 + sg * span / 2.0, span))
    start = np.array([x[0] for x in rows])
    end = np.array([x[1] for x in rows])
    length = np.array([x[2] for x in rows])
    tn = np.array([x[3] for x in rows])
    # an element ends at a tangent join (no acceptance radius) when it or its successor is an arc
    accept = np.ones(len(rows))
    for e in range(len(rows) - 1):
        if tn[e] != 0.0 or tn[e + 1] != 0.0:
            accept[e] = 0.0
    return dict(start=start, end=end, s0=np.concatenate([[0.0], np.cumsum(length)[:-1]]), length=length, turn=tn,
                center=np.array([x[4] for x in rows]), radius=np.where(tn != 0.0, r, 1.0),
                phi_mid=np.array([x[5] for x in rows]), span=np.array([x[6] for x in rows]), accept=accept)


def point_at(el: dict, e: int, s: float) -> np.ndarray:
    """The NED point [m] ``s`` metres (horizontal arc length) along element ``e`` (NumPy)."""
    a, b, L = el["start"][e], el["end"][e], el["length"][e]
    f = s / L
    d = a[2] + f * (b[2] - a[2])
    if el["turn"].size and el["turn"][e] != 0.0:
        sg, R, c = el["turn"][e], el["radius"][e], el["center"][e]
        ang = el["phi_mid"][e] + sg * (s / R - el["span"][e] / 2.0)
        return np.array([c[0] + R * math.cos(ang), c[1] + R * math.sin(ang), d])
    return np.array([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), d])


def as_path(path: Any, turn_radius_m: float | None = None) -> Path:
    """A :class:`Path` from a :class:`Path`, a waypoint array ``(M, 3)`` or a path file (see
    :func:`read_path`); ``turn_radius_m`` (when given) replaces the path's own."""
    if isinstance(path, (str, os.PathLike)):
        path = read_path(path)
    if isinstance(path, Path):
        return path if turn_radius_m is None else Path(path.waypoints, turn_radius_m)
    return Path(tuple(map(tuple, waypoints(path))), 0.0 if turn_radius_m is None else turn_radius_m)


def read_path(file: str | os.PathLike) -> Path:
    """A path from a JSON file ``{"waypoints": [[N, E, D], …], "turn_radius_m": r}`` (NED [m];
    ``turn_radius_m`` ≥ 0, optional, default 0: sharp corners). ``ValueError`` naming the file and
    the field on anything else."""
    try:
        with open(file, encoding="utf-8") as f:
            data = json.load(f)
    except OSError as exc:
        raise ValueError(f"path file {str(file)!r} cannot be read ({exc.strerror or exc})") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"path file {str(file)!r} is not JSON ({exc})") from None
    return path_from_dict(data, where=f"path file {str(file)!r}")


def path_from_dict(data: Any, *, where: str = "path") -> Path:
    """A :class:`Path` from ``{"waypoints": [[N, E, D], …], "turn_radius_m": r}`` (validated)."""
    if not isinstance(data, dict):
        raise ValueError(f"{where}: must be a JSON object with the fields 'waypoints' and 'turn_radius_m'")
    unknown = sorted(set(data) - {"waypoints", "turn_radius_m"})
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {unknown}; the fields are 'waypoints' and 'turn_radius_m'")
    if "waypoints" not in data:
        raise ValueError(f"{where}: field 'waypoints' is missing (a list of [north, east, down] in m, at least 2)")
    pts = data["waypoints"]
    ok = (
        isinstance(pts, list)
        and len(pts) >= 2
        and all(
            isinstance(p, list)
            and len(p) == 3
            and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in p)
            for p in pts
        )
    )
    if not ok:
        raise ValueError(
            f"{where}: field 'waypoints' must be a list of at least 2 [north, east, down] numbers (m), got {pts!r:.200}"
        )
    r = data.get("turn_radius_m", 0.0)
    if not isinstance(r, (int, float)) or isinstance(r, bool) or not math.isfinite(r) or r < 0:
        raise ValueError(f"{where}: field 'turn_radius_m' must be a finite number >= 0 (m), got {r!r}")
    try:
        return Path(tuple(tuple(float(c) for c in p) for p in pts), float(r))
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


def feasible_radius(rate_limit: float, speed: float, margin: float = 0.75) -> float:
    """The smallest turn radius [m] a vehicle at ``speed`` U [m/s] with the yaw-rate limit
    ``rate_limit`` r_lim [rad/s] follows with the margin ``margin``: curvature κ ≤ margin·r_lim/U,
    i.e. r ≥ U / (margin r_lim) (T-SEA I at 2°/s and 1.29 m/s: 49.3 m)."""
    if rate_limit <= 0 or speed <= 0 or not (0 < margin <= 1):
        raise ValueError("feasible_radius needs rate_limit > 0, speed > 0 and margin in (0, 1]")
    return speed / (margin * rate_limit)


def geometry_of(path: Any, dtype=None) -> PathGeometry:
    """A :class:`PathGeometry` from a :class:`PathGeometry`, a :class:`Path` or waypoints ``(M, 3)``
    (a polyline, traced arrays allowed)."""
    if isinstance(path, PathGeometry):
        return path
    if isinstance(path, Path):
        return path.geometry(dtype)
    wp = jnp.asarray(path, dtype)
    a, b = wp[:-1], wp[1:]
    L = jnp.sqrt((b[:, 0] - a[:, 0]) ** 2 + (b[:, 1] - a[:, 1]) ** 2)
    return PathGeometry(a, b, jnp.concatenate([jnp.zeros((1,), wp.dtype), jnp.cumsum(L)[:-1]]), L,
                        jnp.zeros((0, len(ARC_COLUMNS)), wp.dtype))


def _safe_sqrt(x: Array) -> Array:
    return jnp.sqrt(jnp.maximum(x, 1e-12))


def _safe_atan2(y: Array, x: Array) -> Array:
    """``atan2(y, x)`` with a finite gradient at the origin."""
    pos = x * x + y * y > 1e-12
    return jnp.where(pos, atan2(jnp.where(pos, y, 0.0), jnp.where(pos, x, 1.0)), 0.0)


def arc_coordinates(row: Array, north: Array, east: Array) -> tuple[Array, Array, Array, Array]:
    """On the arc of ``row`` (a row of :attr:`PathGeometry.arc`): ``(d, y_e, π_h, ρ)`` — the angle
    ``d = σ ∠(mid, p − c) ∈ (−π, π]`` of the radial projection from the arc's middle (the arc
    length from its start is ``R (d + span/2)``), the signed cross-track ``y_e = σ (R − ρ)``
    (positive to starboard), the tangent angle ``π_h = χ_mid + σ d`` there (unwrapped) and the
    distance ``ρ`` from the centre. One ``atan2`` and one square root."""
    sg, R, mn, me = row[0], row[3], row[4], row[5]
    vn, ve = north - row[1], east - row[2]
    rho = _safe_sqrt(vn * vn + ve * ve)
    d = _safe_atan2(sg * (mn * ve - me * vn), mn * vn + me * ve)
    return d, sg * (R - rho), row[6] + sg * d, rho


def path_projection(path: Any, north: Array, east: Array, down: Array) -> tuple[Array, Array, Array, Array]:
    """The nearest path point of a position (JAX, traced): ``(h, dz, dist, s)`` [m] — the
    horizontal distance ``h`` to it, the depth error ``dz = down − D`` there, the 3-D distance
    ``√(h² + dz²)`` and its horizontal arc length ``s`` along the whole path.

    Per line ``a → b`` the nearest point is ``a + t (b − a)``, ``t = clip(((p − a)·(b − a))_NE /
    |b − a|²_NE, 0, 1)``; per arc it is the radial projection onto the circle with the polar
    angle clipped to the arc, ``t`` its fraction of the arc length; depth ``D = D_a + t (D_b − D_a)``;
    the element with the smallest ``h`` is taken. ``path``: a :class:`PathGeometry`, a
    :class:`Path` or waypoints ``(M, 3)`` (polyline)."""
    g = geometry_of(path, jnp.result_type(north))
    a, b = g.start, g.end
    dn, de = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    L2 = dn * dn + de * de
    t = jnp.clip(((north - a[:, 0]) * dn + (east - a[:, 1]) * de) / L2, 0.0, 1.0)
    hn, he = north - (a[:, 0] + t * dn), east - (a[:, 1] + t * de)
    h2 = hn * hn + he * he
    if g.arc.shape[0]:
        # arcs without a transcendental per element: the radial projection lies on the arc when
        # the position is on the arc's side of both end radii (span < π); else an end is nearest
        A = g.arc
        sg, R = A[:, 0], A[:, 3]
        vn, ve = north - A[:, 1], east - A[:, 2]
        un0, ue0, un1, ue1 = a[:, 0] - A[:, 1], a[:, 1] - A[:, 2], b[:, 0] - A[:, 1], b[:, 1] - A[:, 2]
        inside = (sg * (un0 * ve - ue0 * vn) >= 0.0) & (sg * (vn * ue1 - ve * un1) >= 0.0)
        rho = _safe_sqrt(vn * vn + ve * ve)
        an, ae, bn, be = north - a[:, 0], east - a[:, 1], north - b[:, 0], east - b[:, 1]
        ends = jnp.minimum(an * an + ae * ae, bn * bn + be * be)
        h2 = jnp.where(sg != 0.0, jnp.where(inside, (rho - R) ** 2, ends), h2)
        i = jnp.argmin(h2)
        d = arc_coordinates(A[i], north, east)[0]
        half = 0.5 * A[i, 7]
        ti = jnp.where(A[i, 0] != 0.0, (jnp.clip(d, -half, half) + half) / A[i, 7], t[i])
    else:
        i = jnp.argmin(h2)
        ti = t[i]
    dz = down - (a[i, 2] + ti * (b[i, 2] - a[i, 2]))
    h = jnp.sqrt(h2[i] + 1e-12)
    return h, dz, jnp.sqrt(h2[i] + dz * dz + 1e-12), g.s0[i] + ti * g.length[i]


# ----------------------------------------------------------------------------- trials aligned by arc length
def arc_length_grid(total_length: float, spacing_m: float = 1.0) -> np.ndarray:
    """A grid ``s_i = i·Δs`` [m], ``i = 0 … ⌈S/Δs⌉``, covering the path's arc length ``S``."""
    if not (total_length > 0 and spacing_m > 0):
        raise ValueError("arc_length_grid needs total_length > 0 and spacing_m > 0")
    return np.arange(int(math.ceil(total_length / spacing_m)) + 1) * float(spacing_m)


def to_grid(path_s: Array, values: Array, grid: Array, valid: Array | None = None) -> Array:
    """A trial's samples ``values`` (K,) at arc lengths ``path_s`` (K,) resampled onto ``grid``
    (G,) [m] (JAX, traced, vmappable over seeds): the arc length is made monotone (running
    maximum: a sample that falls back along the path, e.g. around a corner, counts at the
    furthest point reached) and the values linearly interpolated at ``s_i``, held constant beyond
    the samples' range. ``valid`` (K,) bool masks samples out (after completion, after a
    failure): they take the last valid sample's arc length and value."""
    s = jax.lax.cummax(path_s, axis=0)
    x = values
    if valid is not None:
        last = jax.lax.cummax(jnp.where(valid, jnp.arange(s.shape[0]), 0), axis=0)
        s, x = s[last], x[last]
    # strictly increasing abscissae for the interpolation (ties broken by a vanishing ramp)
    s = s + jnp.arange(s.shape[0], dtype=s.dtype) * jnp.asarray(1e-7, s.dtype) * (1.0 + jnp.abs(s[-1]))
    return jnp.interp(grid, s, x)


def from_grid(grid: Array, profile: Array, path_s: Array, lead_m: Array | float = 0.0) -> Array:
    """A profile stored on the grid (G,) read at ``path_s + lead_m`` (any shape) [m] by linear
    interpolation (held at the ends): how a learned profile is applied in the next trial at
    ``s(k) + s_ℓ``."""
    return jnp.interp(path_s + lead_m, grid, profile)
