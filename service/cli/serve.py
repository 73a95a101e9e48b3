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
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from service.settings import Settings

SHUTDOWN_GRACE = 1
"""[s] after SIGTERM (or SIGINT), how long open HTTP requests may still finish before they are
cut off; then the lifespan ends: every driven robot gets its zero command and final status, and
the process exits (within 2 s of the signal, well inside ``docker stop``'s 10 s)."""


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "serve", help="run the HTTP planning service",
        description="Run the HTTP planning service with uvicorn. Every option falls back to its "
                    "FUSIONNAV_* environment variable, then to its default.")
    parser.add_argument("--host", help="listen address (FUSIONNAV_HOST, default 127.0.0.1)")
    parser.add_argument("--port", type=int, help="listen port (FUSIONNAV_PORT, default 8080)")
    parser.add_argument("--data-dir", type=Path,
                        help="map store directory (FUSIONNAV_DATA_DIR, default ./data)")
    parser.add_argument("--store", choices=("sqlite", "memory", "postgres"),
                        help="store backend (FUSIONNAV_STORE, default sqlite)")
    parser.add_argument("--database-url", metavar="URL",
                        help="PostgreSQL URL of --store postgres (FUSIONNAV_DATABASE_URL, "
                             "default none)")
    parser.add_argument("--replica-id", metavar="ID",
                        help="this replica's id (FUSIONNAV_REPLICA_ID, default svc-<random>)")
    parser.add_argument("--workers", type=int,
                        help="planning worker threads (FUSIONNAV_WORKERS, default 2)")
    parser.add_argument("--control-workers", type=int, metavar="N",
                        help="control worker processes that split the robots; 0: this process "
                             "drives them (FUSIONNAV_CONTROL_WORKERS, default 0; README, "
                             "'Sizing')")
    parser.add_argument("--log-level",
                        choices=("critical", "error", "warning", "info", "debug", "trace"),
                        help="log level (FUSIONNAV_LOG_LEVEL, default info)")
    parser.add_argument("--limit-concurrency", type=int, metavar="N",
                        help="open HTTP connections at most, 503 beyond "
                             "(FUSIONNAV_HTTP_LIMIT_CONCURRENCY, default 1000)")
    parser.add_argument("--timeout-keep-alive", type=float, metavar="S",
                        help="close idle keep-alive connections after S seconds "
                             "(FUSIONNAV_HTTP_KEEP_ALIVE_TIMEOUT, default 5)")
    parser.add_argument("--request-timeout", type=float, metavar="S",
                        help="close a connection whose request headers take longer than S "
                             "seconds or whose body pauses longer (FUSIONNAV_HTTP_REQUEST_TIMEOUT, "
                             "default 10)")
    parser.add_argument("--zenoh-mode", choices=("peer", "client", "router"),
                        help="Zenoh session mode (FUSIONNAV_ZENOH_MODE, default peer)")
    parser.add_argument("--zenoh-listen", metavar="EPS",
                        help="comma-separated Zenoh endpoints to listen on "
                             "(FUSIONNAV_ZENOH_LISTEN, default tcp/127.0.0.1:7447)")
    parser.add_argument("--zenoh-connect", metavar="EPS",
                        help="comma-separated Zenoh endpoints to connect to "
                             "(FUSIONNAV_ZENOH_CONNECT, default none)")
    parser.add_argument("--zenoh-multicast", action=argparse.BooleanOptionalAction, default=None,
                        help="Zenoh multicast scouting (FUSIONNAV_ZENOH_MULTICAST, default off)")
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

    overrides = {key: value for key, value in (
        ("host", args.host), ("port", args.port), ("data_dir", args.data_dir),
        ("store", args.store), ("workers", args.workers), ("log_level", args.log_level),
        ("zenoh_mode", args.zenoh_mode), ("zenoh_listen", args.zenoh_listen),
        ("zenoh_connect", args.zenoh_connect), ("zenoh_multicast", args.zenoh_multicast),
        ("database_url", args.database_url), ("replica_id", args.replica_id),
        ("control_workers", args.control_workers),
        ("http_limit_concurrency", args.limit_concurrency),
        ("http_keep_alive_timeout", args.timeout_keep_alive),
        ("http_request_timeout", args.request_timeout),
    ) if value is not None}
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
