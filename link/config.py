"""The one place that builds a ``zenoh.Config`` from fusionnav settings.

Defaults suit a robot fleet on one site and reconnect fast: peer mode (no router needed), a
1 s link lease (a frozen peer's liveliness tokens vanish after about 1 s instead of 10 s) and a
connect retry of 100 ms doubling up to 500 ms (a restarted peer is back within about a second
instead of about 3 s). A JSON5 file, when given, is the base for everything else (TLS, access
control...); the settings below are applied on top of it, endpoints only when given.
"""

from __future__ import annotations

import json
import re
import socket
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Protocol

import zenoh

Mode = Literal["peer", "client", "router"]
MODES: tuple[Mode, ...] = ("peer", "client", "router")
RETRY = {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 2}
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
SOURCE_LOCATION = re.compile(r"\s*\bat \S+\.rs:\d+(?::\d+)?\.?")
"""`` at /root/.cargo/.../unicast.rs:338.``: where in its Rust sources zenoh raised an error."""


def split_endpoints(value: str | Iterable[str] | None) -> tuple[str, ...]:
    """Endpoints from a comma-separated string or an iterable, blanks dropped."""
    if value is None:
        return ()
    items = value.split(",") if isinstance(value, str) else value
    return tuple(e.strip() for e in items if e.strip())


def endpoints_or_default(value: str | None, default: str,
                         config_file: Path | None) -> tuple[str, ...]:
    """``value`` when given; else ``default`` without a config file and none with one, so that
    the file's own endpoints (e.g. ``tls/...`` ones) apply (as they do when ``value`` is ``""``:
    empty endpoints replace nothing)."""
    if value is not None:
        return split_endpoints(value)
    return () if config_file is not None else split_endpoints(default)


@dataclass(frozen=True)
class ZenohSettings:
    """How to open a Zenoh session.

    mode: ``peer`` (default), ``client`` (needs a router or peer to connect to) or ``router``.
    listen, connect: endpoints such as ``tcp/127.0.0.1:7447`` (``tls/...``, ``udp/...``).
    multicast: multicast scouting (discovers peers on the LAN); gossip: gossip scouting (peers
        learn each other through the ones they are connected to).
    lease_ms: link lease [ms]; a silent peer is dropped (and its liveliness tokens deleted)
        after it.
    config_file: optional JSON5 zenoh configuration applied first.
    timestamping: stamp every sample with the session's hybrid logical clock (needed by an
        advanced publisher with a cache, e.g. a latched ROS 2 topic as the bridge serves it).
    """

    mode: Mode = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    multicast: bool = False
    gossip: bool = False
    lease_ms: int = 1000
    config_file: Path | None = None
    timestamping: bool = False

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"zenoh mode must be one of {MODES}, got {self.mode!r}")
        if self.lease_ms < 100:
            raise ValueError(f"zenoh lease_ms must be >= 100, got {self.lease_ms}")
        object.__setattr__(self, "listen", split_endpoints(self.listen))
        object.__setattr__(self, "connect", split_endpoints(self.connect))


class Declared(Protocol):
    """Anything declared on a session (publisher, subscriber, token...): undeclare it."""

    def undeclare(self) -> None: ...


class Publishing(Declared, Protocol):
    """A publisher, plain or advanced."""

    def put(self, payload: bytes) -> None: ...


def build_config(settings: ZenohSettings) -> zenoh.Config:
    """A ``zenoh.Config`` for ``settings`` (raises ``ValueError`` naming the bad setting)."""
    if settings.config_file is not None:
        path = Path(settings.config_file)
        if not path.is_file():
            raise ValueError(f"zenoh config file not found: {path}")
        try:
            config = zenoh.Config.from_file(str(path))
        except zenoh.ZError as exc:
            raise ValueError(f"zenoh config file {path} is invalid: {exc}") from exc
    else:
        config = zenoh.Config()
    values: dict[str, object] = {
        "mode": settings.mode,
        "scouting/multicast/enabled": settings.multicast,
        "scouting/gossip/enabled": settings.gossip,
        "transport/link/tx/lease": settings.lease_ms,
        "connect/retry": RETRY,
        "listen/retry": RETRY,
        "connect/exit_on_failure": False,
    }
    if settings.timestamping:
        values["timestamping/enabled"] = True
    if settings.listen:
        values["listen/endpoints"] = list(settings.listen)
    if settings.connect:
        values["connect/endpoints"] = list(settings.connect)
    for key, value in values.items():
        try:
            config.insert_json5(key, json.dumps(value))
        except zenoh.ZError as exc:
            raise ValueError(f"zenoh setting {key}={value!r} rejected: {exc}") from exc
    return config


class ZenohOpenError(ValueError):
    """Zenoh could not open a session; the message names the mode and endpoints and the cause,
    without the library's source locations."""


def zenoh_cause(exc: Exception) -> str:
    """A zenoh error's text without the Rust source locations it carries."""
    return SOURCE_LOCATION.sub("", str(exc)).strip()


def endpoints_of(config: zenoh.Config, which: Literal["listen", "connect"],
                 mode: Mode) -> list[str]:
    """The ``which`` endpoints ``config`` gives a session in ``mode`` (those of the settings or
    of the config file)."""
    value = json.loads(config.get_json(f"{which}/endpoints"))
    return list(value.get(mode, []) if isinstance(value, dict) else value)


def session_endpoints(settings: ZenohSettings) -> tuple[list[str], list[str]]:
    """``(listen, connect)``: the endpoints a session of ``settings`` uses, the config file's
    where the settings give none (the settings' own when the file cannot be read)."""
    if settings.config_file is None:
        return list(settings.listen), list(settings.connect)
    try:
        config = build_config(settings)
    except ValueError:
        return list(settings.listen), list(settings.connect)
    return (endpoints_of(config, "listen", settings.mode),
            endpoints_of(config, "connect", settings.mode))


def open_session(settings: ZenohSettings) -> zenoh.Session:
    """Open a session (use it as a context manager so that it is closed); raises
    :class:`ZenohOpenError` (a ``ValueError``) when zenoh cannot, e.g. its listen port is taken."""
    config = build_config(settings)
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        where = ", ".join([*(f"{which} {e}" for which in ("listen", "connect")
                             for e in endpoints_of(config, which, settings.mode))]) \
            or "no endpoints"
        raise ZenohOpenError(f"zenoh could not open a {settings.mode} session ({where}): "
                             f"{zenoh_cause(exc)}") from exc


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 free at the time of the call (for loopback endpoints)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def heard(publisher: zenoh.Publisher) -> bool:
    """Whether a put on ``publisher`` would reach a subscriber now (Zenoh's matching status,
    about 0.5 us). eclipse-zenoh 1.10's stubs type ``matching_status`` as a ``bool``; it is a
    ``MatchingStatus`` whose ``matching`` says it: this reads either."""
    status: object = publisher.matching_status
    return bool(getattr(status, "matching", status))
