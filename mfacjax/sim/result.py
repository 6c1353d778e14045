"""What a rollout returns: saved signals, the final state, metrics and a status per run.

A :class:`Result` prints short (``repr``: shape, dtype, failures by status with a Wilson
interval, the PG drift line where the loop streams ``pg_motion``/``pg_drift``
(:meth:`Result.pg_line`), the metrics' mean ± std; ``_repr_html_`` a small table in Jupyter) whatever the number
of seeds, summarises itself (:meth:`Result.summary`), draws a saved signal
(:meth:`Result.plot`) and round-trips through an ``.npz`` with its field names
(:meth:`Result.save`, :meth:`Result.load`).
"""

from __future__ import annotations

import html
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from mfacjax import tree
from mfacjax._io import atomic_write
from mfacjax.metrics import METRIC_NAMES, PG_METRIC_NAMES, pg_line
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
    sample_time: the sample period ``T`` [s] of the saved signals (static, like ``statuses``):
                :meth:`plot` and :meth:`to_xarray` put time in seconds, ``t(k) = k·T``; ``None``:
                unknown (plots then count samples). :meth:`for_loop` reads it from the loop
                (:func:`loop_sample_time`), :meth:`with_sample_time` sets it.
    """

    trajectory: Any
    final: Any
    metrics: dict
    status: Array
    k_fail: Array
    statuses: tuple[int, ...] | None = None
    sample_time: float | None = None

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
        return self._replace(
            statuses=tuple(int(s) for s in statuses_of(loop)),
            sample_time=self.sample_time if self.sample_time is not None else loop_sample_time(loop),
        )

    def with_sample_time(self, T: float) -> Result:
        """This result with the sample period ``T`` [s] > 0 of its saved signals."""
        T = float(T)
        if not (T > 0 and math.isfinite(T)):
            raise ValueError(f"sample_time T must be a finite number > 0 [s], got {T!r}")
        return self._replace(sample_time=T)

    def with_metrics(self, **metrics: Any) -> Result:
        """This result with further per-run metrics (each shaped like :attr:`status`), e.g. the
        step-response metrics of :meth:`step_metrics`: summaries, :func:`compare` and the
        exports then treat them like the loop's own."""
        shape = np.shape(self.status)
        for k, v in metrics.items():
            if np.shape(v) != shape:
                raise ValueError(f"metric {k!r} must have one value per run, shape {shape}, got {np.shape(v)}")
        return self._replace(metrics={**self.metrics, **{k: np.asarray(v) for k, v in metrics.items()}})

    def step_metrics(
        self, signal: str = "y", *, t0: float, y0: float, y1: float, band: float = 0.02, last: float = 0.2
    ) -> Result:
        """This result with the step-response metrics of saved ``signal`` to a reference step
        ``y0 → y1`` at ``t0`` [s] (:func:`mfacjax.metrics.step_response`: ``overshoot`` [%],
        ``rise_time`` [s], ``settling_time`` [s] into ``±band·|y1 − y0|``, ``steady_state_error``)
        added to :attr:`metrics`, over each run's valid samples (before ``k_fail``)."""
        from mfacjax.metrics import step_response

        y = self._signal(signal)
        K = y.shape[-1]
        t = np.arange(K) * (self.sample_time or 1.0)
        kf = np.asarray(self.k_fail).reshape(np.shape(self.status) + (1,))
        active = np.arange(K) < np.where(np.asarray(self.status)[..., None] == 0, NEVER, kf)
        m = step_response(y, t, t0=t0, y0=y0, y1=y1, band=band, last=last, active=active)
        return self.with_metrics(**m.as_dict())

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
        out = summarize_metrics(
            {k: np.asarray(v) for k, v in m.items()},
            status,
            quantiles=TAIL_QUANTILES,
            statuses=self.possible_statuses,
            missing=math.nan,
        )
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
        floats = [
            x
            for x in jax.tree.leaves((self.metrics, self.trajectory, self.final))
            if hasattr(x, "dtype") and jnp.issubdtype(x.dtype, jnp.floating)
        ]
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

    def pg_line(self) -> str | None:
        """The PG drift diagnostic of this result (:func:`mfacjax.metrics.pg_line`) from its
        streamed ``pg_motion`` and ``pg_drift`` over every seed (a failed one too: its metrics
        stop at its last valid sample, and a drift is what often made it fail), e.g. ``"PG:
        fixed-gain (moved < 2 %)"`` or ``"PG: moved up to 80 %; drifted beyond ×1000 in 3/100
        seeds (worst ×5e+04)"``; ``None`` when the metrics hold neither (a loop without them)."""
        if not all(n in self.metrics for n in PG_METRIC_NAMES):
            return None
        try:
            m = jax.device_get({n: self.metrics[n] for n in PG_METRIC_NAMES})
        except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
            return None
        return pg_line(m["pg_motion"], m["pg_drift"])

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
        pg = self.pg_line()
        if pg is not None:
            lines.append(pg)
        # the PG diagnostics are the line above, not rows of the table (the text stays short)
        names = [n for n in _main_first(self.metrics) if pg is None or n not in PG_METRIC_NAMES]
        if names:
            lines.append(f"{'metric':<12} {'mean ± std':>23} {'p50':>10} {'p99':>10}   (valid seeds)")
            for name in names[:REPR_METRICS]:
                m = s[name]
                lines.append(
                    f"{name[:12]:<12} {_num(m['mean']):>10} ± {_num(m['std']):<10} {_num(m['p50']):>10} "
                    f"{_num(m['p99']):>10}   n={m['n']}"
                )
            if len(names) > REPR_METRICS:
                lines.append(f"… {len(names) - REPR_METRICS} more metrics: .summary() has all")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        ov = self._overview()
        if ov is None:
            return f"<pre>{html.escape(repr(self))}</pre>"
        s, text = ov
        head = f"<b>Result</b>: {html.escape(text)}<br>{html.escape(_failures_line(s))}"
        pg = self.pg_line()
        if pg is not None:
            head += f"<br>{html.escape(pg)}"
        cols = ("n", "mean", "std", "p05", "p50", "p95", "p99", "max")
        rows = "".join(
            "<tr><td>"
            + html.escape(name)
            + "</td>"
            + "".join(f"<td>{_num(s[name][c]) if c != 'n' else s[name][c]}</td>" for c in cols)
            + "</tr>"
            for name in _main_first(self.metrics)
        )
        table = (
            (
                "<table><thead><tr><th>metric</th>" + "".join(f"<th>{c}</th>" for c in cols) + "</tr></thead>"
                f"<tbody>{rows}</tbody></table>"
            )
            if rows
            else ""
        )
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
                arrays["/".join(("traj", *(_key_part(k) for k in tree.key_parts(kp))))] = np.asarray(leaf)
        for k, v in extra.items():
            if k in arrays or k.split("/")[0] in _RESERVED or k.startswith("metrics/"):
                raise ValueError(
                    f"extra array name {k!r} is taken by the result itself ({', '.join(_RESERVED)}, metrics/...)"
                )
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
        metrics = {k[len("metrics/") :]: v for k, v in data.items() if k.startswith("metrics/")}
        traj = data.get("traj")
        if traj is None:
            parts = {tuple(k.split("/")[1:]): v for k, v in data.items() if k.startswith("traj/")}
            traj = _rebuild(parts) if parts else None
        statuses = tuple(int(c) for c in data["statuses"]) if "statuses" in data else None
        return cls(
            trajectory=traj,
            final=None,
            metrics=metrics,
            status=data["status"],
            k_fail=data["k_fail"],
            statuses=statuses,
        )

    # ------------------------------------------------------------------ figures
    def _signal(self, signal: str | Callable[[Any], Any] | None) -> np.ndarray:
        if self.trajectory is None:
            raise ValueError("nothing to plot: the result kept metrics only (simulate with a SaveAt that keeps steps)")
        if isinstance(signal, str):
            t = self.trajectory
            names = _record_names(t) or []
            if signal not in names:
                raise ValueError(f"signal {signal!r} is not saved; saved: {names}")
            return np.asarray(t[signal] if isinstance(t, dict) else getattr(t, signal), float)
        return np.asarray(self.trajectory if signal is None else signal(self.trajectory), float)

    def plot(
        self,
        signal: str | Callable[[Any], Any] | None = None,
        *,
        label: str | None = None,
        name: str | None = None,
        max_runs: int = 64,
        ax=None,
        reference: Any = None,
        window: tuple[float, float] | None = None,
        band: bool = False,
        T: float | None = None,
        color: Any = None,
        ls: Any = None,
    ):
        """Plot a saved signal over time [s]: ``t(k) = k·T`` with ``T`` the sample period
        (argument, else :attr:`sample_time`; unknown: the sample index ``k``).

        ``band=False``: at most ``max_runs`` runs (valid runs solid, failed runs dashed up to
        their ``k_fail``, marked ``×``). ``band=True``: the seed band of every run — the mean and
        p05–p95 over the seeds still valid at each sample (the figures' one rule,
        :data:`mfacjax.figures.common.BAND_RULE`), the number of failed seeds in the legend.

        ``signal``: a field name of the trajectory (``"y"``), a function of ``trajectory``
        returning (…, K), or ``None`` when the trajectory is one array. ``label``: the y-axis
        label (default the signal's name); ``name``: this result's legend entry (default
        ``"result"``) — overlay several results with ``ax=`` (each gets the next colour and line
        style of the figures' cycle unless ``color``/``ls`` say). ``reference``: an optional (K,)
        curve over the same samples (e.g. ``y*(k)`` for ``"y"``), black, dashed, labelled.
        ``window``: ``(t_start, t_end)`` in the x-axis unit (seconds with ``T``), the x-range
        shown (zoom; y fitted to it).

        Returns the figure. The figure is not registered with pyplot, so in Jupyter a cell that
        ends with ``r.plot(...)`` shows it once (the figure's own display), and one that assigns
        it shows nothing until displayed."""
        from mfacjax.figures import common

        sig = np.atleast_2d(self._signal(signal))
        label = (signal if isinstance(signal, str) else "signal") if label is None else label
        st = np.atleast_1d(np.asarray(self.status)).reshape(-1)
        kf = np.atleast_1d(np.asarray(self.k_fail)).reshape(-1)
        sig = sig.reshape(st.size, -1) if sig.shape[0] != st.size and sig.size % max(st.size, 1) == 0 else sig
        T = self.sample_time if T is None else float(T)
        K = sig.shape[1]
        t = np.arange(K) * (T if T else 1.0)
        if ax is None:
            fig = _figure((8.0, 3.5))
            ax = fig.add_subplot(1, 1, 1)
        else:
            fig = ax.figure
        index = len(getattr(ax, "_mfacjax_results", ()))
        ax._mfacjax_results = [*getattr(ax, "_mfacjax_results", ()), name]
        sty = common.style(name or "result", None, index)
        color = sty["color"] if color is None else color
        ls = sty["ls"] if ls is None else ls
        kmask = np.where(st == 0, NEVER, kf)
        ref = None
        if reference is not None:
            ref = np.asarray(reference, float).reshape(-1)
            if ref.size != K:
                raise ValueError(f"reference has {ref.size} samples, the signal {K}")
            if not any(line.get_gid() == "reference" for line in ax.get_lines()):
                (line,) = ax.plot(t, ref, color="k", lw=1.0, ls="--", label="reference", zorder=3)
                line.set_gid("reference")
        failed = int(np.sum(st != 0))
        who = name or "result"
        if band:
            b = common.seed_band(sig, kmask)
            common.draw_band(
                ax, t, b, color=color, ls=ls, label=f"{who} ({st.size} seeds, {failed} failed)", gid=f"band:{who}"
            )
            drawn = [np.where(b.n >= 2, b.lo, b.mean), np.where(b.n >= 2, b.hi, b.mean)]
            ax.set_title(f"{label}: {common.BAND_RULE}", fontsize=9)
        else:
            n = min(max_runs, sig.shape[0])
            masked = common.mask_after(sig[:n], kmask[:n])
            for i in range(n):
                ok = st[i] == 0
                ax.plot(
                    t,
                    masked[i],
                    lw=0.8,
                    color=color if ok else "C3",
                    ls=ls if ok else "--",
                    alpha=0.6 if ok else 0.8,
                    label=(f"{who} ({n} of {sig.shape[0]} runs, {failed} failed)" if i == 0 else None),
                )
                end = min(int(kf[i]), K)
                if not ok and end > 0:
                    ax.plot([t[end - 1]], [sig[i, end - 1]], marker="x", color="C3")
            drawn = [masked]
            ax.set_title(
                f"{label}: {n} of {sig.shape[0]} runs drawn, {failed} failed (dashed, × at k_fail)", fontsize=9
            )
        if window is not None:
            w0, w1 = float(window[0]), float(window[1])
            if not (w1 > w0 and w0 < t[-1] and w1 > t[0]):
                raise ValueError(
                    f"window must be (t_start, t_end) with t_start < t_end inside [{t[0]:g}, {t[-1]:g}], got {window!r}"
                )
            ax.set_xlim(w0, w1)
            inside = (t >= w0) & (t <= w1)
            vals = np.concatenate(
                [np.ravel(d[..., inside]) for d in drawn] + ([ref[inside]] if ref is not None else [])
            )
            vals = vals[np.isfinite(vals)]
            if vals.size:
                pad = 0.08 * max(float(vals.max() - vals.min()), 1e-9)
                ax.set_ylim(float(vals.min()) - pad, float(vals.max()) + pad)
        ax.set_xlabel("time t [s]" if T else "sample k")
        ax.set_ylabel(label)
        ax.legend(fontsize=8, frameon=False)
        return fig

    # ------------------------------------------------------------------ tables and exports
    def summary_rows(self, metrics: Sequence[str] | None = None) -> list[SummaryRow]:
        """One :class:`SummaryRow` per metric (default: all, the standard ones first): the
        numbers of :meth:`summary` over the valid runs, for the CSV/markdown/DataFrame exports."""
        s = self.summary()
        names = _main_first(self.metrics) if metrics is None else list(metrics)
        rows = []
        for n in names:
            if n not in self.metrics:
                raise ValueError(f"metric {n!r} is not in this result; metrics: {list(self.metrics)}")
            m = s[n]
            rows.append(SummaryRow(n, int(m["n"]), *(float(m[c]) for c in SummaryRow._fields[2:])))
        return rows

    def to_csv(self, path: str | os.PathLike | None = None, metrics: Sequence[str] | None = None) -> str:
        """The summary rows (:meth:`summary_rows`) as CSV text (header ``metric,n,mean,…``);
        written atomically to ``path`` when given. Returns the text."""
        import csv
        import io

        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(SummaryRow._fields)
        for r in self.summary_rows(metrics):
            w.writerow([r.metric, r.n, *(repr(float(v)) for v in r[2:])])
        text = buf.getvalue()
        if path is not None:
            write_text_atomic(path, text)
        return text

    def to_markdown(self, metrics: Sequence[str] | None = None) -> str:
        """The summary rows as a GitHub-flavoured markdown table (4 significant digits), with
        the failure line above it."""
        head = (
            "| "
            + " | ".join(SummaryRow._fields)
            + " |\n|"
            + "|".join(["---"] + ["---:"] * (len(SummaryRow._fields) - 1))
            + "|\n"
        )
        body = "".join(
            f"| {r.metric} | {r.n} | " + " | ".join(_num(v) for v in r[2:]) + " |\n" for r in self.summary_rows(metrics)
        )
        return _failures_line(self.summary()) + "\n\n" + head + body

    def to_dataframe(self, metrics: Sequence[str] | None = None):
        """The summary rows as a ``pandas.DataFrame`` indexed by metric (pandas is optional:
        ``ImportError`` with the install line when it is missing)."""
        try:
            import pandas as pd
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError(
                "Result.to_dataframe needs pandas: pip install pandas (or use to_csv / to_markdown)"
            ) from e
        rows = self.summary_rows(metrics)
        return pd.DataFrame([r._asdict() for r in rows]).set_index("metric")

    def to_xarray(
        self,
        *,
        units: dict[str, str] | None = None,
        config: dict[str, Any] | None = None,
        signals: Sequence[str] | None = None,
    ):
        """An ``xarray.Dataset`` (xarray is optional: the ``export`` extra) with

        * ``signals`` (dims ``seed``, ``time``, ``signal``): the saved scalar signals per step
          (those of shape (N, K)); coordinate ``time`` [s] (``k·T``, or the sample index when
          :attr:`sample_time` is unknown; its ``units`` attribute says which), ``signal`` the
          names, ``seed`` the run index;
        * one variable per metric (dim ``seed``), ``status`` and ``k_fail`` (dim ``seed``);
        * attrs: ``units`` per signal (``units`` argument, JSON), ``config`` (JSON of the config
          record the caller passes, e.g. the params by path), ``statuses``, ``sample_time``.

        :func:`load_netcdf` reads back what :meth:`save_netcdf` writes."""
        import json

        xr = _require_xarray("Result.to_xarray")
        st = np.atleast_1d(np.asarray(self.status)).reshape(-1)
        N = st.size
        data_vars: dict[str, Any] = {}
        names: list[str] = []
        arrays: list[np.ndarray] = []
        if self.trajectory is not None:
            for n in (_record_names(self.trajectory) or []) if signals is None else list(signals):
                a = self._signal(n)
                if a.ndim == 2 and a.shape[0] == N:
                    names.append(n)
                    arrays.append(a)
        coords: dict[str, Any] = {"seed": np.arange(N)}
        if arrays:
            K = min(a.shape[1] for a in arrays)
            stack = np.stack([a[:, :K] for a in arrays], axis=-1)
            T = self.sample_time
            coords["time"] = ("time", np.arange(K) * (T or 1.0), {"units": "s" if T else "sample"})
            coords["signal"] = names
            data_vars["signals"] = (("seed", "time", "signal"), stack)
        for k, v in self.metrics.items():
            data_vars[f"metric_{k}"] = (("seed",), np.asarray(v, float).reshape(-1))
        data_vars["status"] = (("seed",), st.astype(np.int32))
        data_vars["k_fail"] = (("seed",), np.asarray(self.k_fail).reshape(-1).astype(np.int32))
        attrs = {
            "units": json.dumps(units or {}),
            "config": json.dumps(config or {}, default=_json_default),
            "statuses": json.dumps(list(self.statuses) if self.statuses is not None else None),
            "sample_time": float(self.sample_time) if self.sample_time else 0.0,
        }
        return xr.Dataset(data_vars, coords=coords, attrs=attrs)

    def save_netcdf(self, path: str | os.PathLike, **kw: Any) -> Path:
        """:meth:`to_xarray` (``kw`` passed on) written to a netCDF file, atomically (the
        ``export`` extra: xarray and scipy's netCDF3 writer)."""
        ds = self.to_xarray(**kw)
        return atomic_write(path, lambda f: f.write(ds.to_netcdf(None, engine="scipy")))

    @classmethod
    def load_netcdf(cls, path: str | os.PathLike) -> tuple[Result, dict[str, Any]]:
        """``(result, attrs)`` from a :meth:`save_netcdf` file: the trajectory a :class:`Record`
        of the saved signals, metrics, status, k_fail, statuses and sample time as saved;
        ``attrs`` the decoded ``units`` and ``config``."""
        import json

        xr = _require_xarray("Result.load_netcdf")
        with xr.open_dataset(path, engine="scipy") as ds:
            ds.load()
            traj = None
            if "signals" in ds:
                traj = Record({str(n): np.asarray(ds["signals"].sel(signal=n).values) for n in ds["signal"].values})
            metrics = {k[len("metric_") :]: np.asarray(ds[k].values) for k in ds.data_vars if k.startswith("metric_")}
            statuses = json.loads(ds.attrs["statuses"])
            T = float(ds.attrs.get("sample_time", 0.0)) or None
            r = cls(
                trajectory=traj,
                final=None,
                metrics=metrics,
                status=np.asarray(ds["status"].values),
                k_fail=np.asarray(ds["k_fail"].values),
                statuses=None if statuses is None else tuple(statuses),
                sample_time=T,
            )
            return r, {"units": json.loads(ds.attrs["units"]), "config": json.loads(ds.attrs["config"])}


class SummaryRow(NamedTuple):
    """One metric's summary over the valid runs (:meth:`Result.summary`)."""

    metric: str
    n: int
    mean: float
    std: float
    p05: float
    p50: float
    p95: float
    p99: float
    max: float


# ----------------------------------------------------------------------------- paired comparison
class PairedRow(NamedTuple):
    """The paired difference ``a − b`` of one metric over the seeds valid in both: mean
    ``effect`` with its t-interval ``[lo, hi]`` at ``level``, ``n`` pairs, ``dropped`` seeds
    (failed in either), and the two means ``mean_a``, ``mean_b`` over those pairs."""

    metric: str
    mean_a: float
    mean_b: float
    effect: float
    lo: float
    hi: float
    n: int
    dropped: int
    level: float


class Comparison(NamedTuple):
    """:func:`compare`'s table: one :class:`PairedRow` per metric, the names of the two results
    and the failures of each. Prints as text, shows as an HTML table in Jupyter."""

    rows: tuple[PairedRow, ...]
    name_a: str
    name_b: str
    failed_a: int
    failed_b: int

    def row(self, metric: str) -> PairedRow:
        for r in self.rows:
            if r.metric == metric:
                return r
        raise KeyError(f"no metric {metric!r}; metrics: {[r.metric for r in self.rows]}")

    def _lines(self) -> list[tuple[str, ...]]:
        return [
            (
                r.metric,
                _num(r.mean_a),
                _num(r.mean_b),
                _num(r.effect),
                f"[{_num(r.lo)}, {_num(r.hi)}]",
                str(r.n),
                str(r.dropped),
            )
            for r in self.rows
        ]

    def _head(self) -> tuple[str, ...]:
        lvl = f"{100 * self.rows[0].level:g} %" if self.rows else "95 %"
        return ("metric", self.name_a, self.name_b, f"{self.name_a} − {self.name_b}", f"t-CI {lvl}", "pairs", "dropped")

    def __repr__(self) -> str:
        head, lines = self._head(), self._lines()
        w = [max(len(h), *(len(l[i]) for l in lines)) if lines else len(h) for i, h in enumerate(head)]
        fmt = lambda cells: "  ".join(c.rjust(w[i]) if i else c.ljust(w[i]) for i, c in enumerate(cells))
        top = f"paired on the same seeds: {self.name_a} failed {self.failed_a}, {self.name_b} failed {self.failed_b}"
        return "\n".join([top, fmt(head), *(fmt(l) for l in lines)])

    def _repr_html_(self) -> str:
        head = "".join(f"<th>{html.escape(h)}</th>" for h in self._head())
        body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in l) + "</tr>" for l in self._lines())
        top = html.escape(
            f"paired on the same seeds: {self.name_a} failed {self.failed_a}, {self.name_b} failed {self.failed_b}"
        )
        return f"<div>{top}<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>"

    def to_markdown(self) -> str:
        head = self._head()
        return (
            "| "
            + " | ".join(head)
            + " |\n|"
            + "|".join(["---"] + ["---:"] * (len(head) - 1))
            + "|\n"
            + "".join("| " + " | ".join(l) + " |\n" for l in self._lines())
        )


def paired_table(
    metrics_a: dict[str, Any],
    valid_a: Any,
    metrics_b: dict[str, Any],
    valid_b: Any,
    names: Sequence[str] | None = None,
    level: float = 0.95,
) -> tuple[PairedRow, ...]:
    """The paired statistic of :func:`compare`, on plain per-seed arrays (so a ``mfacjax
    compare`` command can call it on two result files): for each metric in ``names`` (default:
    those both hold), ``d_i = a_i − b_i`` over the seeds valid in both and finite, and the
    Student t-interval of its mean (:func:`mfacjax.stats.paired_effect`)."""
    from mfacjax.stats import paired_effect

    names = [n for n in _main_first(metrics_a) if n in metrics_b] if names is None else list(names)
    rows = []
    for n in names:
        if n not in metrics_a or n not in metrics_b:
            raise ValueError(f"metric {n!r} must be in both results; a has {list(metrics_a)}, b has {list(metrics_b)}")
        a = np.asarray(metrics_a[n], float).reshape(-1)
        b = np.asarray(metrics_b[n], float).reshape(-1)
        e = paired_effect(a, b, valid_a, valid_b, level)
        keep = (
            np.isfinite(a)
            & np.isfinite(b)
            & np.asarray(valid_a, bool).reshape(-1)
            & np.asarray(valid_b, bool).reshape(-1)
        )
        ma = float(np.mean(a[keep])) if keep.any() else math.nan
        mb = float(np.mean(b[keep])) if keep.any() else math.nan
        rows.append(PairedRow(n, ma, mb, e.effect, e.lo, e.hi, e.n, e.dropped, level))
    return tuple(rows)


def compare(
    a: Result,
    b: Result,
    *,
    names: tuple[str, str] = ("a", "b"),
    metrics: Sequence[str] | None = None,
    level: float = 0.95,
) -> Comparison:
    """Paired comparison of two results **on the same seeds** (seed ``i`` of ``a`` and of ``b``
    drew the same noise): per metric the mean of ``a_i − b_i`` over the seeds valid in both with
    its ``level`` t-interval (:func:`paired_table`). A negative effect with the whole interval
    below 0 means ``a`` is lower (better, for an error) on these seeds. ``names`` label the
    columns; ``metrics`` (default: every metric both hold)."""
    na, nb = np.size(a.status), np.size(b.status)
    if na != nb:
        raise ValueError(f"compare needs the same seeds in a and b: a has {na} runs, b has {nb}")
    rows = paired_table(
        a.metrics, np.asarray(a.valid).reshape(-1), b.metrics, np.asarray(b.valid).reshape(-1), metrics, level
    )
    return Comparison(
        rows, str(names[0]), str(names[1]), int(np.sum(~np.asarray(a.valid))), int(np.sum(~np.asarray(b.valid)))
    )


def loop_sample_time(loop: Any) -> float | None:
    """The sample period [s] a loop declares: the first float attribute ``T`` found on the loop
    or the loops it wraps (``Guard`` → ``Metrics`` → ``SISOLoop`` → its controller/plant);
    ``None`` when none does."""
    seen = 0
    todo = [loop]
    while todo and seen < 32:
        node = todo.pop(0)
        seen += 1
        T = getattr(node, "T", None)
        if isinstance(T, (int, float)) and not isinstance(T, bool) and T > 0:
            return float(T)
        for attr in ("loop", "inner", "controller", "plant"):
            child = getattr(node, attr, None)
            if child is not None and not isinstance(child, (int, float, str)):
                todo.append(child)
    return None


def _figure(size: tuple[float, float]):
    """A figure that pyplot does not manage (so Jupyter shows it once, when displayed), with an
    Agg canvas; pyplot is imported first so that in a kernel its inline display is set up."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    display_hooks()
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def display_hooks() -> None:
    """Load pyplot's backend once: in a Jupyter kernel its inline backend then registers the
    display of a returned :class:`~matplotlib.figure.Figure` (PNG), which it does only when the
    backend module is loaded (pyplot resolves it lazily, at its first figure)."""
    import matplotlib.pyplot as plt

    resolve = getattr(plt, "_get_backend_mod", None)
    if resolve is not None:
        resolve()


def _require_xarray(what: str):
    try:
        import xarray
    except ImportError as e:
        raise ImportError(f"{what} needs xarray (and scipy for netCDF): pip install 'mfacjax[export]'") from e
    return xarray


def _json_default(x: Any) -> Any:
    a = np.asarray(x)
    return a.tolist()


def _key_flatten(r: Result):
    keys = [jax.tree_util.GetAttrKey(n) for n in Result._fields[:5]]
    return list(zip(keys, r[:5])), (r.statuses, r.sample_time)


def _unflatten(aux, children) -> Result:
    return Result(*children, statuses=aux[0], sample_time=aux[1])


# ``statuses`` and ``sample_time`` are static metadata: a pytree leaf of Python numbers would be
# batched by ``vmap``.
jax.tree_util.register_pytree_with_keys(
    Result, _key_flatten, _unflatten, lambda r: (tuple(r[:5]), (r.statuses, r.sample_time))
)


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
    return (
        f"failed {s['failed']}/{s['seeds']} = {_pct(f['p'])} "
        f"(Wilson {100 * s['failure_probability']['confidence']:g} %: "
        f"{_pct(f['lo'])} … {_pct(f['hi'])})" + (f"; {by}" if by else "")
    )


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
