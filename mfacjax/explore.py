"""The control engineer's bench: gains on sliders over a compiled Monte Carlo, in Jupyter.

``mfacjax.explore(loop, params, xs, paths, seeds=1000)`` (or
``mfacjax.explore.from_scenario("benchmark", "ffdl")``) returns an :class:`Explorer`:

* ``.widget`` — the ipywidgets panel: one slider per gain path (log scale where the declared
  range is positive, bounds from the params' ``constraints()``), the number of seeds shown and
  the base seed, a reference selector; the seed band of the output and of the input
  (:meth:`mfacjax.sim.Result.plot`, ``band=True``), the metrics table over the valid seeds, the
  failure count and the PG drift diagnostic (:func:`mfacjax.design.drift`); buttons to tune from
  the current gains (a few Adam steps of :func:`mfacjax.tuning.tune` on training seeds) and to
  copy the gains as a ``--set`` line or a ``gains.json``;
* ``.set(path, value)`` — what moving a slider does, and returns after the redraw;
* ``.last_seconds`` — the last round trip [s]: params → compiled simulation → figure, table;
* ``.compiles`` — compilations of the simulation since the explorer was built (1 after the
  first draw, and it stays 1: gains, base seed and reference are traced arguments of one jitted
  function; :meth:`set` raises ``RuntimeError`` if a change ever recompiled).

The simulation is compiled once for ``seeds`` runs; "seeds shown" selects the first ``n`` of
them on the host (no new shape, no recompile). References must share one shape (checked when
the explorer is built).
"""

from __future__ import annotations

import html
import io
import json
import math
import sys
import time
import types
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax.sim import Result, SaveAt, seed_keys, simulate
from mfacjax.tuning import paths as P

__all__ = ["Explorer", "SliderSpec", "explore", "from_scenario", "slider_spec"]

#: Decades a log slider spans on each side of the starting value (clipped to the declared range).
LOG_DECADES = 2.0


class SliderSpec(NamedTuple):
    """One gain's slider: dotted ``path``, ``log`` scale or linear, its ``lo``/``hi`` (values,
    not exponents) and starting ``value``."""

    path: str
    log: bool
    lo: float
    hi: float
    value: float


def _first_value(params: Any, path: str) -> float:
    base = P.as_path(path.removesuffix(".*"))
    leaves = jax.tree.leaves(P.get(params, base))
    if not leaves:
        raise ValueError(f"path {path!r} holds no value")
    return float(np.ravel(np.asarray(leaves[0]))[0])


def slider_spec(
    params: Any, path: str, decades: float = LOG_DECADES, span: tuple[float, float] | None = None
) -> SliderSpec:
    """The slider of gain ``path`` (``"controller.lam"``, shared ``"controller.rho.*"``): log
    scale when the declared range (``constraints()``) lies in ``x > 0`` or ``x ≥ 0`` and the value
    is positive — from ``value·10^−decades`` to ``value·10^decades``, clipped inside the range
    (an open bound is kept 1e-6 relative inside); linear otherwise, ``value ± max(10|value|, 1)``
    clipped likewise. ``span = (lo, hi)`` overrides the bounds (checked against the range)."""
    base = P.as_path(path.removesuffix(".*"))
    c = P.constraint(params, base)
    v = _first_value(params, path)
    lo_c, hi_c = float(np.asarray(c.lo)), float(np.asarray(c.hi))
    lo_in = lo_c if not c.lo_open else (lo_c + 1e-6 * max(abs(lo_c), 1.0) if math.isfinite(lo_c) else lo_c)
    hi_in = hi_c if not c.hi_open else (hi_c - 1e-6 * max(abs(hi_c), 1.0) if math.isfinite(hi_c) else hi_c)
    log = lo_c >= 0.0 and v > 0.0
    if span is not None:
        lo, hi = float(span[0]), float(span[1])
        c.check(f"{path} (span low)", lo)
        c.check(f"{path} (span high)", hi)
        if not lo < hi:
            raise ValueError(f"span of {path!r} must be (lo, hi) with lo < hi, got {span!r}")
        return SliderSpec(path, log and lo > 0, lo, hi, min(max(v, lo), hi))
    if log:
        lo = max(v * 10.0**-decades, lo_in if lo_in > 0 else v * 10.0**-decades)
        hi = min(v * 10.0**decades, hi_in)
        if hi <= lo:
            hi = v
        return SliderSpec(path, True, lo, hi, v)
    w = max(10.0 * abs(v), 1.0)
    lo, hi = max(v - w, lo_in), min(v + w, hi_in)
    return SliderSpec(path, False, lo, hi, v)


def _slider_paths(params: Any, path: str) -> list[str]:
    """The slider paths of ``path`` (dotted): itself for a scalar; for a vector of several
    scalars one shared slider ``path.*`` (as ``--set PATH.*=v``) when its elements are equal (or
    ``path`` ends with ``.*``), else one slider per element (``path.0``, ``path.1``, …), so that
    building the bench never changes a gain."""
    base = P.path_name(P.as_path(path.removesuffix(".*")))
    node = P.get(params, base)
    if path.endswith(".*"):
        return [base + ".*"]
    if isinstance(node, (tuple, list)) and len(jax.tree.leaves(node)) > 1:
        vals = [float(np.ravel(np.asarray(x))[0]) for x in jax.tree.leaves(node)]
        if all(v == vals[0] for v in vals):
            return [base + ".*"]
        return [f"{base}.{i}" for i in range(len(node))]
    return [base]


class _Run(NamedTuple):
    result: Result
    seconds: float


def _default_save(out: Any) -> dict[str, Any]:
    """y, u and the PG's largest element magnitude per step (the drift diagnostic reads the
    loop's streamed ``pg_drift``/``pg_motion`` metrics, :func:`mfacjax.design.drift`; ``phi_max``
    serves a loop that does not stream them)."""
    keep = {"y": out.y, "u": out.u}
    phi = getattr(out, "phi", None)
    if phi is not None and jnp.shape(phi)[-1] > 0:
        keep["phi_max"] = jnp.max(jnp.abs(phi), axis=-1)
    return keep


class Explorer:
    """Gains on sliders over one compiled Monte Carlo (module docstring).

    Args:
        loop: any loop of the block protocol (``siso(...)``, a scenario's loop).
        params: its params tree (the starting gains).
        xs: its per-step inputs (the first reference), or use ``references``.
        paths: the gain paths on sliders (dotted; ``".*"`` shares one value over a vector leaf).
        seeds: runs per simulation N ≥ 1 (compiled once for N).
        seed: the base seed of :func:`mfacjax.sim.seed_keys`.
        references: ``{name: (xs, y_ref)}``: selectable inputs of one shape and the curve drawn
            with the output ((K,) over the saved samples, or ``None``); default ``{"reference":
            (xs, reference)}``.
        reference: the curve drawn with the output for ``xs`` ((K,), optional).
        save: the step-output selector ``fn(out) -> {name: (…) array}``; default ``y``, ``u``
            and ``phi_max`` (SISO loops).
        output, input: the saved names drawn in the two panels (``input=None``: one panel).
        labels: axis labels per saved name (with units).
        sample_time: T [s] of the saved samples (default: read from the loop).
        metric: the metric the tune button minimises (default the first the loop reports,
            ``rmse`` where present).
        scenario, controller: recorded in the ``gains.json`` and prefixed to ``--set``.
        spans: ``{path: (lo, hi)}`` slider bounds overriding :func:`slider_spec`.
        report: ``fn(metrics) -> metrics`` mapping the loop's raw metrics to those shown (a
            scenario's :meth:`~mfacjax.scenarios.base.Scenario.report`).
        train_seeds, tune_steps, learning_rate: the tune button's Adam run.
    """

    def __init__(
        self,
        loop: Any,
        params: Any,
        xs: Any,
        paths: Sequence[str],
        *,
        seeds: int = 1000,
        seed: int = 0,
        references: Mapping[str, tuple[Any, Any]] | None = None,
        reference: Any = None,
        save: Callable[[Any], Any] | None = None,
        output: str = "y",
        input: str | None = "u",
        labels: Mapping[str, str] | None = None,
        sample_time: float | None = None,
        metric: str | None = None,
        scenario: str | None = None,
        controller: str | None = None,
        spans: Mapping[str, tuple[float, float]] | None = None,
        report: Callable[[dict], dict] | None = None,
        train_seeds: int = 32,
        tune_steps: int = 5,
        learning_rate: float = 0.1,
        build_widget: bool = True,
    ) -> None:
        if not isinstance(seeds, int) or isinstance(seeds, bool) or seeds < 1:
            raise ValueError(f"seeds must be an integer >= 1, got {seeds!r}")
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        if not paths:
            raise ValueError("paths must name at least one gain (e.g. ['controller.lam'])")
        self.loop, self.params0, self.params = loop, params, params
        self.paths = [q for p in paths for q in _slider_paths(params, p)]
        self.specs = {p: slider_spec(params, p, span=(spans or {}).get(p)) for p in self.paths}
        self.values = {p: s.value for p, s in self.specs.items()}
        self.N, self.n_shown, self.seed = seeds, seeds, seed
        self.references = dict(references) if references is not None else {"reference": (xs, reference)}
        shapes = {n: jax.tree.map(jnp.shape, r[0]) for n, r in self.references.items()}
        first = next(iter(shapes.values()))
        for n, s in shapes.items():
            if s != first:
                raise ValueError(
                    f"references must share one shape (one compiled simulation); {n!r} has {s}, the first {first}"
                )
        self.reference_name = next(iter(self.references))
        self.save = save or _default_save
        self.output, self.input = output, input
        self.labels = dict(labels or {})
        self.sample_time = sample_time
        self.scenario, self.controller = scenario, controller
        self.report = report
        self.train_seeds, self.tune_steps, self.learning_rate = train_seeds, tune_steps, learning_rate
        self.compiles = 0
        self.last_seconds = math.nan
        self.last_sim_seconds = math.nan
        self.history: list[float] = []
        self.result: Result | None = None
        keep = SaveAt(fn=self.save)

        def run(p: Any, keys: Any, x: Any) -> Result:
            self.compiles += 1  # runs once per trace: one trace, one compilation
            return simulate(loop, p, keys, x, save=keep)

        self._fn = jax.jit(run)
        self._keys = seed_keys(seed, seeds)
        self.metric = metric
        self._busy = False
        self.widget = None
        self._ui: dict[str, Any] = {}
        self._fig = None
        if build_widget:
            self._build()
        self.refresh()

    # ------------------------------------------------------------------ running
    def current_params(self) -> Any:
        """The params with the slider values set, each by :func:`mfacjax.tree.set_checked`
        (finite, inside its declared range)."""
        from mfacjax import tree

        p = self.params0
        for path, v in self.values.items():
            p = tree.set_checked(p, path, float(v), require_range=True)
        return p

    def simulate(self) -> _Run:
        """One run of the compiled simulation at the current gains, base seed and reference."""
        t0 = time.perf_counter()
        xs = self.references[self.reference_name][0]
        r = self._fn(self.params, self._keys, xs)
        r = jax.block_until_ready(r)
        r = r.for_loop(self.loop)
        if self.sample_time is not None:
            r = r.with_sample_time(self.sample_time)
        if self.n_shown < self.N:
            r = jax.tree.map(lambda a: a[: self.n_shown], r)
        r = jax.device_get(r)
        if self.report is not None:
            r = r._replace(metrics={k: np.asarray(v) for k, v in self.report(r.metrics).items()})
        if self.metric is None:
            self.metric = "rmse" if "rmse" in r.metrics else next(iter(r.metrics), None)
        return _Run(r, time.perf_counter() - t0)

    def refresh(self) -> float:
        """Re-run and redraw at the current settings; returns the round trip [s] (also
        :attr:`last_seconds`). Raises ``RuntimeError`` if the simulation recompiled after its
        first compilation (a change that altered a shape or a static value)."""
        t0 = time.perf_counter()
        before = self.compiles
        self.params = self.current_params()
        run = self.simulate()
        if before >= 1 and self.compiles > before:
            raise RuntimeError(
                f"the explorer's simulation recompiled ({before} -> {self.compiles} compilations): "
                "a changed value altered a shape or a static setting"
            )
        self.result = run.result
        self.last_sim_seconds = run.seconds
        if self.widget is not None:
            self._redraw()
        self.last_seconds = time.perf_counter() - t0
        self.history.append(self.last_seconds)
        return self.last_seconds

    def set(self, path: str, value: float) -> float:
        """Set gain ``path`` to ``value`` (checked against its declared range, ``ValueError``
        naming the path), re-run the compiled simulation and redraw — what moving its slider
        does. Returns after the redraw with the round trip [s]."""
        from mfacjax import tree

        if path not in self.specs:
            raise ValueError(f"path {path!r} has no slider; sliders: {self.paths}")
        tree.set_checked(self.params0, path, float(value), what=f"explorer.set({path!r})", require_range=True)
        self.values[path] = float(value)
        self._move_slider(path, float(value))
        return self.refresh()

    def _move_slider(self, path: str, value: float) -> None:
        """Put the slider of ``path`` at ``value``, widening its bounds to hold it, without the
        move triggering a re-run (``_busy``)."""
        s = self._ui.get("sliders", {}).get(path)
        if s is None:
            return
        spec = self.specs[path]
        lo, hi = min(spec.lo, value), max(spec.hi, value)
        self.specs[path] = spec._replace(lo=lo, hi=hi)
        self._busy = True
        try:
            if spec.log:
                s.min, s.max = math.log10(lo), math.log10(hi)
            else:
                s.min, s.max = lo, hi
            s.value = value
        finally:
            self._busy = False

    def set_seeds(self, n: int | None = None, seed: int | None = None) -> float:
        """Show the first ``n`` (1 … N) of the compiled seeds and/or draw them from base seed
        ``seed`` (new keys of the same shape: no recompile); re-run and redraw."""
        if n is not None:
            if not isinstance(n, int) or not 1 <= n <= self.N:
                raise ValueError(f"n (seeds shown) must be an integer in [1, {self.N}], got {n!r}")
            self.n_shown = n
        if seed is not None:
            if not isinstance(seed, int) or seed < 0:
                raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
            self.seed = seed
            self._keys = seed_keys(seed, self.N)
        return self.refresh()

    def set_reference(self, name: str) -> float:
        """Select reference ``name`` (one of :attr:`references`); re-run and redraw."""
        if name not in self.references:
            raise ValueError(f"reference must be one of {list(self.references)}, got {name!r}")
        self.reference_name = name
        return self.refresh()

    # ------------------------------------------------------------------ gains out
    def gains(self) -> dict[str, float]:
        """The slider values by dotted path (usable by ``tuning.with_gains``, ``--set``,
        ``gains.json``)."""
        return {p: float(v) for p, v in self.values.items()}

    def set_line(self) -> str:
        """The gains as ``mfacjax`` options: ``--set [CONTROLLER:]PATH=VALUE`` per gain."""
        pre = f"{self.controller}:" if self.controller else ""
        return " ".join(f"--set {pre}{p}={v:.6g}" for p, v in self.gains().items())

    def gains_json(self) -> str:
        """The gains as the ``gains.json`` that ``--gains FILE`` reads: ``{"scenario",
        "controller", "gains": {path: value}}``."""
        return json.dumps({"scenario": self.scenario, "controller": self.controller, "gains": self.gains()}, indent=2)

    def save_gains(self, path: str) -> str:
        """Write :meth:`gains_json` to ``path`` (atomically); returns the path."""
        from mfacjax.sim.result import write_text_atomic

        return str(write_text_atomic(path, self.gains_json() + "\n"))

    # ------------------------------------------------------------------ tuning
    def tune(self, steps: int | None = None) -> Any:
        """A few Adam steps (:func:`mfacjax.tuning.tune`) from the current gains on
        ``train_seeds`` training keys (:func:`mfacjax.tuning.train_keys`, never the keys shown)
        of the loss :class:`~mfacjax.tuning.MonteCarloLoss` of :attr:`metric` (failed seeds
        penalised); the sliders move to the result and the bench redraws. Returns the
        :class:`~mfacjax.tuning.TuningResult`. (The tuner compiles its own gradient step; the
        bench's simulation does not recompile.)"""
        import optax

        from mfacjax import tuning

        metric = self.metric or "rmse"
        loss = tuning.MonteCarloLoss(self.loop, tuning.Objective(((metric, 1.0),)))
        keys = tuning.train_keys(self.seed, 0, self.train_seeds, fresh=False)
        xs = self.references[self.reference_name][0]
        tuned = tuning.tune(
            lambda p: loss(p, keys, xs),
            self.params,
            self.paths,
            steps=self.tune_steps if steps is None else steps,
            optimizer=optax.adam(self.learning_rate),
        )
        for p in self.paths:
            v = _first_value(tuned.params, p)
            self.values[p] = v
            self._move_slider(p, v)
        self.refresh()
        return tuned

    # ------------------------------------------------------------------ the panel
    def table_html(self) -> str:
        """The metrics table (mean, p05, p50, p95 over the valid seeds), the failure count and
        the drift diagnostic, as HTML."""
        from mfacjax.design import drift

        r = self.result
        s = r.summary()
        rows = "".join(
            f"<tr><td>{n}</td>" + "".join(f"<td>{s[n][c]:.4g}</td>" for c in ("mean", "p05", "p50", "p95")) + "</tr>"
            for n in r.metrics
            if n in s
        )
        fail = f"<b>failed {s['failed']}/{s['seeds']}</b>" + "".join(
            f", {k} {v}" for k, v in s["failures"].items() if v
        )
        d = drift(r, self.params)
        alarm = d is not None and (d.drifted > 0 or d.fixed_gain)
        line = r.pg_line()  # no PG estimator (a PID): the streamed line, fixed-gain by design
        tail = (
            (f"<br><span style='color:#b00'><b>warning</b>: {d.text()}</span>" if alarm else f"<br>{d.text()}")
            if d is not None
            else (f"<br>{html.escape(line)}" if line else "")
        )
        timing = (f"<br>round trip {self.last_seconds:.3f} s (simulation {self.last_sim_seconds:.3f} s), "
                  f"compilations {self.compiles}")
        return (
            f"<div>{fail}{tail}{timing}<table><thead><tr><th>metric</th><th>mean</th><th>p05</th><th>p50</th><th>p95</th>"
            f"</tr></thead><tbody>{rows}</tbody></table></div>"
        )

    def figure(self):
        """The figure of the current result: the seed band (mean and p05–p95 over the seeds
        still valid at each sample, :func:`mfacjax.figures.common.seed_band`) of the output (with
        the reference) and of the input over time [s]. Built once; each redraw replaces the
        curves and keeps the axes (a fixed layout: no layout pass per frame)."""
        from matplotlib.colors import to_rgba

        from mfacjax.figures.common import BAND_ALPHA, BAND_RULE, seed_band

        r = self.result
        panels = [self.output] + ([self.input] if self.input else [])
        st = np.asarray(r.status).reshape(-1)
        kmask = np.where(st == 0, np.iinfo(np.int32).max, np.asarray(r.k_fail).reshape(-1))
        ref = self.references[self.reference_name][1]
        if self._fig is None:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            from mfacjax.sim.result import display_hooks

            display_hooks()  # in a kernel: the inline display of a returned figure

            fig = Figure(figsize=(8.0, 2.2 * len(panels)))
            FigureCanvasAgg(fig)
            axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
            fig.subplots_adjust(left=0.1, right=0.98, top=0.9, bottom=0.14, hspace=0.15)
            self._fig, self._artists = fig, {}
            from matplotlib.ticker import MaxNLocator

            for ax, name in zip(axes, panels):
                ax.set_ylabel(self.labels.get(name, name), fontsize=8)
                ax.tick_params(labelsize=7)
                ax.yaxis.set_major_locator(MaxNLocator(4))  # few labels: text is most of a frame's drawing
                ax.xaxis.set_major_locator(MaxNLocator(6))
            axes[-1].set_xlabel("time t [s]" if r.sample_time else "sample k")
        fig = self._fig
        for ax, name in zip(fig.axes, panels):
            x = np.asarray(r.trajectory[name], float).reshape(st.size, -1)
            t = np.arange(x.shape[1]) * (r.sample_time or 1.0)
            b = seed_band(x, kmask)
            old = self._artists.get(name)
            if old is not None:
                for art in old:
                    art.remove()
            arts = []
            (line,) = ax.plot(t, b.mean, color="C0", lw=1.4)
            arts.append(line)
            two = b.n >= 2
            lo, hi = np.where(two, b.lo, np.nan), np.where(two, b.hi, np.nan)
            arts.append(
                ax.fill_between(
                    t, lo, hi, facecolor=to_rgba("C0", max(BAND_ALPHA, 0.2)), edgecolor=to_rgba("C0", 0.8), lw=0.6
                )
            )
            vals = [lo, hi, b.mean]
            if name == self.output and ref is not None:
                curve = np.asarray(ref, float).reshape(-1)[: t.size]
                (rl,) = ax.plot(t[: curve.size], curve, color="k", ls="--", lw=1.0, label="reference")
                arts.append(rl)
                vals.append(curve)
            self._artists[name] = arts
            v = np.concatenate([np.ravel(q) for q in vals])
            v = v[np.isfinite(v)]
            if v.size:
                pad = 0.08 * max(float(v.max() - v.min()), 1e-9)
                ax.set_ylim(float(v.min()) - pad, float(v.max()) + pad)
            ax.set_xlim(float(t[0]), float(t[-1]))
        fig.axes[0].set_title(
            f"{self.n_shown} seeds, {int(np.sum(st != 0))} failed — seed band: {BAND_RULE}"
            + ("; reference dashed" if ref is not None else ""),
            fontsize=8,
        )
        return fig

    def _png(self) -> bytes:
        buf = io.BytesIO()
        self.figure().savefig(buf, format="png", dpi=72, pil_kwargs={"compress_level": 1})
        return buf.getvalue()

    def _redraw(self) -> None:
        self._ui["image"].value = self._png()
        self._ui["table"].value = self.table_html()

    def _build(self) -> None:
        try:
            import ipywidgets as W
        except ImportError as e:
            raise ImportError(
                "mfacjax.explore needs ipywidgets: pip install 'mfacjax[jupyter]' "
                "(or build_widget=False for the bench without a panel)"
            ) from e
        sliders = {}
        for p, spec in self.specs.items():
            common = dict(
                description=p,
                continuous_update=False,
                style={"description_width": "180px"},
                layout=W.Layout(width="520px"),
                readout_format=".3g",
            )
            if spec.log:
                s = W.FloatLogSlider(
                    value=spec.value, base=10, min=math.log10(spec.lo), max=math.log10(spec.hi), step=0.01, **common
                )
            else:
                s = W.FloatSlider(value=spec.value, min=spec.lo, max=spec.hi, step=(spec.hi - spec.lo) / 500, **common)
            s.observe(self._on_slider(p), names="value")
            sliders[p] = s
        n = W.IntSlider(value=self.N, min=1, max=self.N, description="seeds shown", continuous_update=False)
        base = W.BoundedIntText(value=self.seed, min=0, max=2**31 - 1, description="base seed")
        ref = W.Dropdown(options=list(self.references), value=self.reference_name, description="reference")
        n.observe(lambda ch: None if self._busy else self.set_seeds(n=int(ch["new"])), names="value")
        base.observe(lambda ch: None if self._busy else self.set_seeds(seed=int(ch["new"])), names="value")
        ref.observe(lambda ch: None if self._busy else self.set_reference(ch["new"]), names="value")
        tune_b = W.Button(description=f"tune ({self.tune_steps} steps)")
        set_b = W.Button(description="copy as --set")
        json_b = W.Button(description="copy as gains.json")
        text = W.Textarea(layout=W.Layout(width="520px", height="90px"))
        status = W.HTML()

        def on_tune(_):
            status.value = "tuning…"
            t = self.tune()
            status.value = (f"tuned: cost {t.history[0]:.4g} → {t.history[-1]:.4g} "
                            f"({self.metric}, {self.train_seeds} training seeds)")

        tune_b.on_click(on_tune)
        set_b.on_click(lambda _: setattr(text, "value", self.set_line()))
        json_b.on_click(lambda _: setattr(text, "value", self.gains_json()))
        image = W.Image(format="png")
        table = W.HTML()
        self._ui = {
            "sliders": sliders,
            "n": n,
            "seed": base,
            "reference": ref,
            "image": image,
            "table": table,
            "tune": tune_b,
            "copy_set": set_b,
            "copy_json": json_b,
            "text": text,
            "status": status,
        }
        controls = W.VBox([*sliders.values(), W.HBox([n, base]), ref, W.HBox([tune_b, set_b, json_b]), status, text])
        self.widget = W.VBox([controls, image, table])

    def _on_slider(self, path: str) -> Callable[[dict], None]:
        def handler(change: dict) -> None:
            if self._busy:
                return
            self.values[path] = float(change["new"])
            self.refresh()

        return handler

    def _ipython_display_(self) -> None:  # pragma: no cover - Jupyter only
        from IPython.display import display

        display(self.widget if self.widget is not None else self.table_html())

    def __repr__(self) -> str:
        return (
            f"Explorer({len(self.paths)} gains, {self.N} seeds, reference {self.reference_name!r}; "
            f"last round trip {self.last_seconds:.3f} s, compilations {self.compiles})"
        )


def explore(loop: Any, params: Any, xs: Any, paths: Sequence[str], **kw: Any) -> Explorer:
    """An :class:`Explorer` of ``loop`` at ``params`` over inputs ``xs`` with a slider per gain
    in ``paths`` (keywords: :class:`Explorer`)."""
    return Explorer(loop, params, xs, paths, **kw)


def from_scenario(
    scenario: Any,
    controller: str | None = None,
    *,
    paths: Sequence[str] | None = None,
    seeds: int = 1000,
    steps: int | None = None,
    dtype: Any = "float32",
    **kw: Any,
) -> Explorer:
    """An :class:`Explorer` of one row of a scenario's controller table (``scenario``: a name of
    :func:`mfacjax.scenarios.get` or a :class:`~mfacjax.scenarios.base.Scenario`): its loop,
    default gains and inputs; sliders on ``paths`` (default: the row's ``tune_gains``, else the
    scenario's tuning gains the params hold); the scenario's reference curve, sample time and
    reported metrics."""
    from mfacjax import scenarios

    sc = scenarios.get(scenario) if isinstance(scenario, str) else scenario
    spec = sc.controller(sc.defaults[0] if controller is None else controller)
    setup = sc.build(spec.name, steps=steps, dtype=dtype)
    if paths is None:
        cand = list(spec.tune_gains) or (list(sc.tuning.gains) if sc.tuning is not None else [])
        paths = []
        for p in cand:
            try:
                P.constraint(setup.params, P.as_path(p.removesuffix(".*")))
                paths.append(p)
            except (ValueError, KeyError, TypeError, AttributeError):
                continue
    K = steps or sc.steps
    ref = None
    if sc.reference is not None:
        ref = np.asarray(sc.reference(K), float).reshape(-1)[:K]
    kw.setdefault("sample_time", sc.sample_time)
    kw.setdefault("scenario", sc.name)
    kw.setdefault("controller", spec.name)
    if sc.metrics:
        kw.setdefault("report", sc.report)
    return Explorer(setup.loop, setup.params, setup.xs, list(paths), seeds=seeds, reference=ref, **kw)


class _CallableModule(types.ModuleType):
    """``mfacjax.explore(...)`` calls :func:`explore` (the module is callable), while
    ``mfacjax.explore.Explorer`` and ``mfacjax.explore.from_scenario`` stay reachable."""

    def __call__(self, *args: Any, **kw: Any) -> Explorer:
        return explore(*args, **kw)


sys.modules[__name__].__class__ = _CallableModule
