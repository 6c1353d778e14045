"""Claim C1 on the paper's benchmark (docs/equations.md §6): FFDL-MFAC tracks more accurately than
CFDL- and PFDL-MFAC.

Scenario ``benchmark`` (scenario 2's 90 dB measurement noise, the sine output disturbance of the
tuning study, the plant's input-gain coefficients spread per seed): each of FFDL(3,3), CFDL and
PFDL(3) is tuned by the same budget (:func:`mfacjax.studies.claims.fair.fair_gains`, the
scenario's objective ISE + 0.01 · effort), then run on the held-out keys; the effect is the
paired per-seed difference of the RMSE, FFDL minus the other (negative: FFDL better).

C1c (the noise level, the paper's "the superiority of FFDL" in its noisy scenario): with the gains
chosen at 90 dB held, the same held-out keys are run at every SNR of :data:`SNR_SWEEP_DB` (white
measurement noise ``σ = sqrt(P · 10^(−SNR/10))``, ``P = mean(y*²)`` over the horizon,
:func:`mfacjax.environment.noise_std_from_snr`; ``None``: no noise). Per key the gap
``g(SNR) = RMSE_FFDL − RMSE_CFDL``; the row's effect is ``g(90 dB) − g(no noise)`` (negative: noise
magnifies FFDL's advantage). The noise is the same draw scaled (one key, σ changed), so the pairs
share it. Every SNR's gap against CFDL and PFDL is in ``arms`` (C1c), paired against no noise.

δ (declared before the run, docs/claims.md): 2 % of the baseline arm's mean RMSE of the run of
docs/claims.md — CFDL 0.0277 → 5.5e-4, PFDL 0.0161 → 3.2e-4 [units of y]; C1c the CFDL one.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import numpy as np

from mfacjax import scenarios, stats
from mfacjax.sim import SaveAt
from mfacjax.studies.claims.core import ClaimSpec, Outcome, SeedSets, valid
from mfacjax.studies.claims.experiment import Context, Experiment
from mfacjax.studies.claims.fair import apply_gains, fair_gains

DESCRIPTION = (
    "C1 benchmark: scenario 2 noise + sine disturbance, plants spread per seed, each scheme tuned by the same budget"
)
C1A = ClaimSpec("C1a", "FFDL-MFAC tracks the benchmark more accurately than CFDL-MFAC", DESCRIPTION,
                "held-out RMSE [units of y], FFDL(3,3) - CFDL, paired per seed", "negative", 5.5e-4,
                band="white noise at 90 dB SNR")
C1B = ClaimSpec("C1b", "FFDL-MFAC tracks the benchmark more accurately than PFDL-MFAC", DESCRIPTION,
                "held-out RMSE [units of y], FFDL(3,3) - PFDL(3), paired per seed", "negative", 3.2e-4,
                band="white noise at 90 dB SNR")
C1C = ClaimSpec("C1c", "Measurement noise magnifies FFDL-MFAC's advantage over CFDL-MFAC", DESCRIPTION,
                "held-out RMSE gap g = RMSE_FFDL(3,3) - RMSE_CFDL [units of y], g(90 dB) - g(no noise), gains held, "
                "paired per seed", "negative", 5.5e-4, band="90 dB against no noise (sweep: none, 90, 60, 40, 20 dB)")
SPECS = (C1A, C1B, C1C)
#: the SNRs [dB] of C1c's sweep (``None``: no noise); the row reads 90 dB against none
SNR_SWEEP_DB: tuple[float | None, ...] = (None, 90.0, 60.0, 40.0, 20.0)
#: the SNR [dB] of the benchmark (scenario 2) and of the row C1c
SNR_DB = 90.0
SCHEMES = ("ffdl", "cfdl", "pfdl")
#: the benchmark loop's metric the claims compare
RMSE = "rmse"


def _output(o: Any) -> Any:
    return o.y_next


def _held_out_run(prob: Any, params: Any, keys: Any) -> Any:
    """The held-out run of the tuning problem's distribution (per-seed plants), output kept."""
    from mfacjax.sim import simulate

    axis = None
    if prob.loss.perturbation is not None:
        params, axis = prob.loss.perturbation.apply(params, keys)
    return jax.device_get(simulate(prob.loss.loop, params, keys, prob.xs, save=SaveAt(fn=_output), params_axis=axis))


class SchemeRun(NamedTuple):
    """One scheme's held-out run: per key the ``rmse`` (B,) [units of y] and ``valid`` (B,), and
    ``abs_e`` (B, K), the tracking error ``|y_ref(k+1) − y(k+1)|`` per step [units of y]."""

    rmse: np.ndarray
    valid: np.ndarray
    abs_e: np.ndarray


class SchemeArm(NamedTuple):
    """A scheme in the claim's ``arms``: its ``label``, the held-out keys it ``failed`` on and its
    mean RMSE [units of y] (NaN-skipping)."""

    label: str
    failed: int
    rmse_mean: float


class SweepRun(NamedTuple):
    """One scheme at one SNR of the sweep, per held-out key: ``rmse`` (B,) [units of y], ``valid`` (B,)."""

    rmse: np.ndarray
    valid: np.ndarray


def noise_std(snr_db: float | None, steps: int) -> float:
    """The measurement noise σ [units of y] at ``snr_db`` (``None``: 0) relative to ``mean(y*²)``."""
    from mfacjax.references import paper_reference
    from mfacjax.scenarios.paper import noise_record

    return noise_record(snr_db, paper_reference(steps))[0]


def scheme_run(sc: Any, name: str, seeds: SeedSets, tune: bool,
               snrs: tuple[float | None, ...] = SNR_SWEEP_DB) -> tuple[SchemeRun, Any, dict[str, SweepRun]]:
    """Scheme ``name`` tuned by the fair protocol (or its stated gains when ``tune`` is off) and run
    on the held-out keys: its :class:`SchemeRun`, its tuning record and, with the gains held, its
    run at every SNR of ``snrs`` (:func:`snr_name` → :class:`SweepRun`)."""
    from mfacjax import tree
    from mfacjax.studies.claims.auv import UNTUNED
    from mfacjax.studies.tune import problem

    gains, rec = fair_gains(sc, name, seeds, horizon=sc.steps) if tune else ({}, UNTUNED)
    prob = problem(sc, controller=name)
    params = apply_gains(prob.params, gains)
    held = seeds.held_out()
    r = _held_out_run(prob, params, held)
    rmse = np.asarray(r.metrics[RMSE], float)
    sweep = {}
    for snr in snrs:
        p = tree.set_checked(params, NOISE_STD, noise_std(snr, sc.steps), what=f"the noise at {snr_name(snr)}")
        q = _held_out_run(prob, p, held)
        sweep[snr_name(snr)] = SweepRun(np.asarray(q.metrics[RMSE], float), valid(q.status))
    return SchemeRun(
        rmse, valid(r.status), np.abs(np.asarray(prob.xs.y_ref_next)[None, :] - np.asarray(r.trajectory))
    ), rec, sweep


#: the dotted path of the benchmark's measurement noise σ
NOISE_STD = "env.noise_std"


def snr_name(snr_db: float | None) -> str:
    """A sweep point's name: ``"no noise"`` or ``"<SNR> dB"``."""
    return "no noise" if snr_db is None else f"{snr_db:g} dB"


class Gap(NamedTuple):
    """At one SNR: the gap ``RMSE_FFDL − RMSE_other`` [units of y] paired per key, and that gap minus
    the gap without noise (paired per key; ``None`` at no noise itself)."""

    gap: stats.PairedEffect
    gap_minus_gap_no_noise: stats.PairedEffect | None


class NoiseSweep(NamedTuple):
    """C1c's ``arms``: the SNRs [dB] (``None``: no noise), the noise σ of each [units of y], per
    compared scheme (``cfdl``, ``pfdl``) the :class:`Gap` at each SNR, and the gains' rule."""

    snr_db: tuple[float | None, ...]
    noise_std: dict[str, float]
    gaps: dict[str, dict[str, Gap]]
    gains: str = "each scheme's gains chosen at 90 dB (the tuning step), held at every SNR"


def gap_per_key(sweep: dict[str, dict[str, SweepRun]], other: str, at: str) -> tuple[np.ndarray, np.ndarray]:
    """Per key ``RMSE_FFDL − RMSE_other`` at sweep point ``at`` and where both runs are valid."""
    a, b = sweep[SCHEMES[0]][at], sweep[other][at]
    return a.rmse - b.rmse, a.valid & b.valid


def noise_sweep(sweep: dict[str, dict[str, SweepRun]], steps: int) -> NoiseSweep:
    base = snr_name(None)
    gaps: dict[str, dict[str, Gap]] = {}
    for other in SCHEMES[1:]:
        g0, v0 = gap_per_key(sweep, other, base)
        gaps[other] = {}
        for snr in SNR_SWEEP_DB:
            g, v = gap_per_key(sweep, other, snr_name(snr))
            gaps[other][snr_name(snr)] = Gap(stats.paired_effect(g, np.zeros_like(g), v),
                                             None if snr is None else stats.paired_effect(g, g0, v, v0))
    return NoiseSweep(SNR_SWEEP_DB, {snr_name(s): noise_std(s, steps) for s in SNR_SWEEP_DB}, gaps)


def run(ctx: Context) -> list[Outcome]:
    """C1a and C1b (module docstring); ``ctx.tune`` off compares the paper's shared stated gains."""
    sc = scenarios.get("benchmark")
    runs, tuning, sweep = {}, {}, {}
    for name in SCHEMES:
        runs[name], tuning[name], sweep[name] = scheme_run(sc, name, ctx.seeds, ctx.tune)
    arms = {n: SchemeArm(sc.labels[n], int(np.sum(~r.valid)), float(np.nanmean(r.rmse))) for n, r in runs.items()}
    first = SCHEMES[0]
    out = [Outcome(spec, runs[first].rmse, runs[other].rmse, runs[first].valid, runs[other].valid,
                   arms={k: arms[k] for k in (first, other)}, tuning={k: tuning[k] for k in (first, other)},
                   arrays=runs, figure=functools.partial(_figure, other=other, labels=sc.labels))
           for spec, other in ((C1A, "cfdl"), (C1B, "pfdl"))]
    g90, v90 = gap_per_key(sweep, "cfdl", snr_name(SNR_DB))
    g0, v0 = gap_per_key(sweep, "cfdl", snr_name(None))
    out.append(Outcome(C1C, g90, g0, v90, v0, arms=noise_sweep(sweep, sc.steps),
                       tuning={k: tuning[k] for k in (first, "cfdl")},
                       notes=["the gains chosen at 90 dB held at every SNR; the noise one draw per key, scaled; "
                              "every SNR's gap against CFDL and PFDL in arms.gaps"]))
    return out


def _figure(runs: dict[str, SchemeRun], *, other: str, labels: dict[str, str]) -> Any:
    from mfacjax.studies.claims import figures as F

    return F.schemes(runs, SCHEMES, labels, other=other, metric="held-out RMSE")


#: C1 as an experiment of the claims study
EXPERIMENT = Experiment("c1", SPECS, run, "FFDL-MFAC beats CFDL- and PFDL-MFAC, and noise magnifies it")
