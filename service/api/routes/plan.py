"""``POST /v1/plan``: plan on a stored or an inline map."""

from __future__ import annotations

import time

from fastapi import APIRouter, Request, Response

from schemas import ErrorCode, PlanRequest, PlanResponse
from service import convert
from service.core import GridMap, InvalidMap, PlanResult
from service.store import content_id

from ..auth import checked_in_route
from ..body import json_body, openapi_body
from ..errors import ServiceError, problem_responses
from ..runtime import PlanningRuntime
from .maps import check_cells

router = APIRouter(prefix="/v1", tags=["planning"])
_AUTH, _SECURITY = checked_in_route("plan")

_PLAN_ERRORS = problem_responses(
    ErrorCode.START_OUTSIDE_MAP, ErrorCode.GOAL_OUTSIDE_MAP, ErrorCode.START_OCCUPIED,
    ErrorCode.GOAL_OCCUPIED, ErrorCode.NO_VALID_PATH, ErrorCode.VALIDATION_ERROR,
    ErrorCode.INVALID_MAP, ErrorCode.MAP_NOT_FOUND, ErrorCode.MAP_TOO_LARGE,
    ErrorCode.PAYLOAD_TOO_LARGE, ErrorCode.TIMEOUT, ErrorCode.CANCELLED,
    ErrorCode.TOO_MANY_REQUESTS)


def _budget_s(req: PlanRequest, runtime: PlanningRuntime) -> float:
    """The request's time budget [s], checked against the service's bounds."""
    settings = runtime.settings
    opts = req.options
    budget_ms = opts.time_budget_ms or settings.default_time_budget_ms
    if budget_ms > settings.max_time_budget_ms:
        raise ServiceError(ErrorCode.VALIDATION_ERROR,
                           f"time_budget_ms is {budget_ms:g}, more than the limit of "
                           f"{settings.max_time_budget_ms:g}", field="options.time_budget_ms")
    radius = sum(convert.footprint(opts))
    if radius > settings.max_inflation_radius:
        raise ServiceError(ErrorCode.VALIDATION_ERROR,
                           f"the inflation radius robot_radius + safety_margin is {radius:g} m, "
                           f"more than the limit of {settings.max_inflation_radius:g} m",
                           field="options.robot_radius")
    return budget_ms / 1e3


def _inline_grid(req: PlanRequest, runtime: PlanningRuntime) -> GridMap:
    """The request's inline map, parsed once and cached by content id (its EDT is reused)."""
    assert req.map is not None
    check_cells(runtime.settings, req.map.width, req.map.height, field="map.data")
    try:
        grid = convert.grid_from_occupancy(req.map)
    except InvalidMap as exc:
        raise InvalidMap(exc.message, field=f"map.{exc.field}" if exc.field else "map",
                         value=exc.value) from exc
    map_id = content_id(grid)
    cached = runtime.cache.get(map_id)
    if cached is not None:
        return cached
    runtime.cache.put(map_id, grid)
    return grid


@router.post("/plan", response_model=PlanResponse, responses=_PLAN_ERRORS,
             summary="Plan a path from start to goal",
             openapi_extra={**openapi_body(PlanRequest), **_SECURITY})
async def plan(request: Request) -> Response:
    """Runs the chosen planner in the worker pool. The time budget counts from the request's
    arrival, so time spent waiting for a free worker is part of it; a client that disconnects
    cancels its search. Without ``robot_radius`` / ``safety_margin`` it plans for the service's
    default footprint and margin (those navigate drives with, ``GET /v1/defaults``), stated in
    the response's ``robot_radius`` and ``safety_margin``. When ``plan_queue`` plans already
    wait for a worker it answers
    ``429 TOO_MANY_REQUESTS`` with ``Retry-After`` at once instead of queuing without bound."""
    arrival = time.monotonic()
    # the scope check, the body from its bytes and the runtime from app.state, not as FastAPI
    # parameters: FastAPI solves each dependency per request, its body JSON -> dict -> model
    _AUTH.check(request)
    req = await json_body(request, PlanRequest)
    runtime: PlanningRuntime = request.app.state.runtime
    budget = _budget_s(req, runtime)
    grid = req.map_id if req.map_id is not None else _inline_grid(req, runtime)
    map_id, planned_for = req.map_id, convert.footprint(req.options)

    def encode(result: PlanResult) -> bytes:
        return convert.plan_response_json(result, map_id, planned_for)

    body = await runtime.plan(grid, convert.point(req.start), convert.point(req.goal),
                              req.planner, convert.planner_options(req.options),
                              arrival + budget, encode, request.receive)
    return Response(body, media_type="application/json")
