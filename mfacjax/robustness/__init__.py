"""Robustness studies of a loop with fixed gains: the worst-case disturbance within a bound
(:mod:`mfacjax.robustness.worst_case`)."""

from mfacjax.robustness import worst_case
from mfacjax.robustness.worst_case import WorstCase, plot, report, search

__all__ = ["WorstCase", "plot", "report", "search", "worst_case"]
