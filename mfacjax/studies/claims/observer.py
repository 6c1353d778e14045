"""Experiment E-B, claim C2: the IESO estimates and compensates the disturbance.

Architecture S with a repeatable yaw moment, wave yaw near the surface and a fin bias; the
estimate is scored against the true data-model residual ``r(k) = y(k+1) − y(k) − φ̂ᵀΔH(k)``
(per key: the correlation of ``d̂`` with ``r``; claimed positive), and the compensation by the
paired difference of the heading RMSE with the estimate applied (κ = 1) and not (κ = 0).
"""

from __future__ import annotations

from mfacjax.scenarios import Scenario
from mfacjax.studies.claims.auv import missing
from mfacjax.studies.claims.core import ClaimSpec, Outcome, SeedSets

EXPERIMENT = "E-B observer: architecture S, repeatable yaw moment N_d(s), wave yaw at 1.5 m, 3-degree fin bias"
C2A = ClaimSpec("C2a", "The IESO estimates the disturbance (its estimate follows the true data-model residual)", EXPERIMENT,
                "per-seed correlation of the heading estimate d_hat with the true residual r(k), held-out", "positive")
C2B = ClaimSpec("C2b", "The IESO compensates the disturbance (applying its estimate lowers the tracking error)", EXPERIMENT,
                "held-out heading RMSE [deg], IESO-FFDL with the estimate applied (kappa = 1) - not applied (kappa = 0), paired",
                "negative")
SPECS = (C2A, C2B)


def parts() -> list[str]:
    """The parts of the toolkit E-B needs that this tree lacks."""
    from mfacjax.loops.autopilot import AutopilotOutputs

    need = []
    if "residual_heading" not in AutopilotOutputs._fields:
        need.append("AutopilotOutputs.residual_heading (the true data-model residual)")
    return need


def run(sc: Scenario, seeds: SeedSets, *, tune: bool = True, cache: dict | None = None) -> list[Outcome]:
    need = parts()
    return [missing(s, need) for s in SPECS]
