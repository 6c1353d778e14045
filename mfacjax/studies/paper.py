"""The paper's benchmark studies (docs/equations.md §6): :func:`run_paper` — every controller of a
benchmark scenario over Monte Carlo seeds (``mfacjax reproduce scenario1|scenario2``) — and
:func:`run_observer` — the observer study: every controller under each disturbance variant,
repeated trials, learning across them (``mfacjax reproduce observer``).

Summaries come from :func:`mfacjax.sim.summarize_metrics` (over valid seeds, failures counted by
status); the configuration record holds the scenario's own description, every params leaf by
path of every controller, the command and the versions.

Arrays (the NPZ, by tree path as every study's): a benchmark study :class:`PaperArrays` —
``y_ref``, ``<controller>/{y,u,phi,pivot,status,k_fail}``, ``<controller>/metrics/<metric>``; the
observer study :class:`ObserverArrays` — ``y_ref``, ``<variant>/d``,
``<variant>/<controller>/{y,u,phi,dhat,resid,f_ff,status,k_fail,status_trials}``,
``<variant>/<controller>/metrics/<metric>`` (per trial). ``StudyResult.load(dir)`` reads them
back typed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, NamedTuple

import jax
import numpy as np

from mfacjax._io import command, versions
from mfacjax._validate import check_int
from mfacjax.metrics import METRIC_DEFINITIONS, PG_METRIC_DEFINITIONS
from mfacjax.scenarios import Scenario, SisoOptions, TrialsOptions, options_of
from mfacjax.scenarios.paper import BENCHMARK_TRACKING, noise_record
from mfacjax.sim import SaveAt, run_trials, seed_keys, simulate, summarize_metrics
from mfacjax.studies.result import Definition, StudyResult, as_json, definitions, register, unflatten
from mfacjax.studies.settings import Overrides, controller_setups, params_record

RECORD_MODES = ("full", "metrics")


_Y_REF = "y_ref"  # the NPZ key of the reference (no controller or variant may be named so)


# --------------------------------------------------------------------------- arrays (<scenario>.npz)
class BenchArrays(NamedTuple):
    """One controller of a benchmark study over N seeds (K steps, L = Ly + Lu): ``status`` (N,)
    int (0 = valid, else the failure code), ``k_fail`` (N,) int (the step a run failed at; a large
    sentinel for a valid one), ``pivot`` () int (0-based index of φ̂_p in φ̂, = Ly), ``metrics``
    (the loop's metric name, ``rmse``, ``iae``, … → (N,), output units); with ``record="full"``
    also ``y`` (N, K+1) the outputs y(0…K), ``u`` (N, K) the inputs u(0…K−1), ``phi`` (N, K, L)
    φ̂(k) (``None``: not recorded)."""

    status: np.ndarray
    k_fail: np.ndarray
    pivot: np.ndarray
    metrics: dict[str, np.ndarray]
    y: np.ndarray | None = None
    u: np.ndarray | None = None
    phi: np.ndarray | None = None


class PaperArrays(NamedTuple):
    """``<scenario>.npz`` of :func:`run_paper`: ``y_ref`` (K+1,) the reference y*(0…K) and per
    controller its :class:`BenchArrays` (``schemes``, in the order they ran)."""

    y_ref: np.ndarray
    schemes: dict[str, BenchArrays]

    def tree(self) -> dict[str, Any]:
        """The NPZ tree: the controllers (arms) at the top level, beside ``y_ref``."""
        return {**self.schemes, _Y_REF: self.y_ref}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> "PaperArrays":
        """The typed arrays of a saved benchmark NPZ (its tree paths)."""
        t = unflatten(arrays)
        y_ref = t.pop(_Y_REF)
        return cls(y_ref, {c: BenchArrays(**a) for c, a in t.items()})


class TrialArrays(NamedTuple):
    """One controller under one disturbance variant of the observer study, N seeds, J trials, K
    steps (trajectories of the last trial): ``y`` (N, K+1) y(0…K); ``u`` (N, K); ``phi`` (N, K, L)
    φ̂(k); ``dhat`` (N, K) d̂(k) (zeros without an observer); ``resid`` (N, K) the data-model
    residual d̂ estimates, y(k+1) − y(k) − φ̂(k)ᵀΔH(k); ``f_ff`` (N, K) the feedforward learned
    over the trials; ``status``, ``k_fail`` (N,) of the last trial; ``status_trials`` (N, J) every
    trial's status; ``metrics`` (the loop's metric name → (N, J), per trial, output units)."""

    y: np.ndarray
    u: np.ndarray
    phi: np.ndarray
    dhat: np.ndarray
    resid: np.ndarray
    f_ff: np.ndarray
    status: np.ndarray
    k_fail: np.ndarray
    status_trials: np.ndarray
    metrics: dict[str, np.ndarray]


_D = "d"  # the NPZ key of a variant's disturbance (no controller may be named so)


class VariantArrays(NamedTuple):
    """One disturbance variant of the observer study: ``d`` (N, K) the additive disturbance d(k)
    and per controller its :class:`TrialArrays` (``runs``, in the order they ran)."""

    d: np.ndarray
    runs: dict[str, TrialArrays]

    def tree(self) -> dict[str, Any]:
        """The variant's NPZ subtree: the controllers at its top level, beside ``d``."""
        return {**self.runs, _D: self.d}


class ObserverArrays(NamedTuple):
    """``observer.npz`` of :func:`run_observer`: ``y_ref`` (K+1,) and per disturbance variant its
    :class:`VariantArrays` (``variants``, in the order they ran)."""

    y_ref: np.ndarray
    variants: dict[str, VariantArrays]

    def tree(self) -> dict[str, Any]:
        """The NPZ tree: the variants at the top level, beside ``y_ref``."""
        return {**self.variants, _Y_REF: self.y_ref}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> "ObserverArrays":
        """The typed arrays of a saved ``observer.npz`` (its tree paths)."""
        t = unflatten(arrays)
        y_ref = t.pop(_Y_REF)
        variants = {}
        for v, sub in t.items():
            d = sub.pop(_D)
            variants[v] = VariantArrays(d, {c: TrialArrays(**a) for c, a in sub.items()})
        return cls(y_ref, variants)


def _check_names(names: tuple[str, ...], reserved: tuple[str, ...], what: str) -> None:
    clash = set(names) & set(reserved)
    if clash:
        raise ValueError(f"{what}: none may be named {sorted(reserved)} (NPZ keys), got {sorted(clash)}")


# --------------------------------------------------------------------------- records (<scenario>.json)
class SchemeSummary(NamedTuple):
    """One controller of a benchmark study: ``controller`` (:func:`controller_record`: windows
    ``Ly``, ``Lu`` and the gains ``lambda``, ``rho``, ``mu``, ``eta``, ``epsilon``, ``phi1`` as the
    paper states them) and ``metrics`` (:func:`mfacjax.sim.summarize_metrics`: per metric its
    statistics over the valid seeds, output units; ``seeds``, ``failed``, ``failures`` by status)."""

    controller: dict[str, Any]
    metrics: dict[str, Any]


class PaperRecord(NamedTuple):
    """``<scenario>.json`` of :func:`run_paper`: ``study`` (the scenario), ``config``
    (:func:`_config`: scenario record, horizon, seeds, gains, settings, noise, bound, lost-tracking
    check, dtype, record, metric definitions, params, command, versions), ``schemes`` (controller →
    :class:`SchemeSummary`)."""

    study: str
    config: dict[str, Any]
    schemes: dict[str, SchemeSummary]

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "PaperRecord":
        """The typed record of a saved benchmark JSON (its ``definitions`` are the table's)."""
        return cls(d["study"], d["config"], {c: SchemeSummary(**r) for c, r in d["schemes"].items()})


#: field → meaning and units of a benchmark study's JSON (written beside the record)
PAPER_DEFINITIONS: dict[str, Definition] = definitions(
    PaperRecord,
    study=Definition("the scenario's name"),
    config=Definition(
        "the configuration: scenario record, steps, seeds, gains, settings, noise, y_bound, lost-tracking check, "
        "dtype, record, metric definitions, params, command, versions"
    ),
    schemes=Definition(
        "per controller: its windows and gains (controller) and per metric its statistics over the valid seeds",
        "output units",
    ),
)


class ObserverRun(NamedTuple):
    """One controller under one disturbance variant of the observer study: ``controller``
    (:func:`controller_record`), ``observer`` (model, gains, limiter, ``omega0`` [rad/step],
    ``gamma``, ``b0``; ``None``: no observer), ``metrics_last_trial`` / ``metrics_first_trial``
    (:func:`mfacjax.sim.summarize_metrics` over the seeds valid in every trial, output units),
    ``rmse_per_trial_mean`` / ``rmse_per_trial_std`` (J,) the RMSE per trial over those seeds
    (``None``: no seed valid in every trial)."""

    controller: dict[str, Any]
    observer: dict[str, Any] | None
    metrics_last_trial: dict[str, Any]
    metrics_first_trial: dict[str, Any]
    rmse_per_trial_mean: list[float] | None
    rmse_per_trial_std: list[float] | None


class ObserverRecord(NamedTuple):
    """``observer.json`` of :func:`run_observer`: ``study``, ``config`` (as :class:`PaperRecord`'s
    plus ``trials``, ``learning``, ``disturbances``), ``results`` (variant → controller →
    :class:`ObserverRun`)."""

    study: str
    config: dict[str, Any]
    results: dict[str, dict[str, ObserverRun]]

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "ObserverRecord":
        """The typed record of a saved observer JSON."""
        res = {v: {c: ObserverRun(**r) for c, r in rows.items()} for v, rows in d["results"].items()}
        return cls(d["study"], d["config"], res)


#: field → meaning and units of the observer study's JSON (written beside the record)
OBSERVER_DEFINITIONS: dict[str, Definition] = definitions(
    ObserverRecord,
    study=Definition("the scenario's name"),
    config=Definition(
        "the configuration: as a benchmark study's, plus trials, learning (gamma, lead, q_window, omega0, b0) "
        "and the disturbance variants"
    ),
    results=Definition(
        "per disturbance variant and controller: gains, observer, metrics of the first and last trial, the "
        "RMSE per trial",
        "output units",
    ),
)


def check_sizes(seeds: int, steps: int, seed: int, record: str = "full") -> None:
    """The checks every study shares: seeds ≥ 1, steps ≥ 1, seed ≥ 0, the record mode."""
    check_int("seeds", seeds, 1)
    check_int("steps", steps, 1)
    check_int("seed", seed, 0)
    if record not in RECORD_MODES:
        raise ValueError(f"record must be one of {RECORD_MODES}, got {record!r}")


def _bench_traj(o):
    return (o.y, o.u, o.phi, o.y_next)


def _observer_traj(o):
    return (o.y, o.u, o.phi, o.y_next, o.dhat, o.d, o.increment)


def controller_record(loop: Any, params: Any) -> dict[str, Any]:
    """The controller's windows and gains as the paper states them (from the params that ran)."""
    from mfacjax.loops.schedule import Scheduled

    if isinstance(loop, Scheduled):  # a gain schedule (--gains with knots): the wrapped loop's controller
        loop = loop.loop
    c = loop.loop.loop.controller if hasattr(loop, "loop") else None
    p = params.controller
    out: dict[str, Any] = {}
    if c is not None and hasattr(c, "Ly"):
        out.update(name=c.name, Ly=c.Ly, Lu=c.Lu)

    def num(x: Any) -> Any:  # a number, or a scheduled gain's knots (a list)
        return float(x) if np.ndim(x) == 0 else np.asarray(x, float).tolist()

    out.update(
        **{"lambda": num(p.lam), "rho": [num(r) for r in p.rho], "mu": num(p.pg.mu), "eta": num(p.pg.eta),
           "epsilon": num(p.pg.eps), "phi1": [num(x) for x in p.pg.phi1]})
    return out


class BenchConfig(NamedTuple):
    """What a benchmark or observer study records of its run (``config`` of its JSON, beside the
    scenario's own description, :meth:`~mfacjax.scenarios.Scenario.describe`, in the same object):
    ``plant`` (``"paper"``), ``steps`` K, ``seeds`` N, ``seed`` (the base seed), ``gains`` (the
    scenario's gain table: ``lam``, ``rho``, ``mu``, ``eta``, ``eps``, ``phi_p1``; ``None``: none),
    ``settings`` (the ``--set`` lines), ``gains_file`` (``--gains``; ``None``: none), ``noise``
    (``snr_db``, ``signal_power`` = mean(y*²), ``noise_std``), ``y_bound`` (|y| beyond it: diverged,
    output units), ``lost_tracking`` (the criterion, ``None``: not checked), ``dtype``, ``record``
    (``full`` or ``metrics``), ``metric_definitions``, ``params`` (every leaf by path, per
    controller), ``command``, ``versions``."""

    plant: str
    steps: int
    seeds: int
    seed: int
    gains: dict[str, Any] | None
    settings: list[str]
    gains_file: str | None
    noise: dict[str, Any]
    y_bound: float
    lost_tracking: dict[str, Any] | None
    dtype: str
    record: str
    metric_definitions: dict[str, str]
    params: dict[str, Any]
    command: str
    versions: dict[str, Any]


class TrialsConfig(NamedTuple):
    """What the observer study adds to :class:`BenchConfig`: ``trials`` J, ``learning`` (``gamma``,
    ``lead``, ``q_window``, ``omega0`` [rad/step], ``b0``) and ``disturbances`` (per variant its
    ``kind`` and settings)."""

    trials: int
    learning: dict[str, Any]
    disturbances: list[dict[str, Any]]


def _config(sc: Scenario, *, seeds: int, steps: int, seed: int, dtype: str, record: str, overrides: Overrides,
            params: dict[str, Any], trials: TrialsConfig | None = None) -> dict[str, Any]:
    """The ``config`` of a benchmark or observer JSON: the scenario's description, then the
    :class:`BenchConfig` of the run (and the observer study's :class:`TrialsConfig`)."""
    opt = options_of(sc, SisoOptions)
    noise = noise_record(opt.snr_db, sc.reference(steps))[1] if sc.reference is not None \
        else {"snr_db": None, "noise_std": 0.0}
    g = opt.gains
    run = BenchConfig(
        plant="paper", steps=steps, seeds=seeds, seed=seed,
        gains=None if g is None else {k: getattr(g, k) for k in ("lam", "rho", "mu", "eta", "eps", "phi_p1")},
        settings=[str(s) for s in overrides.all],
        gains_file=None if overrides.gains is None else overrides.gains.source,
        noise=noise, y_bound=opt.y_bound,
        lost_tracking=dataclasses.asdict(BENCHMARK_TRACKING) if opt.tracking else None,
        dtype=dtype, record=record, metric_definitions={**METRIC_DEFINITIONS, **PG_METRIC_DEFINITIONS},
        params=params, command=command(),
        versions=versions())
    return {**sc.describe(), **as_json(run), **(as_json(trials) if trials is not None else {})}


def run_paper(sc: Scenario, *, seeds: int = 5, seed: int = 0, steps: int | None = None, record: str = "full",
              dtype: str = "float32", controllers: tuple[str, ...] | None = None, overrides: Overrides = Overrides(),
              progress=None) -> StudyResult:
    """Every controller of ``sc`` (default: all) on the same ``seeds`` Monte Carlo seeds.
    ``record="metrics"`` keeps per-seed metrics and status only (no trajectories, no figure)."""
    K = sc.steps if steps is None else steps
    check_sizes(seeds, K, seed, record)
    ctrl = sc.controller_names if controllers is None else tuple(controllers)
    _check_names(ctrl, (_Y_REF,), "controllers")
    keys = seed_keys(seed, seeds)
    arms: dict[str, BenchArrays] = {}
    schemes: dict[str, Any] = {}
    recorded: dict[str, Any] = {}
    for name, loop, params, xs, rec in controller_setups(sc, ctrl, K, dtype, overrides):
        recorded[name] = rec
        save = SaveAt(fn=_bench_traj) if record == "full" else SaveAt(steps=False)
        r = jax.device_get(simulate(loop, params, keys, xs, save=save))
        traj = {}
        if r.trajectory is not None:
            y, u, phi, y_next = r.trajectory
            traj = dict(y=np.concatenate([y, y_next[:, -1:]], axis=1), u=u, phi=phi)
        arms[name] = BenchArrays(np.asarray(r.status), np.asarray(r.k_fail),
                                 np.asarray(loop.loop.loop.controller.pivot),
                                 {m: np.asarray(v) for m, v in r.metrics.items()}, **traj)
        schemes[name] = SchemeSummary(controller_record(loop, params), summarize_metrics(r.metrics, r.status))
        if progress is not None:
            progress(name)
    rec_ = PaperRecord(
        sc.name,
        _config(
            sc,
            seeds=seeds,
            steps=K,
            seed=seed,
            dtype=dtype,
            record=record,
            overrides=overrides,
            params=recorded,
        ),
        schemes,
    )
    data = PaperArrays(np.asarray(sc.reference(K)), arms)
    out = StudyResult.of(sc.name, rec_, data, definitions=PAPER_DEFINITIONS, table_fn=paper_table)
    if record == "full":
        from mfacjax.figures.paper import plot_benchmark

        # the scenario's own description (its environment may be its own: the SNR option alone does not say it)
        out.figures[f"{sc.name}.png"] = lambda: plot_benchmark(out.arrays, ctrl, title=f"{sc.name}: {sc.description}",
                                                               labels=sc.labels)
    return out


def paper_table(run: Any) -> str:
    """The printed table (``run``: a :class:`PaperRecord` or its JSON): per controller the RMSE
    (mean ± std over the valid seeds) and the failures by status."""
    rec = run if isinstance(run, PaperRecord) else PaperRecord.from_json(run)
    seeds = rec.config["seeds"]
    lines = []
    for name, res in rec.schemes.items():
        m = res.metrics
        r = m["rmse"]
        rmse = "None (every seed failed)" if _missing(r["mean"]) else f"{r['mean']:.5f} ± {r['std']:.5f}"
        why = ", ".join(f"{k} {v}" for k, v in m["failures"].items() if v)
        lines.append(f"  {name:5s} RMSE = {rmse}  failed {m['failed']}/{seeds}" + (f" ({why})" if why else ""))
    return "\n".join(lines)


def _missing(v: Any) -> bool:
    return v is None or (isinstance(v, float) and v != v)


def run_observer(
    sc: Scenario,
    *,
    seeds: int = 16,
    seed: int = 0,
    steps: int | None = None,
    trials: int | None = None,
    dtype: str = "float32",
    controllers: tuple[str, ...] | None = None,
    variants: tuple[str, ...] | None = None,
    overrides: Overrides = Overrides(),
    progress=None,
) -> StudyResult:
    """The observer study: every controller under each variant (disturbance) of ``sc``, ``trials``
    repetitions of the same task; only a controller with learning (γ > 0) learns across them."""
    K = sc.steps if steps is None else steps
    opt = options_of(sc, TrialsOptions)
    J = opt.trials if trials is None else trials
    check_sizes(seeds, K, seed)
    check_int("trials", J, 1)
    ctrl = sc.controller_names if controllers is None else tuple(controllers)
    dists = sc.variants if variants is None else tuple(variants)
    _check_names(ctrl, (_D,), "controllers")
    _check_names(dists, (_Y_REF,), "variants")
    keys = seed_keys(seed, seeds)
    variants: dict[str, VariantArrays] = {}
    results: dict[str, Any] = {}
    recorded: dict[str, Any] = {}
    lead, q_window = opt.lead, opt.q_window
    for dist in dists:
        results[dist] = {}
        runs: dict[str, TrialArrays] = {}
        d = None
        for name in ctrl:
            loop, params, xs = overrides.build(sc, name, steps=K, dtype=dtype, variant=dist)
            recorded[f"{dist}/{name}"] = params_record(params)
            tr = jax.device_get(
                run_trials(
                    loop,
                    params,
                    keys,
                    xs,
                    J,
                    learner=loop.learner(lead=lead, q_window=q_window),
                    save=SaveAt(fn=_observer_traj),
                )
            )
            y, u, phi, y_next, dhat, d, inc = tr.last.trajectory
            runs[name] = TrialArrays(
                y=np.concatenate([y, y_next[:, -1:]], axis=1), u=u, phi=phi, dhat=dhat,
                resid=y_next - y - inc,  # what d̂ estimates: y(k+1) − y(k) − φ̂ᵀΔH(k)
                f_ff=np.asarray(tr.learned[0]), status=tr.status[:, -1], k_fail=tr.k_fail[:, -1],
                status_trials=tr.status, metrics={m: np.asarray(v) for m, v in tr.metrics.items()})
            ok = np.all(tr.status == 0, axis=1)
            status_any = np.where(ok, 0, np.max(tr.status, axis=1))
            obs = loop.loop.loop.observer
            results[dist][name] = ObserverRun(
                controller=controller_record(loop, params),
                observer=None if obs is None else dict(
                    model=obs.model, gains=obs.gains, limiter=obs.limiter,
                    **{f: float(getattr(params.observer, f)) for f in ("omega0", "gamma", "b0")}),
                metrics_last_trial=summarize_metrics({n: v[:, -1] for n, v in tr.metrics.items()}, status_any),
                metrics_first_trial=summarize_metrics({n: v[:, 0] for n, v in tr.metrics.items()}, status_any),
                rmse_per_trial_mean=np.mean(tr.metrics["rmse"][ok], axis=0).tolist() if ok.any() else None,
                rmse_per_trial_std=np.std(tr.metrics["rmse"][ok], axis=0).tolist() if ok.any() else None,
            )
            if progress is not None:
                progress(f"{dist}_{name}")
        variants[dist] = VariantArrays(d, runs)  # the disturbance of the seeds (the same for every controller)
    disturbances = dict(opt.disturbances)
    rec_ = ObserverRecord(
        sc.name,
        _config(
            sc,
            seeds=seeds,
            steps=K,
            seed=seed,
            dtype=dtype,
            record="full",
            overrides=overrides,
            params=recorded,
            trials=TrialsConfig(J, {k: getattr(opt, k) for k in ("gamma", "lead", "q_window", "omega0", "b0")},
                                [{"kind": d, **disturbances.get(d, {})} for d in dists]),
        ),
        results,
    )
    from mfacjax.figures.paper import plot_observer

    out = StudyResult.of(sc.name, rec_, ObserverArrays(np.asarray(sc.reference(K)), variants),
                         definitions=OBSERVER_DEFINITIONS, table_fn=observer_table)
    out.figures[f"{sc.name}.png"] = lambda: plot_observer(out.arrays, list(dists), ctrl, labels=sc.labels,
                                                          title=f"Observer study: last of {J} trials, {seeds} seeds")
    return out


def observer_table(run: Any) -> str:
    """The printed table (``run``: an :class:`ObserverRecord` or its JSON): per variant and
    controller the last trial's RMSE over the seeds valid in every trial and the failures."""
    rec = run if isinstance(run, ObserverRecord) else ObserverRecord.from_json(run)
    seeds = rec.config["seeds"]
    lines = []
    for dist, rows in rec.results.items():
        for name, res in rows.items():
            m = res.metrics_last_trial
            mean = m["rmse"]["mean"]
            lines.append(f"  {dist:12s} {name:10s} RMSE(last trial) = {'None' if _missing(mean) else f'{mean:.5f}'}  "
                         f"failed {m['failed']}/{seeds}")
    return "\n".join(lines)


def _loader(name: str, record: type, arrays_type: type, table_fn: Any) -> None:
    """Register how StudyResult.load reads the study saved as ``<name>.json`` back (typed record and arrays)."""
    @register(name)
    def _load(summary: dict[str, Any], arrays: dict[str, np.ndarray]) -> StudyResult:
        try:
            data = arrays_type.from_arrays(arrays) if arrays else None  # --no-npz: the record only
        except (KeyError, TypeError, AttributeError):  # an NPZ of the layout before tree paths (y_cfdl, …): arrays only
            data = None
        return StudyResult(name, summary, arrays, table_fn=table_fn, record=record.from_json(summary), data=data)


# the built-in scenarios of these studies (a scenario of your own is read back untyped)
for _name in ("scenario1", "scenario2", "benchmark"):
    _loader(_name, PaperRecord, PaperArrays, paper_table)
_loader("observer", ObserverRecord, ObserverArrays, observer_table)
