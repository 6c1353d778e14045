"""Guidance and navigation: 3-D line-of-sight guidance (LOS / ILOS / ALOS) along paths of lines
and arcs (waypoints with sharp corners or joined by arcs of a turn radius), the path errors and
arc length, the alignment of trials by arc length, and the navigation filter that feeds the
guidance its position."""

from mfacjax.guidance.los import MODES, LOS, LOSInputs, LOSOutputs, LOSParams, LOSState
from mfacjax.guidance.navigation import Navigation, NavigationOutputs, NavigationParams, NavigationState
from mfacjax.guidance.paths import (
    LV2_WAYPOINTS,
    Path,
    PathGeometry,
    arc_length_grid,
    as_path,
    distance_to_path,
    feasible_radius,
    from_grid,
    helix,
    lawnmower,
    path_errors,
    path_from_dict,
    path_length,
    path_projection,
    read_path,
    to_grid,
    waypoints,
)

__all__ = [
    "LOS", "LOSInputs", "LOSOutputs", "LOSParams", "LOSState", "LV2_WAYPOINTS", "MODES", "Navigation",
    "NavigationOutputs", "NavigationParams", "NavigationState", "Path", "PathGeometry", "arc_length_grid", "as_path",
    "distance_to_path", "feasible_radius", "from_grid", "helix", "lawnmower", "path_errors", "path_from_dict",
    "path_length", "path_projection", "read_path", "to_grid", "waypoints",
]
