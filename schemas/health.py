"""Bodies of ``/healthz`` and ``/readyz``."""

from __future__ import annotations

from typing import Literal

from .base import WireModel


class Health(WireModel):
    """The process is alive."""

    status: Literal["ok"] = "ok"


class Readiness(WireModel):
    """Whether the service can answer plans: the store is open and the planner kernels are warm."""

    ready: bool
    store_open: bool
    planner_warm: bool
