"""FastAPI dependencies: the running :class:`PlanningRuntime` (its ``settings``, ``store``,
``cache``, ``metrics``) and the parts the control plane's lifespan puts on ``app.state``;
extra routers use them too."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Depends, Path, Request

from schemas import ErrorCode
from service.control import ControlPlane
from service.control.coordination import Coordinator

from .errors import ServiceError
from .runtime import PlanningRuntime


async def get_runtime(request: Request) -> PlanningRuntime:
    return request.app.state.runtime


Runtime = Annotated[PlanningRuntime, Depends(get_runtime)]
RobotIdPath = Annotated[str, Path(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_-]+$",
                                  description="robot id (letters, digits, '_', '-')")]


def control_part(request: Request, name: str, what: str) -> Any:
    """``app.state.<name>``, set while the control plane runs; else ``503 NOT_READY`` saying
    why ``what`` is not available (the plane's open error, or ``not started``)."""
    part = getattr(request.app.state, name, None)
    if part is None:
        reason = getattr(request.app.state, "control_error", None) or "not started"
        raise ServiceError(ErrorCode.NOT_READY, f"{what} is not available: {reason}")
    return part


def get_control(request: Request) -> ControlPlane:
    return control_part(request, "control", "robot control")


Control = Annotated[ControlPlane, Depends(get_control)]


def get_coordinator(request: Request, plane: Control) -> Coordinator:
    return request.app.state.coordinator


Coordination = Annotated[Coordinator, Depends(get_coordinator)]
