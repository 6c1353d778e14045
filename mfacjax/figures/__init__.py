"""Every figure of the package, in one place.

Figures take results and plain data (arrays, summaries, metadata strings, a dict of controller
styles ``{name: {"label": …, "color": …, "ls": …}}``), never study objects; each returns a
pyplot-managed :class:`matplotlib.figure.Figure` (shown inline in Jupyter), and
:func:`save` writes one atomically and closes it. The multi-figure writers take an optional
``progress(name)`` callback, called before each figure is drawn.

Modules:
    ``common``      the seed-band rule (mean and p05–p95 over the seeds still valid at each
                    sample), masking after ``k_fail``, styles, legends, :func:`save`;
    ``paper``       the benchmark (paper Figs. 3/4), observer and MIMO studies, one signal of
                    a batch (``Result.plot``); also importable as :mod:`mfacjax.plotting`;
    ``lv2``         figure 6 of the AUV scenario Lv.2, its top view and depth, the learning curve;
    ``montecarlo``  per-seed histogram, robustness maps, replay of one seed;
    ``tuning``      loss, gain trajectories and the closed loop before and after tuning;
    ``maneuvers``   the standard manoeuvring trials;
    ``worst_case``  the worst-case searches.
"""

from __future__ import annotations

from mfacjax.figures import common, lv2, maneuvers, montecarlo, paper, tuning, worst_case
from mfacjax.figures.common import BAND_RULE, Band, mask_after, nanquantile, save, seed_band
from mfacjax.figures.paper import plot_benchmark, plot_mimo, plot_observer, plot_runs

__all__ = [
    "BAND_RULE",
    "Band",
    "common",
    "lv2",
    "maneuvers",
    "mask_after",
    "montecarlo",
    "nanquantile",
    "paper",
    "plot_benchmark",
    "plot_mimo",
    "plot_observer",
    "plot_runs",
    "save",
    "seed_band",
    "tuning",
    "worst_case",
]
