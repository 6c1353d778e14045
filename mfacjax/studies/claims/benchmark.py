"""Claim C1 on the paper's benchmark (docs/equations.md §6): FFDL-MFAC tracks more accurately than
CFDL- and PFDL-MFAC.

Scenario ``benchmark`` (scenario 2's 90 dB measurement noise, the sine output disturbance of the
tuning study, the plant's input-gain coefficients spread per seed): each of FFDL(3,3), CFDL and
PFDL(3) is tuned by the same budget (:func:`mfacjax.studies.claims.fair.fair_gains`, the
scenario's objective ISE + 0.01 · effort), then run on the held-out keys; the effect is the
paired per-seed difference of the RMSE, FFDL minus the other (negative: FFDL better).
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from mfacjax import scenarios
from mfacjax.sim import SaveAt
from mfacjax.studies.claims.core import ClaimSpec, Outcome, SeedSets, valid
from mfacjax.studies.claims.fair import apply_gains, fair_gains

EXPERIMENT = "C1 benchmark: scenario 2 noise + sine disturbance, plants spread per seed, each scheme tuned by the same budget"
C1A = ClaimSpec("C1a", "FFDL-MFAC tracks the benchmark more accurately than CFDL-MFAC", EXPERIMENT,
                "held-out RMSE [units of y], FFDL(3,3) - CFDL, paired per seed", "negative")
C1B = ClaimSpec("C1b", "FFDL-MFAC tracks the benchmark more accurately than PFDL-MFAC", EXPERIMENT,
                "held-out RMSE [units of y], FFDL(3,3) - PFDL(3), paired per seed", "negative")
SPECS = (C1A, C1B)
SCHEMES = ("ffdl", "cfdl", "pfdl")


def _output(o: Any) -> Any:
    return o.y_next


def _held_out_run(prob: Any, params: Any, keys: Any) -> Any:
    """The held-out run of the tuning problem's distribution (per-seed plants), output kept."""
    from mfacjax.sim import simulate

    axis = None
    if prob.loss.perturbation is not None:
        params, axis = prob.loss.perturbation.apply(params, keys)
    return jax.device_get(simulate(prob.loss.loop, params, keys, prob.xs, save=SaveAt(fn=_output), params_axis=axis))


def run(seeds: SeedSets, *, tune: bool = True) -> list[Outcome]:
    """C1a and C1b (module docstring); ``tune=False`` compares the paper's shared stated gains."""
    from mfacjax.studies.tune import problem

    sc = scenarios.get("benchmark")
    held = seeds.held_out()
    arrays: dict[str, np.ndarray] = {}
    tuned: dict[str, Any] = {}
    for name in SCHEMES:
        gains, rec = fair_gains(sc, name, seeds, horizon=sc.steps) if tune else ({}, {"chosen": "stated", "rule": "tuning off"})
        tuned[name] = rec
        prob = problem(sc, controller=name)
        p = apply_gains(prob.params, gains)
        r = _held_out_run(prob, p, held)
        arrays[f"rmse_{name}"] = np.asarray(r.metrics["rmse"], float)
        arrays[f"valid_{name}"] = valid(r.status)
        arrays[f"abs_e_{name}"] = np.abs(np.asarray(prob.xs.y_ref_next)[None, :] - np.asarray(r.trajectory))
    arms = {n: {"label": sc.labels[n], "failed": int(np.sum(~arrays[f"valid_{n}"])),
                "rmse_mean": float(np.nanmean(arrays[f"rmse_{n}"]))} for n in SCHEMES}
    out = []
    for spec, other in ((C1A, "cfdl"), (C1B, "pfdl")):
        out.append(Outcome(spec, arrays["rmse_ffdl"], arrays[f"rmse_{other}"], arrays["valid_ffdl"], arrays[f"valid_{other}"],
                           arms={k: arms[k] for k in ("ffdl", other)}, tuning={k: tuned[k] for k in ("ffdl", other)},
                           arrays=dict(arrays), figure=_figure(other, sc.labels)))
    return out


def _figure(other: str, labels: dict[str, str]):
    def draw(arrays: dict[str, np.ndarray]):
        from mfacjax.figures import claims as F

        return F.schemes(arrays, SCHEMES, labels, other=other, metric="held-out RMSE")

    return draw
