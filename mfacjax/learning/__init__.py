"""Learning over trials on the AUV's repeated path (docs/learning.md): every learner is a
:class:`mfacjax.base.Learner` for :func:`mfacjax.sim.run_trials` (vmapped over seeds, jitted),
its profiles stored on an arc-length grid (:mod:`mfacjax.learning.align`).

``--learning`` names (:data:`LEARNINGS`, :func:`learner`): ``none`` (trials without learning),
``ieso`` (the IESO's own feedforward learning, docs/equations.md §4), ``ilc`` (error-based ILC at
the guidance level with its design rule and convergence check, :mod:`~mfacjax.learning.ilc`),
``mfailc`` (its data-driven form, :mod:`~mfacjax.learning.mfailc`), ``ieso_iter`` (the IESO on
the iteration axis, :mod:`~mfacjax.learning.ieso_iter`).
"""

from __future__ import annotations

from typing import Any

from mfacjax.learning.base import DIVERGED, LEARNING, REFUSED, TrialState, signed_cross_track
from mfacjax.learning.ieso import AutopilotLearner, NoLearning
from mfacjax.learning.ieso_iter import IterationIESO
from mfacjax.learning.ilc import PILOT, RULE, ChannelDesign, Design, GuidanceILC, rule_design
from mfacjax.learning.mfailc import MFAILC

LEARNINGS = ("none", "ieso", "ilc", "mfailc", "ieso_iter")


def learner(name: str, loop: Any, *, keep_current: bool = True, controller: str | None = None, **options: Any) -> Any:
    """The learner ``name`` (one of :data:`LEARNINGS`) for the autopilot ``loop`` (guarded or
    not); ``options`` go to its constructor (``ieso``: the loop's own ``loop.learner(**options)``).
    ``controller`` (the loop's controller row, e.g. ``"pid"``, ``"ieso_ffdl"``): ``ilc`` and
    ``mfailc`` take that controller's design rule settings (:func:`rule_design`) for the heading
    channel unless ``heading=`` / ``design=`` is given."""
    if name not in LEARNINGS:
        raise ValueError(f"learning must be one of {LEARNINGS}, got {name!r}")
    if name == "ieso":
        return loop.learner(**options)
    if controller is not None:
        key = {"ilc": "heading", "mfailc": "design"}.get(name)
        if key is not None and key not in options:
            options[key] = rule_design(controller)
    cls = {"none": NoLearning, "ilc": GuidanceILC, "mfailc": MFAILC, "ieso_iter": IterationIESO}[name]
    return cls(keep_current=keep_current, **options)


__all__ = ["DIVERGED", "LEARNING", "LEARNINGS", "MFAILC", "PILOT", "REFUSED", "RULE", "AutopilotLearner", "ChannelDesign",
           "Design", "GuidanceILC", "IterationIESO", "NoLearning", "TrialState", "learner", "rule_design", "signed_cross_track"]
