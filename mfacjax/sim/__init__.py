"""Drivers: time (:func:`rollout`), seeds (:func:`simulate`; streamed in chunks from the host with
resume: :func:`stream`) and trials (:func:`run_trials`).

They run any loop of the protocol in :mod:`mfacjax.base` and import no block, loop, tuning or
study module (checked by ``tests/test_architecture.py``).
"""

from mfacjax.sim.montecarlo import seed_keys, seed_sharding, simulate
from mfacjax.sim.result import NEVER, Result, save_npz, write_text_atomic
from mfacjax.sim.rollout import METRICS_ONLY, SaveAt, rollout
from mfacjax.sim.streaming import stream
from mfacjax.sim.summary import (
    cvar,
    failure_counts,
    failure_probability,
    summarize_metrics,
    summarize_seeds,
    wilson_interval,
)
from mfacjax.sim.trials import Trials, run_trials

__all__ = [
    "METRICS_ONLY",
    "NEVER",
    "Result",
    "SaveAt",
    "Trials",
    "cvar",
    "failure_counts",
    "rollout",
    "run_trials",
    "failure_probability",
    "save_npz",
    "seed_keys",
    "seed_sharding",
    "simulate",
    "stream",
    "summarize_metrics",
    "summarize_seeds",
    "wilson_interval",
    "write_text_atomic",
]
