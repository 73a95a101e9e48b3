"""``fusionnav router``: a Zenoh router for deployments with many robots and services.

The Python wheel ships no ``zenohd``; a session opened in router mode routes between the client
and peer sessions connected to it. Runs until SIGINT or SIGTERM. Also home of the Zenoh options
shared by ``fusionnav router``, ``fusionnav sim`` and ``fusionnav replay``.
"""

from __future__ import annotations

import argparse
import signal
import threading
from typing import TYPE_CHECKING

from . import one_line_errors

if TYPE_CHECKING:
    from link.config import Mode, ZenohSettings

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
DEFAULT_CONNECT = "tcp/127.0.0.1:7447"
"""Where the robot-side commands (``fusionnav sim``, ``fusionnav replay``) find the service."""


def add_zenoh_arguments(parser: argparse.ArgumentParser, *, listen: str, connect: str) -> None:
    """Add ``--listen``/``--connect`` (comma-separated endpoints), ``--multicast`` and
    ``--zenoh-config``."""
    parser.add_argument("--listen", default=None, metavar="EPS",
                        help=f"endpoints to listen on, comma-separated (default: {listen or '-'}; "
                             f"with --zenoh-config: the file's)")
    parser.add_argument("--connect", default=None, metavar="EPS",
                        help=f"endpoints to connect to, comma-separated (default: "
                             f"{connect or '-'}; with --zenoh-config: the file's)")
    parser.set_defaults(default_listen=listen, default_connect=connect)
    parser.add_argument("--multicast", action="store_true",
                        help="enable multicast scouting (off by default)")
    parser.add_argument("--zenoh-config", default=None, metavar="FILE",
                        help="JSON5 zenoh configuration applied first (TLS, access control...; "
                             "default: none)")


def zenoh_settings(args: argparse.Namespace, mode: Mode, *,
                   timestamping: bool = False) -> ZenohSettings:
    """The ``ZenohSettings`` of the options added by :func:`add_zenoh_arguments`
    (``timestamping``: the session stamps what it puts)."""
    from link.config import ZenohSettings, endpoints_or_default

    file = args.zenoh_config
    return ZenohSettings(mode=mode,
                         listen=endpoints_or_default(args.listen, args.default_listen, file),
                         connect=endpoints_or_default(args.connect, args.default_connect, file),
                         multicast=args.multicast, config_file=file, timestamping=timestamping)


def shutdown_event() -> threading.Event:
    """An event set on SIGINT or SIGTERM (call from the main thread)."""
    event = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: event.set())
    return event


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("router", help="run a Zenoh router (routes between sessions)",
                            description="A Zenoh router for deployments with many robots and "
                                        "services: it routes between the sessions connected to "
                                        "it.")
    add_zenoh_arguments(parser, listen=DEFAULT_LISTEN, connect="")
    parser.set_defaults(handler=run)


@one_line_errors("router")
def run(args: argparse.Namespace) -> int:
    from link.config import build_config, endpoints_of, open_session

    stop = shutdown_event()
    settings = zenoh_settings(args, "router")
    session = open_session(settings)
    endpoints = endpoints_of(build_config(settings), "listen", "router")
    with session:
        print(f"fusionnav router {session.zid()} listening on {', '.join(endpoints)}",
              flush=True)
        stop.wait()
    return 0
