""":class:`StudyResult`: what every study returns — its typed record (the JSON), its typed arrays
(the NPZ, one key per tree path ``{arm}/{field}``), the figures it can draw — with one way to
save it (JSON, NPZ, side files, PNG; each file atomic), to load it back
(:meth:`StudyResult.load`) and to print it (:meth:`StudyResult.table`).

A study's records are NamedTuples whose docstrings give each field's meaning and units; the
saved JSON is the record (``_asdict``, nested) plus a ``definitions`` table beside it (field →
meaning, units: :class:`Definition`), and :func:`register` tells :meth:`StudyResult.load` how to
rebuild the typed record and arrays from the files.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mfacjax._io import write_json
from mfacjax.tree import ARRAY_SEP as SEP  # the separator of the tree paths that name NPZ arrays (ffdl/status)


class Definition(NamedTuple):
    """What one field of a record means (``meaning``) and its unit (``units``; ``""``: none)."""

    meaning: str
    units: str = ""


def as_json(x: Any) -> Any:
    """A JSON-ready copy of a record: NamedTuples and dataclasses as objects of their fields
    (recursively; :func:`mfacjax._io.jsonable` would write a NamedTuple as a list; one without
    fields stays a list), mappings
    with string keys, sequences as lists; arrays and NumPy scalars are left to ``jsonable``."""
    if hasattr(x, "_asdict") and isinstance(x, tuple) and x._fields:
        return {k: as_json(v) for k, v in x._asdict().items()}
    # (a NamedTuple without fields, e.g. an empty params node, stays a list, as jsonable writes it)
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: as_json(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, Mapping):
        return {str(k): as_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [as_json(v) for v in x]
    return x


def flatten(tree: Any, prefix: str = "") -> dict[str, np.ndarray]:
    """The arrays of a record tree (NamedTuples and mappings of arrays) by tree path
    ``a/b/c``; ``None`` leaves are left out. One naming rule for every study's NPZ. A record
    with a ``tree()`` method is flattened as what it returns (e.g. its arms at the top level)."""
    if tree is None:
        return {}
    if callable(getattr(tree, "tree", None)):
        tree = tree.tree()
    items = tree._asdict().items() if hasattr(tree, "_asdict") and isinstance(tree, tuple) else \
        tree.items() if isinstance(tree, Mapping) else None
    if items is None:
        return {prefix: np.asarray(tree)}
    out: dict[str, np.ndarray] = {}
    for k, v in items:
        if SEP in str(k):
            raise ValueError(f"array tree: a key must not contain {SEP!r}, got {k!r}")
        out.update(flatten(v, f"{prefix}{SEP}{k}" if prefix else str(k)))
    return out


def unflatten(arrays: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """The nested mapping of :func:`flatten`'s keys (``a/b`` → ``{"a": {"b": …}}``)."""
    out: dict[str, Any] = {}
    for key, v in arrays.items():
        *head, leaf = key.split(SEP)
        node = out
        for h in head:
            node = node.setdefault(h, {})
        node[leaf] = v
    return out


def definitions(record: type, **meaning: Definition) -> dict[str, Definition]:
    """The ``definitions`` table of ``record`` (a NamedTuple type): one :class:`Definition` per
    field, given by field name; ``ValueError`` at import time for a field left undefined or a
    definition of no field (a renamed field fails where it is declared, not when a file is read)."""
    fields = tuple(record._fields)
    missing = [f for f in fields if f not in meaning]
    extra = [k for k in meaning if k not in fields]
    if missing or extra:
        raise ValueError(
            f"definitions of {record.__name__}: every field {fields} needs one; missing {missing}, unknown {extra}"
        )
    return {f: meaning[f] for f in fields}


def definitions_json(definitions: Mapping[str, Definition]) -> dict[str, Any]:
    return {k: as_json(d) for k, d in definitions.items()}


#: file stem → ``(summary, arrays) -> StudyResult``: how :meth:`StudyResult.load` rebuilds a study
_LOADERS: dict[str, Callable[[dict[str, Any], dict[str, np.ndarray]], "StudyResult"]] = {}


def register(name: str) -> Callable:
    """Decorator: ``fn(summary, arrays) -> StudyResult`` rebuilds the study saved as ``<name>.json``."""
    def put(fn: Callable) -> Callable:
        _LOADERS[name] = fn
        return fn

    return put


@dataclasses.dataclass
class StudyResult:
    """A finished study.

    ``name``: the file stem (``DIR/<name>.json``, ``DIR/<name>.npz``); ``summary``: the JSON
    content (configuration, command, versions, results; for a typed study the record as JSON
    with its ``definitions``); ``arrays``: NPZ arrays by key (tree paths ``arm/field``);
    ``figures``: ``{file name: draw()}`` — each ``draw`` returns a matplotlib figure;
    ``table_fn``: ``(record or summary) -> str``, the printed table. Typed studies also carry ``record``
    (the typed summary) and ``data`` (the typed arrays, whose :func:`flatten` is ``arrays``).
    ``files``: side files ``{file name: JSON content or writer(path) -> path}`` (``gains.json``); ``scratch``: folders
    of intermediate state (resumable chunks) removed once everything is saved.
    """

    name: str
    summary: dict[str, Any]
    arrays: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    figures: dict[str, Callable[[], Any]] = dataclasses.field(default_factory=dict)
    table_fn: Callable[[dict[str, Any]], str] | None = None
    json_indent: int = 2
    record: Any = None
    data: Any = None
    files: dict[str, Any] = dataclasses.field(default_factory=dict)
    scratch: tuple[Path, ...] = ()

    @classmethod
    def of(cls, name: str, record: Any, data: Any = None, *, definitions: Mapping[str, Definition] | None = None,
           **kw: Any) -> "StudyResult":
        """The result of a typed study: the JSON is ``record`` (nested ``_asdict``) plus its
        ``definitions`` table; the NPZ arrays are ``data`` by tree path (:func:`flatten`)."""
        summary = as_json(record)
        if definitions:
            summary["definitions"] = definitions_json(definitions)
        return cls(name, summary, flatten(data), record=record, data=data, **kw)

    def table(self) -> str:
        """The study's table (Markdown or aligned text), from the result object."""
        if self.table_fn is None:
            return ""
        return self.table_fn(self.record if self.record is not None else self.summary)

    def __repr__(self) -> str:
        return f"StudyResult({self.name!r}, {len(self.arrays)} arrays, figures {list(self.figures)})"

    def save(self, out_dir: str | Path, *, npz: bool = True, plot: bool = True,
             progress: Callable[[str], None] | None = None) -> dict[str, Path]:
        """Write ``<name>.npz``, ``<name>.json`` and the side files, then each figure's PNG, into
        ``out_dir``, atomically (the JSON before the figures: a figure that fails loses no
        result); ``progress(file)`` is called before each figure is drawn. The scratch folders
        are removed last. Returns the paths by kind (``npz``, ``json``, a side file's stem, ``png``
        or a figure's stem)."""
        from mfacjax.sim import save_npz

        out = Path(out_dir)
        if out.exists() and not out.is_dir():
            raise ValueError(f"out_dir must be a directory, but {str(out)!r} is a file")
        out.mkdir(parents=True, exist_ok=True)
        paths: dict[str, Path] = {}
        if npz and self.arrays:
            paths["npz"] = save_npz(out / f"{self.name}.npz", self.arrays)
        paths["json"] = write_json(out / f"{self.name}.json", self.summary, indent=self.json_indent)
        for fname, content in self.files.items():  # a writer (path -> path) or JSON content
            paths[Path(fname).stem] = content(out / fname) if callable(content) else write_json(out / fname, content)
        if plot and self.figures:
            from mfacjax.figures import save

            for fname, draw in self.figures.items():
                if progress is not None:
                    progress(fname)
                key = "png" if fname == f"{self.name}.png" else Path(fname).stem
                paths[key] = save(draw(), out / fname)
        for s in self.scratch:  # only now: the assembled results are on disk
            shutil.rmtree(s, ignore_errors=True)
        return paths

    @classmethod
    def load(cls, path: str | Path) -> "StudyResult":
        """A saved study read back: ``path`` is its ``<name>.json`` or the folder holding it (a
        folder with one registered study's JSON); the ``.npz`` beside it, when present, gives the
        arrays. Studies registered with :func:`register` come back with their typed ``record``
        and ``data``; others as ``summary`` and ``arrays``. ``ValueError`` names what is missing."""
        p = Path(path)
        known = _known()  # imports the studies that register their loaders
        if p.is_dir():
            found = [p / f"{n}.json" for n in known if (p / f"{n}.json").is_file()]
            if len(found) != 1:
                raise ValueError(f"path {str(p)!r} must hold exactly one study JSON of {sorted(_known())}, found "
                                 f"{[f.name for f in found]}")
            p = found[0]
        if not p.is_file():
            raise ValueError(f"path {str(p)!r}: no such study JSON")
        summary = json.loads(p.read_text())
        z = p.with_suffix(".npz")
        arrays: dict[str, np.ndarray] = {}
        if z.is_file():
            with np.load(z) as f:
                arrays = {k: f[k] for k in f.files}
        loader = _LOADERS.get(p.stem)
        return cls(p.stem, summary, arrays) if loader is None else loader(summary, arrays)


#: the study modules that register a loader (:func:`register`), imported when a result is loaded
#: (by name, as :data:`mfacjax.cli.COMMANDS` names its modules: the studies import this module,
#: so it must not import them)
STUDY_MODULES = ("mfacjax.studies.montecarlo", "mfacjax.studies.tune", "mfacjax.studies.lv2", "mfacjax.studies.mimo",
                 "mfacjax.studies.paper", "mfacjax.studies.compare")


def _known() -> tuple[str, ...]:
    import importlib

    for module in STUDY_MODULES:
        importlib.import_module(module)
    return tuple(_LOADERS)
