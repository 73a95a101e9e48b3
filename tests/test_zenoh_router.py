"""``fusionnav router`` as a separate process routes between client sessions, and they
reconnect on their own after the router restarts."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator

import pytest

from link.config import ZenohSettings, free_tcp_port, open_session

from .tlskit import wait_until


def start_router(endpoint: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, "-m", "service.cli", "router", "--listen", endpoint],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert "listening on" in proc.stdout.readline()
    return proc


def stop(proc: subprocess.Popen[str]) -> int:
    proc.terminate()
    try:
        return proc.wait(timeout=10)
    finally:
        proc.kill()


@pytest.fixture
def endpoint() -> Iterator[str]:
    yield f"tcp/127.0.0.1:{free_tcp_port()}"


def test_router_routes_between_clients_and_they_reconnect(endpoint: str) -> None:
    router = start_router(endpoint)
    try:
        client = ZenohSettings(mode="client", connect=endpoint)
        with open_session(client) as a, open_session(client) as b:
            got: list[bytes] = []
            b.declare_subscriber("t/**", lambda s: got.append(s.payload.to_bytes()))
            assert wait_until(lambda: (a.put("t/x", b"1"), bool(got))[1])
            assert stop(router) == 0
            router = start_router(endpoint)
            got.clear()
            assert wait_until(lambda: (a.put("t/x", b"2"), bool(got))[1], timeout=10)
            assert got[0] == b"2"
    finally:
        stop(router)


def test_router_rejects_a_bad_endpoint() -> None:
    proc = subprocess.run([sys.executable, "-m", "service.cli", "router", "--listen", "bogus"],
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2
    assert "listen/endpoints" in proc.stderr
