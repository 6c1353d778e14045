"""The arms of experiment E-A (claim C3) as values: :class:`LearningArm` — a controller row of the
scenario, optionally its observer's estimate applied outside the law with ``κ``, a learner of
:data:`mfacjax.learning.LEARNINGS`, and whether the current is redrawn every trial.

An arm is checked against the scenario it runs on (:meth:`LearningArm.check`): its controller must
be one of that scenario's own rows (a row a user registered in the scenario is as good as a
shipped one), and the combination must exist (:func:`why_not`). Its text form
``controller[@k<κ>]/learning[+redrawn]`` (:meth:`LearningArm.parse`, ``str(arm)``) names it on the
command line, in ``claims.json`` and in the figures.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

# IESO_LEARNINGS: the learnings that learn an IESO's feedforward (they need the IESO in the heading
# channel), read from the one learner table
from mfacjax.learning import IESO_LEARNINGS

#: the text form of an arm, in the errors that refuse a malformed one
SYNTAX = "controller[@k<kappa>]/learning[+redrawn]"


@dataclasses.dataclass(frozen=True)
class LearningArm:
    """One E-A arm: ``controller`` (a row of the scenario's controller table), ``learning`` (one of
    :data:`mfacjax.learning.LEARNINGS`), ``kappa`` (``None``: the row as it is, no estimate applied
    outside the law; else κ in [0, 1] in both attitude channels) and ``redrawn`` (the current drawn
    anew every trial; else kept per key over the trials)."""

    controller: str
    learning: str
    kappa: float | None = None
    redrawn: bool = False

    def __post_init__(self) -> None:
        from mfacjax.learning import LEARNINGS

        if not isinstance(self.controller, str) or not self.controller:
            raise ValueError(
                f"learning arm: controller must be a non-empty controller row name, got {self.controller!r}"
            )
        if self.learning not in LEARNINGS:
            raise ValueError(
                f"learning arm of {self.controller}: learning must be one of {LEARNINGS}, got {self.learning!r}"
            )
        if self.kappa is not None and not (isinstance(self.kappa, (int, float)) and 0.0 <= self.kappa <= 1.0):
            raise ValueError(
                f"learning arm of {self.controller}: kappa must be a number in [0, 1] ('@k1'), got {self.kappa!r}"
            )

    def __str__(self) -> str:
        k = "" if self.kappa is None else f"@k{self.kappa:g}"
        return f"{self.controller}{k}/{self.learning}{'+redrawn' if self.redrawn else ''}"

    @property
    def name(self) -> str:
        """The arm's text form (its key in ``claims.json``)."""
        return str(self)

    @property
    def spec(self) -> str:
        """The controller with its κ option (``"ieso_ffdl@k1"``): the group of the arm."""
        return self.name.partition("/")[0]

    @property
    def keep_current(self) -> bool:
        return not self.redrawn

    @property
    def baseline(self) -> LearningArm:
        """The same controller and current rule without learning."""
        return dataclasses.replace(self, learning="none")

    @classmethod
    def parse(cls, text: str) -> LearningArm:
        """``"controller[@k<κ>]/learning[+redrawn]"`` → :class:`LearningArm` (the syntax, the
        learning and κ checked; the controller against a scenario by :meth:`check`)."""
        spec, _, how = text.partition("/")
        ctrl, at, opt = spec.partition("@")
        learning, _, extra = how.partition("+")
        if not ctrl or not learning or extra not in ("", "redrawn") or (at and not opt.startswith("k")):
            raise ValueError(f"a learning arm is {SYNTAX!r}, got {text!r}")
        kappa = None
        if at:
            try:
                kappa = float(opt[1:])
            except ValueError:
                kappa = math.nan
            if not 0.0 <= kappa <= 1.0:
                raise ValueError(f"learning arm {text!r}: kappa must be a number in [0, 1] ('@k1'), got {opt[1:]!r}")
        try:
            return cls(ctrl, learning, kappa, extra == "redrawn")
        except ValueError as exc:
            raise ValueError(f"learning arm {text!r}: {str(exc).partition(': ')[2]}") from None

    def check(self, scenario: Any) -> LearningArm:
        """``self`` when it exists on ``scenario``; ``ValueError`` naming the arm, the allowed
        controller rows of the scenario, or why the combination does not exist (:func:`why_not`)."""
        rows = scenario.controller_names
        if self.controller not in rows:
            raise ValueError(f"learning arm {self}: controller must be one of the rows of scenario {scenario.name!r} "
                             f"{rows}, got {self.controller!r}")
        if (reason := why_not(heading_observer_model(scenario, self.controller), self)) is not None:
            raise ValueError(f"learning arm {self} does not exist: {reason}")
        return self


def as_arm(arm: LearningArm | str) -> LearningArm:
    """An arm given as a value or in its text form (:meth:`LearningArm.parse`)."""
    return arm if isinstance(arm, LearningArm) else LearningArm.parse(arm)


def heading_observer_model(scenario: Any, controller: str) -> str | None:
    """The heading observer's model of ``controller`` in ``scenario`` (``"pg"``: the IESO,
    ``"gao"``, ``"nominal"``; ``None``: no observer), read from the loop the scenario builds
    (an AUV loop: Guard → Metrics → Autopilot, whose ``heading`` channel holds the observer)."""
    loop, _, _ = scenario.build(controller, steps=1)
    obs = loop.loop.loop.heading.observer
    return None if obs is None else obs.model


def why_not(observer_model: str | None, arm: LearningArm) -> str | None:
    """Why ``arm`` does not exist on a controller whose heading observer has ``observer_model``
    (``None``: it does): ``κ`` applies an observer's estimate, so it needs an observer; the IESO's
    learnings (:data:`IESO_LEARNINGS`) learn the IESO's feedforward, so they need the iterative ESO
    (``model="pg"``) in the heading channel (PID and FFDL have none; another ESO is not the IESO)."""
    if arm.kappa is not None and observer_model is None:
        return f"kappa applies an observer's estimate and {arm.controller} has no observer"
    if arm.learning in IESO_LEARNINGS and observer_model != "pg":
        have = "no observer" if observer_model is None else f"an ESO with model {observer_model!r}, not the IESO"
        return f"{arm.learning} learns the IESO's feedforward and {arm.controller} has {have}"
    return None


def _arms(*texts: str) -> tuple[LearningArm, ...]:
    return tuple(LearningArm.parse(t) for t in texts)


#: E-A's whole grid (:mod:`~mfacjax.studies.claims.learning`): controllers {IESO-FFDL (κ = 0, the row as it is),
#: IESO-FFDL
#: with κ = 1, FFDL, PID} × learnings {none, ieso, ilc, mfailc, ieso_iter} where the combination exists (the IESO's
#: learnings need the IESO: not for FFDL and PID), and the current redrawn every trial for IESO-FFDL with no learning,
#: its own learning and the ILC. The claim's arm first. ``Sizes(learning_arms=LEARNING_GRID)`` runs it all.
LEARNING_GRID: tuple[LearningArm, ...] = _arms(
    "ieso_ffdl/ieso", "ieso_ffdl/none", "ieso_ffdl/ieso_iter", "ieso_ffdl/ilc", "ieso_ffdl/mfailc",
    "ieso_ffdl@k1/none", "ieso_ffdl@k1/ieso", "ieso_ffdl@k1/ieso_iter", "ieso_ffdl@k1/ilc", "ieso_ffdl@k1/mfailc",
    "ffdl/none", "ffdl/ilc", "ffdl/mfailc", "pid/none", "pid/ilc", "pid/mfailc",
    "ieso_ffdl/none+redrawn", "ieso_ffdl/ieso+redrawn", "ieso_ffdl/ilc+redrawn")
#: E-A's arms of ``mfacjax claims`` (the most informative part of the grid that fits its time: see docs/claims.md)
#: (the redrawn arms are paired against the kept-current none arm: ``ieso_ffdl/none+redrawn`` is in the grid only)
FULL_LEARNING_ARMS: tuple[LearningArm, ...] = _arms(
    "ieso_ffdl/ieso", "ieso_ffdl/none", "ieso_ffdl/ieso_iter", "ieso_ffdl/ilc", "ieso_ffdl/mfailc",
    "ieso_ffdl@k1/none", "ieso_ffdl@k1/ieso", "pid/none", "pid/ilc", "ieso_ffdl/ieso+redrawn", "ieso_ffdl/ilc+redrawn")
#: E-A's arms of ``mfacjax claims --quick``
QUICK_LEARNING_ARMS: tuple[LearningArm, ...] = _arms(
    "ieso_ffdl/ieso", "ieso_ffdl/none", "ieso_ffdl/ilc", "pid/none", "pid/ilc"
)
