"""The IESO's own trial learning on the autopilot (docs/equations.md §4; the class lives beside its
loop in :mod:`mfacjax.loops.autopilot`, as the SISO loop's does, and is named here with the other
learners) and the learner that learns nothing (the baseline of every learning comparison)."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp

from mfacjax.loops.autopilot import AutopilotLearner

__all__ = ["AutopilotLearner", "NoLearning"]


@dataclasses.dataclass(frozen=True)
class NoLearning:
    """Trials without learning: each seed's current kept over its trials (``keep_current``) or
    redrawn; waves and noise new each trial. State: the current direction."""

    keep_current: bool = True

    def init(self, params: dict, xs: Any):
        return params["sea"].current_direction

    def apply(self, state, params: dict, xs: Any):
        d = state if self.keep_current else jnp.full_like(state, jnp.nan)
        return dict(params, sea=params["sea"]._replace(current_direction=d)), xs

    def save(self, out: Any):
        return out.current_direction

    def update(self, state, params: dict, recorded):
        return recorded[0]
