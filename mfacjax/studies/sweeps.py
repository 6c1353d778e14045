"""Sweeps of a scenario's parameters: ``--sweep SPEC`` addresses a params leaf by its dotted path
(:mod:`mfacjax.tree`):

* ``path=lo:hi:n`` — ``n`` values from ``lo`` to ``hi`` (``linspace``); ``path=v1,v2,…`` — a list;
* ``path*=lo:hi:n`` / ``path*=f1,f2`` — factors on the nominal value (``vehicle.mass*=0.7:1.3:3``);
* several sweeps form a grid (every combination); ``lhs=M`` draws ``M`` points of a Latin
  hypercube over the ``lo:hi`` ranges instead (one stratum per point and axis).
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax.scenarios import Scenario
from mfacjax.studies.settings import finite_number
from mfacjax import tree
from mfacjax.tree import as_path
from mfacjax.tree import name as path_name


@dataclasses.dataclass(frozen=True)
class Sweep:
    """One swept parameter: ``path`` in the params tree, ``values`` (absolute, or factors on the
    nominal value when ``relative``), and for a Latin hypercube its range ``(lo, hi)``."""

    path: tuple
    values: tuple[float, ...]
    relative: bool = False
    bounds: tuple[float, float] | None = None

    @property
    def name(self) -> str:
        return path_name(self.path) + ("*" if self.relative else "")


def parse_sweep(spec: str) -> Sweep:
    """``path=lo:hi:n``, ``path=lo:hi`` (range for ``--lhs``), ``path=v1,v2,…``; ``*=`` for factors."""
    if "=" not in spec:
        raise ValueError(f"--sweep {spec!r}: expected PATH=LO:HI:N, PATH=V1,V2,… or PATH*=… (factors on the nominal value)")
    path, _, rhs = spec.partition("=")
    relative = path.endswith("*")
    path = path.rstrip("*").strip()
    if not path:
        raise ValueError(f"--sweep {spec!r}: no parameter path before '='")

    def num(t: str) -> float:
        return finite_number(t, f"--sweep {spec!r}")

    if ":" in rhs:
        parts = rhs.split(":")
        if len(parts) not in (2, 3):
            raise ValueError(f"--sweep {spec!r}: a range is LO:HI:N (or LO:HI with --lhs)")
        lo, hi = num(parts[0]), num(parts[1])
        if lo > hi:
            raise ValueError(f"--sweep {spec!r}: bounds reversed (LO {lo:g} > HI {hi:g})")
        if len(parts) == 2:
            return Sweep(as_path(path), (), relative, (lo, hi))
        try:
            n = int(parts[2])
        except ValueError:
            raise ValueError(f"--sweep {spec!r}: N must be an integer >= 1, got {parts[2]!r}") from None
        if n < 1 or (n == 1 and lo != hi):
            raise ValueError(f"--sweep {spec!r}: N must be an integer >= 2 for a range (>= 1 when LO == HI), got {n}")
        return Sweep(as_path(path), tuple(float(v) for v in np.linspace(lo, hi, n)), relative, (lo, hi))
    values = tuple(num(t) for t in rhs.split(",") if t.strip())
    if not values:
        raise ValueError(f"--sweep {spec!r}: no values")
    return Sweep(as_path(path), values, relative, None)


def sweep_points(sweeps: tuple[Sweep, ...], lhs: int | None = None, seed: int = 0) -> np.ndarray:
    """Points (P, D): the grid of every combination of the sweeps' values, or ``lhs`` points of a
    Latin hypercube over their ranges (each axis cut in ``lhs`` equal strata, one point per
    stratum, uniform inside, strata paired by independent permutations)."""
    if not sweeps:
        return np.zeros((1, 0))
    if lhs is None:
        missing = [s.name for s in sweeps if not s.values]
        if missing:
            raise ValueError(f"--sweep {missing[0]}: LO:HI without N needs --lhs M (or give LO:HI:N)")
        return np.asarray(list(itertools.product(*(s.values for s in sweeps))), float)
    if lhs < 1:
        raise ValueError(f"--lhs must be an integer >= 1, got {lhs}")
    missing = [s.name for s in sweeps if s.bounds is None]
    if missing:
        raise ValueError(f"--lhs needs a range LO:HI for every --sweep; {missing[0]} gives a list of values")
    rng = np.random.default_rng(seed)
    u = (np.stack([rng.permutation(lhs) for _ in sweeps], axis=1) + rng.random((lhs, len(sweeps)))) / lhs
    lo = np.asarray([s.bounds[0] for s in sweeps])
    hi = np.asarray([s.bounds[1] for s in sweeps])
    return lo + (hi - lo) * u


def apply_sweep(scenario: Scenario, params: Any, sweeps: tuple[Sweep, ...], points: np.ndarray) -> tuple[Any, Any]:
    """``(params, params_axis)``: every swept leaf replaced by its P values (leading axis), the
    others shared. Each point is checked by :func:`mfacjax.tree.set_checked` (a path that does not
    exist, a non-finite value or one outside a declared range is refused by name) and by the
    scenario's own check."""
    if not sweeps:
        return params, None
    axis = jax.tree.map(lambda _: None, params)
    for d, s in enumerate(sweeps):
        what = f"--sweep {tree.name(s.path)}"
        try:
            node = tree.get(params, s.path)
        except tree.UnknownPath as exc:
            raise tree.UnknownPath(exc.path, exc.at, f"the params of scenario {scenario.name!r}", exc.close, what) from None
        leaves, treedef = jax.tree.flatten(node)
        if not leaves:
            raise ValueError(f"{what}: the path holds no parameter leaf")
        leaves = [jnp.asarray(x) for x in leaves]
        if any(x.ndim for x in leaves):
            raise ValueError(f"{what}: the parameter has shape {max((x.shape for x in leaves), key=len)}; only scalar "
                             "parameters can be swept")
        col = np.asarray(points[:, d], float)
        # (P, n leaves): a relative sweep scales each leaf's nominal value
        values = col[:, None] * np.array([float(x) for x in leaves])[None, :] if s.relative else np.repeat(col[:, None], len(leaves), 1)
        point = params
        for row in values:  # every point through the one checked setter
            point = tree.set_checked(params, s.path, row.tolist() if len(leaves) > 1 else float(row[0]), what=what)
        if scenario.check is not None:  # the parameter must act in this scenario (e.g. no amplitude without a disturbance)
            try:
                scenario.check(point)
            except ValueError as exc:
                raise ValueError(f"{what}: {exc}") from None
        new = [jnp.asarray(values[:, i], x.dtype) for i, x in enumerate(leaves)]
        params = tree.set(params, s.path, jax.tree.unflatten(treedef, new))
        axis = tree.set(axis, s.path, 0)
    return params, axis
