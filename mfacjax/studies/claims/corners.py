"""Claim C6 on the sharp polygon: IESO-MFAC is more accurate at sharp corners than traditional MFAC.

Lv.2 with its 90° corners not rounded (:func:`~mfacjax.studies.claims.auv.sharp_scenario`);
IESO-FFDL and CFDL each tuned by the same budget, then run on the held-out keys; the effect is the
paired per-key difference of the scenario metric ``corner_deviation_m`` (the maximum horizontal
distance to the path within 30 m of a corner), IESO-FFDL minus CFDL (negative: IESO-FFDL better).

C6-observer (secondary, the observer's share of C6): the tuned IESO-FFDL against FFDL (no observer)
running the same law — the controller params of both attitude channels of the tuned IESO-FFDL
(:func:`~mfacjax.studies.claims.auv.law_edit`), so that only the observer differs; same metric,
IESO-FFDL minus FFDL-with-its-law. Beside the tuned comparison, it says how much of C6's effect the
observer carries (the rest is the tuned law).

δ (declared before the run, docs/claims.md): 2 % of CFDL's mean corner deviation (12.3 m) in the
run of docs/claims.md: 0.25 m, for both rows.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import numpy as np

from mfacjax.studies.claims.auv import law_edit, metric_of, mission, sharp_scenario, tuned, waypoints_of
from mfacjax.studies.claims.core import ClaimSpec, Outcome
from mfacjax.studies.claims.experiment import Context, Experiment

C6 = ClaimSpec(
    "C6",
    "IESO-MFAC is more accurate at sharp corners than traditional MFAC",
    "C6 sharp polygon: Lv.2 with 90-degree corners, IESO-FFDL against CFDL, each tuned by the same budget",
    "held-out max horizontal distance to the path within 30 m of a corner [m], IESO-FFDL - CFDL, paired per seed",
    "negative",
    0.25,
    band="within 30 m of a corner",
)
C6_OBSERVER = ClaimSpec(
    "C6-observer",
    "The observer's share of C6: the same law with and without the IESO",
    "C6 sharp polygon: the tuned IESO-FFDL against FFDL running the tuned IESO-FFDL's law (no observer)",
    "held-out max horizontal distance to the path within 30 m of a corner [m], IESO-FFDL - FFDL with the same law, "
    "paired per seed",
    "negative",
    0.25,
    role="secondary",
    band="within 30 m of a corner",
    of="C6",
)
#: the row without the observer of C6-observer (it runs the IESO-FFDL's law)
NO_OBSERVER = "ffdl"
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
    return _run(sc, ctrl, ctx.seeds.held_out(), gains=gains), rec


def _run(sc: Any, ctrl: str, keys: Any, **kw: Any) -> CornerRun:
    tr = mission(sc, ctrl, keys, **kw)
    v, ok = metric_of(tr, sc, METRIC)
    last = tr.last.trajectory
    return CornerRun(v, ok, np.asarray(last.north), np.asarray(last.east), np.asarray(tr.k_fail[:, -1]))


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
    # the observer's share: the same (tuned) law without the observer
    ieso = CONTROLLERS[0]
    gains, _ = tuned(ctx, sc, ieso)
    bare = _run(sc, NO_OBSERVER, ctx.seeds.held_out(), edit=law_edit(sc, ieso, gains))
    share_arms = {ieso: arms[ieso], f"{NO_OBSERVER} with the law of {ieso}": CornerArm(
        f"{sc.labels[NO_OBSERVER]} with the law of {sc.labels[ieso]}", int(np.sum(~bare.valid)),
        float(np.nanmean(bare.corner[bare.valid])) if bare.valid.any() else None)}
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
        ),
        Outcome(
            C6_OBSERVER,
            a.corner,
            bare.corner,
            a.valid,
            bare.valid,
            arms=share_arms,
            notes=["secondary: the observer's share of C6; FFDL runs the controller params of both attitude "
                   "channels of the tuned IESO-FFDL (the same law), so only the observer differs"],
        ),
    ]


def _figure(arrays: CornerArrays, *, labels: dict[str, str]) -> Any:
    from mfacjax.studies.claims import figures as F

    return F.corners(arrays, labels)


#: C6 as an experiment of the claims study
EXPERIMENT = Experiment("corners", (C6, C6_OBSERVER), run, "IESO-MFAC is more accurate at sharp corners than CFDL")
