"""Parameter trees addressed by path: the one module that reads, writes and names a leaf.

A **path** is a tuple of keys from the root of a params tree to a leaf or a subtree: field names
of ``NamedTuple`` nodes, dict keys and sequence indices, e.g. ``("controller", "lam")`` in a SISO
loop, ``("heading", "controller", "rho", 0)`` in a two-loop autopilot. A dotted string
(``"heading.controller.rho.0"``) is accepted wherever a path is; digits are indices. A path that
ends in ``.*`` addresses every element of the sequence before it (``controller.rho.*``: all L
step factors of FFDL, set to one shared value).

* :func:`get` / :func:`set`: read and replace a subtree (no check: structure only).
* :func:`set_checked`: the one setter that user values go through (``--set``, ``--gains``,
  ``gains.json``, ``tuning.with_gains``, sweeps, scenario gain tables): finite, the right
  number of values, inside the range that the params type declares in ``constraints()``,
  cast to the leaf's dtype.
* :func:`constraint`: that declared range (:class:`~mfacjax.constraints.Interval`) or ``None``.
* :func:`paths` / :func:`leaves_by_name` / :func:`name`: walking and naming.
* :class:`UnknownPath`: a path that does not exist (a ``KeyError``, and a ``ValueError`` for the
  callers that refuse bad input with one), carrying the closest existing paths in ``close``.

The range of a path is declared by the params node that holds its deepest named field (nothing
here knows any gain by name); this module sits next to :mod:`mfacjax.constraints`, below every
block, loop, scenario and study, so each of them can use it.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax.constraints import Interval, constraints_of

PathKey = str | int
Path = tuple[PathKey, ...]
PathLike = str | Sequence[PathKey]

__all__ = ["ARRAY_SEP", "Path", "PathKey", "PathLike", "UnknownPath", "array_key", "as_path", "close_matches",
           "constraint", "get", "key_name", "key_parts", "leaves_by_name", "name", "paths", "set", "set_checked",
           "set_many"]

#: the separator of the tree paths that name saved arrays (NPZ entries: ``ffdl/metrics/rmse``)
ARRAY_SEP = "/"


class UnknownPath(KeyError, ValueError):
    """A path that does not exist in the tree: ``path`` (dotted), ``at`` (the dotted prefix where it
    broke off), ``close`` (the closest existing paths, best first)."""

    def __init__(self, path: str, at: str, node: str, close: Sequence[str], what: str = "", key: PathKey | None = None):
        self.path, self.at, self.close, self.what = path, at, tuple(close), what
        hint = f"; did you mean {', '.join(map(repr, self.close))}?" if self.close else ""
        missing = f"no {key!r} in " if key is not None else "not in "
        self.message = (f"{what + ': ' if what else ''}unknown parameter path {path!r}: {missing}{node}"
                        f"{' at ' + repr(at) if at else ''}{hint}")
        super().__init__(self.message)

    def __str__(self) -> str:  # KeyError would quote the message
        return self.message


def as_path(path: PathLike) -> Path:
    """``"heading.controller.lam"`` or a sequence of keys → a tuple path (digit strings become indices)."""
    if isinstance(path, str):
        if not path:
            return ()
        return tuple(int(p) if p.isdigit() else p for p in path.split("."))
    return tuple(path)


def name(path: PathLike) -> str:
    """The dotted name of a path (``("controller", "rho", 0)`` → ``"controller.rho.0"``)."""
    return path if isinstance(path, str) else ".".join(str(p) for p in path)


def key_parts(keypath: Sequence[Any]) -> tuple[str, ...]:
    """The keys of a JAX key path (``jax.tree_util.tree_flatten_with_path``) as the names
    :func:`name` joins: field names, dict keys, indices (not ``keystr``'s ``['a'].b[0]``)."""
    parts = []
    for k in keypath:
        for attr in ("name", "key", "idx"):
            if hasattr(k, attr):
                parts.append(str(getattr(k, attr)))
                break
        else:
            parts.append(str(k))
    return tuple(parts)


def array_key(*parts: Any) -> str:
    """The name of a saved array (an NPZ entry) at the tree path ``parts``: the keys joined by
    :data:`ARRAY_SEP` (``array_key("step", "ffdl", "y")`` → ``"step/ffdl/y"``); what every study's
    NPZ and the figures that read it use."""
    return ARRAY_SEP.join(str(p) for p in parts)


def key_name(keypath: Sequence[Any]) -> str:
    """The dotted name of a JAX key path (:func:`key_parts` joined by ``.``)."""
    return ".".join(key_parts(keypath))


def _children(node: Any) -> list[tuple[PathKey, Any]]:
    if hasattr(node, "_fields"):
        return [(f, getattr(node, f)) for f in node._fields]
    if isinstance(node, Mapping):
        return list(node.items())
    if isinstance(node, (tuple, list)):
        return list(enumerate(node))
    return []


def _child(node: Any, key: PathKey) -> Any:
    if hasattr(node, "_fields"):
        if isinstance(key, str) and key in node._fields:
            return getattr(node, key)
        raise KeyError(key)
    if isinstance(node, Mapping):
        return node[key]
    if isinstance(node, (tuple, list)) and isinstance(key, int) and not isinstance(key, bool):
        return node[key]
    raise KeyError(key)


def _describe(node: Any) -> str:
    if hasattr(node, "_fields"):
        return f"{type(node).__name__} (fields {', '.join(node._fields)})"
    if isinstance(node, Mapping):
        return f"dict (keys {', '.join(map(str, node))})"
    if isinstance(node, (tuple, list)):
        return f"{type(node).__name__} of {len(node)}"
    return f"a leaf ({type(node).__name__})"


def paths(tree: Any, *, leaves_only: bool = False) -> Iterator[Path]:
    """Every path of ``tree`` in tree order: named fields, dict keys and sequence indices, each
    subtree before its children (``leaves_only``: only the paths to array leaves and numbers)."""

    def walk(node: Any, prefix: Path) -> Iterator[Path]:
        kids = _children(node)
        if not kids:
            container = hasattr(node, "_fields") or isinstance(node, (Mapping, tuple, list))
            if prefix and (not leaves_only or (node is not None and not container)):  # as jax: None and () hold no leaf
                yield prefix
            return
        if prefix and not leaves_only:
            yield prefix
        for k, v in kids:
            yield from walk(v, prefix + (k,))

    yield from walk(tree, ())


def leaves_by_name(tree: Any) -> dict[str, Any]:
    """``{dotted path: leaf}`` of every leaf of ``tree``, in tree order (``None`` leaves left out)."""
    return {name(p): get(tree, p) for p in paths(tree, leaves_only=True)}


def close_matches(tree: Any, path: PathLike, n: int = 5) -> list[str]:
    """Existing paths of ``tree`` that look like ``path``: those ending in the same field first
    (``controller.mu`` → ``controller.pg.mu``), then the closest by :mod:`difflib`."""
    path = as_path(path)
    names = [name(p) for p in paths(tree)]
    last = str(path[-1]) if path else ""
    target = name(path)
    same_leaf = sorted((m for m in names if m.split(".")[-1] == last),
                       key=lambda m: -difflib.SequenceMatcher(None, target, m).ratio())
    fuzzy = difflib.get_close_matches(target, names, n=n, cutoff=0.6)
    return list(dict.fromkeys(same_leaf + fuzzy))[:n]


def get(tree: Any, path: PathLike, *, what: str = "") -> Any:
    """The subtree of ``tree`` at ``path``; :class:`UnknownPath` (naming ``what``, the path, where it
    breaks off and the closest existing paths) if there is none."""
    path = as_path(path)
    node = tree
    for i, key in enumerate(path):
        try:
            node = _child(node, key)
        except (KeyError, IndexError, TypeError):
            raise UnknownPath(
                name(path), name(path[:i]), _describe(node), close_matches(tree, path), what, key
            ) from None
    return node


def set(tree: Any, path: PathLike, value: Any) -> Any:  # noqa: A001 - mirrors get
    """A copy of ``tree`` with the subtree at ``path`` replaced by ``value`` (structure only: no
    check of the value; user values go through :func:`set_checked`)."""
    path = as_path(path)
    if not path:
        return value
    key, rest = path[0], path[1:]
    child = set(_child(tree, key), rest, value)
    if isinstance(tree, Mapping):
        return {**tree, key: child}
    if hasattr(tree, "_fields"):
        return tree._replace(**{key: child})
    items = list(tree)
    items[key] = child
    return type(tree)(items)


def constraint(tree: Any, path: PathLike) -> Interval | None:
    """The declared range of the value at ``path``: that of the deepest named field on the path
    whose params node declares one in ``constraints()``; ``None`` if none does
    (:class:`UnknownPath` if the path does not exist)."""
    path = as_path(path)
    get(tree, path)
    node, found = tree, None
    for key in path:
        if isinstance(key, str):
            c = constraints_of(node).get(key)
            if c is not None:
                found = c
        node = _child(node, key)
    return found


def _base(path: Path) -> tuple[Path, bool]:
    """``(path without a trailing "*", whether it had one)``."""
    return (path[:-1], True) if path and path[-1] == "*" else (path, False)


def set_checked(tree: Any, path: PathLike, value: Any, *, what: str = "", require_range: bool = False) -> Any:
    """A copy of ``tree`` with ``value`` set at ``path``, checked: the one setter of user values.

    * a scalar leaf takes a number;
    * ``path.*`` (every element of a sequence, e.g. ``controller.rho.*``) takes one number for all;
    * a subtree of n scalar leaves takes a sequence of n numbers (in tree order);
    * a scheduled gain (array leaves of knots, :mod:`mfacjax.loops.schedule`) takes its knots:
      all leaves' knots in order, or one leaf's knots shared by every leaf.

    Every value must be finite and inside the range the params type declares for the path
    (:func:`constraint`; ``require_range``: refuse a path that declares none). Values are cast to
    the leaf's dtype. Errors (``ValueError``; :class:`UnknownPath` for a missing path) begin with
    ``what`` (e.g. ``"--set heading.controller.lam"``) or the path, and name the allowed range.
    """
    p = as_path(path)
    label = what or name(p)
    base, shared = _base(p)
    old = get(tree, base, what=what)
    if not shared and not hasattr(value, "shape") and _children(value) and \
            jax.tree.structure(value) == jax.tree.structure(old):
        # a value shaped like the subtree it replaces (a gradient, a tree.map of the old value, a
        # 1-tuple for a 1-element rho) goes in as its leaves, in tree order
        leaves_v = jax.tree.leaves(value)
        value = leaves_v[0] if len(leaves_v) == 1 else list(leaves_v)
    c = constraint(tree, base)
    if c is None and require_range:
        raise ValueError(f"{label}: the path {name(base)!r} has no declared range (its params type declares none in "
                         "constraints()), so it cannot be set as a gain")
    leaves, treedef = jax.tree.flatten(old)
    if not leaves or not all(hasattr(x, "dtype") or isinstance(x, (int, float)) for x in leaves):
        raise ValueError(f"{label}: the path {name(base)!r} holds no parameter ({_describe(old)})")
    if shared and not isinstance(old, (tuple, list)):
        raise ValueError(f"{label}: '.*' needs a sequence at {name(base)!r}, which is {_describe(old)}")
    plain = [isinstance(x, (int, float)) for x in leaves]  # a tree of constructor numbers stays numbers
    leaves = [jnp.asarray(x) for x in leaves]
    if any(x.ndim for x in leaves):
        new = _knots(label, value, leaves, shared)
    else:
        vals = _scalars(label, base, value, leaves, shared, isinstance(old, (tuple, list)))
        new = [v if py else jnp.asarray(v, x.dtype) for v, x, py in zip(vals, leaves, plain)]
    for v in new:
        if isinstance(v, jax.core.Tracer):  # a traced value (jax.grad through a setter) has no number to check
            continue
        a = np.asarray(v, float)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{label}: the value must be finite, got {value!r}")
        if c is not None:
            c.check(label, a)
    out = set(tree, base, jax.tree.unflatten(treedef, new))
    _revalidate(out, base)
    return out


def _revalidate(tree: Any, path: Path) -> None:
    """Validate again the params node that holds the deepest named field of ``path``
    (:func:`mfacjax.constraints.validate`), so that a range that depends on another field is
    checked too: setting an ESO's ``T`` refuses an ``omega0`` no longer below ``2/T``."""
    from mfacjax.constraints import validate

    node, holder, prefix = tree, None, ""
    for i, key in enumerate(path):
        if hasattr(node, "_fields") and isinstance(key, str) and hasattr(node, "constraints"):
            holder, prefix = node, (name(path[:i]) + "." if i else "")
        node = _child(node, key)
    if holder is not None:
        validate(holder, prefix)


def _scalars(label: str, base: Path, value: Any, leaves: list, shared: bool, sequence: bool) -> list[float]:
    """The numbers for the scalar ``leaves`` (``sequence``: the path holds a sequence of them, so a
    1-element rho takes ``[v]`` as well as ``v``, e.g. from a gains.json list)."""
    traced = isinstance(value, jax.core.Tracer)
    seq = isinstance(value, (list, tuple)) or (value.ndim > 0 if traced else np.ndim(value) > 0)
    if seq and sequence and not shared and len(leaves) == 1 and len(value) == 1:
        return [_number(label, value[0])]
    if shared or len(leaves) == 1:
        if seq:
            raise ValueError(f"{label}: expected one number, got {len(value)} value(s)")
        return [_number(label, value)] * len(leaves)
    if not seq:
        raise ValueError(f"{label}: the path holds {len(leaves)} parameters, not one; give {len(leaves)} values, set "
                         f"{name(base)}.* for one value in all, or one element ({name(base)}.0 …)")
    vals = (
        list(value)
        if isinstance(value, (list, tuple))
        else list(jnp.ravel(value) if isinstance(value, jax.core.Tracer) else np.ravel(np.asarray(value, dtype=object)))
    )
    if len(vals) != len(leaves):
        raise ValueError(f"{label}: the path holds {len(leaves)} parameters, got {len(vals)} value(s)")
    return [_number(label, v) for v in vals]


def _number(label: str, v: Any) -> Any:
    if isinstance(v, jax.core.Tracer):  # inside jit/grad: the value is checked where it is concrete
        return v
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{label}: expected a number, got {v!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{label}: the value must be finite, got {v!r}")
    return x


def _knots(label: str, value: Any, leaves: list, shared: bool) -> list:
    """The leaves of a scheduled gain from ``value``: every leaf's knots in order (nested or flat),
    or one leaf's knots for all (``shared``, or a list the size of one leaf)."""
    try:
        a = jnp.asarray(value) if isinstance(value, jax.core.Tracer) else np.asarray(value, float)
    except (TypeError, ValueError):
        raise ValueError(f"{label}: expected numbers (knot values), got {value!r}") from None
    size = sum(int(x.size) for x in leaves)
    if a.size == size:
        flat, ends = a.reshape(-1), np.cumsum([x.size for x in leaves])
        parts = [flat[e - x.size:e] for e, x in zip(ends, leaves)]
    elif (shared or len(leaves) > 1) and all(x.shape == leaves[0].shape for x in leaves) and a.size == leaves[0].size:
        parts = [a.reshape(-1)] * len(leaves)
    else:
        raise ValueError(
            f"{label}: the gain is scheduled with {[list(x.shape) for x in leaves]} knot value(s) per leaf, "
            f"got {a.size} value(s)"
        )
    return [jnp.asarray(v.reshape(x.shape), x.dtype) for v, x in zip(parts, leaves)]


def set_many(tree: Any, values: Mapping[str, Any], *, what: str = "", require_range: bool = False) -> Any:
    """``tree`` with every ``{dotted path: value}`` of ``values`` set by :func:`set_checked`, in order
    (a gains file, a ``--set`` list); ``what`` prefixes each error (``"--gains 'g.json'"``)."""
    for path, value in values.items():
        tree = set_checked(
            tree, path, value, what=f"{what} {path}".strip() if what else "", require_range=require_range
        )
    return tree
