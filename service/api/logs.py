"""Logging of ``fusionnav serve``: uvicorn's configuration plus the service's own loggers.

Without it the ``service.*`` and ``client.*`` loggers (the control plane's endpoints, the
planner warm-up, a Zenoh failure) have no handler and their INFO lines are lost. A Zenoh failure
at start-up is logged by the robot lifespan as one line; the traceback Starlette hands uvicorn
for it says nothing more and is dropped. The access log holds paths without their query string:
a query can carry a secret (``?access_token=...``, which the service refuses, is still what
some clients send).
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


class PathsOnly(logging.Filter):
    """Cuts the query string off every path in an access-log line (uvicorn passes the request
    target, query included, as an argument of the line)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.args, tuple):
            record.args = tuple(arg.split("?", 1)[0] if isinstance(arg, str)
                                and arg.startswith("/") else arg for arg in record.args)
        return True


def log_config(level: str) -> dict[str, Any]:
    """uvicorn's ``LOGGING_CONFIG`` with ``service`` and ``client`` on its default handler at
    ``level`` (a uvicorn log level name)."""
    from uvicorn.config import LOGGING_CONFIG

    config = copy.deepcopy(LOGGING_CONFIG)
    config["filters"] = {"one_line_startup": {"()": OneLineStartupErrors},
                         "paths_only": {"()": PathsOnly}}
    config["loggers"]["uvicorn.error"]["filters"] = ["one_line_startup"]
    config["loggers"]["uvicorn.access"]["filters"] = ["paths_only"]
    for name in OWN_LOGGERS:
        config["loggers"][name] = {"handlers": ["default"], "level": level.upper(),
                                   "propagate": False}
    return config
