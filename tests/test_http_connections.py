"""HTTP connection limits of a real ``fusionnav serve``: a client that sends half a request, or
stops in the middle of a body, has its connection closed by the server (the attack held 120
such connections for 30 s); a client that behaves is served as before."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest

from tests.test_e2e_navigation import Service

WAIT = 60.0
"""Bounded wait for the server's close [s] (the request timeout is 1 s; no timing asserted)."""


@pytest.fixture(scope="module")
def svc() -> Iterator[Service]:
    service = Service(extra=("--request-timeout", "1", "--timeout-keep-alive", "1"))
    try:
        yield service
    finally:
        service.close()


def _closed_by_server(sock: socket.socket) -> bytes:
    """Everything the server sends until it closes the connection (waits at most WAIT s)."""
    sock.settimeout(WAIT)
    received = b""
    while chunk := sock.recv(4096):
        received += chunk
    return received


@pytest.mark.parametrize("half", [
    b"GET /healthz HTTP/1.1\r\nHost: x\r\n",  # headers never end
    b"",  # connects and says nothing
    b"POST /v1/maps?width=10&height=10&resolution=1 HTTP/1.1\r\nHost: x\r\n"
    b"Content-Type: application/octet-stream\r\nContent-Length: 100\r\n\r\n" + bytes(10),
])
def test_a_half_request_is_closed_by_the_server(svc: Service, half: bytes) -> None:
    with socket.create_connection(("127.0.0.1", svc.port), timeout=WAIT) as sock:
        sock.sendall(half)
        assert b"HTTP/1.1 2" not in _closed_by_server(sock)
    assert svc.http.get("/healthz").status_code == 200  # the server itself is fine
    assert svc.http.get("/metrics").text.count("fusionnav_uploads_pending 0") == 1


def test_a_whole_request_is_answered_then_an_idle_connection_closed(svc: Service) -> None:
    with socket.create_connection(("127.0.0.1", svc.port), timeout=WAIT) as sock:
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        assert _closed_by_server(sock).startswith(b"HTTP/1.1 200")  # then keep-alive's timeout
