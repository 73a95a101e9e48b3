"""``GET/PUT/DELETE /v1/robots/{id}/config``: a robot's own settings (footprint, limits,
sensing), stored once and used by every navigate that leaves them out (:meth:`RobotConfigs.apply`).

Kept in this service process's memory (:class:`RobotConfigs` on ``app.state.robot_configs``):
not shared between replicas and lost on restart, so with several replicas put the config to
each one (or give the options in the navigate request). At most ``max_robots`` configs.
"""

from __future__ import annotations

import threading
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Request, Response

from schemas import ErrorCode
from schemas.base import WireModel
from schemas.robot import NavigateRequest, RobotConfig
from service import convert
from service.core import InvalidOptions

from ..auth import require
from ..deps import RobotIdPath, Runtime
from ..errors import ServiceError, problem_responses
from ..responses import model_response

router = APIRouter(prefix="/v1/robots", tags=["robots"])


def _merged(stored: WireModel, given: WireModel) -> WireModel:
    """``given``'s set fields over ``stored``'s."""
    return type(given).model_validate({**stored.model_dump(exclude_none=True),
                                       **given.model_dump(exclude_none=True)})


class RobotConfigs:
    """Robot id -> :class:`RobotConfig`, at most ``limit`` of them."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self._configs: dict[str, RobotConfig] = {}
        self._lock = threading.Lock()

    def get(self, robot_id: str) -> RobotConfig:
        """The robot's config (an empty one when none is stored)."""
        return self._configs.get(robot_id, RobotConfig())

    def put(self, robot_id: str, config: RobotConfig) -> None:
        with self._lock:
            if robot_id not in self._configs and len(self._configs) >= self.limit:
                raise ServiceError(ErrorCode.VALIDATION_ERROR,
                                   f"{self.limit} robot configs are stored already "
                                   f"(FUSIONNAV_MAX_ROBOTS): delete one first", field="robot_id")
            self._configs[robot_id] = config

    def delete(self, robot_id: str) -> None:
        with self._lock:
            self._configs.pop(robot_id, None)

    def apply(self, robot_id: str, req: NavigateRequest) -> NavigateRequest:
        """``req`` with the robot's stored controller and navigation options where it gives
        none (the request's own fields win)."""
        config = self._configs.get(robot_id)
        if config is None:
            return req
        return req.model_copy(update={"controller": _merged(config.controller, req.controller),
                                      "navigation": _merged(config.navigation, req.navigation)})


def get_configs(request: Request) -> RobotConfigs:
    return request.app.state.robot_configs


Configs = Annotated[RobotConfigs, Depends(get_configs)]


def check(config: RobotConfig, period: float) -> None:
    """Raise ``422`` naming the field (``controller.max_speed``...) of an option the core
    refuses, as a navigate would."""
    fields: dict[str, Any] = {"controller": config.controller,
                              "navigation": config.navigation, "planner": "improved_astar",
                              "options": None}  # no goal, no map: only the options are read
    req = NavigateRequest.model_construct(**fields)
    try:
        convert.navigate_options(req, period, 1.0)
    except InvalidOptions as exc:
        raise ServiceError(ErrorCode.VALIDATION_ERROR, exc.message, field=exc.field) from exc


_ERRORS = problem_responses(ErrorCode.VALIDATION_ERROR)


@router.get("/{robot_id}/config", response_model=RobotConfig, summary="A robot's stored config",
            dependencies=[require("robots:read")])
async def get_config(robot_id: RobotIdPath, configs: Configs) -> Response:
    """The robot's stored settings (empty options when none are stored; the robot need not
    be known). Kept in this service process's memory (see PUT)."""
    return model_response(configs.get(robot_id))


@router.put("/{robot_id}/config", response_model=RobotConfig, responses=_ERRORS,
            summary="Store a robot's footprint, limits and sensing",
            dependencies=[require("robots:drive")])
async def put_config(robot_id: RobotIdPath, config: RobotConfig, configs: Configs,
                     runtime: Runtime) -> Response:
    """Replaces the robot's config. Every navigate of this robot then uses its ``controller``
    (footprint ``robot_radius`` / ``safety_margin``, speed and acceleration limits...) and
    ``navigation`` options (``sensing``, timeouts...) for the fields the request leaves out;
    the request's own fields win. Checked like a navigate's options (``422`` naming the
    field). Kept in this service process's memory: not shared with other replicas and lost on
    restart (put it to each replica, or give the options in the navigate request)."""
    check(config, 1.0 / runtime.settings.control_rate)
    configs.put(robot_id, config)
    return model_response(config)


@router.delete("/{robot_id}/config", status_code=204, summary="Forget a robot's config",
               dependencies=[require("robots:drive")])
async def delete_config(robot_id: RobotIdPath, configs: Configs) -> Response:
    """Navigates of the robot use the request and the service defaults again."""
    configs.delete(robot_id)
    return Response(status_code=204)
