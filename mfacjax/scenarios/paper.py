"""The paper's nonlinear benchmark (docs/equations.md §6) as scenarios: ``scenario1`` (no
disturbance), ``scenario2`` (white measurement noise at 90 dB), ``observer`` (output
disturbances: step, sine, random walk; trials) and ``benchmark`` (scenario 2 for Monte Carlo, with
the tuning study's sine-disturbance variant and defaults).

Every benchmark loop is the one construction :func:`benchmark_setup`:
``siso(PaperBenchmark(), controller, observer, env, y_bound, tracking)`` with
``y*(k)`` of :func:`mfacjax.references.paper_reference` and the noise σ of
``SNR = 10 log10(mean(y*²) / σ²)`` over the horizon.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp
import numpy as np

from mfacjax.controllers import MFAC, cfdl, ffdl, pfdl
from mfacjax.environment import Environment, noise_std_from_snr
from mfacjax.loops import LostTracking, siso
from mfacjax.observers import cfdl_model_eso, ieso
from mfacjax.plants import PaperBenchmark
from mfacjax.references import paper_reference
from mfacjax.scenarios import register
from mfacjax.metrics import METRIC_DEFINITIONS
from mfacjax.scenarios.base import ControllerSpec, MetricSpec, Scenario, TuningDefaults, WorstCaseSpace
from mfacjax.scenarios.options import SisoOptions, TrialsOptions, options_of

#: Lost tracking on the paper benchmark (|y*| ≤ 0.8): windowed error RMS above 0.5 for 50 samples.
BENCHMARK_TRACKING = LostTracking(error="e", threshold=0.5, window=50, patience=50)


@dataclasses.dataclass(frozen=True)
class Gains:
    """MFAC gains shared by the schemes of a benchmark study (paper §4.1: same λ and ρ for all):
    λ > 0, ρ ∈ (0, 1] (every element), μ > 0, η ∈ (0, 1], ε > 0, φ̂_p(1) ≠ 0."""

    lam: float = 1.0
    rho: float = 0.6
    mu: float = 1.0
    eta: float = 1.0
    eps: float = 1e-5
    phi_p1: float = 1.0

    def params(self, controller: MFAC, dtype=None):
        return controller.params(
            lam=self.lam, rho=self.rho, mu=self.mu, eta=self.eta, eps=self.eps, phi_p1=self.phi_p1, dtype=dtype
        )


#: short names of the benchmark gains ↔ their dotted paths in a SISO loop's params tree
GAIN_PATHS = (
    ("lam", "controller.lam"),
    ("rho", "controller.rho.*"),
    ("mu", "controller.pg.mu"),
    ("eta", "controller.pg.eta"),
    ("eps", "controller.pg.eps"),
)

#: the benchmark loops' metrics, as the loop names them (e = y* − y; T = 1)
METRICS = tuple(MetricSpec(k, k, 1.0, u, METRIC_DEFINITIONS[k]) for k, u in (
    ("rmse", "units of y"), ("iae", "units of y · steps"), ("ise", "units of y² · steps"), ("max_abs_e", "units of y"),
    ("effort", "units of u")))

#: every benchmark scenario has the same SISO params layout: gains files apply across them
FAMILY = "paper-benchmark"

#: the observer study's disturbances (variant name → environment parameters)
OBSERVER_DISTURBANCES = {
    "step": {"amplitude": 0.05, "k0": 200.0},
    "sine": {"amplitude": 0.05, "period": 60.0},
    "random_walk": {"walk_std": 0.002},
}
#: the tuning study's disturbance on the benchmark (variant ``sine`` of scenario ``benchmark``)
TUNING_SINE = {"amplitude": 0.05, "period": 60.0}


def noise_record(snr_db: float | None, y_ref: np.ndarray) -> tuple[float, dict[str, Any]]:
    """Noise σ at ``snr_db`` relative to the mean power of ``y_ref``, and its JSON record."""
    power = float(np.mean(np.asarray(y_ref) ** 2))
    std = 0.0 if snr_db is None else noise_std_from_snr(snr_db, power)
    return std, {"snr_db": snr_db, "signal_power": power, "signal": "mean(y_ref**2)", "noise_std": std}


def benchmark_setup(controller: MFAC, observer: Any, sc: Scenario, dt: Any, variant: str | None, steps: int,
                    observer_gains: dict[str, float] | None = None) -> tuple[Any, Any]:
    """The one construction of a benchmark loop: ``(loop, params)`` with the scenario's options
    (``snr_db``, ``gains``, ``y_bound``, ``tracking``, ``disturbances``)."""
    opt = options_of(sc, SisoOptions)
    snr_db = opt.snr_db
    dist = dict(opt.disturbances).get(variant, {}) if variant is not None else {}
    kind = variant if variant in ("step", "sine", "random_walk") else "none"
    env = Environment(kind, noise=snr_db is not None)
    loop = siso(PaperBenchmark(), controller, observer, env, y_bound=opt.y_bound,
                tracking=BENCHMARK_TRACKING if opt.tracking else None)
    std, _ = noise_record(snr_db, paper_reference(steps))
    env_p = env.params(noise_std=std, dtype=dt, **dist) if (snr_db is not None or dist) else None
    obs_p = None if observer is None else observer.params(dtype=dt, **(observer_gains or {}))
    gains = opt.gains if opt.gains is not None else Gains()
    return loop, loop.params(gains.params(controller, dt), observer=obs_p, env=env_p)


def _inputs(loop: Any, steps: int, dt: Any, variant: str | None) -> Any:
    return loop.inputs(jnp.asarray(paper_reference(steps), dt))


def _mfac(name: str, label: str, make, color: str, ls: str = "-") -> ControllerSpec:
    def build(sc: Scenario, dt: Any, variant: str | None, steps: int):
        return benchmark_setup(make(), None, sc, dt, variant, steps)

    return ControllerSpec(name, label, build, color=color, ls=ls, description=f"{label}-MFAC, no observer")


def _observed(name: str, label: str, observer_make, gains_of, color: str, ls: str) -> ControllerSpec:
    def build(sc: Scenario, dt: Any, variant: str | None, steps: int):
        return benchmark_setup(ffdl(3, 3), observer_make(), sc, dt, variant, steps, observer_gains=gains_of(sc))

    return ControllerSpec(
        name, label, build, color=color, ls=ls, description=f"FFDL(3,3)-MFAC with {label.rsplit('-FFDL', 1)[0]}"
    )


def _observer_gains(sc: Scenario, *, learn: bool) -> dict[str, float]:
    """The observer's gains from the scenario's :class:`TrialsOptions`: the CFDL-model ESO
    (ω0, b0, no learning) or the IESO (ω0 and its learning gain γ)."""
    o = options_of(sc, TrialsOptions)
    return {"omega0": o.omega0, "gamma": o.gamma} if learn else {"omega0": o.omega0, "b0": o.b0, "gamma": 0.0}


CFDL = _mfac("cfdl", "CFDL", cfdl, "#1f77b4")
PFDL = _mfac("pfdl", "PFDL(3)", lambda: pfdl(3), "#ff7f0e")
FFDL = _mfac("ffdl", "FFDL(3,3)", lambda: ffdl(3, 3), "#2ca02c")
ESO_FFDL = _observed("eso_ffdl", "CFDL-model-ESO-FFDL", cfdl_model_eso,
                     lambda sc: _observer_gains(sc, learn=False), "#9467bd", "--")
IESO_FFDL = _observed("ieso_ffdl", "IESO-FFDL", ieso,
                      lambda sc: _observer_gains(sc, learn=True), "#d62728", "-")


def _common(snr_db: float | None, gains: Gains | None, y_bound: float, tracking: bool) -> dict[str, Any]:
    """The :class:`SisoOptions` fields every benchmark scenario sets."""
    return dict(snr_db=snr_db, gains=gains or Gains(), y_bound=y_bound, tracking=tracking)


def _record(snr_db: float | None) -> tuple[tuple[str, Any], ...]:
    return (
        ("plant", "paper"),
        ("reference", "paper_reference: y*(k) of docs/equations.md §6"),
        (
            "noise",
            "white Gaussian measurement noise at SNR snr_db w.r.t. mean(y*^2) over the horizon"
            if snr_db is not None
            else None,
        ),
    )


def _check_env(params: Any, kinds: tuple[str, ...] = ("none",)) -> None:
    """An environment parameter must act in this loop (a disturbance amplitude with no disturbance
    is refused, by name): the environment of one of the scenario's disturbance ``kinds``
    validates the whole set (the first refusal is raised when none accepts it)."""
    env = getattr(params, "env", None)
    if env is None or not hasattr(env, "_fields"):
        return
    kw = {f: float(np.asarray(getattr(env, f)).reshape(-1)[-1]) for f in env._fields}
    first = None
    for kind in kinds:
        try:
            Environment(kind, noise=True).params(**kw)
            return
        except ValueError as exc:
            first = first or exc
    raise first


def _check_observer_env(params: Any) -> None:
    """:func:`_check_env` over the observer study's disturbances (each variant has one)."""
    _check_env(params, tuple(OBSERVER_DISTURBANCES))


def _paper(name: str, description: str, snr_db: float | None, *, steps: int = 700, gains: Gains | None = None,
           y_bound: float = 1e3, tracking: bool = True) -> Scenario:
    return Scenario(
        name=name,
        description=description,
        controllers=(CFDL, PFDL, FFDL),
        inputs=_inputs,
        steps=steps,
        main_metric="rmse",
        study="siso",
        check=_check_env,
        metrics=METRICS,
        options=SisoOptions(**_common(snr_db, gains, y_bound, tracking)),
        record=_record(snr_db),
        reference=paper_reference,
        family=FAMILY,
    )


def scenario1(**kw: Any) -> Scenario:
    """Paper §4.1 scenario 1: CFDL, PFDL(3), FFDL(3,3) on the benchmark, no disturbance."""
    return _paper("scenario1", "paper benchmark, no disturbance", None, **kw)


def scenario2(*, snr_db: float = 90.0, **kw: Any) -> Scenario:
    """Paper §4.1 scenario 2: white measurement noise at ``snr_db`` (default 90 dB)."""
    return _paper("scenario2", f"paper benchmark, white measurement noise at {snr_db:g} dB SNR", snr_db, **kw)


def observer(*, snr_db: float | None = 90.0, steps: int = 700, gains: Gains | None = None, omega0: float = 0.5,
             gamma: float = 0.5, b0: float = 1.0, lead: int = 3, q_window: int = 5, trials: int = 10,
             y_bound: float = 1e3, tracking: bool = True) -> Scenario:
    """CFDL, FFDL, ESO-FFDL and IESO-FFDL under output disturbances (variants ``step``,
    ``sine``, ``random_walk``), repeated trials; only IESO-FFDL learns across them (γ)."""
    return Scenario(
        name="observer",
        description="paper benchmark with output disturbances, repeated trials",
        controllers=(CFDL, FFDL, ESO_FFDL, IESO_FFDL),
        inputs=_inputs,
        steps=steps,
        main_metric="rmse",
        study="trials",
        metrics=METRICS,
        variants=tuple(OBSERVER_DISTURBANCES),
        check=_check_observer_env,
        reference=paper_reference,
        options=TrialsOptions(
            **_common(snr_db, gains, y_bound, tracking),
            omega0=omega0,
            gamma=gamma,
            b0=b0,
            lead=lead,
            q_window=q_window,
            trials=trials,
            disturbances=tuple(OBSERVER_DISTURBANCES.items()),
        ),
        record=_record(snr_db),
        family=FAMILY,
    )


def _harsh_benchmark(params: Any, dt: Any) -> Any:
    """The tuning study's harsher environment: noise at 80 dB, sine disturbance 0.1."""
    power = float(np.mean(paper_reference(700) ** 2))
    env = Environment("sine", noise=True)
    return params._replace(
        env=env.params(noise_std=noise_std_from_snr(80.0, power), amplitude=0.1, period=60.0, dtype=dt)
    )


def benchmark(*, snr_db: float = 90.0, steps: int = 700, gains: Gains | None = None) -> Scenario:
    """The benchmark of ``mfacjax montecarlo`` and ``mfacjax tune``: scenario 2 (noise at
    ``snr_db``), controllers CFDL, PFDL(3), FFDL(3,3) (default FFDL); variant ``sine`` adds the
    tuning study's output disturbance (0.05, period 60 steps). Tuning defaults: λ, ρ (shared), μ,
    η of FFDL(3,3); cost ISE + 0.01 effort; plants perturbed per seed (a_bias, a_amp, σ 0.05)."""
    tuning = TuningDefaults(
        gains=("controller.lam", "controller.rho.*", "controller.pg.mu", "controller.pg.eta"),
        terms=(("ise", 1.0), ("effort", 0.01)),
        steps=50,
        seeds=32,
        horizon=700,
        test_seeds=256,
        lr=0.3,
        grad_mode="forward",
        fail_cost=1.0,
        perturbation=(("plant.a_bias", 0.05), ("plant.a_amp", 0.05)),
        harsh_perturbation=(("plant.a_bias", 0.15), ("plant.a_amp", 0.15)),
        robust_perturbation=(
            ("plant.a_bias", 0.15),
            ("plant.a_amp", 0.15),
            ("env.amplitude", 0.5),
            ("env.noise_std", 1.0),
        ),
        variant="sine",
        controller="ffdl",
        aliases=tuple((p, a) for a, p in GAIN_PATHS),
        budget_s=30.0,
        validation_seeds=64,
        restarts=4,
    )
    return Scenario(
        name="benchmark", description=f"paper benchmark, white measurement noise at {snr_db:g} dB SNR",
        controllers=(CFDL, PFDL, FFDL), inputs=_inputs, steps=steps, main_metric="rmse", study="siso", metrics=METRICS,
        default_controllers=("ffdl",), variants=("none", "sine"), check=_check_env,
        options=SisoOptions(**_common(snr_db, gains, 1e3, True), disturbances=(("sine", TUNING_SINE),)),
        record=_record(snr_db), reference=paper_reference, tuning=tuning, harsh=_harsh_benchmark,
        worst_case=WorstCaseSpace("input", metric="rmse", steps=40, energy=1.0), family=FAMILY,
    )


register("scenario1", scenario1)
register("scenario2", scenario2)
register("observer", observer)
register("benchmark", benchmark)
