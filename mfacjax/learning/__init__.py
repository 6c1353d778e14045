"""Learning over trials on the AUV's repeated path (docs/learning.md): every learner is a
:class:`mfacjax.base.Learner` for :func:`mfacjax.sim.run_trials` (vmapped over seeds, jitted),
its profiles stored on an arc-length grid (:mod:`mfacjax.learning.align`).

``--learning`` names (the table :data:`LEARNERS`, its names :data:`LEARNINGS`, :func:`learner`): ``none`` (trials
without learning), ``ieso`` (the IESO's own feedforward learning, docs/equations.md §4), ``ilc`` (error-based ILC at
the guidance level with its design rule and convergence check, :mod:`~mfacjax.learning.ilc`),
``mfailc`` (its data-driven form, :mod:`~mfacjax.learning.mfailc`), ``ieso_iter`` (the IESO on
the iteration axis, :mod:`~mfacjax.learning.ieso_iter`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

from mfacjax.learning.base import DIVERGED, LEARNING, REFUSED, TrialState, signed_cross_track
from mfacjax.learning.ieso import AutopilotLearner, NoLearning
from mfacjax.learning.ieso_iter import IterationIESO
from mfacjax.learning.ilc import PILOT, RULE, ChannelDesign, Design, GuidanceILC, rule_design
from mfacjax.learning.mfailc import MFAILC


def _ieso_options(loop: Any, keep_current: bool, options: dict[str, Any]) -> Any:
    """The IESO's own feedforward learning: the loop's ``learner(**options)`` (it keeps the current)."""
    own = getattr(loop, "learner", None)
    if not callable(own):
        raise ValueError(f"learning 'ieso' needs a loop with its own learner() (an autopilot or a SISO loop), "
                         f"got {type(loop).__name__}")
    return own(**options)


def _constructor(cls: type) -> Callable[[Any, bool, dict[str, Any]], Any]:
    def build(loop: Any, keep_current: bool, options: dict[str, Any]) -> Any:
        return cls(keep_current=keep_current, **options)

    return build


class LearnerEntry(NamedTuple):
    """One row of :data:`LEARNERS`.

    build: ``(loop, keep_current, options) -> learner`` (a :class:`mfacjax.base.Learner`).
    options: the keyword options it takes (anything else is refused by name).
    needs_ieso: it learns the IESO's feedforward: only a heading channel with ``ieso()``
      (``ESO(model="pg")``) learns anything (the claims study reads it to leave out the arms that
      do not exist).
    design_option: the option that receives the controller's design rule
      (:func:`rule_design`) when ``learner(..., controller=...)`` is given and the option is not.
    description: one line, for listings and ``--help``.
    takes_keep_current: whether ``keep_current=False`` is accepted (else refused by name).
    """

    build: Callable[[Any, bool, dict[str, Any]], Any]
    options: tuple[str, ...]
    needs_ieso: bool
    design_option: str | None
    description: str
    #: the learner takes ``keep_current=False`` (redraws each seed's current every trial); the IESO's
    #: own learner always keeps it (a study wraps it to redraw)
    takes_keep_current: bool = True


def _fields(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls) if f.name != "keep_current")


#: ``--learning`` name → learner (the one table every command and study reads).
LEARNERS: dict[str, LearnerEntry] = {
    "none": LearnerEntry(_constructor(NoLearning), _fields(NoLearning), False, None, "trials without learning"),
    "ieso": LearnerEntry(_ieso_options, ("lead", "q_window"), True, None,
                         "the IESO's own feedforward learning (docs/equations.md §4)", takes_keep_current=False),
    "ilc": LearnerEntry(_constructor(GuidanceILC), _fields(GuidanceILC), False, "heading",
                        "error-based ILC at the guidance level (mfacjax.learning.ilc)"),
    "mfailc": LearnerEntry(_constructor(MFAILC), _fields(MFAILC), False, "design",
                           "model-free adaptive ILC, the data-driven form (mfacjax.learning.mfailc)"),
    "ieso_iter": LearnerEntry(_constructor(IterationIESO), _fields(IterationIESO), True, None,
                              "the IESO on the iteration axis (mfacjax.learning.ieso_iter)"),
}

#: the learner names, in table order
LEARNINGS = tuple(LEARNERS)
#: the learnings that learn the IESO's feedforward (need ``ieso()`` in the heading channel)
IESO_LEARNINGS = tuple(n for n, e in LEARNERS.items() if e.needs_ieso)


def learner(name: str, loop: Any, *, keep_current: bool = True, controller: str | None = None, **options: Any) -> Any:
    """The learner ``name`` (one of :data:`LEARNINGS`, rows of :data:`LEARNERS`) for the autopilot
    ``loop`` (guarded or not); ``options`` go to its constructor (``ieso``: the loop's own
    ``loop.learner(**options)``). ``controller`` (the loop's controller row, e.g. ``"pid"``,
    ``"ieso_ffdl"``): ``ilc`` and ``mfailc`` take that controller's design rule settings
    (:func:`rule_design`) for the heading channel unless ``heading=`` / ``design=`` is given.

    ``ValueError`` naming the argument for an unknown ``name`` or option. An IESO learning
    (:data:`IESO_LEARNINGS`) on a loop whose heading channel has no IESO learns nothing (the
    baseline of a study that runs every controller with one learning)."""
    if not isinstance(name, str) or name not in LEARNERS:
        raise ValueError(f"learning must be one of {LEARNINGS}, got {name!r}")
    if not isinstance(keep_current, bool):
        raise TypeError(f"keep_current must be a bool, got {type(keep_current).__name__} {keep_current!r}")
    entry = LEARNERS[name]
    unknown = sorted(set(options) - set(entry.options))
    if unknown:
        raise ValueError(f"learning {name!r} takes the options {list(entry.options)}, got unknown option(s) {unknown}")
    if not keep_current and not entry.takes_keep_current:
        raise ValueError(f"learning {name!r} always keeps each seed's current over its trials (keep_current=True); "
                         "wrap its learner to redraw it (mfacjax.studies.claims.learning.Redrawn does)")
    if controller is not None and entry.design_option is not None and entry.design_option not in options:
        options[entry.design_option] = rule_design(controller)
    return entry.build(loop, keep_current, options)


__all__ = [
    "DIVERGED",
    "IESO_LEARNINGS",
    "LEARNERS",
    "LEARNING",
    "LEARNINGS",
    "LearnerEntry",
    "MFAILC",
    "PILOT",
    "REFUSED",
    "RULE",
    "AutopilotLearner",
    "ChannelDesign",
    "Design",
    "GuidanceILC",
    "IterationIESO",
    "NoLearning",
    "TrialState",
    "learner",
    "rule_design",
    "signed_cross_track",
]
