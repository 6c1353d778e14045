"""Claim C6 on the sharp polygon: IESO-MFAC is more accurate at sharp corners than traditional MFAC.

Lv.2 with its 90° corners not rounded (:func:`~mfacjax.studies.claims.auv.sharp_scenario`);
IESO-FFDL and CFDL each tuned by the same budget, then run on the held-out keys; the effect is the
paired per-key difference of the scenario metric ``corner_deviation_m`` (the maximum horizontal
distance to the path within 30 m of a corner), IESO-FFDL minus CFDL (negative: IESO-FFDL better).
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import numpy as np

from mfacjax.studies.claims.auv import metric_of, mission, sharp_scenario, tuned, waypoints_of
from mfacjax.studies.claims.core import ClaimSpec, Outcome
from mfacjax.studies.claims.experiment import Context, Experiment

C6 = ClaimSpec(
    "C6",
    "IESO-MFAC is more accurate at sharp corners than traditional MFAC",
    "C6 sharp polygon: Lv.2 with 90-degree corners, IESO-FFDL against CFDL, each tuned by the same budget",
    "held-out max horizontal distance to the path within 30 m of a corner [m], IESO-FFDL - CFDL, paired per seed",
    "negative",
)
#: the compared controllers, the claim's first (effect: first − second)
CONTROLLERS = ("ieso_ffdl", "cfdl")
#: the scenario metric of the claim
METRIC = "corner_deviation_m"


class CornerRun(NamedTuple):
    """One controller on the sharp polygon, per held-out key: ``corner`` deviation (B,) [m],
    ``valid`` (B,), the last trial's ``north``/``east`` (B, K) [m] and ``k_fail`` (B,) (the
    step a run failed at; K + 1 when it did not)."""

    corner: np.ndarray
    valid: np.ndarray
    north: np.ndarray
    east: np.ndarray
    k_fail: np.ndarray


class CornerArrays(NamedTuple):
    """What the C6 figure draws: the polygon's ``waypoints`` (n, 3) [m] and each controller's run."""

    waypoints: np.ndarray
    runs: dict[str, CornerRun]


class CornerArm(NamedTuple):
    """A controller in the claim's ``arms``: ``label``, keys ``failed``, mean corner deviation [m]
    over its valid keys (``None`` when none)."""

    label: str
    failed: int
    corner_deviation_m_mean: float | None


def corner_run(ctx: Context, sc: Any, ctrl: str) -> tuple[CornerRun, Any]:
    """``ctrl`` tuned (once per run) and run on the held-out keys of ``sc``: its run and tuning record."""
    gains, rec = tuned(ctx, sc, ctrl)
    tr = mission(sc, ctrl, ctx.seeds.held_out(), gains=gains)
    v, ok = metric_of(tr, sc, METRIC)
    last = tr.last.trajectory
    return CornerRun(v, ok, np.asarray(last.north), np.asarray(last.east), np.asarray(tr.k_fail[:, -1])), rec


def run(ctx: Context) -> list[Outcome]:
    """C6 (module docstring)."""
    sc = sharp_scenario()
    runs, tuning = {}, {}
    for ctrl in CONTROLLERS:
        runs[ctrl], tuning[ctrl] = corner_run(ctx, sc, ctrl)
    arms = {
        c: CornerArm(
            sc.labels[c], int(np.sum(~r.valid)), float(np.nanmean(r.corner[r.valid])) if r.valid.any() else None
        )
        for c, r in runs.items()
    }
    a, b = (runs[c] for c in CONTROLLERS)
    labels = {c: sc.labels[c] for c in CONTROLLERS}
    return [
        Outcome(
            C6,
            a.corner,
            b.corner,
            a.valid,
            b.valid,
            arms=arms,
            tuning=tuning,
            arrays=CornerArrays(waypoints_of(sc), runs),
            notes=["pairs: the held-out keys valid in both arms; each arm's failures are counted in arms"],
            figure=functools.partial(_figure, labels=labels),
        )
    ]


def _figure(arrays: CornerArrays, *, labels: dict[str, str]) -> Any:
    from mfacjax.studies.claims import figures as F

    return F.corners(arrays, labels)


#: C6 as an experiment of the claims study
EXPERIMENT = Experiment("corners", (C6,), run, "IESO-MFAC is more accurate at sharp corners than CFDL")
