"""Reproducible studies: the paper's §4.1 scenarios and the observer study.

Each study is a frozen configuration (everything that made the result) with ``run()`` returning
arrays and a JSON-able summary, and :func:`write` storing ``<name>.json``, ``<name>.npz`` and
``<name>.png`` in an output directory (schema in the README). Summaries come from
:func:`mfacjax.sim.summarize_metrics` — over valid seeds, with failures counted by status — the
same summary the figures and the CLI use.
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax import __version__
from mfacjax._validate import check_int
from mfacjax.controllers import MFAC, MFACParams, cfdl, ffdl, pfdl
from mfacjax.environment import Environment, noise_std_from_snr
from mfacjax.loops import LostTracking, siso
from mfacjax.metrics import METRIC_DEFINITIONS
from mfacjax.observers import ESO, ieso, linear_eso
from mfacjax.plants import get_plant
from mfacjax.references import paper_reference
from mfacjax.sim import SaveAt, run_trials, save_npz, seed_keys, simulate, summarize_metrics, write_text_atomic

SCENARIOS = ("scenario1", "scenario2", "observer", "mimo")
RECORD_MODES = ("full", "metrics")

# Lost tracking on the paper benchmark (|y*| ≤ 0.8): windowed error RMS above 0.5 for 50 samples.
BENCHMARK_TRACKING = LostTracking(error="e", threshold=0.5, window=50, patience=50)


@dataclasses.dataclass(frozen=True)
class Gains:
    """MFAC gains shared by the schemes of a study (paper §4.1: same λ and ρ for all three).

    Recorded in the results exactly as given (``--gains FILE`` reads the same keys back).
    """

    lam: float = 1.0
    rho: float = 0.6
    mu: float = 1.0
    eta: float = 1.0
    eps: float = 1e-5
    phi_p1: float = 1.0

    def params(self, controller: MFAC, dtype=None) -> MFACParams:
        return controller.params(
            lam=self.lam, rho=self.rho, mu=self.mu, eta=self.eta, eps=self.eps, phi_p1=self.phi_p1, dtype=dtype
        )

    @classmethod
    def from_json(cls, path: str | Path) -> "Gains":
        """Gains from a JSON file: ``{"lam": …, …}``, a study result (its ``config.gains``) or a
        ``mfacjax tune --scenario benchmark`` result (its ``tuned.study_gains``)."""
        data = json.loads(Path(path).read_text())
        if "study_gains" in data.get("tuned", {}):
            data = data["tuned"]["study_gains"]
        elif "config" in data and "gains" in data["config"]:
            data = data["config"]["gains"]
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - fields
        if unknown:
            raise ValueError(f"--gains: unknown gain(s) {sorted(unknown)}; allowed: {sorted(fields)}")
        g = cls(**{k: float(v) for k, v in data.items()})
        g.params(cfdl())  # validate now, by name
        return g


def versions() -> dict[str, str]:
    """Package versions and, when available, the git commit of the source tree."""
    out = {"mfacjax": __version__, "jax": jax.__version__, "numpy": np.__version__, "python": platform.python_version()}
    try:
        here = Path(__file__).resolve().parent
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        if commit.returncode == 0:
            out["git_commit"] = commit.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return out


def _noise(snr_db: float | None, y_ref: np.ndarray) -> tuple[float, dict[str, Any]]:
    """Noise std at ``snr_db`` relative to the mean power of ``y_ref``, and its JSON record."""
    power = float(np.mean(y_ref**2))
    std = 0.0 if snr_db is None else noise_std_from_snr(snr_db, power)
    return std, {"snr_db": snr_db, "signal_power": power, "signal": "mean(y_ref**2)", "noise_std": std}


def _run_record(study, noise: dict[str, Any], **extra) -> dict[str, Any]:
    """The configuration block every study writes: what made the numbers."""
    return {
        "steps": study.steps,
        "seeds": study.seeds,
        "seed": study.seed,
        **extra,
        "gains": dataclasses.asdict(study.gains),
        "noise": noise,
        "y_bound": study.y_bound,
        "lost_tracking": dataclasses.asdict(BENCHMARK_TRACKING) if study.tracking else None,
        "dtype": study.dtype,
        "record": getattr(study, "record", "full"),
        "metric_definitions": METRIC_DEFINITIONS,
        "command": " ".join(sys.argv),
        "versions": versions(),
    }


def _controller_record(controller: MFAC, g: Gains) -> dict[str, Any]:
    L = controller.L
    phi1 = [0.0] * L
    phi1[controller.pivot] = g.phi_p1
    return {
        "name": controller.name, "Ly": controller.Ly, "Lu": controller.Lu, "lambda": g.lam, "rho": [g.rho] * L,
        "mu": g.mu, "eta": g.eta, "epsilon": g.eps, "phi1": phi1,
    }


def _save_for(record: str) -> SaveAt:
    return SaveAt(fn=_bench_traj) if record == "full" else SaveAt(steps=False)


def _bench_traj(o):
    return (o.y, o.u, o.phi, o.y_next)


def _observer_traj(o):
    return (o.y, o.u, o.phi, o.y_next, o.dhat, o.d, o.increment)


def _dtype(name: str):
    if name == "float64" and not jax.config.jax_enable_x64:
        raise ValueError("dtype float64 needs jax_enable_x64 (the CLI's --dtype float64 sets it before any computation)")
    return jnp.dtype(name)


# --------------------------------------------------------------------------- paper §4.1
BENCHMARK_SCHEMES: dict[str, MFAC] = {"cfdl": cfdl(), "pfdl": pfdl(3), "ffdl": ffdl(3, 3)}
LABELS = {"cfdl": "CFDL", "pfdl": "PFDL(3)", "ffdl": "FFDL(3,3)", "eso_ffdl": "ESO-FFDL", "ieso_ffdl": "IESO-FFDL"}


def _check_study(study: Any) -> None:
    """The checks every study shares: seeds ≥ 1, steps ≥ 1, seed ≥ 0, and the record mode if it has one."""
    check_int("seeds", study.seeds, 1)
    check_int("steps", study.steps, 1)
    check_int("seed", study.seed, 0)
    if hasattr(study, "record") and study.record not in RECORD_MODES:
        raise ValueError(f"record must be one of {RECORD_MODES}, got {study.record!r}")


@dataclasses.dataclass(frozen=True)
class BenchmarkStudy:
    """Paper §4.1 (docs/equations.md §6): CFDL, PFDL and FFDL on the nonlinear benchmark.

    scenario 1: no disturbance; scenario 2: white Gaussian measurement noise at ``snr_db``
    relative to the mean power of ``y*`` over the horizon. ``record="metrics"`` keeps per-seed
    metrics and status only (memory independent of the horizon; no trajectories, no figure).
    """

    name: str = "scenario1"
    snr_db: float | None = None
    seeds: int = 5
    seed: int = 0
    steps: int = 700
    plant: str = "paper"
    gains: Gains = Gains()
    y_bound: float = 1e3
    tracking: bool = True
    record: str = "full"
    dtype: str = "float32"

    def __post_init__(self) -> None:
        _check_study(self)

    def run(self, progress=None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        dt = _dtype(self.dtype)
        y_ref = paper_reference(self.steps)
        noise_std, noise = _noise(self.snr_db, y_ref)
        env = Environment("none", noise=self.snr_db is not None)
        keys = seed_keys(self.seed, self.seeds)
        arrays: dict[str, np.ndarray] = {"y_ref": y_ref}
        schemes: dict[str, Any] = {}
        for key, controller in BENCHMARK_SCHEMES.items():
            loop = siso(get_plant(self.plant), controller, None, env, y_bound=self.y_bound, tracking=BENCHMARK_TRACKING if self.tracking else None)
            params = loop.params(self.gains.params(controller, dt), env=env.params(noise_std=noise_std, dtype=dt) if self.snr_db is not None else None)
            r = jax.device_get(simulate(loop, params, keys, loop.inputs(jnp.asarray(y_ref, dt)), save=_save_for(self.record)))
            if r.trajectory is not None:
                y, u, phi, y_next = r.trajectory
                arrays[f"y_{key}"] = np.concatenate([y, y_next[:, -1:]], axis=1)
                arrays[f"u_{key}"] = u
                arrays[f"phi_{key}"] = phi
            arrays[f"pivot_{key}"] = np.asarray(controller.pivot)
            arrays[f"status_{key}"] = np.asarray(r.status)
            arrays[f"k_fail_{key}"] = np.asarray(r.k_fail)
            for m, v in r.metrics.items():
                arrays[f"{m}_{key}"] = np.asarray(v)
            schemes[key] = {"controller": _controller_record(controller, self.gains), "metrics": summarize_metrics(r.metrics, r.status)}
            if progress is not None:
                progress(key)
        summary = {"study": self.name, "config": _run_record(self, noise, plant=self.plant), "schemes": schemes}
        return arrays, summary

    def figure(self, arrays):
        from mfacjax.plotting import plot_benchmark

        noise = "no disturbance" if self.snr_db is None else f"white noise, SNR {self.snr_db:g} dB"
        return plot_benchmark(arrays, tuple(BENCHMARK_SCHEMES), title=f"{self.name}: {noise}", labels=LABELS)


# --------------------------------------------------------------------------- observer study
@dataclasses.dataclass(frozen=True)
class Disturbance:
    kind: str
    amplitude: float = 0.0
    k0: float = 0.0
    period: float = 100.0
    walk_std: float = 0.0


OBSERVER_DISTURBANCES = (
    Disturbance("step", amplitude=0.05, k0=200),
    Disturbance("sine", amplitude=0.05, period=60),
    Disturbance("random_walk", walk_std=0.002),
)


@dataclasses.dataclass(frozen=True)
class ObserverStudy:
    """CFDL, FFDL, ESO-FFDL and IESO-FFDL on the benchmark with output disturbances (§4).

    Every scheme runs ``trials`` repetitions of the same task; only IESO-FFDL learns across them
    (``gamma``); the others' per-trial curves show the trial-to-trial spread of the random parts.
    """

    name: str = "observer"
    seeds: int = 16
    seed: int = 0
    trials: int = 10
    steps: int = 700
    snr_db: float | None = 90.0
    omega0: float = 0.5
    gamma: float = 0.5
    lead: int = 3
    q_window: int = 5
    b0: float = 1.0
    gains: Gains = Gains()
    disturbances: tuple[Disturbance, ...] = OBSERVER_DISTURBANCES
    y_bound: float = 1e3
    tracking: bool = True
    dtype: str = "float32"

    def __post_init__(self) -> None:
        _check_study(self)
        check_int("trials", self.trials, 1)

    def schemes(self) -> dict[str, tuple[MFAC, ESO | None, dict]]:
        return {
            "cfdl": (cfdl(), None, {}),
            "ffdl": (ffdl(3, 3), None, {}),
            "eso_ffdl": (ffdl(3, 3), linear_eso(), {"omega0": self.omega0, "b0": self.b0, "gamma": 0.0}),
            "ieso_ffdl": (ffdl(3, 3), ieso(), {"omega0": self.omega0, "gamma": self.gamma}),
        }

    def run(self, progress=None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        dt = _dtype(self.dtype)
        y_ref = paper_reference(self.steps)
        noise_std, noise = _noise(self.snr_db, y_ref)
        keys = seed_keys(self.seed, self.seeds)
        arrays: dict[str, np.ndarray] = {"y_ref": y_ref}
        results: dict[str, Any] = {}
        for dist in self.disturbances:
            env = Environment(dist.kind, noise=self.snr_db is not None)
            given = {"amplitude": dist.amplitude, "k0": dist.k0, "period": dist.period, "walk_std": dist.walk_std}
            used = {"step": ("amplitude", "k0"), "sine": ("amplitude", "period"), "random_walk": ("walk_std",)}[dist.kind]
            ep = env.params(noise_std=noise_std, dtype=dt, **{k: given[k] for k in used})
            results[dist.kind] = {}
            for key, (controller, observer, op) in self.schemes().items():
                loop = siso(get_plant("paper"), controller, observer, env, y_bound=self.y_bound, tracking=BENCHMARK_TRACKING if self.tracking else None)
                obs_p = None if observer is None else observer.params(dtype=dt, **op)
                params = loop.params(self.gains.params(controller, dt), observer=obs_p, env=ep)
                tr = jax.device_get(
                    run_trials(loop, params, keys, loop.inputs(jnp.asarray(y_ref, dt)), self.trials,
                               learner=loop.learner(lead=self.lead, q_window=self.q_window), save=SaveAt(fn=_observer_traj))
                )
                y, u, phi, y_next, dhat, d, inc = tr.last.trajectory
                tag = f"{dist.kind}_{key}"
                y_full = np.concatenate([y, y_next[:, -1:]], axis=1)
                arrays[f"y_{tag}"] = y_full
                arrays[f"u_{tag}"] = u
                arrays[f"dhat_{tag}"] = dhat
                arrays[f"resid_{tag}"] = y_next - y - inc  # what d̂ estimates: y(k+1) − y(k) − φ̂ᵀΔH(k)
                arrays[f"phi_{tag}"] = phi
                arrays[f"f_ff_{tag}"] = np.asarray(tr.learned[0])
                arrays[f"rmse_trials_{tag}"] = tr.metrics["rmse"]
                arrays[f"status_{tag}"] = tr.status[:, -1]
                arrays[f"k_fail_{tag}"] = tr.k_fail[:, -1]
                arrays[f"status_trials_{tag}"] = tr.status
                arrays[f"d_{dist.kind}"] = d
                ok = np.all(tr.status == 0, axis=1)
                status_any = np.where(ok, 0, np.max(tr.status, axis=1))
                results[dist.kind][key] = {
                    "controller": _controller_record(controller, self.gains),
                    "observer": None if observer is None else {"model": observer.model, "gains": observer.gains, "limiter": observer.limiter, **op},
                    "metrics_last_trial": summarize_metrics({n: v[:, -1] for n, v in tr.metrics.items()}, status_any),
                    "metrics_first_trial": summarize_metrics({n: v[:, 0] for n, v in tr.metrics.items()}, status_any),
                    "rmse_per_trial_mean": np.mean(tr.metrics["rmse"][ok], axis=0).tolist() if ok.any() else None,
                    "rmse_per_trial_std": np.std(tr.metrics["rmse"][ok], axis=0).tolist() if ok.any() else None,
                }
                if progress is not None:
                    progress(tag)
        summary = {
            "study": self.name,
            "config": _run_record(
                self, noise, plant="paper", trials=self.trials,
                learning={"gamma": self.gamma, "lead": self.lead, "q_window": self.q_window, "omega0": self.omega0, "b0": self.b0},
                disturbances=[dataclasses.asdict(d) for d in self.disturbances],
            ),
            "results": results,
        }
        return arrays, summary

    def figure(self, arrays):
        from mfacjax.plotting import plot_observer

        return plot_observer(
            arrays,
            [d.kind for d in self.disturbances],
            tuple(self.schemes()),
            labels=LABELS,
            title=f"Observer study: last of {self.trials} trials, {self.seeds} seeds",
        )


def make_study(name: str, **overrides: Any):
    """Study configuration by CLI name; ``overrides`` (``None`` values ignored) replace fields."""
    over = {k: v for k, v in overrides.items() if v is not None}
    if name == "scenario1":
        return BenchmarkStudy(name="scenario1", snr_db=None, **over)
    if name == "scenario2":
        return BenchmarkStudy(name="scenario2", snr_db=90.0, **over)
    if name == "observer":
        return ObserverStudy(**over)
    if name == "mimo":
        return MimoStudy(**over)
    raise ValueError(f"scenario must be one of {SCENARIOS}, got {name!r}")


def jsonable(x: Any) -> Any:
    """JSON-safe copy: NumPy scalars/arrays as Python numbers/lists; non-finite floats as ``None``
    (documented encoding: ``null`` stands for NaN or ±inf, e.g. an unlimited ``u_max``)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def write(study, out_dir: str | Path, *, plot: bool = True, npz: bool = True, progress=None) -> tuple[dict[str, Path], dict[str, Any]]:
    """Run ``study`` and write ``<name>.json`` (+ ``.npz``, ``.png``) into ``out_dir`` atomically.

    Returns the paths written and the summary (the same dict that went into the JSON)."""
    from mfacjax.plotting import save

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    arrays, summary = study.run(progress=progress)
    paths = {"json": out / f"{study.name}.json"}
    write_text_atomic(paths["json"], json.dumps(jsonable(summary), indent=2, allow_nan=False))
    if npz:
        paths["npz"] = save_npz(out / f"{study.name}.npz", arrays)
    if plot and getattr(study, "record", "full") == "full":
        paths["png"] = out / f"{study.name}.png"
        save(study.figure(arrays), paths["png"])
    return paths, summary


# --------------------------------------------------------------------------- MIMO study
def _mimo_schemes():
    from mfacjax.controllers import MIMOMFAC

    return {"cfdl": MIMOMFAC(2, 0, 1), "pfdl": MIMOMFAC(2, 0, 2), "ffdl": MIMOMFAC(2, 1, 1)}


#: The source's MIMO gains (docs/mimo.md), recorded exactly as given; Φ̂(1) is ``Phi_p1`` in the
#: pivot block and 0 elsewhere.
MIMO_GAINS = {"lam": 0.01, "rho": 0.5, "mu": 1.0, "eta": 0.5, "b1": 0.3, "b2": 1.3, "alpha": 1.5, "Phi_p1": [[1.5, 0.1], [0.1, 1.5]]}

#: Display names of the MIMO study's schemes (MIMO forms and their decentralised SISO twins).
MIMO_LABELS = {"cfdl": "MIMO-CFDL", "pfdl": "MIMO-PFDL(2)", "ffdl": "MIMO-FFDL(1,1)"}


def _mimo_traj(o):
    return (o.y, o.u, o.Phi, o.y_next)


def _dec_traj(o):
    return (o.y, o.y_next, {n: c.u for n, c in o.channel.items()})


def _per_output(summary: dict[str, Any], names: tuple[str, ...]) -> dict[str, Any]:
    """``summarize_metrics`` of ``y1_rmse, …`` regrouped as ``{"y1": {"rmse": …}, …}`` (the
    failure counts stay at the top: a run fails as a whole)."""
    out: dict[str, Any] = {n: {} for n in names}
    rest: dict[str, Any] = {}
    for key, v in summary.items():
        head, _, metric = key.partition("_")
        if head in out and metric:
            out[head][metric] = v
        else:
            rest[key] = v
    return {**out, **rest}


@dataclasses.dataclass(frozen=True)
class MimoStudy:
    """MIMO MFAC (CFDL, PFDL(2), FFDL(1,1); docs/mimo.md) on the coupled 2 × 2 benchmark
    :class:`~mfacjax.plants.mimo.HouCoupled2x2` with the source's references and gains, and the
    decentralised SISO MFAC baseline of the same form (one loop per output/input pair, same λ, ρ,
    μ, η, φ̂_p(1) = Φ̂_p(1)_ii) run on the same seeds.

    ``noise_std`` is the measurement noise σ per output (0: noise-free, the default; the seeds
    are then identical). MIMO and decentralised runs with the same seed see the same noise
    (both draw ``rng.normals(rng.stream(key), k, 2)``). ``record="metrics"`` keeps per-seed metrics
    and status only (no trajectories, no figure).
    """

    name: str = "mimo"
    seeds: int = 5
    seed: int = 0
    steps: int = 800
    noise_std: float = 0.0
    decentralized: bool = True
    y_bound: float = 1e3
    record: str = "full"
    dtype: str = "float32"

    def __post_init__(self) -> None:
        _check_study(self)
        if not (math.isfinite(self.noise_std) and self.noise_std >= 0.0):
            raise ValueError(f"noise_std must be a finite number >= 0, got {self.noise_std!r}")

    @staticmethod
    def siso_gains(g: dict[str, Any]) -> dict[str, float]:
        """The decentralised loops' SISO gains from the MIMO gains: λ, ρ, μ, η and φ̂_p(1) = the
        mean diagonal of Φ̂_p(1) (1.5 for the source's gains); ε = 1e-5 (the SISO default)."""
        return {"lam": g["lam"], "rho": g["rho"], "mu": g["mu"], "eta": g["eta"], "eps": 1e-5, "phi_p1": float(np.mean(np.diag(g["Phi_p1"])))}

    def run(self, progress=None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        from mfacjax.loops import decentralized_mimo, mimo
        from mfacjax.plants import HouCoupled2x2, mimo_reference

        dt = _dtype(self.dtype)
        plant = HouCoupled2x2()
        y_ref = mimo_reference(self.steps)
        keys = seed_keys(self.seed, self.seeds)
        save = self.record == "full"
        noisy = self.noise_std > 0.0
        arrays: dict[str, np.ndarray] = {"y_ref": y_ref}
        schemes: dict[str, Any] = {}
        dec: dict[str, Any] = {}
        siso_of = {"cfdl": cfdl(), "pfdl": pfdl(2), "ffdl": ffdl(1, 1)}
        for key, ctrl in _mimo_schemes().items():
            loop = mimo(plant, ctrl, noise=noisy, y_bound=self.y_bound)
            cp = ctrl.params(**MIMO_GAINS, dtype=dt)
            Phi1 = np.zeros((ctrl.m, ctrl.m * ctrl.L))
            Phi1[:, ctrl.pivot : ctrl.pivot + ctrl.m] = MIMO_GAINS["Phi_p1"]
            params = loop.params(cp, noise_std=self.noise_std, dtype=dt)
            r = jax.device_get(simulate(loop, params, keys, loop.inputs(jnp.asarray(y_ref, dt)),
                                        save=SaveAt(fn=_mimo_traj) if save else SaveAt(steps=False)))
            if r.trajectory is not None:
                y, u, Phi, y_next = r.trajectory
                arrays[f"y_{key}"] = np.concatenate([y, y_next[:, -1:]], axis=1)
                arrays[f"u_{key}"] = u
                arrays[f"phi_{key}"] = Phi
            arrays[f"pivot_{key}"] = np.asarray(ctrl.pivot)
            for gname in ("b1", "b2", "alpha"):
                arrays[f"{gname}_{key}"] = np.asarray(getattr(cp, gname))
            arrays[f"status_{key}"] = np.asarray(r.status)
            arrays[f"k_fail_{key}"] = np.asarray(r.k_fail)
            for mname, v in r.metrics.items():
                arrays[f"{mname}_{key}"] = np.asarray(v)
            rec = {
                "name": ctrl.name, "m": ctrl.m, "Ly": ctrl.Ly, "Lu": ctrl.Lu, "lambda": MIMO_GAINS["lam"],
                "rho": [MIMO_GAINS["rho"]] * ctrl.L, "mu": MIMO_GAINS["mu"], "eta": MIMO_GAINS["eta"], "b1": MIMO_GAINS["b1"],
                "b2": MIMO_GAINS["b2"], "alpha": MIMO_GAINS["alpha"], "Phi1": Phi1.tolist(),
                "u_min": np.asarray(cp.limits.u_min).tolist(), "u_max": np.asarray(cp.limits.u_max).tolist(),
                "du_max": np.asarray(cp.limits.du_max).tolist(),
            }
            schemes[key] = {"controller": rec, "metrics": _per_output(summarize_metrics(r.metrics, r.status), loop.names)}
            if progress is not None:
                progress(key)
            if not self.decentralized:
                continue
            sc = siso_of[key]
            g = self.siso_gains(MIMO_GAINS)
            dloop = decentralized_mimo(plant, sc, y_bound=self.y_bound)
            chp = dloop.loop.loop.channels[0][1].params(sc.params(**g, dtype=dt))
            dparams = dloop.params(dtype=dt, noise_std={n: self.noise_std for n in loop.names}, **{n: chp for n in loop.names})
            dr = jax.device_get(simulate(
                dloop, dparams, keys, dloop.inputs({n: jnp.asarray(y_ref[:, i], dt) for i, n in enumerate(loop.names)}),
                save=SaveAt(fn=_dec_traj) if save else SaveAt(steps=False),
            ))
            if dr.trajectory is not None:
                yd, ynd, ud = dr.trajectory
                names = loop.names
                arrays[f"y_siso_{key}"] = np.concatenate(
                    [np.stack([yd[n] for n in names], -1), np.stack([ynd[n] for n in names], -1)[:, -1:]], axis=1)
                arrays[f"u_siso_{key}"] = np.stack([ud[n] for n in names], -1)
            arrays[f"status_siso_{key}"] = np.asarray(dr.status)
            for mname, v in dr.metrics.items():
                arrays[f"{mname}_siso_{key}"] = np.asarray(v)
            dec[key] = {
                "controller": {"name": sc.name, "Ly": sc.Ly, "Lu": sc.Lu, "per_channel": True, "lambda": g["lam"],
                               "rho": [g["rho"]] * sc.L, "mu": g["mu"], "eta": g["eta"], "epsilon": g["eps"],
                               "phi_p1": g["phi_p1"]},
                "metrics": _per_output(summarize_metrics(dr.metrics, dr.status), loop.names),
            }
            if progress is not None:
                progress(f"siso_{key}")
        summary = {
            "study": self.name,
            "config": {
                "plant": {"name": plant.name, "m": plant.m, "source": plant.source,
                          "params": {k: float(v) for k, v in plant.params()._asdict().items()},
                          "reference": "y1*(k) = 2 sin(k/50) + 5 cos(k/20), y2*(k) = 5 sin(k/50) + 2 cos(k/20)"},
                "steps": self.steps, "seeds": self.seeds, "seed": self.seed,
                "noise": {"std": self.noise_std, "kind": "white Gaussian measurement noise per output, mfacjax.rng.normal(stream(key), k, i, m)"},
                "y_bound": self.y_bound, "dtype": self.dtype, "record": self.record,
                "metric_definitions": METRIC_DEFINITIONS, "command": " ".join(sys.argv), "versions": versions(),
            },
            "schemes": schemes,
        }
        if self.decentralized:
            summary["decentralized"] = dec
        return arrays, summary

    def figure(self, arrays):
        from mfacjax.plotting import plot_mimo

        noise = "noise-free" if self.noise_std == 0 else f"measurement noise σ = {self.noise_std:g}"
        return plot_mimo(arrays, tuple(_mimo_schemes()), labels=MIMO_LABELS,
                         title=f"MIMO MFAC on the coupled 2×2 benchmark (HouCoupled2x2), {noise}")
