"""``/readyz`` tells the truth: 503 with the reason while robot control (Zenoh) is down, the parts
that are ready, the Zenoh endpoints; ``FUSIONNAV_ZENOH_REQUIRED`` makes a Zenoh failure fatal."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager

import httpx
import pytest

from client.inprocess import InProcessTransport
from link.config import ZenohOpenError, ZenohSettings, free_tcp_port, open_session
from schemas import Readiness, ZenohReadiness
from service.api.control import create_robot_app
from service.api.routes.health import readiness
from service.settings import Settings


@contextmanager
def taken_port() -> Iterator[int]:
    """A loopback TCP port something else listens on."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        yield sock.getsockname()[1]


@contextmanager
def robot_app(**settings: object) -> Iterator[httpx.Client]:
    transport = InProcessTransport(create_robot_app(Settings(store="memory", **settings)))
    try:
        with httpx.Client(transport=transport, base_url="http://fusionnav.test") as client:
            yield client
    finally:
        transport.close()


def ready_body(client: httpx.Client, status: int) -> Readiness:
    """Wait for the planner warm-up; the ``/readyz`` body once it is, checked for ``status``."""
    for _ in range(2400):
        response = client.get("/readyz")
        body = Readiness.model_validate_json(response.content)
        if body.planner_warm:
            assert response.status_code == status, response.text
            return body
        assert response.status_code == 503
        time.sleep(0.05)
    raise TimeoutError("the planner did not warm up")


def test_ready_when_zenoh_is_open_and_the_body_names_its_endpoints() -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with robot_app(zenoh_listen=endpoint) as client:
        body = ready_body(client, 200)
    assert body.ready and body.store_open and body.reasons == []
    assert body.zenoh == ZenohReadiness(open=True, required=False, mode="peer",
                                        listen=[endpoint], connect=[], error=None)


def test_not_ready_while_zenoh_cannot_listen_and_the_reason_has_no_source_paths() -> None:
    with taken_port() as port, robot_app(zenoh_listen=f"tcp/127.0.0.1:{port}") as client:
        body = ready_body(client, 503)
        robots = client.get("/v1/robots")
    assert not body.ready and body.store_open and body.planner_warm
    assert body.zenoh is not None and not body.zenoh.open
    assert body.zenoh.listen == [f"tcp/127.0.0.1:{port}"]
    error = body.zenoh.error or ""
    assert f"tcp/127.0.0.1:{port}" in error and "Address already in use" in error
    assert ".rs" not in error and "/root/" not in error
    assert body.reasons == [f"robot control is down: {error}"]
    assert robots.status_code == 503 and robots.json()["code"] == "NOT_READY"
    assert error in robots.json()["detail"] and ".rs:" not in robots.json()["detail"]


def test_zenoh_required_makes_the_failure_fatal_at_start_up() -> None:
    with taken_port() as port, pytest.raises(ZenohOpenError, match="Address already in use"):
        with robot_app(zenoh_listen=f"tcp/127.0.0.1:{port}", zenoh_required=True):
            pass


def test_open_session_names_the_endpoint_and_the_cause_in_one_line() -> None:
    with taken_port() as port, pytest.raises(ZenohOpenError) as caught:
        open_session(ZenohSettings(listen=f"tcp/127.0.0.1:{port}"))
    message = str(caught.value)
    assert message.startswith(f"zenoh could not open a peer session (listen tcp/127.0.0.1:{port})")
    assert "\n" not in message and ".rs:" not in message


def test_each_part_that_is_not_ready_gives_its_reason() -> None:
    down = ZenohReadiness(open=False, required=False, mode="client", listen=[],
                          connect=["tcp/127.0.0.1:1"], error="no router")
    body = readiness(store_open=False, planner_warm=False, zenoh=down)
    assert not body.ready
    assert [r.split(" ")[1] for r in body.reasons] == ["map", "planner", "control"]
    assert body.reasons[2] == "robot control is down: no router"
    planning_only = readiness(store_open=True, planner_warm=True, zenoh=None)
    assert planning_only.ready and planning_only.reasons == [] and planning_only.zenoh is None
