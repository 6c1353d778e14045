"""Experiment E-C, claims C4 and C5: the multi closed loop M (attitude controller → rate command
→ rate PI → fins) against the single loop S (attitude controller → fins), each tuned by the same
budget.

C4 (converges faster): the settling time of the heading-error envelope below 5° after the start
[s], M minus S, paired per key (negative: M faster). C5 (less sensitive to parameter jumps): the
change a jump causes, ``Δm = m(jump) − m(no jump)`` of the cross-track RMSE on the same key, M
minus S, paired (negative: M less sensitive).
"""

from __future__ import annotations

from mfacjax.scenarios import Scenario
from mfacjax.studies.claims.auv import missing
from mfacjax.studies.claims.core import ClaimSpec, Outcome, SeedSets

EXPERIMENT = "E-C architecture: Lv.2 feasible path, multi closed loop M against single loop S, each tuned by the same budget"
C4 = ClaimSpec("C4", "The multi closed-loop structure converges faster than a single loop", EXPERIMENT,
               "held-out settling time of the heading-error envelope below 5 deg after the start [s], M - S, paired", "negative")
C5 = ClaimSpec("C5", "The multi closed-loop structure is less sensitive to parameter jumps than a single loop", EXPERIMENT,
               "held-out jump effect dm = cross-track RMSE(jump) - RMSE(no jump) [m], M - S, paired per seed", "negative")
SPECS = (C4, C5)


def parts() -> list[str]:
    """The parts of the toolkit E-C needs that this tree lacks."""
    from mfacjax.scenarios.lv2_controllers import CONTROLLERS

    need = []
    if not any(c.endswith("_s") for c in CONTROLLERS):
        need.append("the single-loop architecture S")
    return need


def run(sc: Scenario, seeds: SeedSets, *, tune: bool = True, cache: dict | None = None) -> list[Outcome]:
    need = parts()
    return [missing(s, need) for s in SPECS]
