"""``fusionnav serve``: run the HTTP planning service with uvicorn.

Every option falls back to its ``FUSIONNAV_*`` environment variable, then to the default
(``127.0.0.1:8080``, store under ``./data``). Connections are bounded (docs/security.md): at most
``FUSIONNAV_HTTP_LIMIT_CONCURRENCY`` (1000) open, 503 beyond; idle keep-alive ones closed after
``FUSIONNAV_HTTP_KEEP_ALIVE_TIMEOUT`` (5 s); a request whose headers take longer than
``FUSIONNAV_HTTP_REQUEST_TIMEOUT`` (10 s), or whose body pauses longer, has its connection
closed (:mod:`service.api.connections`); request line plus headers at most
``FUSIONNAV_HTTP_MAX_HEADER_BYTES`` (16 KiB).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from service.settings import Settings

SHUTDOWN_GRACE = 1
"""[s] after SIGTERM (or SIGINT), how long open HTTP requests may still finish before they are
cut off; then the lifespan ends: every driven robot gets its zero command and final status, and
the process exits (within 2 s of the signal, well inside ``docker stop``'s 10 s)."""


@dataclass(frozen=True)
class _Option:
    """A ``serve`` option that overrides the :class:`~service.settings.Settings` field ``setting``;
    its help names that field's environment variable and the ``default`` used when neither is
    given; ``kwargs`` go to ``add_argument`` as they are."""

    flag: str
    setting: str
    help: str
    default: str
    kwargs: Mapping[str, Any] = field(default_factory=dict)


_OPTIONS = (
    _Option("--host", "host", "listen address", "127.0.0.1"),
    _Option("--port", "port", "listen port", "8080", {"type": int}),
    _Option("--data-dir", "data_dir", "map store directory", "./data", {"type": Path}),
    _Option("--store", "store", "store backend", "sqlite",
            {"choices": ("sqlite", "memory", "postgres")}),
    _Option("--database-url", "database_url", "PostgreSQL URL of --store postgres", "none",
            {"metavar": "URL"}),
    _Option("--replica-id", "replica_id", "this replica's id", "svc-<random>", {"metavar": "ID"}),
    _Option("--workers", "workers", "planning worker threads", "2", {"type": int}),
    _Option("--control-workers", "control_workers",
            "control worker processes that split the robots; 0: this process drives them",
            "0; README, 'Sizing'", {"type": int, "metavar": "N"}),
    _Option("--log-level", "log_level", "log level", "info",
            {"choices": ("critical", "error", "warning", "info", "debug", "trace")}),
    _Option("--limit-concurrency", "http_limit_concurrency",
            "open HTTP connections at most, 503 beyond", "1000", {"type": int, "metavar": "N"}),
    _Option("--timeout-keep-alive", "http_keep_alive_timeout",
            "close idle keep-alive connections after S seconds", "5",
            {"type": float, "metavar": "S"}),
    _Option("--request-timeout", "http_request_timeout",
            "close a connection whose request headers take longer than S seconds or whose body "
            "pauses longer", "10", {"type": float, "metavar": "S"}),
    _Option("--zenoh-mode", "zenoh_mode", "Zenoh session mode", "peer",
            {"choices": ("peer", "client", "router")}),
    _Option("--zenoh-listen", "zenoh_listen", "comma-separated Zenoh endpoints to listen on",
            "tcp/127.0.0.1:7447", {"metavar": "EPS"}),
    _Option("--zenoh-connect", "zenoh_connect", "comma-separated Zenoh endpoints to connect to",
            "none", {"metavar": "EPS"}),
    _Option("--zenoh-multicast", "zenoh_multicast", "Zenoh multicast scouting", "off",
            {"action": argparse.BooleanOptionalAction, "default": None}),
)
"""Every option of ``fusionnav serve``, in the order of its help."""


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "serve", help="run the HTTP planning service",
        description="Run the HTTP planning service with uvicorn. Every option falls back to its "
                    "FUSIONNAV_* environment variable, then to its default.")
    for option in _OPTIONS:
        parser.add_argument(option.flag, dest=option.setting, **option.kwargs,
                            help=f"{option.help} (FUSIONNAV_{option.setting.upper()}, "
                                 f"default {option.default})")
    parser.set_defaults(handler=run)


def check_store(settings: Settings) -> str | None:
    """Open and close the store once before serving: an unreachable database or a schema
    newer than this code is one line and exit status 1, not a traceback from the lifespan."""
    from service.api.app import make_store
    from service.store import SchemaTooNew, StoreUnavailable

    store = make_store(settings)
    try:
        store.open()
    except (StoreUnavailable, SchemaTooNew, OSError) as exc:
        return str(exc)
    store.close()
    return None


def port_taken(host: str, port: int) -> bool:
    """Whether something already listens on ``host:port`` (a bind as uvicorn's fails)."""
    import socket

    if port == 0:
        return False
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError:
            return True
    return False


def run(args: argparse.Namespace) -> int:
    import uvicorn
    from pydantic import ValidationError

    from service.api.auth import AuthConfigError
    from service.api.control import create_robot_app
    from service.settings import Settings

    overrides = {option.setting: getattr(args, option.setting) for option in _OPTIONS
                 if getattr(args, option.setting) is not None}
    try:
        settings = Settings(**overrides)
    except ValidationError as exc:
        for error in exc.errors(include_url=False):
            where = ".".join(map(str, error["loc"]))
            print(f"fusionnav serve: {where + ': ' if where else ''}{error['msg']}")
        return 2
    try:
        app = create_robot_app(settings)
    except AuthConfigError as exc:  # protected mode: one line, no traceback, nothing opened
        print(f"fusionnav serve: {exc}", file=sys.stderr)
        return 2
    if port_taken(settings.host, settings.port):  # before the lifespan: no half-start
        print(f"fusionnav serve: {settings.host}:{settings.port} is taken (another fusionnav "
              f"serve?): choose another port with --port (FUSIONNAV_PORT)", file=sys.stderr,
              flush=True)
        return 2
    problem = check_store(settings)
    if problem is not None:
        print(f"fusionnav serve: {problem}", file=sys.stderr, flush=True)
        return 1
    from service.api.connections import request_timeout_protocol
    from service.api.logs import log_config

    uvicorn.run(app, host=settings.host, port=settings.port,
                log_level=settings.log_level, log_config=log_config(settings.log_level),
                proxy_headers=False, server_header=False,
                timeout_graceful_shutdown=SHUTDOWN_GRACE,
                http=request_timeout_protocol(settings.http_request_timeout),
                limit_concurrency=settings.http_limit_concurrency,
                # uvicorn annotates an int but takes a float (asyncio's call_later)
                timeout_keep_alive=settings.http_keep_alive_timeout,  # type: ignore[arg-type]
                h11_max_incomplete_event_size=settings.http_max_header_bytes)
    return 0
