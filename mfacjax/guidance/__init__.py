"""Guidance and navigation: 3-D line-of-sight guidance (LOS / ILOS / ALOS) along waypoint paths,
the path errors, and the navigation filter that feeds the guidance its position."""

from mfacjax.guidance.los import MODES, LOS, LOSInputs, LOSOutputs, LOSParams, LOSState
from mfacjax.guidance.navigation import Navigation, NavigationOutputs, NavigationParams, NavigationState
from mfacjax.guidance.paths import LV2_WAYPOINTS, distance_to_path, helix, lawnmower, path_errors, path_length, waypoints

__all__ = [
    "LOS", "LOSInputs", "LOSOutputs", "LOSParams", "LOSState", "LV2_WAYPOINTS", "MODES", "Navigation",
    "NavigationOutputs", "NavigationParams", "NavigationState", "distance_to_path", "helix", "lawnmower",
    "path_errors", "path_length", "waypoints",
]
