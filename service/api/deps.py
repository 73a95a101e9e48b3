"""FastAPI dependencies: the running :class:`PlanningRuntime` and the settings."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from service.settings import Settings

from .runtime import PlanningRuntime


def get_runtime(request: Request) -> PlanningRuntime:
    return request.app.state.runtime


def get_settings(request: Request) -> Settings:
    return request.app.state.runtime.settings


Runtime = Annotated[PlanningRuntime, Depends(get_runtime)]
AppSettings = Annotated[Settings, Depends(get_settings)]
