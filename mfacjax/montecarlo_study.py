"""Monte Carlo at scale: ``mfacjax montecarlo`` (streamed seeds, sweeps, robustness maps) and
``mfacjax replay`` (one seed of a finished run again, with full trajectories).

A **scenario** builds, per controller, the loop, its nominal parameters and its inputs:

* ``benchmark`` — the paper benchmark (docs/equations.md §6) with white measurement noise of the
  paper's scenario 2 (SNR 90 dB w.r.t. mean(y*²), ``--snr-db``), K = 700, controllers CFDL, PFDL(3),
  FFDL(3,3) with the paper's gains (default: FFDL(3,3) only);
* ``lv2`` — the AUV scenario Lv.2 of ``mfacjax demo`` (:mod:`mfacjax.auv_study`), one trial per
  seed, K = 4200 at T = 0.1 s, controllers ``ieso_ffdl|cfdl|eso_ffdl|pid`` (default ieso_ffdl).

A **sweep** (``--sweep SPEC``, repeatable) addresses parameters by their path in the loop's params
tree (:mod:`mfacjax.tuning.paths`):

* ``path=lo:hi:n`` — ``n`` values from ``lo`` to ``hi`` (``linspace``); ``path=v1,v2,…`` — a list;
* ``path*=lo:hi:n`` / ``path*=f1,f2`` — factors on the nominal value (``vehicle.mass*=0.7:1.3:3``);
* several ``--sweep`` form a grid (every combination); ``--lhs M`` draws ``M`` points of a Latin
  hypercube over the ``lo:hi`` ranges instead (one stratum per point and axis).

Every point is a Monte Carlo batch of the same ``N`` seeds (common random numbers), all points
streamed together as one vmapped batch per chunk (:func:`mfacjax.sim.streaming.stream`).

Results: ``DIR/montecarlo.json`` (configuration, command, versions; per controller and point the
summary of :func:`summarize`; throughput; peak RSS), ``DIR/montecarlo.npz`` (per-seed metrics,
status, ``k_fail`` per controller, shape (P, N); the sweep values), and figures
``DIR/montecarlo_hist.png`` (per-seed distribution, tail marked) and ``DIR/montecarlo_map.png``
(robustness maps of a sweep).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax.sim.summary import TAIL_QUANTILES, failure_probability, summarize_metrics

SCENARIOS = ("benchmark", "lv2")
N_WORST = 10


# --------------------------------------------------------------------------- scenarios
@dataclasses.dataclass(frozen=True)
class Scenario:
    """Static description of a Monte Carlo scenario (everything needed to rebuild it: replay).

    name: ``benchmark`` or ``lv2``; steps: horizon K (default 700 / 4200); snr_db: measurement
    noise of the benchmark [dB w.r.t. mean(y*²)]; dtype: ``float32`` or ``float64``.
    """

    name: str = "benchmark"
    steps: int | None = None
    snr_db: float = 90.0
    dtype: str = "float32"

    def __post_init__(self) -> None:
        if self.name not in SCENARIOS:
            raise ValueError(f"scenario must be one of {SCENARIOS}, got {self.name!r}")
        if self.steps is not None and (not isinstance(self.steps, int) or self.steps < 1):
            raise ValueError(f"steps must be an integer >= 1, got {self.steps!r}")
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"dtype must be float32 or float64, got {self.dtype!r}")

    @property
    def K(self) -> int:
        return self.steps if self.steps is not None else (700 if self.name == "benchmark" else 4200)

    @property
    def controllers(self) -> tuple[str, ...]:
        if self.name == "benchmark":
            from mfacjax.studies import BENCHMARK_SCHEMES

            return tuple(BENCHMARK_SCHEMES)
        from mfacjax.loops.autopilot import CONTROLLERS

        return tuple(CONTROLLERS)

    @property
    def default_controllers(self) -> tuple[str, ...]:
        return ("ffdl",) if self.name == "benchmark" else ("ieso_ffdl",)

    @property
    def main_metric(self) -> str:
        return "rmse" if self.name == "benchmark" else "cross_track_rmse_m"

    def build(self, controller: str) -> tuple[Any, Any, Any]:
        """``(loop, nominal params, inputs)`` of ``controller`` in this scenario."""
        if controller not in self.controllers:
            raise ValueError(f"controller for scenario {self.name!r} must be one of {self.controllers}, got {controller!r}")
        dt = jnp.dtype(self.dtype)
        if dt == jnp.float64 and not jax.config.jax_enable_x64:
            raise ValueError("dtype float64 needs jax_enable_x64 (the CLI's --dtype float64 sets it)")
        if self.name == "benchmark":
            from mfacjax.environment import Environment
            from mfacjax.loops import siso
            from mfacjax.plants import get_plant
            from mfacjax.references import paper_reference
            from mfacjax.studies import BENCHMARK_SCHEMES, BENCHMARK_TRACKING, Gains, _noise

            y_ref = paper_reference(self.K)
            std, _ = _noise(self.snr_db, y_ref)
            c = BENCHMARK_SCHEMES[controller]
            env = Environment("none", noise=True)
            loop = siso(get_plant("paper"), c, None, env, y_bound=1e3, tracking=BENCHMARK_TRACKING)
            params = loop.params(Gains().params(c, dt), env=env.params(noise_std=std, dtype=dt))
            return loop, params, loop.inputs(jnp.asarray(y_ref, dt))
        from mfacjax.auv_study import lv2_loop

        loop, params = lv2_loop(controller, dt)
        return loop, params, loop.inputs(self.K, dtype=dt)

    def metrics(self, raw: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The loop's metrics as reported (lv2: named and scaled as in ``mfacjax demo``)."""
        if self.name == "benchmark":
            return dict(raw)
        from mfacjax.auv_study import METRICS

        return {k: np.asarray(raw[src]) * scale for k, (src, scale, _) in METRICS.items()}

    def record(self) -> dict[str, Any]:
        out: dict[str, Any] = {"scenario": self.name, "steps": self.K, "dtype": self.dtype}
        if self.name == "benchmark":
            from mfacjax.references import paper_reference
            from mfacjax.studies import BENCHMARK_TRACKING, Gains, _noise

            _, noise = _noise(self.snr_db, paper_reference(self.K))
            out.update(plant="paper", gains=dataclasses.asdict(Gains()), noise=noise, y_bound=1e3,
                       lost_tracking=dataclasses.asdict(BENCHMARK_TRACKING))
        else:
            from mfacjax.auv_study import LV2Study

            cfg = LV2Study(seeds=1, trials=1, steps=self.K).config()
            out.update({k: cfg[k] for k in ("vehicle", "sample_time_s", "horizon_s", "ocean", "shaft_speed_rpm", "metrics")})
            out["trials"] = "one trial per seed (key = seed_keys(seed, N)[i]); mfacjax demo's trial 1 uses fold_in(key, 0)"
        return out


# --------------------------------------------------------------------------- sweeps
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
        from mfacjax.tuning.paths import path_name

        return path_name(self.path) + ("*" if self.relative else "")


def parse_sweep(spec: str) -> Sweep:
    """``path=lo:hi:n``, ``path=lo:hi`` (range for ``--lhs``), ``path=v1,v2,…``; ``*=`` for factors."""
    from mfacjax.tuning.paths import as_path

    if "=" not in spec:
        raise ValueError(f"--sweep {spec!r}: expected PATH=LO:HI:N, PATH=V1,V2,… or PATH*=… (factors on the nominal value)")
    path, _, rhs = spec.partition("=")
    relative = path.endswith("*")
    path = path.rstrip("*").strip()
    if not path:
        raise ValueError(f"--sweep {spec!r}: no parameter path before '='")

    def num(t: str) -> float:
        try:
            v = float(t)
        except ValueError:
            raise ValueError(f"--sweep {spec!r}: {t!r} is not a number") from None
        if not math.isfinite(v):
            raise ValueError(f"--sweep {spec!r}: {t!r} is not finite")
        return v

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
    others shared. Refuses a path that does not exist, and values outside a declared range, by name."""
    from mfacjax.tuning import paths

    if not sweeps:
        return params, None
    axis = jax.tree.map(lambda _: None, params)
    for d, s in enumerate(sweeps):
        name = paths.path_name(s.path)
        try:
            node = paths.get(params, s.path)
        except ValueError as exc:
            raise ValueError(f"--sweep {name}: unknown parameter for scenario {scenario.name!r} ({exc})") from None
        leaves, treedef = jax.tree.flatten(node)
        if not leaves:
            raise ValueError(f"--sweep {name}: the path holds no parameter leaf")
        col = points[:, d]
        new = []
        for leaf in leaves:
            leaf = jnp.asarray(leaf)
            if leaf.ndim:
                raise ValueError(f"--sweep {name}: the parameter has shape {leaf.shape}; only scalar parameters can be swept")
            v = col * float(leaf) if s.relative else col
            new.append(jnp.asarray(v, leaf.dtype))
        try:
            interval = paths.constraint(params, s.path)
        except ValueError:
            interval = None
        if interval is not None:
            for v in new:
                interval.check(f"--sweep {name}", np.asarray(v))
        _check_effect(scenario, params, s.path, new[0])
        params = paths.set(params, s.path, jax.tree.unflatten(treedef, new))
        axis = paths.set(axis, s.path, 0)
    return params, axis


def _check_effect(scenario: Scenario, params: Any, path: tuple, values: Any) -> None:
    """A swept parameter must act in this scenario: the benchmark's environment validates it
    (e.g. a disturbance amplitude with no disturbance is refused there, by name)."""
    if scenario.name == "benchmark" and path and path[0] == "env" and len(path) == 2:
        from mfacjax.environment import Environment

        kw = {f: float(getattr(params.env, f)) for f in params.env._fields}
        kw[path[1]] = float(np.asarray(values).reshape(-1)[-1])
        try:
            Environment("none", noise=True).params(**kw)
        except ValueError as exc:
            raise ValueError(f"--sweep {'.'.join(map(str, path))}: {exc}") from None


# --------------------------------------------------------------------------- summary
def summarize(metrics: dict[str, np.ndarray], status: np.ndarray, k_fail: np.ndarray, main: str, *, n_worst: int = N_WORST) -> dict[str, Any]:
    """Summary of one Monte Carlo batch (per-seed arrays of shape (N,)): per metric
    ``{n, mean, std, p05, p50, p95, p99, cvar95, max}`` over valid seeds; failures by status
    and the failure probability with its Wilson interval (95 %); and the worst seeds — the
    ``n_worst`` largest values of ``main`` among valid seeds and the first failed seeds, each
    with its index (replay it with ``mfacjax replay``)."""
    out = summarize_metrics(metrics, status, quantiles=TAIL_QUANTILES)
    out["failure_probability"] = failure_probability(status)
    v = np.where(status == 0, np.nan_to_num(np.asarray(metrics[main], float), nan=-np.inf), -np.inf)
    n_ok = int(np.sum(status == 0))
    idx = np.argsort(-v, kind="stable")[: min(n_worst, n_ok)]
    out["worst"] = {
        "metric": main,
        "valid": [{"seed_index": int(i), main: float(metrics[main][i])} for i in idx],
        "failed": [{"seed_index": int(i), "status": int(status[i]), "k_fail": int(k_fail[i])} for i in np.flatnonzero(status != 0)[:n_worst]],
    }
    return out


def peak_rss_mib() -> float:
    """Peak resident set size of this process (``VmHWM``) [MiB]; NaN where /proc is missing."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return math.nan


# --------------------------------------------------------------------------- the study
@dataclasses.dataclass(frozen=True)
class MonteCarloStudy:
    """A streamed Monte Carlo run: scenario, controllers, seeds, chunk and sweep."""

    scenario: Scenario = Scenario()
    controllers: tuple[str, ...] | None = None
    seeds: int = 1000
    seed: int = 0
    chunk: int = 65536
    sweeps: tuple[Sweep, ...] = ()
    lhs: int | None = None

    def __post_init__(self) -> None:
        for name, v, lo in (("seeds", self.seeds, 1), ("chunk", self.chunk, 1), ("seed", self.seed, 0)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
        for c in self.ctrl:
            if c not in self.scenario.controllers:
                raise ValueError(f"controller for scenario {self.scenario.name!r} must be one of {self.scenario.controllers}, got {c!r}")
        sweep_points(self.sweeps, self.lhs, self.seed)  # refuses now, by name

    @property
    def ctrl(self) -> tuple[str, ...]:
        return self.scenario.default_controllers if self.controllers is None else tuple(self.controllers)

    def points(self) -> np.ndarray:
        return sweep_points(self.sweeps, self.lhs, self.seed)

    def nominal(self) -> np.ndarray:
        """Nominal value of each swept parameter (D,): the first controller's, first leaf; 1 for factors."""
        from mfacjax.tuning import paths

        if not self.sweeps:
            return np.zeros(0)
        _, params, _ = self.scenario.build(self.ctrl[0])
        return np.asarray([1.0 if s.relative else float(jax.tree.leaves(paths.get(params, s.path))[0]) for s in self.sweeps])

    def prepare(self) -> dict[str, tuple[Any, Any, Any, Any]]:
        """Per controller ``(loop, params, params_axis, xs)`` with the sweep applied (validates
        every sweep path before anything runs)."""
        pts = self.points()
        out = {}
        for c in self.ctrl:
            loop, params, xs = self.scenario.build(c)
            params, axis = apply_sweep(self.scenario, params, self.sweeps, pts)
            out[c] = (loop, params, axis, xs)
        return out

    def config(self) -> dict[str, Any]:
        from mfacjax.studies import versions

        return {
            **self.scenario.record(),
            "controllers": list(self.ctrl),
            "seeds": self.seeds, "seed": self.seed, "chunk": self.chunk,
            "keys": "run (point p, seed i) uses seed_keys(seed, seeds)[i] at every point (common random numbers)",
            "sweep": [{"path": s.name.rstrip("*"), "relative": s.relative, "values": list(s.values), "bounds": s.bounds} for s in self.sweeps],
            "lhs": self.lhs,
            "points": self.points().tolist(),
            "statistics": "over the seeds valid at that point (status ok); quantiles np.quantile (linear); cvar95 = mean of the worst ceil(5 %) values",
            "command": " ".join(sys.argv),
            "versions": versions(),
        }

    def to_json(self) -> dict[str, Any]:
        """What :meth:`from_json` needs to rebuild this study (replay)."""
        return {
            "scenario": dataclasses.asdict(self.scenario), "controllers": list(self.ctrl), "seeds": self.seeds, "seed": self.seed,
            "chunk": self.chunk, "lhs": self.lhs,
            "sweeps": [{"path": list(s.path), "values": list(s.values), "relative": s.relative, "bounds": s.bounds} for s in self.sweeps],
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "MonteCarloStudy":
        sweeps = tuple(Sweep(tuple(s["path"]), tuple(s["values"]), s["relative"], None if s["bounds"] is None else tuple(s["bounds"])) for s in d["sweeps"])
        return cls(Scenario(**d["scenario"]), tuple(d["controllers"]), d["seeds"], d["seed"], d["chunk"], sweeps, d["lhs"])


def run(study: MonteCarloStudy, out_dir: str | Path, *, resume: bool = False, progress: Any = True, plot: bool = True) -> tuple[dict[str, Path], dict[str, Any]]:
    """Stream ``study`` and write ``montecarlo.json``, ``montecarlo.npz`` and the figures into
    ``out_dir`` (atomically). Finished chunks live in ``out_dir/.montecarlo_<controller>/``
    until the results are written; ``resume=True`` continues an interrupted run from them."""
    from mfacjax.sim import save_npz, write_text_atomic
    from mfacjax.sim.streaming import clear_store, stream
    from mfacjax.studies import jsonable

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir must be a directory, but {str(out)!r} is a file")
    prepared = study.prepare()  # every sweep path checked before anything is written
    out.mkdir(parents=True, exist_ok=True)
    pts = study.points()
    sc = study.scenario
    t_all = time.perf_counter()
    arrays: dict[str, np.ndarray] = {"sweep_values": pts, "sweep_paths": np.asarray([s.name for s in study.sweeps], dtype=str),
                                     "sweep_nominal": study.nominal()}
    controllers: dict[str, Any] = {}
    stores = []
    total_steps, total_wall = 0, 0.0
    for c, (loop, params, axis, xs) in prepared.items():
        store = out / f".montecarlo_{c}"
        r = stream(loop, params, xs, study.seeds, seed=study.seed, chunk=study.chunk, params_axis=axis, store=store,
                   resume=resume, config={"study": study.to_json(), "controller": c}, progress=progress)
        stores.append(store)
        m = sc.metrics(r.metrics)
        for k, v in m.items():
            arrays[f"{k}_{c}"] = v
        arrays[f"status_{c}"] = r.status
        arrays[f"k_fail_{c}"] = r.k_fail
        points = []
        for p in range(pts.shape[0]):
            points.append({
                "values": {s.name: float(pts[p, d]) for d, s in enumerate(study.sweeps)},
                "summary": summarize({k: v[p] for k, v in m.items()}, r.status[p], r.k_fail[p], sc.main_metric),
            })
        steady = r.chunk_s[1:] or r.chunk_s  # the first chunk compiles
        if steady:
            total_steps += len(steady) * r.chunk * r.steps
            total_wall += sum(steady)
        controllers[c] = {
            "points": points,
            "throughput_seed_steps_per_s": r.seed_steps_per_s,
            "wall_s": r.wall_s, "first_chunk_s": r.chunk_s[0] if r.chunk_s else None, "chunk": r.chunk,
            "chunks_run": r.chunks_run, "chunks_resumed": r.chunks_resumed,
        }
    summary = {
        "study": "montecarlo",
        "config": study.config(),
        "replay": study.to_json(),
        "controllers": controllers,
        "throughput_seed_steps_per_s": total_steps / total_wall if total_wall > 0 else None,
        "wall_s": time.perf_counter() - t_all,
        "peak_rss_mib": peak_rss_mib(),
    }
    paths = {"npz": save_npz(out / "montecarlo.npz", arrays)}
    if plot:
        from mfacjax.plotting import save

        paths["hist"] = out / "montecarlo_hist.png"
        save(histogram_figure(study, arrays), paths["hist"])
        if study.sweeps:
            paths["map"] = out / "montecarlo_map.png"
            save(map_figure(study, arrays), paths["map"])
    summary["peak_rss_mib"] = peak_rss_mib()
    paths["json"] = write_text_atomic(out / "montecarlo.json", json.dumps(jsonable(summary), indent=1, allow_nan=False))
    for s in stores:  # only now: the assembled results are on disk
        clear_store(s)
    return paths, summary


# --------------------------------------------------------------------------- figures
def _label(study: MonteCarloStudy, c: str) -> str:
    if study.scenario.name == "benchmark":
        from mfacjax.studies import LABELS
    else:
        from mfacjax.loops.autopilot import LABELS
    return LABELS.get(c, c)


def _metric_label(study: MonteCarloStudy, metric: str) -> str:
    if study.scenario.name == "benchmark":
        return {"rmse": "tracking RMSE of e = y* − y [units of y]", "max_abs_e": "max |e| [units of y]"}.get(metric, metric)
    unit = {"m": "m", "deg": "°", "kj": "kJ", "s": "s", "rad": "rad"}.get(metric.rsplit("_", 1)[-1], "")
    return f"{metric.rsplit('_', 1)[0].replace('_', ' ')} [{unit}]"


def nominal_point(study: MonteCarloStudy, arrays: dict[str, np.ndarray]) -> int:
    """The sweep point nearest the nominal parameters (``arrays["sweep_nominal"]``), each axis
    scaled by its range; 0 without a sweep."""
    pts, nom = arrays["sweep_values"], arrays.get("sweep_nominal")
    if pts.shape[1] == 0 or nom is None:
        return 0
    span = np.ptp(pts, axis=0)
    return int(np.argmin(np.sum(((pts - nom) / np.where(span > 0, span, 1.0)) ** 2, axis=1)))


def histogram_figure(study: MonteCarloStudy, arrays: dict[str, np.ndarray], point: int | None = None):
    """Per controller: histogram of the main metric over the valid seeds of ``point`` (log
    counts), p50/p95/p99, CVaR₀.₉₅ and the max marked; failures in the title. ``None``: the
    sweep point where the first controller's metric spreads most (the most informative tail)."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    from mfacjax.sim.summary import cvar

    main = study.scenario.main_metric
    if point is None:
        point = nominal_point(study, arrays)
    n = len(study.ctrl)
    fig, axes = plt.subplots(1, n, figsize=(max(8.0, 5.5 * n), 4.2), squeeze=False)
    for ax, c in zip(axes[0], study.ctrl):
        st = arrays[f"status_{c}"][point]
        v = np.asarray(arrays[f"{main}_{c}"][point], float)[(st == 0)]
        v = v[np.isfinite(v)]
        if v.size:
            lo, hi = float(v.min()), float(v.max())
            q = np.quantile(v, (0.5, 0.95, 0.99))
            rel = (hi - lo) / max(abs(float(q[0])), 1e-300)
            if rel < 1e-6:  # (numerically) identical runs, e.g. noise-free: one bar on a readable axis
                c0, w = float(q[0]), max(abs(float(q[0])) * 1e-3, 1e-12)
                ax.bar([c0], [v.size], width=0.2 * w, color="0.6")
                ax.set_xlim(c0 - w, c0 + w)
                ax.text(0.02, 0.95, f"all {v.size} valid seeds within {hi - lo:.2g} of {c0:.6g}", transform=ax.transAxes,
                        fontsize=8, va="top")
            else:
                counts, _, _ = ax.hist(v, bins=min(100, max(10, int(np.sqrt(v.size)))), range=(lo, hi), color="0.6")
                if counts.max() > 100:  # a log axis shows the tail bins of a large batch
                    ax.set_yscale("log")
            # enough digits that p50 and max read differently when the seeds barely differ
            digits = int(min(9, max(4, 2 + math.ceil(-math.log10(rel))))) if rel >= 1e-6 else 4
            for x, lab, col in ((q[0], "p50", "k"), (q[1], "p95", "tab:orange"), (q[2], "p99", "tab:red"),
                                (cvar(v, 0.95), "CVaR$_{0.95}$", "tab:purple"), (v.max(), "max", "tab:blue")):
                ax.axvline(x, color=col, lw=1.2, ls="--" if lab != "p50" else "-", label=f"{lab} = {x:.{digits}g}")
            ax.ticklabel_format(axis="x", useOffset=False)  # an offset label would overprint the axis label
            ax.xaxis.set_major_locator(MaxNLocator(5))
            ax.axvspan(q[1], v.max(), color="tab:red", alpha=0.08, lw=0)
            ax.legend(fontsize=8)
        ax.set_xlabel(_metric_label(study, main))
        ax.set_ylabel("seeds per bin")
        k = int(np.sum(st != 0))
        ax.set_title(f"{_label(study, c)}: {st.size} seeds, {k} failed", fontsize=10)
    pt = arrays["sweep_values"][point]
    where = ", ".join(f"{s.name} = {x:.3g}" for s, x in zip(study.sweeps, pt))
    fig.suptitle(f"{study.scenario.name}: per-seed {main}, tail p95…max shaded" + (f"\npoint {point}: {where}" if where else ""), fontsize=10)
    fig.tight_layout()
    return fig


def map_figure(study: MonteCarloStudy, arrays: dict[str, np.ndarray], metric: str | None = None, stat: str = "mean"):
    """Robustness maps, one row per controller: ``stat`` (mean or p95) of ``metric`` over the
    valid seeds, and the failure probability, per sweep point. Two swept axes on a grid: heat
    maps; one: curves (failure with its 95 % Wilson band); otherwise a scatter of the first two."""
    import matplotlib.pyplot as plt

    from mfacjax.sim.summary import wilson_interval

    metric = metric or study.scenario.main_metric
    pts = arrays["sweep_values"]
    names = [s.name for s in study.sweeps]
    n = len(study.ctrl)
    fig, axes = plt.subplots(n, 2, figsize=(11, 4.0 * n), squeeze=False)
    for row, c in zip(axes, study.ctrl):
        st = arrays[f"status_{c}"]
        v = np.asarray(arrays[f"{metric}_{c}"], float)
        ok = (st == 0) & np.isfinite(v)
        vals = np.full(st.shape[0], np.nan)
        for p in range(st.shape[0]):
            if ok[p].any():
                vals[p] = v[p][ok[p]].mean() if stat == "mean" else np.quantile(v[p][ok[p]], 0.95)
        pf = np.mean(st != 0, axis=1)
        lab = _label(study, c)
        grid = len(names) == 2 and study.lhs is None
        for ax, z, title, cmap in ((row[0], vals, f"{lab}: {stat} {metric} (valid seeds)", "viridis"),
                                   (row[1], pf, f"{lab}: failure probability", "magma_r")):
            if grid:
                xs_, ys_ = study.sweeps[0].values, study.sweeps[1].values
                Z = z.reshape(len(xs_), len(ys_)).T
                norm = _norm(z, z is pf)
                im = ax.pcolormesh(_edges(xs_), _edges(ys_), Z, cmap=cmap, shading="flat", norm=norm)
                for i, x in enumerate(xs_):
                    for j, y in enumerate(ys_):
                        zz = Z[j, i]
                        dark = np.isfinite(zz) and norm(zz) > 0.5 if z is pf else np.isfinite(zz) and norm(zz) < 0.6
                        ax.text(x, y, "all\nfailed" if not np.isfinite(zz) else f"{zz:.3g}", ha="center", va="center", fontsize=7,
                                color="w" if dark else "k")
                fig.colorbar(im, ax=ax, label=_metric_label(study, metric) if z is vals else "P(failure)")
                ax.set_xlabel(_axis(study.sweeps[0]))
                ax.set_ylabel(_axis(study.sweeps[1]))
            elif len(names) == 1:
                x = pts[:, 0]
                if z is vals:
                    ax.plot(x, z, "o-")
                    for xf in x[~np.isfinite(z)]:  # no valid seed: no value, but say so
                        ax.axvline(xf, color="0.7", lw=6, alpha=0.5)
                        ax.text(xf, 0.5, "all failed", rotation=90, ha="center", va="center", fontsize=8, transform=ax.get_xaxis_transform())
                    ax.set_ylabel(_metric_label(study, metric))
                    if np.isfinite(z).any() and _norm(z, False).__class__.__name__ == "LogNorm":
                        ax.set_yscale("log")
                else:
                    N = st.shape[1]
                    ci = np.asarray([wilson_interval(int(k), N) for k in np.sum(st != 0, axis=1)])
                    ax.plot(x, z, "o-", color="tab:red")
                    ax.fill_between(x, ci[:, 0], ci[:, 1], color="tab:red", alpha=0.2, label="95 % Wilson interval")
                    ax.set_ylabel("P(failure)")
                    ax.legend(fontsize=8)
                ax.set_xlabel(_axis(study.sweeps[0]))
                ax.set_xlim(x.min() - 0.05 * np.ptp(x), x.max() + 0.05 * np.ptp(x))
            else:
                sc = ax.scatter(pts[:, 0], pts[:, 1] if pts.shape[1] > 1 else np.zeros(len(pts)), c=z, cmap=cmap, s=40,
                                norm=_norm(z, z is pf), plotnonfinite=True)
                fig.colorbar(sc, ax=ax, label=_metric_label(study, metric) if z is vals else "P(failure)")
                ax.set_xlabel(_axis(study.sweeps[0]))
                ax.set_ylabel(_axis(study.sweeps[1]) if len(names) > 1 else "")
            ax.set_title(title, fontsize=10)
    fig.suptitle(f"{study.scenario.name}: robustness map, {study.seeds} seeds per point", fontsize=11)
    fig.tight_layout()
    return fig


def _norm(z: np.ndarray, probability: bool):
    """Colour scale: [0, max(P)] for a probability; logarithmic for a metric spanning > 10×
    (a few surviving seeds near the failure boundary would wash out the rest of a linear map)."""
    from matplotlib.colors import LogNorm, Normalize

    if probability:
        return Normalize(0.0, max(1e-3, float(np.nanmax(z))))
    f = z[np.isfinite(z)]
    if f.size and f.min() > 0 and f.max() > 10 * f.min():
        return LogNorm(f.min(), f.max())
    return Normalize(float(f.min()) if f.size else 0.0, float(f.max()) if f.size else 1.0)


#: Units of the parameters most often swept (axis labels); others are labelled by path only.
PATH_UNITS = {"plant.a_bias": "–", "plant.a_amp": "–", "env.noise_std": "units of y", "vehicle.mass": "kg",
              "ocean.current.speed": "m/s", "ocean.waves.hs": "m", "controller.lam": "–", "controller.rho": "–"}


def _axis(s: Sweep) -> str:
    base = s.name.rstrip("*")
    if s.relative:
        return f"{base} [× nominal]"
    return f"{base} [{PATH_UNITS[base]}]" if base in PATH_UNITS else base


def _edges(v) -> np.ndarray:
    v = np.asarray(v, float)
    if v.size == 1:
        return np.asarray([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


# --------------------------------------------------------------------------- replay
def replay(summary: dict[str, Any], controller: str, seed_index: int, point: int = 0):
    """One seed of a finished run again, with every per-step output (the loop's outputs as a
    pytree, time axis K): returns ``(Result, stored per-seed metrics or None)``. The run uses
    key ``seed_keys(seed, N)[seed_index]`` and the parameters of sweep point ``point``."""
    from mfacjax.sim import SaveAt, seed_keys, simulate

    study = MonteCarloStudy.from_json(summary["replay"])
    if controller not in study.ctrl:
        raise ValueError(f"--controller must be one of the run's controllers {study.ctrl}, got {controller!r}")
    if not 0 <= seed_index < study.seeds:
        raise ValueError(f"--seed-index must be in [0, {study.seeds - 1}], got {seed_index}")
    P = study.points().shape[0]
    if not 0 <= point < P:
        raise ValueError(f"--point must be in [0, {P - 1}], got {point}")
    loop, params, axis, xs = study.prepare()[controller]
    if axis is not None:
        from mfacjax.sim.streaming import _leaf_axes

        leaves, treedef = jax.tree.flatten(params)
        params = jax.tree.unflatten(treedef, [x if ax is None else x[point] for ax, x in zip(_leaf_axes(params, axis), leaves)])
    keys = seed_keys(study.seed, study.seeds)[seed_index : seed_index + 1]
    return jax.device_get(simulate(loop, params, keys, xs, save=SaveAt())), study


def replay_figure(study: MonteCarloStudy, r, controller: str, seed_index: int, point: int):
    import matplotlib.pyplot as plt

    o = r.trajectory
    from mfacjax.base import STATUS_NAMES

    title = (f"replay: {study.scenario.name}, {_label(study, controller)}, seed index {seed_index}, point {point}, "
             f"status {STATUS_NAMES.get(int(r.status[0]), int(r.status[0]))}")
    if study.scenario.name == "benchmark":
        from mfacjax.references import paper_reference

        k = np.arange(1, study.scenario.K + 1)
        fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        ax[0].plot(k, paper_reference(study.scenario.K)[1:], "k--", lw=1, label="y*(k)")
        ax[0].plot(k, np.asarray(o.y_next)[0], lw=1, label="y(k)")
        ax[0].set_ylabel("output y")
        ax[0].legend(fontsize=8)
        ax[1].plot(k - 1, np.asarray(o.u)[0], lw=1)
        ax[1].set_ylabel("input u(k)")
        ax[1].set_xlabel("step k")
    else:
        from mfacjax.guidance import LV2_WAYPOINTS

        wp = np.asarray(LV2_WAYPOINTS, float)  # (north, east, down)
        fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
        ax[0].plot(wp[:, 1], wp[:, 0], "k--o", lw=1, ms=4, label="waypoint path")
        ax[0].plot(np.asarray(o.east)[0], np.asarray(o.north)[0], lw=1, label="vehicle")
        ax[0].legend(fontsize=8)
        ax[0].set_xlabel("east [m]")
        ax[0].set_ylabel("north [m]")
        ax[0].set_aspect("equal", adjustable="datalim")
        ax[1].plot(np.asarray(o.t)[0], np.asarray(o.down)[0], lw=1)
        ax[1].invert_yaxis()
        ax[1].set_xlabel("time [s]")
        ax[1].set_ylabel("depth [m]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- CLI
def add_parser(sub) -> None:
    """``mfacjax montecarlo`` and ``mfacjax replay``."""
    from mfacjax.cli import _int_at_least

    mc = sub.add_parser("montecarlo", help="streamed Monte Carlo (sweeps, robustness maps): DIR/montecarlo.{json,npz}, figures")
    mc.add_argument("--scenario", choices=SCENARIOS, default="benchmark", help="benchmark (paper §4.1, FFDL) or lv2 (AUV)")
    mc.add_argument("--seeds", type=_int_at_least(1, "--seeds"), default=1000, help="seeds N per controller and sweep point (default 1000)")
    mc.add_argument("--chunk", type=_int_at_least(1, "--chunk"), default=None,
                    help="runs per jitted chunk (default: about 65536 benchmark, 4096 lv2, balanced so the last chunk is full); "
                         "results do not depend on it")
    mc.add_argument("--sweep", action="append", default=[], metavar="SPEC",
                    help="PATH=LO:HI:N | PATH=V1,V2 | PATH*=… (factors on the nominal); repeat for a grid")
    mc.add_argument("--lhs", type=_int_at_least(1, "--lhs"), default=None, metavar="M", help="Latin hypercube of M points over the sweeps' LO:HI ranges")
    mc.add_argument("--controllers", default=None, help="comma-separated (benchmark: cfdl,pfdl,ffdl; lv2: ieso_ffdl,cfdl,eso_ffdl,pid)")
    mc.add_argument("--steps", type=_int_at_least(1, "--steps"), default=None, help="horizon K (default 700 benchmark, 4200 lv2)")
    mc.add_argument("--seed", type=_int_at_least(0, "--seed"), default=0, help="base seed (default 0)")
    mc.add_argument("--snr-db", type=float, default=90.0, help="benchmark measurement noise, SNR in dB (default 90, scenario 2)")
    mc.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    mc.add_argument("--out", default="results", help="output directory (default results)")
    mc.add_argument("--resume", action="store_true", help="continue an interrupted run in DIR from its last finished chunk")
    mc.add_argument("--no-plot", action="store_true", help="write no figure")
    mc.add_argument("--worst-case", action="store_true",
                    help="also search the worst case for each controller against as many random draws at equal budget "
                         "(mfacjax.robustness.worst_case): benchmark, the input disturbance of energy <= --energy; "
                         "lv2, the current speed in [0, --current-max] and its direction")
    mc.add_argument("--energy", type=float, default=1.0, help="--worst-case energy bound E on sum_k d_u(k)^2 (default 1)")
    mc.add_argument("--worst-case-steps", type=_int_at_least(1, "--worst-case-steps"), default=None,
                    help="--worst-case ascent steps (default 40 benchmark, 12 lv2)")
    mc.add_argument("--current-max", type=float, default=0.4,
                    help="lv2 --worst-case: upper bound of the current speed [m/s] (default 0.4, twice Lv.2's 0.2)")
    rp = sub.add_parser("replay", help="rerun one seed of DIR/montecarlo.json with full trajectories")
    rp.add_argument("result", help="a montecarlo.json (or the directory holding it)")
    rp.add_argument("--controller", default=None, help="controller of the run (default: its first)")
    rp.add_argument("--seed-index", type=_int_at_least(0, "--seed-index"), default=None, help="seed index i (default: the worst valid seed)")
    rp.add_argument("--point", type=_int_at_least(0, "--point"), default=0, help="sweep point index (default 0)")
    rp.add_argument("--out", default=None, help="output directory (default: the result's directory)")


def run_cli(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``mfacjax montecarlo``: every option checked before anything runs or is written."""
    from mfacjax.cli import check_out_dir

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    if not math.isfinite(args.snr_db):
        parser.error(f"--snr-db must be finite, got {args.snr_db}")
    if args.scenario != "benchmark" and args.snr_db != 90.0:
        parser.error("--snr-db applies to the benchmark scenario only")
    if not (math.isfinite(args.energy) and args.energy > 0):
        parser.error(f"--energy must be a finite number > 0, got {args.energy}")
    if args.scenario != "benchmark" and args.energy != 1.0:
        parser.error("--energy applies to the benchmark scenario only (lv2 searches the current: --current-max)")
    if not (math.isfinite(args.current_max) and 0 < args.current_max <= 0.5):
        parser.error(f"--current-max must be in (0, 0.5] m/s (the current model's speed_max), got {args.current_max}")
    if args.scenario == "benchmark" and args.current_max != 0.4:
        parser.error("--current-max applies to the lv2 scenario only")
    out = check_out_dir(parser, args.out)
    try:
        sweeps = tuple(parse_sweep(s) for s in args.sweep)
        scenario = Scenario(args.scenario, args.steps, args.snr_db, args.dtype)
        ctrl = None if args.controllers is None else tuple(c.strip() for c in args.controllers.split(",") if c.strip())
        if args.chunk is not None:
            chunk = args.chunk
        else:
            from mfacjax.sim.streaming import balanced_chunk

            runs = args.seeds * sweep_points(sweeps, args.lhs, args.seed).shape[0]
            # lv2: 4096 runs per chunk, the smallest batch that simulate splits over two host threads
            # (1.9e5 against 1.2e5 seed-steps/s for 256-run chunks on one thread, measured)
            chunk = balanced_chunk(runs, 65536 if args.scenario == "benchmark" else 4096)
        study = MonteCarloStudy(scenario, ctrl, args.seeds, args.seed, chunk, sweeps, args.lhs)
        study.prepare()  # unknown paths / out-of-range values refused here, before anything is written
    except ValueError as exc:
        parser.error(str(exc))
    try:
        paths, summary = run(study, out, resume=args.resume, plot=not args.no_plot)
    except ValueError as exc:
        if str(exc).startswith("resume:"):  # chunks of another configuration: refused, kept
            parser.error(f"--resume: {exc}")
        raise
    if args.worst_case:
        steps = args.worst_case_steps or (40 if args.scenario == "benchmark" else 12)
        paths.update(worst_case_cli(study, summary, out, energy=args.energy, steps=steps, plot=not args.no_plot,
                                    current_max=args.current_max))
    print(f"montecarlo: wrote {', '.join(str(p) for p in paths.values())}")
    main = scenario.main_metric
    for c, res in summary["controllers"].items():
        for pt in res["points"][:8]:
            s = pt["summary"]
            m, f = s[main], s["failure_probability"]["any"]
            where = ", ".join(f"{k}={v:.3g}" for k, v in pt["values"].items())
            stat = "None (every seed failed)" if m["mean"] is None else f"mean {m['mean']:.5g}, p99 {m['p99']:.5g}, CVaR95 {m['cvar95']:.5g}"
            print(f"  {c:9s} {where} {main}: {stat}; P(fail) {f['p']:.3g} [{f['lo']:.3g}, {f['hi']:.3g}]")
        if len(res["points"]) > 8:
            print(f"  … {len(res['points']) - 8} more points in montecarlo.json")
    tp = summary["throughput_seed_steps_per_s"]
    print(f"  throughput {tp:.3g} seed-steps/s (chunks after the first, which compiles), peak RSS {summary['peak_rss_mib']:.0f} MiB" if tp else
          f"  every chunk resumed from disk; peak RSS {summary['peak_rss_mib']:.0f} MiB")
    return 0


def worst_case_cli(study: "MonteCarloStudy", summary: dict, out: Path, *, energy: float, steps: int, plot: bool,
                   current_max: float = 0.4) -> dict[str, Path]:
    """``--worst-case``: per controller, at the nominal configuration (no sweep) and the key of seed
    0, :func:`mfacjax.robustness.worst_case.search` (benchmark: input disturbance of energy
    ``≤ energy``) or :func:`~mfacjax.robustness.worst_case.search_parameters` (lv2: current speed in
    ``[0, current_max]`` m/s and direction in ``[0, 2π)``, waves and sensor noise of that key); the
    reports go into ``summary["worst_case"]`` and ``montecarlo.json`` is rewritten (atomically);
    one figure per controller."""
    from mfacjax.robustness import worst_case
    from mfacjax.sim import seed_keys, write_text_atomic
    from mfacjax.studies import jsonable

    nominal = dataclasses.replace(study, sweeps=(), lhs=None)
    key = seed_keys(study.seed, 1)[0]
    reports, paths = {}, {}
    lv2 = study.scenario.name == "lv2"
    bounds = {"ocean.current.speed": (0.0, current_max), "sea.current_direction": (0.0, 2 * math.pi)}
    raw = study.scenario.main_metric
    if lv2:
        from mfacjax.auv_study import METRICS

        raw = METRICS[raw][0]  # the loop's own name of the reported metric (scale 1)
    for c, (loop, params, _, xs) in nominal.prepare().items():
        if lv2:
            res = worst_case.search_parameters(loop, params, xs, bounds=bounds, key=key, metric=raw, steps=steps, seed=study.seed)
        else:
            res = worst_case.search(loop, params, xs, energy=energy, key=key, metric=raw, steps=steps)
        reports[c] = worst_case.report(res)
        where = ""
        if lv2:
            v, d = res.disturbance
            where = f" at {v:.3f} m/s towards {math.degrees(d):.0f}°"
        print(f"  worst case {c:9s}: {raw} {res.cost:.5g}{where} (nominal {res.nominal_cost:.5g}); "
              f"worst of {res.random_costs.size} random draws {res.random_worst:.5g}", file=sys.stderr)
        if plot:
            paths[f"worst_case_{c}"] = out / f"montecarlo_worst_case_{c}.png"
            if lv2:
                worst_case.plot_parameters(res, labels={"ocean.current.speed": "current speed [m/s]",
                                                        "sea.current_direction": "current direction (towards, from north) [rad]"},
                                           path=paths[f"worst_case_{c}"])
            else:
                worst_case.plot(res, path=paths[f"worst_case_{c}"])
    what = ({"searched": {k: list(v) for k, v in bounds.items()}, "metric": raw} if lv2 else {"energy_bound": energy})
    summary["worst_case"] = {**what, "steps": steps, "key": "seed_keys(seed, 1)[0]",
                             "configuration": "nominal (no sweep)", "controllers": reports}
    paths["json"] = write_text_atomic(out / "montecarlo.json", json.dumps(jsonable(summary), indent=1, allow_nan=False))
    return paths


def replay_cli(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``mfacjax replay``: one seed again, full trajectories, checked against the stored metrics."""
    from mfacjax.cli import check_out_dir
    from mfacjax.plotting import save
    from mfacjax.sim import save_npz

    path = Path(args.result)
    if path.is_dir():
        path = path / "montecarlo.json"
    if not path.is_file():
        parser.error(f"result {args.result!r}: no montecarlo.json there")
    try:
        summary = json.loads(path.read_text())
        summary["replay"]
    except (OSError, ValueError, KeyError) as exc:
        parser.error(f"result {args.result!r} is not a montecarlo.json ({exc})")
    if summary["replay"]["scenario"]["dtype"] == "float64":
        jax.config.update("jax_enable_x64", True)
    out = check_out_dir(parser, args.out or str(path.parent))
    c = args.controller or summary["replay"]["controllers"][0]
    res = summary["controllers"].get(c)
    if res is None:
        parser.error(f"--controller must be one of {list(summary['controllers'])}, got {c!r}")
    if not 0 <= args.point < len(res["points"]):
        parser.error(f"--point must be in [0, {len(res['points']) - 1}], got {args.point}")
    i = args.seed_index
    if i is None:
        worst = res["points"][args.point]["summary"]["worst"]
        pick = worst["valid"] or worst["failed"]
        if not pick:
            parser.error("the run records no worst seed; give --seed-index")
        i = pick[0]["seed_index"]
    try:
        r, study = replay(summary, c, i, args.point)
    except ValueError as exc:
        parser.error(str(exc))
    metrics = study.scenario.metrics({k: np.asarray(v) for k, v in r.metrics.items()})
    tag = f"replay_{c}_p{args.point}_s{i}"
    arrays = {f"traj_{k}": np.asarray(v)[0] for k, v in r.trajectory._asdict().items()} if hasattr(r.trajectory, "_asdict") else \
        {f"traj_{n}": np.asarray(v)[0] for n, v in enumerate(jax.tree.leaves(r.trajectory))}
    arrays.update({f"{k}": np.asarray(v)[0] for k, v in metrics.items()})
    arrays["status"], arrays["k_fail"] = np.asarray(r.status)[0], np.asarray(r.k_fail)[0]
    save_npz(out / f"{tag}.npz", arrays)
    save(replay_figure(study, r, c, i, args.point), out / f"{tag}.png")
    stored = None
    npz = path.parent / "montecarlo.npz"
    if npz.exists():
        with np.load(npz) as z:
            stored = {k: float(z[f"{k}_{c}"][args.point, i]) for k in metrics if f"{k}_{c}" in z.files}
    print(f"replay: wrote {out / (tag + '.npz')}, {out / (tag + '.png')}; status {int(arrays['status'])}")
    for k, v in metrics.items():
        s = "" if stored is None else f" (stored {stored.get(k, math.nan):.6g})"
        print(f"  {k} = {float(np.asarray(v)[0]):.6g}{s}")
    return 0
