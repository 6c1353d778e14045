"""Alias of :mod:`mfacjax.figures.paper`, kept so that existing imports keep working.

Every figure of the package lives in :mod:`mfacjax.figures` (``paper``, ``lv2``,
``montecarlo``, ``tuning``, ``maneuvers``, ``worst_case``; shared rules in
``figures.common``). This module re-exports the paper figures and the helpers that were
defined here: ``from mfacjax.plotting import plot_benchmark`` and
``from mfacjax.figures import plot_benchmark`` give the same function.
"""

from __future__ import annotations

from mfacjax.figures.common import save, seed_band
from mfacjax.figures.paper import (
    BAND_DESCRIPTION,
    LOG_MIN_SPAN,
    MAX_PLOT_SEEDS,
    PAPER_SWITCH,
    SWITCH_ZOOM,
    SeedSelection,
    data_model_residual,
    plot_benchmark,
    plot_mimo,
    plot_observer,
    plot_runs,
    select_seeds,
    sliding_variance,
)

__all__ = [
    "BAND_DESCRIPTION",
    "LOG_MIN_SPAN",
    "MAX_PLOT_SEEDS",
    "PAPER_SWITCH",
    "SWITCH_ZOOM",
    "SeedSelection",
    "data_model_residual",
    "plot_benchmark",
    "plot_mimo",
    "plot_observer",
    "plot_runs",
    "save",
    "seed_band",
    "select_seeds",
    "sliding_variance",
]
