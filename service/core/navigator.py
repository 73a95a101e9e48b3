"""The fusion navigator's public names at their original import path; the navigator lives in
:mod:`service.core.nav` (following, recovering, guarding and sensing in modules of their own)."""

from .nav.maps import CONTROL_GRID_CELLS, ControlMaps, refined
from .nav.navigator import NAV_STATES, SENSED_NOW, FusionNavigator, NavEvent, NavStatus, NavStep
from .nav.options import WAYPOINTS, NavigatorOptions

__all__ = ["CONTROL_GRID_CELLS", "NAV_STATES", "SENSED_NOW", "WAYPOINTS", "ControlMaps",
           "FusionNavigator", "NavEvent", "NavStatus", "NavStep", "NavigatorOptions", "refined"]
