"""Atomic file writes: the one place that knows how results reach the disk.

A file is written to a temporary file in the target's directory and moved over the target with
``os.replace`` (atomic on POSIX), so an interrupted write leaves the previous file intact and
never a half-written one. The temporary file is created private (``mkstemp``: mode 0600); the
result gets the permissions of an ordinary new file (0666 masked by the process umask).
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import shlex
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, write: Callable[[IO[Any]], None], *, binary: bool = True) -> Path:
    """Call ``write(file)`` on a temporary file next to ``path``, then rename it to ``path``."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def jsonable(x: Any) -> Any:
    """JSON-safe copy: NumPy/JAX scalars and arrays as Python numbers/lists, tuples as lists,
    dataclasses as dicts; non-finite floats as ``None`` (the documented encoding: ``null`` stands
    for NaN or ±inf, e.g. an unlimited ``u_max``)."""
    import dataclasses
    import math

    import numpy as np

    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return jsonable(dataclasses.asdict(x))
    if hasattr(x, "__array__") and not isinstance(x, (str, bytes)):
        a = np.asarray(x)
        return jsonable(a.tolist()) if a.ndim else jsonable(a.item())
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def write_json(path: str | os.PathLike, obj: Any, *, indent: int = 2) -> Path:
    """``obj`` (made :func:`jsonable`) as JSON at ``path``, atomically."""
    import json

    text = json.dumps(jsonable(obj), indent=indent, allow_nan=False)
    return atomic_write(path, lambda f: f.write(text), binary=False)


def versions() -> dict[str, str]:
    """Package versions, the XLA flag set and flags in effect (:mod:`mfacjax._xla_flags`), the
    CPU's vector ISA and, when available, the git commit of the source tree: what every result
    records beside its configuration and command."""
    import platform
    import subprocess

    import jax
    import numpy as np

    from mfacjax import __version__

    from mfacjax import _xla_flags

    xla = _xla_flags.record()
    out = {"mfacjax": __version__, "jax": jax.__version__, "numpy": np.__version__, "python": platform.python_version(),
           "xla_flag_set": str(xla["set"]), "xla_flags": xla["xla_flags"], "simd": xla["simd"]}
    try:
        here = Path(__file__).resolve().parent
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        if commit.returncode == 0:
            out["git_commit"] = commit.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return out


#: the command line of the ``mfacjax`` call in progress (set by :func:`mfacjax.cli.main`, so that a
#: call with its own ``argv`` — a test, a notebook, a script — records that line, not the host's)
_COMMAND: contextvars.ContextVar[str | None] = contextvars.ContextVar("mfacjax_command", default=None)


@contextlib.contextmanager
def recording_command(argv: Sequence[str]) -> Iterator[None]:
    """Within the block, :func:`command` is ``"mfacjax " + " ".join(argv)`` (shell-quoted)."""
    token = _COMMAND.set(" ".join(["mfacjax", *(shlex.quote(a) for a in argv)]))
    try:
        yield
    finally:
        _COMMAND.reset(token)


def command() -> str:
    """The command line that made a result: the ``mfacjax`` command being run (:func:`recording_command`),
    else the process's ``sys.argv``."""
    import sys

    c = _COMMAND.get()
    return " ".join(sys.argv) if c is None else c
