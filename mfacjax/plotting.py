"""Alias of :mod:`mfacjax.figures.paper`, kept so that existing imports keep working.

Every figure of the package lives in :mod:`mfacjax.figures` (``paper``, ``lv2``,
``montecarlo``, ``tuning``, ``maneuvers``, ``worst_case``; shared rules in
``figures.common``). This module re-exports the paper figures and the helpers that were
defined here (``save`` and ``seed_band`` now come from ``figures.common``):
``from mfacjax.plotting import plot_benchmark`` and ``from mfacjax.figures import
plot_benchmark`` give the same function.
"""

from __future__ import annotations

from mfacjax.figures import paper as _paper
from mfacjax.figures.common import save, seed_band
from mfacjax.figures.paper import *  # noqa: F403  (the alias: every public name of figures.paper)

__all__ = [*_paper.__all__, "save", "seed_band"]
