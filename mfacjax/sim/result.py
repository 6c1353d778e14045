"""What a rollout returns: saved signals, the final state, metrics and a status per run.

A :class:`Result` prints short (``repr``: shape, dtype, failures by status with a Wilson
interval, the metrics' mean ± std; ``_repr_html_`` a small table in Jupyter) whatever the number
of seeds, summarises itself (:meth:`Result.summary`), draws a saved signal
(:meth:`Result.plot`) and round-trips through an ``.npz`` with its field names
(:meth:`Result.save`, :meth:`Result.load`).
"""

from __future__ import annotations

import html
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from mfacjax._io import atomic_write
from mfacjax.metrics import METRIC_NAMES
from mfacjax.base import GUARD_STATUSES, STATUS_NAMES, Status, merge_statuses, statuses_of
from mfacjax.sim.summary import TAIL_QUANTILES, failure_probability, summarize_metrics

NEVER = int(jnp.iinfo(jnp.int32).max)  # k_fail of a run that never failed

#: Metrics shown by ``repr`` (the rest are counted); keeps the text short for loops with many.
REPR_METRICS = 8
#: Saved field names listed by ``repr``.
REPR_FIELDS = 12
#: NPZ keys :meth:`Result.save` writes itself (an ``extra`` array may not take one of them).
_RESERVED = ("status", "k_fail", "statuses", "traj")


class Result(NamedTuple):
    """Result of one run, or of a batch (every field with the batch axes in front).

    trajectory: what the :class:`~mfacjax.sim.SaveAt` selector kept, time axis after the batch
                axes (length K, or K // every); ``None`` when only metrics were kept.
    final:      the loop state after the last step.
    metrics:    the loop's streaming metrics (``{}`` if the loop keeps none), NaN for a run with
                no valid sample.
    status:     ``int32`` :class:`~mfacjax.base.Status` code per run (0: valid to the end).
    k_fail:     ``int32`` index of the first invalid sample (the check fired in step
                ``k_fail − 1``); :data:`NEVER` (int32 max) if the run never failed.
    statuses:   the failure codes the loop can raise (:func:`mfacjax.base.statuses_of`), static
                (not a pytree leaf: it passes ``jit``/``vmap`` unchanged); ``None`` when the
                driver did not record them: summaries then assume
                :data:`~mfacjax.base.GUARD_STATUSES`. Set it with :meth:`for_loop`.
    """

    trajectory: Any
    final: Any
    metrics: dict
    status: Array
    k_fail: Array
    statuses: tuple[int, ...] | None = None

    @property
    def valid(self) -> Array:
        """Per run: valid to the end of the horizon (``status == 0``)."""
        return self.status == Status.OK

    @property
    def failed(self) -> Array:
        return ~self.valid

    @property
    def possible_statuses(self) -> tuple[Status, ...]:
        """The failure codes a summary lists: :attr:`statuses`, or the guard's when unknown."""
        return merge_statuses(GUARD_STATUSES if self.statuses is None else self.statuses)

    def for_loop(self, loop: Any) -> Result:
        """This result with the failure codes ``loop`` declares (:func:`~mfacjax.base.statuses_of`),
        so that summaries list exactly those."""
        return self._replace(statuses=tuple(int(s) for s in statuses_of(loop)))

    def valid_mean(self, name: str) -> Array:
        """Mean of metric ``name`` over the valid runs (NaN if none): the mask every summary of a
        Monte Carlo batch needs. Traceable (usable inside ``jit``)."""
        v = self.metrics[name]
        ok = self.valid & jnp.isfinite(v)
        return jnp.sum(jnp.where(ok, v, 0.0)) / jnp.sum(ok).astype(v.dtype)

    def summary(self, confidence: float = 0.95) -> dict[str, Any]:
        """Host-side Monte Carlo summary.

        Per metric ``{n, mean, std, p05, p50, p95, p99, cvar95, max}`` over the valid runs (NaN,
        never ``None``, where no run is valid); ``seeds``, ``failed``; ``failures``: runs per
        failure status the loop can raise (:attr:`possible_statuses`, zeros included, plus any
        other code that occurred); ``failure_probability``: ``{"any": {k, n, p, lo, hi}, <status>:
        …}``, ``lo``/``hi`` the Wilson score interval at ``confidence``
        (:func:`mfacjax.sim.summary.wilson_interval`).
        """
        m = jax.device_get(self.metrics)
        status = np.asarray(self.status)
        out = summarize_metrics({k: np.asarray(v) for k, v in m.items()}, status, quantiles=TAIL_QUANTILES,
                                statuses=self.possible_statuses, missing=math.nan)
        out["failure_probability"] = failure_probability(status, confidence, statuses=self.possible_statuses)
        return out

    def status_names(self) -> np.ndarray:
        """Status per run as names (``"ok"``, ``"bound_exceeded"``, …)."""
        return np.vectorize(STATUS_NAMES.get)(np.asarray(self.status))

    # ------------------------------------------------------------------ printing
    def _shape(self) -> tuple[str, str]:
        """("1000 seeds × 400 steps", dtype name) without touching the per-step data."""
        batch = tuple(np.shape(self.status))
        n = int(np.prod(batch)) if batch else 1
        runs = f"{n} seed{'s' if n != 1 else ''}" + (f" {batch}" if len(batch) > 1 else "")
        steps = None
        k = getattr(self.final, "k", None)  # the guard's step counter, when there is one
        if k is not None and np.shape(k) == batch and jnp.issubdtype(jnp.result_type(k), jnp.integer):
            steps = int(np.max(np.asarray(k))) if n else 0
        leaves = [] if self.trajectory is None else jax.tree.leaves(self.trajectory)
        saved = next((np.shape(x)[len(batch)] for x in leaves if np.ndim(x) > len(batch)), None)
        if steps is None and saved is not None:
            steps = saved
        shape = f"{runs} × {steps if steps is not None else '?'} steps"
        if saved is not None and saved != steps:
            shape += f" ({saved} saved)"
        floats = [x for x in jax.tree.leaves((self.metrics, self.trajectory, self.final))
                  if hasattr(x, "dtype") and jnp.issubdtype(x.dtype, jnp.floating)]
        return shape, (str(floats[0].dtype) if floats else "-")

    def _saved(self) -> str:
        t = self.trajectory
        if t is None:
            return "metrics only"
        names = _record_names(t)
        if names is None:
            return f"one array {tuple(np.shape(t))}"
        more = f", … {len(names) - REPR_FIELDS} more" if len(names) > REPR_FIELDS else ""
        return ", ".join(names[:REPR_FIELDS]) + more

    def _overview(self) -> tuple[dict[str, Any], str] | None:
        """(summary, "<shape>, <dtype>; saved: <fields>") — ``None`` for a traced result."""
        try:
            s = self.summary()
        except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
            return None
        shape, dtype = self._shape()
        return s, f"{shape}, {dtype}; saved: {self._saved()}"

    def __repr__(self) -> str:
        ov = self._overview()
        if ov is None:
            return f"Result(traced, status {jnp.shape(self.status)})"
        s, head = ov
        lines = [f"Result: {head}", _failures_line(s)]
        names = _main_first(self.metrics)
        if names:
            lines.append(f"{'metric':<12} {'mean ± std':>23} {'p50':>10} {'p99':>10}   (valid seeds)")
            for name in names[:REPR_METRICS]:
                m = s[name]
                lines.append(f"{name[:12]:<12} {_num(m['mean']):>10} ± {_num(m['std']):<10} {_num(m['p50']):>10} {_num(m['p99']):>10}   n={m['n']}")
            if len(names) > REPR_METRICS:
                lines.append(f"… {len(names) - REPR_METRICS} more metrics: .summary() has all")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        ov = self._overview()
        if ov is None:
            return f"<pre>{html.escape(repr(self))}</pre>"
        s, text = ov
        head = f"<b>Result</b>: {html.escape(text)}<br>{html.escape(_failures_line(s))}"
        cols = ("n", "mean", "std", "p05", "p50", "p95", "p99", "max")
        rows = "".join(
            "<tr><td>" + html.escape(name) + "</td>" + "".join(f"<td>{_num(s[name][c]) if c != 'n' else s[name][c]}</td>" for c in cols) + "</tr>"
            for name in _main_first(self.metrics)
        )
        table = ("<table><thead><tr><th>metric</th>" + "".join(f"<th>{c}</th>" for c in cols) + "</tr></thead>"
                 f"<tbody>{rows}</tbody></table>") if rows else ""
        return f"<div>{head}{table}</div>"

    # ------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike, **extra: Any) -> Path:
        """Write metrics (``metrics/<name>``), ``status``, ``k_fail``, the declared ``statuses``
        and the trajectory leaves under their tree paths (``traj/y``, ``traj/u``, … for a
        NamedTuple or dict of signals; ``traj`` for one array) to an ``.npz``, atomically (temp
        file + rename): an interrupted write leaves no half file. ``extra`` arrays are stored
        under their own names. :meth:`load` reads it back."""
        arrays = {f"metrics/{_key_part(k)}": np.asarray(v) for k, v in self.metrics.items()}
        arrays["status"] = np.asarray(self.status)
        arrays["k_fail"] = np.asarray(self.k_fail)
        if self.statuses is not None:
            arrays["statuses"] = np.asarray(self.statuses, np.int32)
        if self.trajectory is not None:
            for kp, leaf in jax.tree_util.tree_flatten_with_path(self.trajectory)[0]:
                arrays["/".join(("traj", *(_key_part(_key_name(k)) for k in kp)))] = np.asarray(leaf)
        for k, v in extra.items():
            if k in arrays or k.split("/")[0] in _RESERVED or k.startswith("metrics/"):
                raise ValueError(f"extra array name {k!r} is taken by the result itself ({', '.join(_RESERVED)}, metrics/...)")
            arrays[k] = np.asarray(v)
        return save_npz(path, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Result:
        """A :class:`Result` read from a :meth:`save` file: ``trajectory`` rebuilt from the
        ``traj/…`` keys as a :class:`Record` (a dict whose keys also read as attributes:
        ``r.trajectory.y`` as with the saved NamedTuple), ``metrics`` a dict, ``final`` ``None``
        (not saved). Arrays are NumPy; ``extra`` arrays are read with ``np.load``."""
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
        for k in ("status", "k_fail"):
            if k not in data:
                raise ValueError(f"{str(path)!r} is not a Result file: no {k!r} array")
        metrics = {k[len("metrics/"):]: v for k, v in data.items() if k.startswith("metrics/")}
        traj = data.get("traj")
        if traj is None:
            parts = {tuple(k.split("/")[1:]): v for k, v in data.items() if k.startswith("traj/")}
            traj = _rebuild(parts) if parts else None
        statuses = tuple(int(c) for c in data["statuses"]) if "statuses" in data else None
        return cls(trajectory=traj, final=None, metrics=metrics, status=data["status"], k_fail=data["k_fail"], statuses=statuses)

    # ------------------------------------------------------------------ figures
    def plot(
        self,
        signal: str | Callable[[Any], Any] | None = None,
        *,
        label: str | None = None,
        max_runs: int = 64,
        ax=None,
        reference: Any = None,
        window: tuple[int, int] | None = None,
    ):
        """Plot a saved signal over time for at most ``max_runs`` runs (valid runs solid, failed
        runs dashed up to their ``k_fail``, marked ``×``; :func:`mfacjax.figures.plot_runs`).

        ``signal``: a field name of the trajectory (``"y"``), a function of ``trajectory``
        returning (…, K), or ``None`` when the trajectory is one array. ``reference``: an
        optional (K,) curve over the same steps (e.g. ``y*(k)`` for ``"y"``), drawn black, dashed
        and labelled. ``window``: ``(k_start, k_end)``, the x-range shown (zoom). Returns the
        figure.

        The drawing is :func:`mfacjax.figures.plot_runs`, imported here when a figure is asked
        for (the one declared upward import of the drivers, tests/test_architecture.py)."""
        from mfacjax import figures

        if self.trajectory is None:
            raise ValueError("nothing to plot: the result kept metrics only (simulate with a SaveAt that keeps steps)")
        if isinstance(signal, str):
            sig = self.trajectory[signal] if isinstance(self.trajectory, dict) else getattr(self.trajectory, signal)
            label = signal if label is None else label
        else:
            sig = self.trajectory if signal is None else signal(self.trajectory)
        return figures.plot_runs(np.asarray(sig), np.asarray(self.status), np.asarray(self.k_fail), label=label or "signal",
                         max_runs=max_runs, ax=ax, reference=None if reference is None else np.asarray(reference), window=window)


def _key_flatten(r: Result):
    keys = [jax.tree_util.GetAttrKey(n) for n in Result._fields[:5]]
    return list(zip(keys, r[:5])), r.statuses


def _unflatten(statuses, children) -> Result:
    return Result(*children, statuses=statuses)


# ``statuses`` is static metadata: a pytree leaf of Python ints would be batched by ``vmap``.
jax.tree_util.register_pytree_with_keys(Result, _key_flatten, _unflatten, lambda r: (tuple(r[:5]), r.statuses))


class Record(dict):
    """A dict whose keys also read as attributes (``rec.y`` is ``rec["y"]``): the trajectory of a
    loaded :class:`Result`, addressed like the NamedTuple that was saved."""

    def __getattr__(self, name: str) -> Any:
        try:
            return self[name]
        except KeyError:
            raise AttributeError(f"no field {name!r}; fields: {list(self)}") from None


jax.tree_util.register_pytree_with_keys(
    Record,
    lambda r: ([(jax.tree_util.DictKey(k), v) for k, v in r.items()], tuple(r)),
    lambda keys, children: Record(zip(keys, children)),
    lambda r: (list(r.values()), tuple(r)),
)


def _main_first(metrics: dict) -> list[str]:
    """Metric names, the standard ones (:data:`mfacjax.metrics.METRIC_NAMES`: rmse first) first."""
    main = [n for n in METRIC_NAMES if n in metrics]
    return main + [n for n in metrics if n not in main]


def _record_names(t: Any) -> list[str] | None:
    if hasattr(t, "_fields"):
        return [n for n in t._fields if getattr(t, n) is not None]
    if isinstance(t, dict):
        return [str(k) for k in t]
    if isinstance(t, (tuple, list)):
        return [str(i) for i in range(len(t))]
    return None


def _key_name(k: Any) -> Any:
    for attr in ("name", "key", "idx"):
        if hasattr(k, attr):
            return getattr(k, attr)
    return str(k)


def _key_part(name: Any) -> str:
    s = str(name)
    if "/" in s or not s:
        raise ValueError(f"field or key name {s!r} cannot name an npz entry (empty, or contains '/')")
    return s


def _rebuild(parts: dict[tuple[str, ...], np.ndarray]) -> Any:
    """Nested :class:`Record` (tuples where the keys are 0…n−1) from ``{path: array}``."""
    if () in parts:
        return parts[()]
    groups: dict[str, dict] = {}
    for p, v in parts.items():
        groups.setdefault(p[0], {})[p[1:]] = v
    items = {k: _rebuild(v) for k, v in groups.items()}
    if all(k.isdigit() for k in items) and sorted(int(k) for k in items) == list(range(len(items))):
        return tuple(items[str(i)] for i in range(len(items)))
    return Record(items)


def _failures_line(s: dict[str, Any]) -> str:
    """``failed k/n = p (Wilson 95 %: lo … hi); <status> <count>, …`` of a :meth:`Result.summary`."""
    f = s["failure_probability"]["any"]
    by = ", ".join(f"{k} {v}" for k, v in s["failures"].items())
    return (f"failed {s['failed']}/{s['seeds']} = {_pct(f['p'])} (Wilson {100 * s['failure_probability']['confidence']:g} %: "
            f"{_pct(f['lo'])} … {_pct(f['hi'])})" + (f"; {by}" if by else ""))


def _num(x: Any) -> str:
    x = float(x)
    return "nan" if math.isnan(x) else f"{x:.4g}"


def _pct(p: float) -> str:
    return "nan" if math.isnan(p) else f"{100 * p:.3g} %"


def save_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray], *, compress: bool = False) -> Path:
    """``np.savez`` to ``path`` atomically (:func:`mfacjax._io.atomic_write`). Uncompressed by
    default: compression dominated the time of large runs."""
    return atomic_write(path, lambda f: (np.savez_compressed if compress else np.savez)(f, **arrays))


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (:func:`mfacjax._io.atomic_write`)."""
    return atomic_write(path, lambda f: f.write(text), binary=False)
