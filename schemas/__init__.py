"""Pydantic v2 wire models shared by the fusionnav service and its clients.

SI units, REP-103 frames, ``nav_msgs/OccupancyGrid`` semantics. ``schemas.robot`` holds the
robot-link models (Zenoh payloads and ``/v1/robots``).
"""

from .base import Finite, NonNegative, Point2D, WireModel
from .errors import PROBLEM_MEDIA_TYPE, ErrorCode, FieldError, Problem
from .health import Health, Readiness, ZenohReadiness
from .maps import MapId, MapInfo, MapList, MapOrigin, OccupancyGrid
from .planning import PathStats, PlannerName, PlanOptions, PlanRequest, PlanResponse, PlanStats

__all__ = [
    "PROBLEM_MEDIA_TYPE",
    "ErrorCode",
    "FieldError",
    "Finite",
    "Health",
    "MapId",
    "MapInfo",
    "MapList",
    "MapOrigin",
    "NonNegative",
    "OccupancyGrid",
    "PathStats",
    "PlanOptions",
    "PlanRequest",
    "PlanResponse",
    "PlanStats",
    "PlannerName",
    "Point2D",
    "Problem",
    "Readiness",
    "WireModel",
    "ZenohReadiness",
]
