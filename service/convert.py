"""The one place converting between the wire schemas (``schemas``) and the core's types.

Maps: :class:`schemas.OccupancyGrid` <-> :class:`~service.core.GridMap`, raw int8 uploads, store
records -> :class:`schemas.MapInfo`. Plans: :class:`schemas.PlanOptions` -> the core's keyword
options, :class:`~service.core.PlanResult` -> :class:`schemas.PlanResponse`. Robots
(``schemas.robot``): odometry and obstacle reports -> core states and obstacles, controller and
navigation options -> the core's option objects, navigator events -> wire events, a robot's
route ahead (the traffic rule's waypoints, speed, distance remaining) <-> ``RouteAhead``.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Callable
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic_core import to_json

from schemas import (
    MapInfo,
    MapOrigin,
    OccupancyGrid,
    PlanOptions,
    PlanResponse,
    Point2D,
)
from schemas.base import WireModel
from schemas.robot import (
    MAX_ROUTE_POINTS,
    ControllerOptions,
    EventKind,
    NavEvent,
    NavigateRequest,
    NavigationOptions,
    NavState,
    Odometry,
    RouteAhead,
    SensingState,
)
from service.core import (
    GridMap,
    InvalidMap,
    InvalidOptions,
    PlannerOptions,
    PlanResult,
    RobotState,
)
from service.core import PathStats as CorePathStats
from service.core.dwa import DWAOptions
from service.core.traffic import Route
from service.store import MapRecord

if TYPE_CHECKING:
    from service.core.nav.codes import NavState as CoreNavState
    from service.core.nav.navigator import NavStatus
    from service.core.nav.options import NavigatorOptions
    from service.core.nav.state import NavEvent as CoreNavEvent

# ------------------------------------------------------------------------------- maps


def grid_from_raw(raw: bytes, width: int, height: int, resolution: float,
                  origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> GridMap:
    """``width * height`` int8 cells, row-major from the bottom-left -> :class:`GridMap`."""
    if len(raw) != width * height:
        raise InvalidMap(f"the body has {len(raw)} bytes, expected width*height = "
                         f"{width * height} int8 cells", field="data", value=len(raw))
    data = np.frombuffer(raw, dtype=np.int8).reshape(height, width)
    return GridMap(data, resolution, origin)


def grid_from_occupancy(msg: OccupancyGrid) -> GridMap:
    """A validated :class:`schemas.OccupancyGrid` -> :class:`GridMap`."""
    origin = (msg.origin.x, msg.origin.y, msg.origin.yaw)
    if msg.data_base64 is not None:
        return grid_from_raw(msg.data_base64, msg.width, msg.height, msg.resolution, origin)
    data = np.asarray(msg.data, dtype=np.int8).reshape(msg.height, msg.width)
    return GridMap(data, msg.resolution, origin)


def occupancy_from_grid(grid: GridMap, *, name: str | None = None,
                        compact: bool = True) -> OccupancyGrid:
    """:class:`GridMap` -> :class:`schemas.OccupancyGrid`, cells as ``data_base64`` when
    ``compact`` (fast) else as the ``data`` list."""
    raw = grid.data.tobytes()
    cells = {"data_base64": base64.b64encode(raw).decode("ascii")} if compact else {
        "data": grid.data.ravel().tolist()}
    ox, oy, oyaw = grid.origin
    return OccupancyGrid.model_validate({
        "width": grid.width, "height": grid.height, "resolution": grid.resolution,
        "origin": {"x": ox, "y": oy, "yaw": oyaw}, "name": name, **cells})


def map_info(record: MapRecord) -> MapInfo:
    """A store record -> :class:`schemas.MapInfo`."""
    ox, oy, oyaw = record.origin
    return MapInfo(id=record.id, name=record.name, width=record.width, height=record.height,
                   resolution=record.resolution, origin=MapOrigin(x=ox, y=oy, yaw=oyaw),
                   created_at=datetime.fromtimestamp(record.created_at, UTC),
                   stored_bytes=record.stored_bytes)


# ------------------------------------------------------------------------------ plans


DEFAULT_FOOTPRINT = (DWAOptions.robot_radius, DWAOptions.safety_margin)
"""``(robot_radius, safety_margin)`` [m] of a request that gives none: the controller's
defaults, the footprint a navigation drives with."""


def footprint(options: PlanOptions | None,
              default: tuple[float, float] = DEFAULT_FOOTPRINT) -> tuple[float, float]:
    """``(robot_radius, safety_margin)`` [m] of ``options``, ``default`` where omitted."""
    if options is None:
        return default
    radius, margin = options.robot_radius, options.safety_margin
    return (default[0] if radius is None else radius, default[1] if margin is None else margin)


def planner_options(options: PlanOptions,
                    default: tuple[float, float] = DEFAULT_FOOTPRINT) -> dict[str, object]:
    """Wire options -> keyword options of :func:`service.core.plan` (the time budget becomes the
    request's cancel-token deadline instead; an omitted footprint is ``default``)."""
    radius, margin = footprint(options, default)
    return {**options.model_dump(exclude={"time_budget_ms"}), "robot_radius": radius,
            "safety_margin": margin}


def wire_field(field: str | None) -> str | None:
    """The request field a core error names: option names become ``options.<name>`` and the
    core's ``time_budget`` [s] the wire's ``options.time_budget_ms``."""
    if field == "time_budget":
        return "options.time_budget_ms"
    if field in PlanOptions.model_fields:
        return f"options.{field}"
    return field


def point(p: Point2D) -> tuple[float, float]:
    return p.x, p.y


def _points(points: np.ndarray) -> list[dict[str, float]]:
    return [{"x": x, "y": y} for x, y in points.tolist()]


def finite(value: float) -> float | None:
    """``None`` for an infinite clearance (no obstacle): JSON has no infinity."""
    return value if math.isfinite(value) else None


def _stats(stats: CorePathStats) -> dict[str, float | int | None]:
    return {"length": stats.length, "turns": stats.turns, "turning_angle": stats.turning_angle,
            "min_clearance": finite(stats.min_clearance)}


def plan_response_body(result: PlanResult, map_id: str | None,
                       planned_for: tuple[float, float] | None = None,
                       points: Callable[[np.ndarray], Any] = _points) -> dict[str, Any]:
    """A core :class:`PlanResult` -> the JSON-ready body of a :class:`schemas.PlanResponse`
    (lengths [m], angles [rad], times [ms]; an infinite clearance as ``None``;
    ``planned_for``: the ``(robot_radius, safety_margin)`` [m] it was planned for; ``points``
    writes a polyline). Plain dicts, because building a model per path point costs more than
    the rest of the request; :func:`plan_response` validates the same body into the model."""
    radius, margin = planned_for if planned_for is not None else (None, None)
    return {
        "robot_radius": radius,
        "safety_margin": margin,
        "planner": result.planner,
        "map_id": map_id,
        "path": points(result.path),
        "key_points": points(result.key_points),
        "smoothed": points(result.smoothed),
        "raw_length": result.raw_length,
        "smoothed_length": result.smoothed_length,
        "length": result.raw_length,  # deprecated alias, removed in 0.2
        "min_clearance": finite(result.min_clearance),
        "stats": {"path": _stats(result.path_stats),
                  "key_points": _stats(result.key_points_stats),
                  "smoothed": _stats(result.smoothed_stats)},
        "expanded": result.expanded,
        "fallback": result.fallback,
        "planning_time_ms": result.planning_time * 1e3,
        "search_time_ms": result.search_time * 1e3,
        "postprocess_time_ms": result.postprocess_time * 1e3,
    }


def _points_json(points: np.ndarray) -> bytes:
    """``to_json(_points(points))``, written from the array's nested list (``[[x,y],...]``,
    which holds no ``{``, ``}`` nor ``:``) by three byte replacements: a tenth of the cost of
    building and encoding a dict per point, the same bytes (the same float writer)."""
    pairs = to_json(points.tolist())
    if pairs == b"[]":
        return pairs
    return (b'[{"x":' + pairs[2:-2].replace(b"],[", b"\0").replace(b",", b',"y":')
            .replace(b"\0", b'},{"x":') + b"}]")


def plan_response_json(result: PlanResult, map_id: str | None,
                       planned_for: tuple[float, float] | None = None) -> bytes:
    """``to_json(plan_response_body(...))``, the same bytes with the polylines written by
    :func:`_points_json`: each is first a marker string (a NUL and its index: no map id nor
    planner name holds a NUL), replaced in the encoded body."""
    polylines: list[bytes] = []

    def held(points: np.ndarray) -> str:
        polylines.append(_points_json(points))
        return f"\0{len(polylines) - 1}"

    out = to_json(plan_response_body(result, map_id, planned_for, held))
    for i, written in enumerate(polylines):
        out = out.replace(to_json(f"\0{i}"), written, 1)
    return out


def plan_response(result: PlanResult, map_id: str | None,
                  planned_for: tuple[float, float] | None = None) -> PlanResponse:
    """A core :class:`PlanResult` -> :class:`schemas.PlanResponse`."""
    return PlanResponse.model_validate(plan_response_body(result, map_id, planned_for))


# ------------------------------------------------------------------------------ robots


def robot_state(odom: Odometry, stamp: float) -> RobotState:
    """Wire odometry -> core :class:`RobotState` stamped ``stamp`` [s] (the caller's clock)."""
    p = odom.pose
    return RobotState(p.x, p.y, p.theta, odom.v, odom.omega, stamp)


def route_ahead(path: np.ndarray | None, speed: float, remaining: float, **fields: Any
                ) -> RouteAhead:
    """The traffic rule's view of a navigation (a :class:`service.core.traffic.Route`,
    unpacked: the waypoints ahead, or ``None`` for none) -> ``RouteAhead`` with ``fields``
    (``seq``, ``stamp``, ``source``, ``epoch``, ``session_id``, ``map_id``); waypoints beyond
    ``MAX_ROUTE_POINTS`` are cut, a non-finite distance remaining is sent as 0."""
    points = [] if path is None else np.asarray(path, dtype=float)[:MAX_ROUTE_POINTS].tolist()
    return RouteAhead(waypoints=points, speed=speed,
                      distance_remaining=remaining if math.isfinite(remaining) else 0.0,
                      **fields)


def route_path(route: RouteAhead) -> Route:
    """``RouteAhead`` -> the traffic rule's :class:`~service.core.traffic.Route`, as
    :func:`service.core.traffic.route_of` gives it for a local navigation."""
    path = np.array(route.waypoints, dtype=float) if route.waypoints else None
    return Route(path, route.speed, route.distance_remaining)


def _set_fields(options: WireModel) -> dict[str, Any]:
    return options.model_dump(exclude_none=True)


MAX_ROLLOUT_POINTS = 50_000
"""What one control step of a driven robot may roll out and score
(:attr:`DWAOptions.rollout_points`): what a control period affords with a fleet to drive."""


def dwa_options(options: ControllerOptions, dt: float) -> DWAOptions:
    """Wire controller options -> :class:`DWAOptions` with the service's control period ``dt``
    [s] (omitted fields keep the core defaults; raises ``InvalidOptions``, also beyond
    ``MAX_ROLLOUT_POINTS``)."""
    dwa = DWAOptions(**_set_fields(options), dt=dt)
    if dwa.rollout_points > MAX_ROLLOUT_POINTS:
        raise InvalidOptions(
            f"v_samples x w_samples x (predict_time / sim_step) is {dwa.rollout_points}, more "
            f"than {MAX_ROLLOUT_POINTS} rollout points per control step", field="v_samples",
            value=dwa.v_samples)
    return dwa


def navigator_options(options: NavigationOptions, planner: str,
                      **defaults: Any) -> NavigatorOptions:
    """Wire navigation options -> :class:`NavigatorOptions`; ``defaults`` (the service's
    settings, e.g. ``sensor_timeout``) apply to the fields the request leaves out (raises
    ``InvalidOptions``)."""
    from service.core.nav.options import NavigatorOptions

    fields = {**defaults, **_set_fields(options)}
    return NavigatorOptions(planner=planner, **fields)


def navigation_planner_options(options: PlanOptions | None, dwa: DWAOptions) -> PlannerOptions:
    """The global planner's options of a navigation: the request's, or an inflation of the
    controller's ``robot_radius + safety_margin`` when it gives none (or omits them)."""
    if options is None:
        return PlannerOptions(robot_radius=dwa.robot_radius, safety_margin=dwa.safety_margin)
    return PlannerOptions.from_kwargs(**planner_options(options, (dwa.robot_radius,
                                                                  dwa.safety_margin)))


def nav_event(event: CoreNavEvent, stamp: float) -> NavEvent:
    """A navigator event -> wire event stamped ``stamp`` [s, wall clock]."""
    reason = None if event.reason is None else event.reason.value
    return NavEvent(stamp=stamp, kind=EventKind(event.kind.value), message=event.message,
                    reason=reason, key_point=event.key_point)


def navigate_options(req: NavigateRequest, period: float, default_budget_ms: float, *,
                     sensor_timeout: float = 0.5, sensor_lost_timeout: float = 5.0
                     ) -> tuple[PlannerOptions, DWAOptions, NavigatorOptions]:
    """The global planner, controller and navigator options of a navigate request, with the
    service's control ``period`` [s], its sensor timeouts [s] where the request gives none and,
    when the request gives none, ``default_budget_ms`` [ms] as the planner's time budget.
    Raises ``InvalidOptions`` naming the request's field (``controller.max_speed``,
    ``navigation.max_replans``...)."""
    from dataclasses import replace

    def prefixed(name: str, exc: InvalidOptions) -> InvalidOptions:
        return InvalidOptions(exc.message, field=f"{name}.{exc.field}", value=exc.value)

    try:
        dwa = dwa_options(req.controller, period)
    except InvalidOptions as exc:
        raise prefixed("controller", exc) from exc
    try:
        nav = navigator_options(req.navigation, req.planner, sensor_timeout=sensor_timeout,
                                sensor_lost_timeout=sensor_lost_timeout)
    except InvalidOptions as exc:
        raise prefixed("navigation", exc) from exc
    planner = navigation_planner_options(req.options, dwa)
    budget_ms = (req.options.time_budget_ms if req.options is not None else None) \
        or default_budget_ms
    return replace(planner, time_budget=budget_ms / 1e3), dwa, nav


def nav_state(state: CoreNavState) -> NavState:
    """The core's navigation state -> the wire's (the same values; the wire adds
    ``cancelled``)."""
    return NavState(state.value)


def navigation_field(field: str | None) -> str | None:
    """The navigate request's field at fault for a core error's ``field``: the goal is the
    request's ``goal``, options are ``options.<name>``; the start is the robot's own pose (no
    request field)."""
    return None if field in (None, "start") else wire_field(field)


def status_fields(status: NavStatus) -> dict[str, Any]:
    """The navigator's part of a :class:`schemas.robot.NavigationStatus`: state, reason,
    message, field at fault, sensing, warning and the intervention counts."""
    counts = status.interventions
    return {"state": nav_state(status.state),
            "reason": None if status.reason is None else status.reason.value,
            "message": status.message, "field": navigation_field(status.field),
            "sensing": SensingState(status.sensing.value), "warning": status.warning,
            "guard_interventions": counts.guard, "rotations": counts.rotations,
            "sensor_stale_seconds": counts.sensor_stale_seconds}
