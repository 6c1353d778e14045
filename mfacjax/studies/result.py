""":class:`StudyResult`: what every study returns — a JSON-able summary, named arrays, the
figures it can draw — with one way to save it (JSON, NPZ, PNG; each file atomic) and to print
it (:meth:`StudyResult.table`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mfacjax._io import write_json


@dataclasses.dataclass
class StudyResult:
    """A finished study.

    ``name``: the file stem (``DIR/<name>.json``, ``DIR/<name>.npz``); ``summary``: the JSON
    content (configuration, command, versions, results); ``arrays``: NPZ arrays by key (keys from
    tree paths, ``controller/signal``); ``figures``: ``{file name: draw()}`` — each ``draw``
    returns a matplotlib figure; ``table_fn``: ``(summary) -> str``, the printed table.
    """

    name: str
    summary: dict[str, Any]
    arrays: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    figures: dict[str, Callable[[], Any]] = dataclasses.field(default_factory=dict)
    table_fn: Callable[[dict[str, Any]], str] | None = None
    json_indent: int = 2

    def table(self) -> str:
        """The study's table (Markdown or aligned text), from the result object."""
        return self.table_fn(self.summary) if self.table_fn is not None else ""

    def __repr__(self) -> str:
        return f"StudyResult({self.name!r}, {len(self.arrays)} arrays, figures {list(self.figures)})"

    def save(self, out_dir: str | Path, *, npz: bool = True, plot: bool = True,
             progress: Callable[[str], None] | None = None) -> dict[str, Path]:
        """Write ``<name>.json`` (+ ``.npz``, each figure's PNG) into ``out_dir``, atomically;
        ``progress(file)`` is called before each figure is drawn. Returns the paths by kind."""
        from mfacjax.sim import save_npz

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths: dict[str, Path] = {}
        if npz and self.arrays:
            paths["npz"] = save_npz(out / f"{self.name}.npz", self.arrays)
        if plot and self.figures:
            from mfacjax.figures import save

            for fname, draw in self.figures.items():
                if progress is not None:
                    progress(fname)
                key = "png" if fname == f"{self.name}.png" else Path(fname).stem
                paths[key] = save(draw(), out / fname)
        paths["json"] = write_json(out / f"{self.name}.json", self.summary, indent=self.json_indent)
        return paths
