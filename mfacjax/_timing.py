"""Wall-clock timing of a jitted call, shared by the studies that spend a budget in measured
forward-rollout equivalents (worst-case search, tuning's random-search baseline)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import jax
import numpy as np


def time_call(
    fn: Callable[..., Any], *args: Any, repeats: int = 3, reduce: Callable[[list[float]], float] = np.median
) -> float:
    """Seconds per call of ``fn(*args)`` after one warm-up call (compilation excluded):
    ``reduce`` (median by default; ``min`` for a best-of) of ``repeats`` timed calls, each waited
    for with ``jax.block_until_ready``."""
    jax.block_until_ready(fn(*args))
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        ts.append(time.perf_counter() - t0)
    return float(reduce(ts))
