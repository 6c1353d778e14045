"""Learners that wrap another learner (:mod:`mfacjax.learning`'s protocol: ``init``, ``apply``,
``save``, ``update``) and change one thing of every trial."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp

from mfacjax import tree

#: the sea's current direction [rad] (NaN: drawn from the trial's key)
CURRENT_DIRECTION = "sea.current_direction"


@dataclasses.dataclass(frozen=True)
class Redrawn:
    """The learner ``inner`` with the current redrawn every trial: each trial's sea gets a NaN
    current direction, which the autopilot draws from that trial's key. For a learner that keeps
    the current itself and has no ``keep_current`` of its own (the IESO's, ``ieso``)."""

    inner: Any

    def init(self, params: dict, xs: Any) -> Any:
        return self.inner.init(params, xs)

    def apply(self, state: Any, params: dict, xs: Any) -> tuple[dict, Any]:
        params, xs = self.inner.apply(state, params, xs)
        # NaN is not a value a user may set (tree.set_checked refuses it): it means "draw it", so a plain set
        return tree.set(params, CURRENT_DIRECTION, jnp.full_like(tree.get(params, CURRENT_DIRECTION), jnp.nan)), xs

    def save(self, out: Any) -> Any:
        return self.inner.save(out)

    def update(self, state: Any, params: dict, recorded: Any) -> Any:
        return self.inner.update(state, params, recorded)
