"""The pure planning and control algorithms of fusionnav.

Imports numpy, scipy and numba only: never fastapi, zenoh or pydantic (a test enforces it).
"""

from .cancel import CancelToken
from .errors import (
    GoalOccupied,
    GoalOutsideMap,
    InvalidMap,
    InvalidOptions,
    NoPathFound,
    PlanningCancelled,
    PlanningError,
    PlanningTimeout,
    StartOccupied,
    StartOutsideMap,
)
from .grid import GridMap
from .mapfiles import load_map
from .options import PlannerOptions
from .planners import PLANNERS, GridPlanner, plan
from .result import PathStats, PlanResult
from .types import Obstacle, RobotState, Twist

__all__ = [
    "PLANNERS",
    "CancelToken",
    "GoalOccupied",
    "GoalOutsideMap",
    "GridMap",
    "GridPlanner",
    "InvalidMap",
    "InvalidOptions",
    "NoPathFound",
    "Obstacle",
    "PathStats",
    "PlanResult",
    "PlannerOptions",
    "PlanningCancelled",
    "PlanningError",
    "PlanningTimeout",
    "RobotState",
    "StartOccupied",
    "StartOutsideMap",
    "Twist",
    "load_map",
    "plan",
]
