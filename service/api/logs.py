"""Logging of ``fusionnav serve``: uvicorn's configuration plus the service's own loggers.

Without it the ``service.*`` and ``client.*`` loggers (the control plane's endpoints, the
planner warm-up, a Zenoh failure) have no handler and their INFO lines are lost. A Zenoh failure
at start-up is logged by the robot lifespan as one line; the traceback Starlette hands uvicorn
for it says nothing more and is dropped.
"""

from __future__ import annotations

import copy
import logging
from typing import Any

OWN_LOGGERS = ("service", "client")
QUIET_STARTUP_ERRORS = ("ZenohOpenError",)


class OneLineStartupErrors(logging.Filter):
    """Drops the start-up traceback of an error the service already logged as one line."""

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        return not (text.startswith("Traceback")
                    and any(name in text for name in QUIET_STARTUP_ERRORS))


def log_config(level: str) -> dict[str, Any]:
    """uvicorn's ``LOGGING_CONFIG`` with ``service`` and ``client`` on its default handler at
    ``level`` (a uvicorn log level name)."""
    from uvicorn.config import LOGGING_CONFIG

    config = copy.deepcopy(LOGGING_CONFIG)
    config["filters"] = {"one_line_startup": {"()": OneLineStartupErrors}}
    config["loggers"]["uvicorn.error"]["filters"] = ["one_line_startup"]
    for name in OWN_LOGGERS:
        config["loggers"][name] = {"handlers": ["default"], "level": level.upper(),
                                   "propagate": False}
    return config
