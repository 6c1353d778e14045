"""Claim C1 on the paper's benchmark (docs/equations.md §6): FFDL-MFAC tracks more accurately than
CFDL- and PFDL-MFAC.

Scenario ``benchmark`` (scenario 2's 90 dB measurement noise, the sine output disturbance of the
tuning study, the plant's input-gain coefficients spread per seed): each of FFDL(3,3), CFDL and
PFDL(3) is tuned by the same budget (:func:`mfacjax.studies.claims.fair.fair_gains`, the
scenario's objective ISE + 0.01 · effort), then run on the held-out keys; the effect is the
paired per-seed difference of the RMSE, FFDL minus the other (negative: FFDL better).
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import numpy as np

from mfacjax import scenarios
from mfacjax.sim import SaveAt
from mfacjax.studies.claims.core import ClaimSpec, Outcome, SeedSets, valid
from mfacjax.studies.claims.experiment import Context, Experiment
from mfacjax.studies.claims.fair import apply_gains, fair_gains

DESCRIPTION = (
    "C1 benchmark: scenario 2 noise + sine disturbance, plants spread per seed, each scheme tuned by the same budget"
)
C1A = ClaimSpec("C1a", "FFDL-MFAC tracks the benchmark more accurately than CFDL-MFAC", DESCRIPTION,
                "held-out RMSE [units of y], FFDL(3,3) - CFDL, paired per seed", "negative")
C1B = ClaimSpec("C1b", "FFDL-MFAC tracks the benchmark more accurately than PFDL-MFAC", DESCRIPTION,
                "held-out RMSE [units of y], FFDL(3,3) - PFDL(3), paired per seed", "negative")
SPECS = (C1A, C1B)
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


def scheme_run(sc: Any, name: str, seeds: SeedSets, tune: bool) -> tuple[SchemeRun, Any]:
    """Scheme ``name`` tuned by the fair protocol (or its stated gains when ``tune`` is off) and run
    on the held-out keys: its :class:`SchemeRun` and its tuning record."""
    from mfacjax.studies.claims.auv import UNTUNED
    from mfacjax.studies.tune import problem

    gains, rec = fair_gains(sc, name, seeds, horizon=sc.steps) if tune else ({}, UNTUNED)
    prob = problem(sc, controller=name)
    r = _held_out_run(prob, apply_gains(prob.params, gains), seeds.held_out())
    rmse = np.asarray(r.metrics[RMSE], float)
    return SchemeRun(
        rmse, valid(r.status), np.abs(np.asarray(prob.xs.y_ref_next)[None, :] - np.asarray(r.trajectory))
    ), rec


def run(ctx: Context) -> list[Outcome]:
    """C1a and C1b (module docstring); ``ctx.tune`` off compares the paper's shared stated gains."""
    sc = scenarios.get("benchmark")
    runs, tuning = {}, {}
    for name in SCHEMES:
        runs[name], tuning[name] = scheme_run(sc, name, ctx.seeds, ctx.tune)
    arms = {n: SchemeArm(sc.labels[n], int(np.sum(~r.valid)), float(np.nanmean(r.rmse))) for n, r in runs.items()}
    first = SCHEMES[0]
    return [Outcome(spec, runs[first].rmse, runs[other].rmse, runs[first].valid, runs[other].valid,
                    arms={k: arms[k] for k in (first, other)}, tuning={k: tuning[k] for k in (first, other)},
                    arrays=runs, figure=functools.partial(_figure, other=other, labels=sc.labels))
            for spec, other in ((C1A, "cfdl"), (C1B, "pfdl"))]


def _figure(runs: dict[str, SchemeRun], *, other: str, labels: dict[str, str]) -> Any:
    from mfacjax.studies.claims import figures as F

    return F.schemes(runs, SCHEMES, labels, other=other, metric="held-out RMSE")


#: C1 as an experiment of the claims study
EXPERIMENT = Experiment("c1", SPECS, run, "FFDL-MFAC beats CFDL- and PFDL-MFAC")
