"""Monte Carlo at scale (``mfacjax montecarlo``): every chosen controller of a scenario over
streamed seeds, optionally at every point of a sweep (:mod:`mfacjax.studies.sweeps`), with the
worst case (``--worst-case``) and the replay of one seed (``mfacjax replay``).

Every point is a Monte Carlo batch of the same ``N`` seeds (common random numbers), all points
streamed together as one vmapped batch per chunk (:func:`mfacjax.sim.streaming.stream`).

Results: ``DIR/montecarlo.json`` (configuration, command, versions; per controller and point the
summary of :func:`summarize`; throughput; peak RSS), ``DIR/montecarlo.npz`` (per-seed metrics,
status, ``k_fail`` per controller, shape (P, N); the sweep values), and figures
``DIR/montecarlo_hist.png`` (per-seed distribution, tail marked) and ``DIR/montecarlo_map.png``
(robustness maps of a sweep).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import sys
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np

from mfacjax import scenarios
from mfacjax._io import command, versions, write_json
from mfacjax.scenarios import Scenario
from mfacjax.sim.summary import TAIL_QUANTILES, failure_probability, summarize_metrics
from mfacjax.studies.settings import Overrides, Setting, params_record
from mfacjax.studies.sweeps import Sweep, apply_sweep, parse_sweep, sweep_points  # noqa: F401 (parse_sweep: public here too)

N_WORST = 10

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
    """A streamed Monte Carlo run: the scenario (by name or ``module:factory``, with factory
    options), controllers, seeds, chunk, sweep and the user's overrides (``--set``, ``--gains``).
    Everything needed to rebuild it (:meth:`to_json` / :meth:`from_json`: replay)."""

    scenario: str = "benchmark"
    controllers: tuple[str, ...] | None = None
    seeds: int = 1000
    seed: int = 0
    chunk: int | None = None
    sweeps: tuple[Sweep, ...] = ()
    lhs: int | None = None
    steps: int | None = None
    dtype: str = "float32"
    options: tuple[tuple[str, Any], ...] = ()  # scenario factory options (e.g. snr_db)
    overrides: Overrides = Overrides()

    def __post_init__(self) -> None:
        for name, v, lo in (("seeds", self.seeds, 1), ("seed", self.seed, 0)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
        if self.chunk is not None and (isinstance(self.chunk, bool) or not isinstance(self.chunk, (int, np.integer)) or self.chunk < 1):
            raise ValueError(f"chunk must be an integer >= 1, got {self.chunk!r}")
        if self.steps is not None and (isinstance(self.steps, bool) or not isinstance(self.steps, (int, np.integer)) or self.steps < 1):
            raise ValueError(f"steps must be an integer >= 1, got {self.steps!r}")
        for c in self.ctrl:
            self.sc.controller(c)  # refuses by name
        sweep_points(self.sweeps, self.lhs, self.seed)  # refuses now, by name

    @property
    def sc(self) -> Scenario:
        try:
            return scenarios.get(self.scenario, **dict(self.options))
        except TypeError as exc:  # an option the scenario's factory does not take
            raise ValueError(f"scenario {self.scenario!r}: {exc}") from None

    @property
    def K(self) -> int:
        return self.sc.steps if self.steps is None else self.steps

    @property
    def ctrl(self) -> tuple[str, ...]:
        return self.sc.defaults if self.controllers is None else tuple(self.controllers)

    @property
    def chunk_size(self) -> int:
        from mfacjax.sim.streaming import balanced_chunk

        if self.chunk is not None:
            return self.chunk
        return balanced_chunk(self.seeds * self.points().shape[0], self.sc.chunk)

    def points(self) -> np.ndarray:
        return sweep_points(self.sweeps, self.lhs, self.seed)

    def nominal(self) -> np.ndarray:
        """Nominal value of each swept parameter (D,): the first controller's, first leaf; 1 for factors."""
        from mfacjax.tuning import paths

        if not self.sweeps:
            return np.zeros(0)
        params = self.setup(self.ctrl[0])[1]
        return np.asarray([1.0 if s.relative else float(jax.tree.leaves(paths.get(params, s.path))[0]) for s in self.sweeps])

    def setup(self, controller: str) -> tuple[Any, Any, Any]:
        """``(loop, params, xs)`` of ``controller`` with the overrides applied (no sweep)."""
        loop, params, xs = self.overrides.build(self.sc, controller, steps=self.K, dtype=self.dtype)
        return loop, params, xs

    def prepare(self) -> dict[str, tuple[Any, Any, Any, Any]]:
        """Per controller ``(loop, params, params_axis, xs)`` with the overrides and the sweep
        applied (validates every override and sweep path before anything runs)."""
        sc = self.sc
        self.overrides.check(sc, self.ctrl, steps=self.K, dtype=self.dtype)
        pts = self.points()
        out = {}
        for c in self.ctrl:
            loop, params, xs = self.setup(c)
            params, axis = apply_sweep(sc, params, self.sweeps, pts)
            out[c] = (loop, params, axis, xs)
        return out

    def config(self) -> dict[str, Any]:
        sc = self.sc
        return {
            **sc.describe(), "steps": self.K, "dtype": self.dtype,
            "controllers": list(self.ctrl),
            "seeds": self.seeds, "seed": self.seed, "chunk": self.chunk_size,
            "keys": "run (point p, seed i) uses seed_keys(seed, seeds)[i] at every point (common random numbers)",
            "sweep": [{"path": s.name.rstrip("*"), "relative": s.relative, "values": list(s.values), "bounds": s.bounds} for s in self.sweeps],
            "lhs": self.lhs,
            "points": self.points().tolist(),
            "settings": [str(s) for s in self.overrides.all],
            "gains_file": None if self.overrides.gains is None else self.overrides.gains.source,
            "params": {c: params_record(self.setup(c)[1]) for c in self.ctrl},
            "statistics": "over the seeds valid at that point (status ok); quantiles np.quantile (linear); cvar95 = mean of the worst ceil(5 %) values",
            "command": command(),
            "versions": versions(),
        }

    def to_json(self) -> dict[str, Any]:
        """What :meth:`from_json` needs to rebuild this study (replay)."""
        return {
            "scenario": self.scenario, "options": [list(o) for o in self.options], "steps": self.K, "dtype": self.dtype,
            "controllers": list(self.ctrl), "seeds": self.seeds, "seed": self.seed,
            "chunk": self.chunk_size, "lhs": self.lhs,
            "sweeps": [{"path": list(s.path), "values": list(s.values), "relative": s.relative, "bounds": s.bounds} for s in self.sweeps],
            "settings": [[s.controller, s.path, s.value] for s in self.overrides.all],
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "MonteCarloStudy":
        sweeps = tuple(Sweep(tuple(s["path"]), tuple(s["values"]), s["relative"], None if s["bounds"] is None else tuple(s["bounds"])) for s in d["sweeps"])
        sc = d["scenario"]
        options: tuple = tuple(tuple(o) for o in d.get("options", ()))
        steps, dtype = d.get("steps"), d.get("dtype", "float32")
        if isinstance(sc, dict):  # results of earlier versions: {"name", "steps", "snr_db", "dtype"}
            steps, dtype = sc.get("steps"), sc.get("dtype", "float32")
            takes = inspect.signature(scenarios.resolve(sc["name"])).parameters
            options = (("snr_db", sc["snr_db"]),) if "snr_db" in sc and "snr_db" in takes else ()
            sc = sc["name"]
        settings = tuple(Setting(p, v, c) for c, p, v in d.get("settings", ()))
        return cls(sc, tuple(d["controllers"]), d["seeds"], d["seed"], d["chunk"], sweeps, d["lhs"], steps, dtype, options,
                   Overrides(settings))

def run(study: MonteCarloStudy, out_dir: str | Path, *, resume: bool = False, progress: Any = True, plot: bool = True) -> tuple[dict[str, Path], dict[str, Any]]:
    """Stream ``study`` and write ``montecarlo.json``, ``montecarlo.npz`` and the figures into
    ``out_dir`` (atomically). Finished chunks live in ``out_dir/.montecarlo_<controller>/``
    until the results are written; ``resume=True`` continues an interrupted run from them."""
    from mfacjax.sim import save_npz
    from mfacjax.sim.streaming import clear_store, stream

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir must be a directory, but {str(out)!r} is a file")
    prepared = study.prepare()  # every sweep path checked before anything is written
    out.mkdir(parents=True, exist_ok=True)
    pts = study.points()
    sc = study.sc
    t_all = time.perf_counter()
    arrays: dict[str, np.ndarray] = {"sweep_values": pts, "sweep_paths": np.asarray([s.name for s in study.sweeps], dtype=str),
                                     "sweep_nominal": study.nominal()}
    controllers: dict[str, Any] = {}
    stores = []
    total_steps, total_wall = 0, 0.0
    for c, (loop, params, axis, xs) in prepared.items():
        store = out / f".montecarlo_{c}"
        r = stream(loop, params, xs, study.seeds, seed=study.seed, chunk=study.chunk_size, params_axis=axis, store=store,
                   resume=resume, config={"study": study.to_json(), "controller": c}, progress=progress,
                   desc=f"montecarlo {sc.name} {c}")
        stores.append(store)
        m = {k: np.asarray(v) for k, v in sc.report(r.metrics).items()}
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
        from mfacjax.figures import save

        paths["hist"] = out / "montecarlo_hist.png"
        save(histogram_figure(study, arrays), paths["hist"])
        if study.sweeps:
            paths["map"] = out / "montecarlo_map.png"
            save(map_figure(study, arrays), paths["map"])
    summary["peak_rss_mib"] = peak_rss_mib()
    paths["json"] = write_json(out / "montecarlo.json", summary, indent=1)
    for s in stores:  # only now: the assembled results are on disk
        clear_store(s)
    return paths, summary


# --------------------------------------------------------------------------- replay
def replay(summary: dict[str, Any], controller: str, seed_index: int, point: int = 0):
    """One seed of a finished run again, with every per-step output (the loop's outputs as a
    pytree, time axis K): returns ``(Result, stored per-seed metrics or None)``. The run uses
    key ``seed_keys(seed, N)[seed_index]`` and the parameters of sweep point ``point``."""
    from mfacjax.sim import SaveAt, seed_keys, simulate
    from mfacjax.sim.streaming import _leaf_axes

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
        leaves, treedef = jax.tree.flatten(params)
        params = jax.tree.unflatten(treedef, [x if ax is None else x[point] for ax, x in zip(_leaf_axes(params, axis), leaves)])
    keys = seed_keys(study.seed, study.seeds)[seed_index : seed_index + 1]
    return jax.device_get(simulate(loop, params, keys, xs, save=SaveAt())), study


def worst_case(study: MonteCarloStudy, summary: dict, out: Path, *, energy: float | None = None, steps: int | None = None,
               plot: bool = True, bounds: dict[str, tuple[float, float]] | None = None) -> dict[str, Path]:
    """``--worst-case``: per controller, at the nominal configuration (no sweep) and the key of
    seed 0, search the scenario's worst-case space (:class:`mfacjax.scenarios.WorstCaseSpace`):
    ``input`` — :func:`mfacjax.robustness.worst_case.search` (input disturbance of energy
    ``≤ energy``); ``parameters`` — :func:`~mfacjax.robustness.worst_case.search_parameters` over
    the box ``bounds`` (default the scenario's); the reports go into ``summary["worst_case"]`` and
    ``montecarlo.json`` is rewritten (atomically); one figure per controller."""
    from mfacjax.robustness import worst_case as W
    from mfacjax.sim import seed_keys

    sc = study.sc
    space = sc.worst_case
    if space is None:
        raise ValueError(f"--worst-case: scenario {sc.name!r} declares no worst-case search space")
    steps = space.steps if steps is None else steps
    energy = space.energy if energy is None else energy
    box = {p: (lo, hi) for p, lo, hi in space.bounds} if bounds is None else dict(bounds)
    nominal = dataclasses.replace(study, sweeps=(), lhs=None)
    key = seed_keys(study.seed, 1)[0]
    reports, paths = {}, {}
    raw = space.metric
    boxed = space.kind == "parameters"
    for c, (loop, params, _, xs) in nominal.prepare().items():
        if boxed:
            res = W.search_parameters(loop, params, xs, bounds=box, key=key, metric=raw, steps=steps, seed=study.seed)
            where = " at " + ", ".join(f"{p} = {v:.3g}" for p, v in zip(box, np.atleast_1d(res.disturbance)))
        else:
            res = W.search(loop, params, xs, energy=energy, key=key, metric=raw, steps=steps)
            where = ""
        reports[c] = W.report(res)
        print(f"  worst case {c:9s}: {raw} {res.cost:.5g}{where} (nominal {res.nominal_cost:.5g}); "
              f"worst of {res.random_costs.size} random draws {res.random_worst:.5g}", file=sys.stderr)
        if plot:
            paths[f"worst_case_{c}"] = out / f"montecarlo_worst_case_{c}.png"
            if boxed:
                W.plot_parameters(res, labels=dict(space.labels), path=paths[f"worst_case_{c}"])
            else:
                W.plot(res, path=paths[f"worst_case_{c}"])
    what = {"searched": {k: list(v) for k, v in box.items()}, "metric": raw} if boxed else {"energy_bound": energy}
    summary["worst_case"] = {**what, "steps": steps, "key": "seed_keys(seed, 1)[0]",
                             "configuration": "nominal (no sweep)", "controllers": reports}
    paths["json"] = write_json(out / "montecarlo.json", summary, indent=1)
    return paths


# --------------------------------------------------------------------------- figures
def _axis_label(s: Sweep) -> str:
    base = s.name.rstrip("*")
    return f"{base} [× nominal]" if s.relative else base


def _fig_data(study: MonteCarloStudy, metric: str | None = None) -> dict[str, Any]:
    sc = study.sc
    m = sc.metric(metric or sc.main_metric)
    name = m.key
    if m.unit and name.lower().endswith("_" + m.unit.lower()):  # cross_track_rmse_m → cross track rmse [m]
        name = name[: -len(m.unit) - 1]
    return {"controllers": study.ctrl, "styles": sc.styles, "metric": m.key,
            "metric_label": f"{name.replace('_', ' ')} [{m.unit}]" if m.unit else name, "name": sc.name}


def histogram_figure(study: MonteCarloStudy, arrays: dict[str, np.ndarray], point: int | None = None):
    from mfacjax.figures import montecarlo as F

    return F.histogram(arrays, point, sweep_names=[s.name for s in study.sweeps], **_fig_data(study))


def map_figure(study: MonteCarloStudy, arrays: dict[str, np.ndarray], metric: str | None = None, stat: str = "mean"):
    from mfacjax.figures import montecarlo as F

    grid = [s.values for s in study.sweeps] if len(study.sweeps) == 2 and study.lhs is None else None
    return F.robustness_map(arrays, stat=stat, grid=grid, axis_labels=[_axis_label(s) for s in study.sweeps],
                            **_fig_data(study, metric))


def replay_figure(study: MonteCarloStudy, r, controller: str, seed_index: int, point: int):
    from mfacjax.figures import montecarlo as F

    sc = study.sc
    return F.replay(r, title=f"replay: {sc.name}, {sc.labels[controller]}, seed index {seed_index}, point {point}",
                    reference=None if sc.reference is None else np.asarray(sc.reference(study.K)),
                    waypoints=sc.waypoints)


def table(summary: dict[str, Any], *, max_points: int = 8) -> str:
    """The printed summary of a Monte Carlo result: per controller and sweep point the main
    metric (mean, p99, CVaR₉₅), the failure probability with its 95 % Wilson interval; the throughput."""
    main = summary["config"]["main_metric"]
    lines = []
    for c, res in summary["controllers"].items():
        for pt in res["points"][:max_points]:
            s = pt["summary"]
            m, f = s[main], s["failure_probability"]["any"]
            where = ", ".join(f"{k}={v:.3g}" for k, v in pt["values"].items())
            stat = "None (every seed failed)" if m["mean"] is None or m["mean"] != m["mean"] else \
                f"mean {m['mean']:.5g}, p99 {m['p99']:.5g}, CVaR95 {m['cvar95']:.5g}"
            lines.append(f"  {c:9s} {where} {main}: {stat}; P(fail) {f['p']:.3g} [{f['lo']:.3g}, {f['hi']:.3g}]")
        if len(res["points"]) > max_points:
            lines.append(f"  … {len(res['points']) - max_points} more points in montecarlo.json")
    tp = summary["throughput_seed_steps_per_s"]
    lines.append(f"  throughput {tp:.3g} seed-steps/s (chunks after the first, which compiles), peak RSS {summary['peak_rss_mib']:.0f} MiB"
                 if tp else f"  every chunk resumed from disk; peak RSS {summary['peak_rss_mib']:.0f} MiB")
    return "\n".join(lines)
