"""Gains addressed by path in any parameter tree, with the ranges their params types declare.

A path is a tuple of field names (``NamedTuple`` fields), dict keys and sequence indices from the
root of a params tree to a leaf or a subtree, e.g. ``("controller", "lam")`` in a SISO loop,
``("heading", "controller", "lam")`` in a two-loop autopilot, ``("controller", "rho")`` (all L
step factors) or ``("controller", "rho", 0)`` (the first). The range of a path is the
:class:`~mfacjax.constraints.Interval` that the params node holding its first named field
declares in ``constraints()`` — nothing here knows any gain by name. A dotted string
(``"heading.controller.lam"``) is accepted wherever a path is. :func:`gain_paths` lists every tunable
path of a tree with its range and value (a table in a terminal and in Jupyter).

Sample periods are not gains: a field named in :data:`SAMPLE_PERIODS` (``T``, ``sample_time``,
``dt``, …) is never offered by :func:`tunable_paths` and is refused by the tuners, although its
params type declares a range for it (that range validates the configuration).
"""

from __future__ import annotations

import html
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NamedTuple

import jax
import numpy as np

from mfacjax import tree
from mfacjax.constraints import Interval, constraints_of

PathKey = tree.PathKey
Path = tree.Path

#: Field names of sample periods (a step's duration, fixed by the discretisation, not a gain).
SAMPLE_PERIODS = frozenset({"T", "Ts", "dt", "sample_time", "sample_period"})

# the generic tree operations live in mfacjax.tree (below every block and scenario); these names
# are kept here because the tuners' users know them as ``tuning.get`` etc.
as_path = tree.as_path
path_name = tree.name
get = tree.get
set = tree.set  # noqa: A001 - mirrors get
close_matches = tree.close_matches


def is_sample_period(path: Sequence[PathKey]) -> bool:
    """Whether the last named field of ``path`` is a sample period (:data:`SAMPLE_PERIODS`)."""
    named = [k for k in path if isinstance(k, str)]
    return bool(named) and named[-1] in SAMPLE_PERIODS


def constraint(params: Any, path: str | Sequence[PathKey]) -> Interval:
    """The declared range of the gain at ``path`` (:func:`mfacjax.tree.constraint`);
    ``ValueError`` if the path exists but nothing declares its range."""
    found = tree.constraint(params, path)
    if found is None:
        raise ValueError(f"gain path {path_name(as_path(path))!r} has no declared range (its params type declares none in constraints())")
    return found


def check_tunable(tree: Any, path: str | Sequence[PathKey]) -> Interval:
    """The declared range of ``path`` if the tuners may tune it: it exists, its range is
    declared and it is not a sample period (``ValueError`` naming the path otherwise)."""
    path = as_path(path)
    c = constraint(tree, path)
    if is_sample_period(path):
        raise ValueError(f"gain path {path_name(path)!r} is a sample period, not a gain: it is fixed by the "
                         "discretisation and cannot be tuned (list the tunable paths with tuning.gain_paths(params))")
    return c


def tunable_paths(tree: Any, predicate: Callable[[Path], bool] | None = None) -> list[Path]:
    """Every path to a field with a declared range that is not a sample period (optionally
    filtered by ``predicate``)."""
    out: list[Path] = []

    def walk(node: Any, prefix: Path) -> None:
        declared = constraints_of(node)
        if hasattr(node, "_fields"):
            for f in node._fields:
                if f in declared:
                    out.append(prefix + (f,))
                else:
                    walk(getattr(node, f), prefix + (f,))
        elif isinstance(node, dict):
            for k in node:
                walk(node[k], prefix + (k,))

    walk(tree, ())
    return [p for p in out if not is_sample_period(p) and (predicate is None or predicate(p))]


class GainPath(NamedTuple):
    """One row of :func:`gain_paths`: the dotted ``path``, its declared ``range`` (text) and its
    current ``value`` (a float, or a list for a vector gain such as ρ)."""

    path: str
    range: str
    value: float | list


class GainPaths(Sequence):
    """The tunable paths of a params tree (:func:`gain_paths`): a sequence of :class:`GainPath` rows
    that prints as an aligned table (``repr``) and as an HTML table in Jupyter."""

    def __init__(self, rows: Sequence[GainPath]):
        self.rows = tuple(rows)

    def __getitem__(self, i):  # type: ignore[override]
        return self.rows[i]

    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self) -> Iterator[GainPath]:
        return iter(self.rows)

    @property
    def names(self) -> list[str]:
        """The dotted paths, in tree order (pass any of them to the tuners)."""
        return [r.path for r in self.rows]

    def _cells(self) -> list[tuple[str, str, str]]:
        return [(r.path, r.range, _fmt_value(r.value)) for r in self.rows]

    def __repr__(self) -> str:
        head = ("path", "range", "value")
        cells = self._cells()
        w = [max(len(h), *(len(c[i]) for c in cells)) if cells else len(h) for i, h in enumerate(head)]
        lines = ["  ".join(h.ljust(w[i]) for i, h in enumerate(head)).rstrip(), "  ".join("-" * x for x in w)]
        lines += ["  ".join(c[i].ljust(w[i]) for i in range(3)).rstrip() for c in cells]
        return f"{len(self.rows)} tunable path(s)\n" + "\n".join(lines)

    def _repr_html_(self) -> str:
        body = "".join(f"<tr><td><code>{html.escape(p)}</code></td><td>{html.escape(r)}</td><td>{html.escape(v)}</td></tr>"
                       for p, r, v in self._cells())
        return (f"<table><caption>{len(self.rows)} tunable path(s)</caption><thead><tr><th>path</th><th>range</th>"
                f"<th>value</th></tr></thead><tbody>{body}</tbody></table>")


def _fmt_value(v: float | list) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"
    return f"{v:.6g}"


def gain_paths(tree: Any, predicate: Callable[[Path], bool] | None = None) -> GainPaths:
    """Every tunable path of ``tree`` (:func:`tunable_paths`) with its declared range and current
    value: ``print(tuning.gain_paths(params))`` in a terminal, ``tuning.gain_paths(params)`` in Jupyter.
    A vector field (ρ of FFDL) is one row; its elements are ``path.0``, ``path.1``, … and
    ``path.*`` tunes one shared value for all of them."""
    rows = []
    for p in tunable_paths(tree, predicate):
        vals = [float(np.asarray(x)) for x in _leaves(get(tree, p))]
        rows.append(GainPath(path_name(p), constraint(tree, p).describe(), vals[0] if len(vals) == 1 else vals))
    return GainPaths(rows)


def _leaves(node: Any) -> list[Any]:
    return [x for leaf in jax.tree.leaves(node) for x in np.ravel(np.asarray(leaf))]


