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

import difflib
import html
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NamedTuple

import jax
import numpy as np

from mfacjax.constraints import Interval, constraints_of

PathKey = str | int
Path = tuple[PathKey, ...]

#: Field names of sample periods (a step's duration, fixed by the discretisation, not a gain).
SAMPLE_PERIODS = frozenset({"T", "Ts", "dt", "sample_time", "sample_period"})


def is_sample_period(path: Sequence[PathKey]) -> bool:
    """Whether the last named field of ``path`` is a sample period (:data:`SAMPLE_PERIODS`)."""
    named = [k for k in path if isinstance(k, str)]
    return bool(named) and named[-1] in SAMPLE_PERIODS


def as_path(path: str | Sequence[PathKey]) -> Path:
    """``"heading.controller.lam"`` or a sequence → a tuple path (digits become indices)."""
    if isinstance(path, str):
        return tuple(int(p) if p.isdigit() else p for p in path.split("."))
    return tuple(path)


def path_name(path: Path) -> str:
    return ".".join(str(p) for p in path)


def _child(node: Any, key: PathKey) -> Any:
    if isinstance(node, dict):
        return node[key]
    if hasattr(node, "_fields") and isinstance(key, str):
        if key not in node._fields:
            raise KeyError(key)
        return getattr(node, key)
    if isinstance(node, (tuple, list)) and isinstance(key, int):
        return node[key]
    raise KeyError(key)


def get(tree: Any, path: str | Sequence[PathKey]) -> Any:
    """The subtree of ``tree`` at ``path`` (``ValueError`` naming the path, where it breaks off
    and the closest existing paths, if it does not exist)."""
    path = as_path(path)
    node = tree
    for i, key in enumerate(path):
        try:
            node = _child(node, key)
        except (KeyError, IndexError, TypeError):
            hint = close_matches(tree, path)
            raise ValueError(f"unknown gain path {path_name(path)!r}: no {key!r} in {_describe(node)} at "
                             f"{path_name(path[:i]) or '<root>'}" + (f"; did you mean {', '.join(map(repr, hint))}?" if hint else "")) from None
    return node


def close_matches(tree: Any, path: str | Sequence[PathKey], n: int = 5) -> list[str]:
    """Existing paths of ``tree`` that look like ``path``: those ending in the same field first
    (``controller.mu`` → ``controller.pg.mu``), then the closest by :mod:`difflib`."""
    path = as_path(path)
    names = [path_name(p) for p in _all_paths(tree)]
    last = str(path[-1]) if path else ""
    same_leaf = [m for m in names if m.split(".")[-1] == last]
    same_leaf.sort(key=lambda m: -difflib.SequenceMatcher(None, path_name(path), m).ratio())
    fuzzy = difflib.get_close_matches(path_name(path), names, n=n, cutoff=0.6)
    return list(dict.fromkeys(same_leaf + fuzzy))[:n]


def _all_paths(tree: Any) -> list[Path]:
    """Every path to a named field or dict key (leaves and subtrees) of ``tree``."""
    out: list[Path] = []

    def walk(node: Any, prefix: Path) -> None:
        if hasattr(node, "_fields"):
            items = [(f, getattr(node, f)) for f in node._fields]
        elif isinstance(node, dict):
            items = list(node.items())
        else:
            return
        for k, v in items:
            out.append(prefix + (k,))
            walk(v, prefix + (k,))

    walk(tree, ())
    return out


def set(tree: Any, path: str | Sequence[PathKey], value: Any) -> Any:  # noqa: A001 - mirrors get
    """A copy of ``tree`` with the subtree at ``path`` replaced by ``value``."""
    path = as_path(path)
    if not path:
        return value
    key, rest = path[0], path[1:]
    child = set(_child(tree, key), rest, value)
    if isinstance(tree, dict):
        return {**tree, key: child}
    if hasattr(tree, "_fields") and isinstance(key, str):
        return tree._replace(**{key: child})
    items = list(tree)
    items[key] = child
    return type(tree)(items)


def constraint(tree: Any, path: str | Sequence[PathKey]) -> Interval:
    """The declared range of the gain at ``path``: the deepest named field on the path that its
    params node declares. ``ValueError`` if the path exists but nothing declares its range."""
    path = as_path(path)
    get(tree, path)
    node, found = tree, None
    for key in path:
        if isinstance(key, str):
            c = constraints_of(node).get(key)
            if c is not None:
                found = c
        node = _child(node, key)
    if found is None:
        raise ValueError(f"gain path {path_name(tuple(path))!r} has no declared range (its params type declares none in constraints())")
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


def _describe(node: Any) -> str:
    if hasattr(node, "_fields"):
        return f"{type(node).__name__} (fields {', '.join(node._fields)})"
    if isinstance(node, dict):
        return f"dict (keys {', '.join(map(str, node))})"
    return type(node).__name__
