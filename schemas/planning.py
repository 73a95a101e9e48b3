"""Plan requests and responses of ``POST /v1/plan``."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from .base import NonNegative, Number, Point2D, WireModel, exactly_one
from .maps import MapId, OccupancyGrid

PlannerName = Literal["jps", "improved_astar", "astar"]
"""``jps`` (the default): jump point search, key points, Floyd, any-angle shortening;
``improved_astar``: the paper's pipeline; ``astar``: classic exact A* + key points + Floyd."""


class PlanOptions(WireModel):
    """Planner options (the defaults are those of the core's ``PlannerOptions``, except the
    footprint).

    The inflation radius is ``robot_radius + safety_margin``; the service bounds it and the time
    budget (``422`` beyond the bounds). Omitted, ``robot_radius`` and ``safety_margin`` are the
    service's default footprint and margin, the ones ``navigate`` drives a robot with
    (``GET /v1/defaults``; 0.2 m and 0.05 m), not a point robot: give ``0`` for a point. The
    response states the values planned for.
    """

    robot_radius: NonNegative | None = Field(
        None, le=10, description="robot footprint radius [m]; omitted: the service's default "
                                 "(GET /v1/defaults, the footprint navigate drives)")
    safety_margin: NonNegative | None = Field(
        None, le=10, description="extra distance kept from obstacles [m]; omitted: the "
                                 "service's default (GET /v1/defaults)")
    direction_mode: Literal[8, 5, 3] = Field(
        5, description="improved A* only: expand the 5 (or 3) directions within 90 (45) degrees "
                       "of the bearing to the goal, or all 8")
    heuristic_factor: NonNegative = Field(
        1.0, le=100, description="improved A* only: k in the adaptive weight w(n) = 1 + k r(n) / R")
    fallback: bool = Field(True, description="improved A* only: re-open pruned directions when "
                                             "the pruned search exhausts")
    weight: Number = Field(
        1.2, ge=1.0, le=100, allow_inf_nan=False,
        description="jps only: heuristic weight w >= 1; the raw path costs at most w times the "
                    "optimum (1: exact)")
    key_points: bool = Field(True, description="run key-point selection on the raw path")
    floyd: bool = Field(True, description="run Floyd shortening on the key points")
    exact_safe_distance: bool = Field(
        True, description="key-point and Floyd shortcuts keep robot_radius + safety_margin from "
                          "every obstacle square, measured exactly (off: line of sight on the "
                          "inflated grid only)")
    any_angle: bool = Field(
        True, description="jps only: pull the smoothed path's bends tight (exact free and "
                          "safe-distance tests)")
    time_budget_ms: Number | None = Field(
        None, gt=0, allow_inf_nan=False,
        description="search time budget [ms], counted from the request's arrival; omitted: the "
                    "service default")


class PlanRequest(WireModel):
    """Plan from ``start`` to ``goal`` [m, map frame] on a stored map (``map_id``) or on a map
    given inline (``map``): exactly one of the two."""

    map_id: MapId | None = None
    map: OccupancyGrid | None = None
    start: Point2D
    goal: Point2D
    planner: PlannerName = "jps"
    options: PlanOptions = PlanOptions()

    @model_validator(mode="after")
    def _one_map(self) -> PlanRequest:
        return exactly_one(self, "map_id", "map")


class PathStats(WireModel):
    """Geometry of one polyline."""

    length: float = Field(description="[m]")
    turns: int = Field(description="vertices where the heading changes")
    turning_angle: float = Field(description="sum of absolute heading changes [rad]")
    min_clearance: float | None = Field(
        description="distance to the nearest obstacle face [m]; null: the map has no obstacle")


class PlanStats(WireModel):
    """Statistics of the raw path, the key points and the smoothed (Floyd-shortened) path."""

    path: PathStats
    key_points: PathStats
    smoothed: PathStats


class PlanResponse(WireModel):
    """A successful plan, the same document from ``POST /v1/plan``, ``fusionnav plan --json`` and
    a robot's ``plan``. ``path`` is the raw search path through cell centres, ``key_points`` its
    key points and ``smoothed`` the Floyd-shortened key points: **the path to follow**. Lengths
    in metres, angles in radians, times in milliseconds."""

    planner: PlannerName
    map_id: MapId | None = Field(
        description="the stored map planned on; null for an inline map or a map file")
    path: list[Point2D]
    key_points: list[Point2D]
    smoothed: list[Point2D]
    raw_length: float = Field(description="length of the raw search path [m]")
    smoothed_length: float = Field(description="length of the smoothed path, the one to follow "
                                               "[m]")
    length: float = Field(
        description="deprecated alias of raw_length [m] (removed in 0.2): read raw_length, or "
                    "smoothed_length for the path to follow",
        deprecated="length is raw_length (the raw search path); read raw_length or "
                   "smoothed_length (the path to follow)")
    min_clearance: float | None = Field(
        description="minimum clearance of the smoothed path [m]; null: the map has no obstacle")
    stats: PlanStats
    expanded: int = Field(description="nodes expanded by the search")
    fallback: bool = Field(description="the pruned search had to re-open pruned directions")
    planning_time_ms: float = Field(description="search plus post-processing [ms]")
    search_time_ms: float = Field(description="[ms]")
    postprocess_time_ms: float = Field(description="key points, Floyd and statistics [ms]")
    robot_radius: float | None = Field(
        None, description="the footprint radius planned for [m] (the request's, else the "
                          "service's default)")
    safety_margin: float | None = Field(None, description="the margin planned for [m]")
