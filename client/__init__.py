"""fusionnav clients: the typed HTTP clients, their errors and the Zenoh robot link (the simulated
robot is ``service.sim``: it runs the service's algorithms).

``from client import PlannerClient, NotFound, RobotLink`` works; each name is imported on first
use (PEP 562), so a robot that only needs :class:`RobotLink` does not import httpx, and the HTTP
client does not import Zenoh.
"""

from __future__ import annotations

import importlib
from typing import Any

_HOME = {
    **dict.fromkeys(("PlannerClient", "AsyncPlannerClient", "occupancy_of", "DEFAULT_URL",
                     "TOKEN_ENV", "FINAL_STATES"), "client.http"),
    **dict.fromkeys(("FusionNavError", "ServiceUnreachable", "InvalidResponse", "WaitTimeout",
                     "ProblemError", "PlanRejected", "NotFound", "InvalidRequest",
                     "PlanningFailed", "Unauthorized", "Forbidden", "TooManyRequests",
                     "NotReady"), "client.errors"),
    "InProcessTransport": "client.inprocess",
    "RobotLink": "client.robot_link",
}

__all__ = sorted(_HOME)


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module 'client' has no attribute {name!r}")
    return getattr(importlib.import_module(_HOME[name]), name)


def __dir__() -> list[str]:
    return __all__
