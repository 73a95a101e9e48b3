"""Bodies of ``/healthz`` and ``/readyz``."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from .base import WireModel


class Health(WireModel):
    """The process is alive."""

    status: Literal["ok"] = "ok"


class ZenohReadiness(WireModel):
    """The robot control plane: its Zenoh session, as configured."""

    open: bool = Field(description="the Zenoh session is open: robot control is available")
    required: bool = Field(
        description="FUSIONNAV_ZENOH_REQUIRED: a Zenoh failure stops the service at start-up")
    mode: Literal["peer", "client", "router"] = Field(description="Zenoh session mode")
    listen: list[str] = Field(description="endpoints the session listens on")
    connect: list[str] = Field(description="endpoints the session connects to")
    error: str | None = Field(None, description="why the session could not open")


class Readiness(WireModel):
    """Whether the service can do all it runs: the store is open, the planner kernels are warm
    and, in a service with robot control, the Zenoh session is open. ``ready`` is the AND of
    the parts (``503`` otherwise) and ``reasons`` says, one line per part, what is not ready."""

    ready: bool
    store_open: bool
    planner_warm: bool
    zenoh: ZenohReadiness | None = Field(
        None, description="the robot control plane; null: this app runs without one")
    reasons: list[str] = Field(default_factory=list,
                               description="what is not ready, one line per part; empty: ready")
