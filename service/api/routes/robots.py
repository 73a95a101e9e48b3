"""``/v1/robots``: robots heard of over Zenoh and their navigation sessions (thin handlers
over the control plane that :mod:`service.api.control` opens for the app's life; while it is
not open they answer ``503 NOT_READY``)."""

from __future__ import annotations

import functools
import logging

from anyio import to_thread
from fastapi import APIRouter, Response

from schemas import ErrorCode
from schemas.robot import NavigateRequest, NavigateResponse, RobotDetail, RobotList, RobotSummary
from service import convert
from service.control import ControlError
from service.core import InvalidOptions

from ..auth import require
from ..deps import Control, Coordination, RobotIdPath, Runtime
from ..errors import ServiceError, problem_responses
from ..responses import model_response
from .robot_config import Configs

log = logging.getLogger(__name__)

router = APIRouter(prefix="/v1/robots", tags=["robots"])


def _problem(exc: ControlError) -> ServiceError:
    """A control-plane error as the problem the client gets."""
    try:
        code = ErrorCode(exc.code)
    except ValueError:
        code = ErrorCode.VALIDATION_ERROR
    return ServiceError(code, exc.message, field=exc.field)


_ERRORS = problem_responses(ErrorCode.ROBOT_NOT_FOUND, ErrorCode.NOT_READY)
_NAVIGATE_ERRORS = problem_responses(
    ErrorCode.ROBOT_NOT_FOUND, ErrorCode.NO_ODOMETRY, ErrorCode.MAP_NOT_FOUND,
    ErrorCode.START_OUTSIDE_MAP, ErrorCode.GOAL_OUTSIDE_MAP, ErrorCode.START_OCCUPIED,
    ErrorCode.GOAL_OCCUPIED, ErrorCode.NO_VALID_PATH, ErrorCode.TIMEOUT,
    ErrorCode.VALIDATION_ERROR, ErrorCode.SENSOR_LOST, ErrorCode.NOT_READY)


@router.get("", response_model=RobotList, responses=_ERRORS, summary="List the robots",
            dependencies=[require("robots:read")])
async def list_robots(plane: Control) -> Response:
    """Every robot heard of (odometry or liveliness), with its latest navigation status and its
    link ``warnings``; the list's own ``warnings`` are recent samples of ids that got no record
    (an id breaking the rule, obstacles before odometry)."""
    return model_response(RobotList(robots=plane.summaries(),
                                    warnings=plane.registry.faults.recent_warnings()))


@router.get("/{robot_id}", response_model=RobotDetail, responses=_ERRORS,
            summary="A robot, its navigation, plan and trajectory",
            dependencies=[require("robots:read")])
async def get_robot(robot_id: RobotIdPath, plane: Control) -> Response:
    try:
        return model_response(plane.detail(robot_id))
    except ControlError as exc:
        raise _problem(exc) from exc


@router.post("/{robot_id}/navigate", status_code=202, response_model=NavigateResponse,
             responses=_NAVIGATE_ERRORS, summary="Drive the robot to a goal",
             dependencies=[require("robots:drive")])
async def navigate(robot_id: RobotIdPath, req: NavigateRequest, runtime: Runtime,
                   plane: Control, coord: Coordination, configs: Configs) -> Response:
    """Plans from the robot's latest odometry on the stored map, then streams one command per
    control period until the goal is reached, the navigation fails, it is cancelled or a new
    goal replaces it. Planning errors answer like ``POST /v1/plan``; ``409 NO_ODOMETRY`` when
    the robot's odometry is missing or stale. Any replica takes the request: it plans here to
    check the goal, then the robot's owner (or the least-loaded live replica) drives it.
    Options the request leaves out come from the robot's stored config
    (``PUT /v1/robots/{id}/config``), else the service defaults (``GET /v1/defaults``)."""
    settings = runtime.settings
    req = configs.apply(robot_id, req)
    grid = await runtime.grid(req.map_id)
    try:
        planner, dwa, nav = convert.navigate_options(
            req, plane.options.timing.period, settings.default_time_budget_ms,
            sensor_timeout=settings.sensor_timeout,
            sensor_lost_timeout=settings.sensor_lost_timeout)
    except InvalidOptions as exc:
        raise ServiceError(ErrorCode.VALIDATION_ERROR, exc.message, field=exc.field) from exc
    if planner.inflation_radius > settings.max_inflation_radius:
        raise ServiceError(ErrorCode.VALIDATION_ERROR,
                           f"the inflation radius is {planner.inflation_radius:g} m, more than "
                           f"the limit of {settings.max_inflation_radius:g} m",
                           field="options.robot_radius")
    assert planner.time_budget is not None  # convert.planner_options always sets one
    budget_ms = planner.time_budget * 1e3
    if budget_ms > settings.max_time_budget_ms:
        raise ServiceError(ErrorCode.VALIDATION_ERROR,
                           f"time_budget_ms is {budget_ms:g}, more than the limit of "
                           f"{settings.max_time_budget_ms:g}", field="options.time_budget_ms")
    call = functools.partial(plane.prepare, robot_id, grid, (req.goal.x, req.goal.y),
                             goal_yaw=req.goal.theta, planner_options=planner, dwa_options=dwa,
                             nav_options=nav)
    try:
        prepared = await to_thread.run_sync(call)
    except ControlError as exc:
        raise _problem(exc) from exc
    session = await to_thread.run_sync(coord.submit, prepared, req)
    assert session.navigator.plan is not None
    body = NavigateResponse(robot_id=robot_id, session_id=session.session_id,
                            status=session.status,
                            plan=convert.plan_response(
                                session.navigator.plan, req.map_id,
                                (planner.robot_radius, planner.safety_margin)),
                            path=session.path())
    return model_response(body, status_code=202)


@router.post("/{robot_id}/cancel", response_model=RobotSummary, responses=_ERRORS,
             summary="Stop the robot", dependencies=[require("robots:drive")])
async def cancel(robot_id: RobotIdPath, plane: Control, coord: Coordination) -> Response:
    """Ends the robot's navigation (``cancelled``) on whichever replica drives it (within one
    control period) and sends a zero command, also when no navigation runs; it can be
    repeated. A robot never heard of is ``404 ROBOT_NOT_FOUND``."""
    try:
        plane.summary(robot_id)  # ROBOT_NOT_FOUND first
        await to_thread.run_sync(coord.cancel, robot_id)
        return model_response(plane.summary(robot_id))
    except ControlError as exc:
        raise _problem(exc) from exc
