"""FastAPI dependencies: the running :class:`PlanningRuntime` (its ``settings``, ``store``,
``cache``, ``metrics``); extra routers use them too."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from .runtime import PlanningRuntime


async def get_runtime(request: Request) -> PlanningRuntime:
    return request.app.state.runtime


Runtime = Annotated[PlanningRuntime, Depends(get_runtime)]
