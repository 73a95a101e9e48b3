"""Helpers of the TLS and access-control tests: a certificate directory and node configs."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path

from service.security.certs import identities, identity, init_ca, issue
from service.security.zenoh_acl import dumps, node_config

NODES = (("router", "router"), ("svc", "service"), ("svc2", "service"), ("r1", "robot"),
         ("r2", "robot"))


def make_pki(directory: Path, nodes: Sequence[tuple[str, str]] = NODES) -> Path:
    """A certificate authority in ``directory`` and a certificate per ``(name, role)``."""
    init_ca(directory)
    for name, role in nodes:
        issue(directory, name, role)  # type: ignore[arg-type]
    return directory


def write_config(directory: Path, name: str, *, listen: Sequence[str] = (),
                 connect: Sequence[str] = ()) -> Path:
    """Write the Zenoh JSON5 of node ``name`` (as ``fusionnav certs zenoh-config`` does)."""
    node = identity(directory, name)
    path = directory / f"{name}.json5"
    path.write_text(dumps(node_config(directory, node, identities(directory), listen=listen,
                                      connect=connect), node))
    return path


def wait_until(predicate: Callable[[], object], timeout: float = 60.0) -> bool:
    """Poll ``predicate`` until it is true or ``timeout`` [s] passed; whether it became true.
    The bound only ends a failing wait: it is generous so that a loaded machine never fails it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return bool(predicate())
