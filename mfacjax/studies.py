"""Reproducible studies: the paper's §4.1 scenarios and the observer study.

Each study is a frozen configuration (everything that made the result) plus a ``run`` that returns
arrays and a JSON-able summary, and :func:`write` that stores ``<name>.json``, ``<name>.npz`` and
``<name>.png`` in an output directory (schema in the README).
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax import __version__
from mfacjax._validate import check_int
from mfacjax.controllers import MFAC, MFACParams, cfdl, ffdl, pfdl
from mfacjax.environment import Environment, noise_std_from_snr
from mfacjax.observers import ESO, ieso, linear_eso
from mfacjax.plants import get_plant
from mfacjax.references import paper_reference
from mfacjax.sim import ClosedLoop, run_trials, seed_keys, simulate

SCENARIOS = ("scenario1", "scenario2", "observer")


@dataclasses.dataclass(frozen=True)
class Gains:
    """MFAC gains shared by the schemes of a study (paper §4.1: same λ and ρ for all three)."""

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


def _versions() -> dict[str, str]:
    return {"mfacjax": __version__, "jax": jax.__version__, "numpy": np.__version__, "python": platform.python_version()}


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
        "noise": noise,
        "y_bound": study.y_bound,
        "dtype": str(jnp.asarray(0.0).dtype),
        "versions": _versions(),
    }


def _controller_record(controller: MFAC, p: MFACParams) -> dict[str, Any]:
    return {
        "name": controller.name,
        "Ly": controller.Ly,
        "Lu": controller.Lu,
        "lambda": float(p.lam),
        "rho": np.asarray(p.rho).tolist(),
        "mu": float(p.pg.mu),
        "eta": float(p.pg.eta),
        "epsilon": float(p.pg.eps),
        "phi1": np.asarray(p.pg.phi1).tolist(),
        "u_min": float(p.u_min),
        "u_max": float(p.u_max),
        "du_max": float(p.du_max),
    }


def _stats(values: np.ndarray, valid: np.ndarray) -> dict[str, float | None]:
    """Mean/std over seeds that did not diverge (None when every seed diverged)."""
    v = np.asarray(values)[np.asarray(valid)]
    if v.size == 0:
        return {"mean": None, "std": None}
    return {"mean": float(v.mean()), "std": float(v.std())}


def _metric_summary(metrics: dict, diverged: np.ndarray) -> dict[str, Any]:
    ok = ~np.asarray(diverged)
    out = {name: _stats(np.asarray(v), ok) for name, v in metrics.items()}
    out["diverged"] = int(np.sum(~ok))
    return out


# --------------------------------------------------------------------------- paper §4.1
BENCHMARK_SCHEMES: dict[str, MFAC] = {"cfdl": cfdl(), "pfdl": pfdl(3), "ffdl": ffdl(3, 3)}


@dataclasses.dataclass(frozen=True)
class BenchmarkStudy:
    """Paper §4.1 (SPEC §6): CFDL, PFDL and FFDL on the nonlinear benchmark.

    scenario 1: no disturbance; scenario 2: white Gaussian measurement noise at ``snr_db``
    relative to the mean power of ``y*`` over the horizon.
    """

    name: str = "scenario1"
    snr_db: float | None = None
    seeds: int = 5
    seed: int = 0
    steps: int = 700
    plant: str = "paper"
    gains: Gains = Gains()
    y_bound: float = 1e3

    def __post_init__(self) -> None:
        check_int("seeds", self.seeds, 1)
        check_int("steps", self.steps, 1)
        check_int("seed", self.seed, 0)

    def run(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        y_ref = paper_reference(self.steps)
        noise_std, noise = _noise(self.snr_db, y_ref)
        env = Environment("none", noise=self.snr_db is not None)
        keys = seed_keys(self.seed, self.seeds)
        arrays: dict[str, np.ndarray] = {"y_ref": y_ref}
        schemes: dict[str, Any] = {}
        for key, controller in BENCHMARK_SCHEMES.items():
            loop = ClosedLoop(get_plant(self.plant), controller, None, env)
            cp = self.gains.params(controller)
            params = loop.params(cp, env=env.params(noise_std=noise_std), y_bound=self.y_bound)
            r = jax.device_get(simulate(loop, params, keys, jnp.asarray(y_ref)))
            arrays[f"y_{key}"] = np.concatenate([r.traj.y, r.y_final[:, None]], axis=1)
            arrays[f"u_{key}"] = r.traj.u
            arrays[f"phi_{key}"] = r.traj.phi
            arrays[f"pivot_{key}"] = np.asarray(controller.pivot)
            arrays[f"diverged_{key}"] = r.diverged
            schemes[key] = {"controller": _controller_record(controller, cp), "metrics": _metric_summary(r.metrics, r.diverged)}
        summary = {
            "study": self.name,
            "config": _run_record(self, noise, plant=self.plant),
            "schemes": schemes,
        }
        return arrays, summary

    def figure(self, arrays):
        from mfacjax.plotting import plot_benchmark

        noise = "no disturbance" if self.snr_db is None else f"white noise, SNR {self.snr_db:g} dB"
        return plot_benchmark(arrays, tuple(BENCHMARK_SCHEMES), title=f"{self.name}: {noise}", labels={"cfdl": "CFDL", "pfdl": "PFDL(3)", "ffdl": "FFDL(3,3)"})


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
    """CFDL, FFDL, ESO-FFDL and IESO-FFDL on the benchmark with output disturbances (SPEC §4).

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

    def __post_init__(self) -> None:
        check_int("seeds", self.seeds, 1)
        check_int("trials", self.trials, 1)
        check_int("steps", self.steps, 1)

    def schemes(self) -> dict[str, tuple[MFAC, ESO | None, dict]]:
        return {
            "cfdl": (cfdl(), None, {}),
            "ffdl": (ffdl(3, 3), None, {}),
            "eso_ffdl": (ffdl(3, 3), linear_eso(), {"omega0": self.omega0, "b0": self.b0, "gamma": 0.0}),
            "ieso_ffdl": (ffdl(3, 3), ieso(), {"omega0": self.omega0, "gamma": self.gamma}),
        }

    def run(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        y_ref = paper_reference(self.steps)
        noise_std, noise = _noise(self.snr_db, y_ref)
        keys = seed_keys(self.seed, self.seeds)
        arrays: dict[str, np.ndarray] = {"y_ref": y_ref}
        results: dict[str, Any] = {}
        for dist in self.disturbances:
            env = Environment(dist.kind, noise=self.snr_db is not None)
            ep = env.params(noise_std=noise_std, amplitude=dist.amplitude, k0=dist.k0, period=dist.period, walk_std=dist.walk_std)
            results[dist.kind] = {}
            for key, (controller, observer, op) in self.schemes().items():
                loop = ClosedLoop(get_plant("paper"), controller, observer, env)
                cp = self.gains.params(controller)
                obs_p = None if observer is None else observer.params(**op)
                params = loop.params(cp, observer=obs_p, env=ep, y_bound=self.y_bound)
                tr = jax.device_get(
                    run_trials(loop, params, keys, jnp.asarray(y_ref), self.trials, lead=self.lead, q_window=self.q_window)
                )
                last = tr.last
                tag = f"{dist.kind}_{key}"
                arrays[f"y_{tag}"] = np.concatenate([last.traj.y, last.y_final[:, None]], axis=1)
                arrays[f"u_{tag}"] = last.traj.u
                arrays[f"dhat_{tag}"] = last.traj.dhat
                arrays[f"phi_{tag}"] = last.traj.phi
                arrays[f"f_ff_{tag}"] = tr.f_ff
                arrays[f"rmse_trials_{tag}"] = tr.metrics["rmse"]
                arrays[f"diverged_{tag}"] = tr.diverged
                arrays[f"d_{dist.kind}"] = last.traj.d
                ok = ~tr.diverged.any(axis=1)
                results[dist.kind][key] = {
                    "controller": _controller_record(controller, cp),
                    "observer": None if observer is None else {"model": observer.model, "gains": observer.gains, "limiter": observer.limiter, **{k: float(v) for k, v in obs_p._asdict().items()}},
                    "metrics_last_trial": _metric_summary({n: v[:, -1] for n, v in tr.metrics.items()}, ~ok),
                    "metrics_first_trial": _metric_summary({n: v[:, 0] for n, v in tr.metrics.items()}, ~ok),
                    "rmse_per_trial_mean": np.mean(tr.metrics["rmse"][ok], axis=0).tolist() if ok.any() else None,
                    "rmse_per_trial_std": np.std(tr.metrics["rmse"][ok], axis=0).tolist() if ok.any() else None,
                }
        summary = {
            "study": self.name,
            "config": _run_record(
                self,
                noise,
                plant="paper",
                trials=self.trials,
                learning={"gamma": self.gamma, "lead": self.lead, "q_window": self.q_window},
                disturbances=[dataclasses.asdict(d) for d in self.disturbances],
            ),
            "results": results,
        }
        return arrays, summary

    def figure(self, arrays):
        from mfacjax.plotting import plot_observer

        labels = {"cfdl": "CFDL", "ffdl": "FFDL(3,3)", "eso_ffdl": "ESO-FFDL", "ieso_ffdl": "IESO-FFDL"}
        return plot_observer(
            arrays,
            [d.kind for d in self.disturbances],
            tuple(self.schemes()),
            labels=labels,
            title=f"Observer study: last of {self.trials} trials, {self.seeds} seeds",
        )


def make_study(name: str, *, seeds: int | None = None, steps: int | None = None, trials: int | None = None):
    """Study configuration by CLI name, with optional overrides."""
    over = {k: v for k, v in {"seeds": seeds, "steps": steps}.items() if v is not None}
    if name == "scenario1":
        return BenchmarkStudy(name="scenario1", snr_db=None, **over)
    if name == "scenario2":
        return BenchmarkStudy(name="scenario2", snr_db=90.0, **over)
    if name == "observer":
        if trials is not None:
            over["trials"] = trials
        return ObserverStudy(**over)
    raise ValueError(f"scenario must be one of {SCENARIOS}, got {name!r}")


def _jsonable(x):
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


def write(study, out_dir: str | Path) -> dict[str, Path]:
    """Run ``study`` and write ``<name>.json``, ``<name>.npz``, ``<name>.png`` into ``out_dir``."""
    from mfacjax.plotting import save

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    arrays, summary = study.run()
    paths = {"json": out / f"{study.name}.json", "npz": out / f"{study.name}.npz", "png": out / f"{study.name}.png"}
    paths["json"].write_text(json.dumps(_jsonable(summary), indent=2, allow_nan=False))
    np.savez_compressed(paths["npz"], **arrays)
    save(study.figure(arrays), paths["png"])
    return paths
