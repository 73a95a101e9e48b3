"""``fusionnav serve``: run the HTTP planning service with uvicorn.

Every option falls back to its ``FUSIONNAV_*`` environment variable, then to the default
(``127.0.0.1:8080``, store under ``./data``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

SHUTDOWN_GRACE = 1.0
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
    parser.add_argument("--store", choices=("sqlite", "memory"),
                        help="map store backend (FUSIONNAV_STORE, default sqlite)")
    parser.add_argument("--workers", type=int,
                        help="planning worker threads (FUSIONNAV_WORKERS, default 2)")
    parser.add_argument("--log-level",
                        choices=("critical", "error", "warning", "info", "debug", "trace"),
                        help="log level (FUSIONNAV_LOG_LEVEL, default info)")
    parser.add_argument("--zenoh-mode", choices=("peer", "client", "router"),
                        help="Zenoh session mode (FUSIONNAV_ZENOH_MODE, default peer)")
    parser.add_argument("--zenoh-listen", metavar="EPS",
                        help="comma-separated Zenoh endpoints to listen on "
                             "(FUSIONNAV_ZENOH_LISTEN, default tcp/127.0.0.1:7447)")
    parser.add_argument("--zenoh-connect", metavar="EPS",
                        help="comma-separated Zenoh endpoints to connect to "
                             "(FUSIONNAV_ZENOH_CONNECT)")
    parser.add_argument("--zenoh-multicast", action=argparse.BooleanOptionalAction, default=None,
                        help="Zenoh multicast scouting (FUSIONNAV_ZENOH_MULTICAST, default off)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import uvicorn
    from pydantic import ValidationError

    from service.api.robots import create_robot_app
    from service.settings import Settings

    overrides = {key: value for key, value in (
        ("host", args.host), ("port", args.port), ("data_dir", args.data_dir),
        ("store", args.store), ("workers", args.workers), ("log_level", args.log_level),
        ("zenoh_mode", args.zenoh_mode), ("zenoh_listen", args.zenoh_listen),
        ("zenoh_connect", args.zenoh_connect), ("zenoh_multicast", args.zenoh_multicast),
    ) if value is not None}
    try:
        settings = Settings(**overrides)
    except ValidationError as exc:
        for error in exc.errors(include_url=False):
            print(f"fusionnav serve: {'.'.join(map(str, error['loc']))}: {error['msg']}")
        return 2
    uvicorn.run(create_robot_app(settings), host=settings.host, port=settings.port,
                log_level=settings.log_level, proxy_headers=False, server_header=False,
                timeout_graceful_shutdown=SHUTDOWN_GRACE)
    return 0
