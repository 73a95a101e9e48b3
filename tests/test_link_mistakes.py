"""Robot-side mistakes are loud (docs/robots.md, Mistakes): each payload the service cannot use
gives a log line naming robot, key and reason, a counter in ``/metrics`` and, for a known
robot, a ``warnings`` entry in ``GET /v1/robots/{id}`` (and the live feed's robot); samples of
ids that get no record are listed in ``GET /v1/robots``. On real Zenoh sessions over loopback
against the in-process service."""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable, Iterator

import httpx
import numpy as np
import pytest
import zenoh
from fastapi import FastAPI

from client.inprocess import InProcessTransport
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from service.api.control import create_robot_app
from service.control.feed import LiveFeed
from service.convert import occupancy_from_grid
from service.core import GridMap
from service.settings import Settings
from tests.livekit import wait_for
from tests.test_registry_bounds import metric

KEYS = KeySpace()
Payload = Callable[[], bytes]


def odom(stamp: Callable[[], float] = time.time, frame: str = "map") -> Payload:
    return lambda: json.dumps({"stamp": stamp(), "frame_id": frame,
                               "pose": {"x": 0.5, "y": 0.5, "theta": 0.0}}).encode()


def report(**fields: object) -> Payload:
    return lambda: json.dumps({"stamp": time.time(), "obstacles": [], **fields}).encode()


BARE_LIST: Payload = lambda: b'[{"x": 1.0, "y": 2.0, "radius": 0.1}]'  # noqa: E731


class Robot:
    """Publishes ``odometry()`` and ``obstacles()`` (``None``: nothing) at 20 Hz as robot
    ``robot_id``; change the attributes to change what it sends."""

    def __init__(self, session: zenoh.Session, robot_id: str, odometry: Payload | None,
                 obstacles: Payload | None = None) -> None:
        self.session, self.robot_id = session, robot_id
        self.odometry, self.obstacles = odometry, obstacles
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        prefix = f"fusionnav/robots/{self.robot_id}"
        while not self._stop.wait(0.05):
            if self.odometry is not None:
                self.session.put(f"{prefix}/odom", self.odometry())
            if self.obstacles is not None:
                self.session.put(f"{prefix}/obstacles", self.obstacles())

    def close(self) -> None:
        self._stop.set()
        self._thread.join()


@pytest.fixture(scope="module")
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_tcp_port()}"


@pytest.fixture(scope="module")
def app(endpoint: str) -> FastAPI:
    return create_robot_app(Settings(store="memory", zenoh_listen=endpoint))


@pytest.fixture(scope="module")
def http(app) -> Iterator[httpx.Client]:
    transport = InProcessTransport(app)
    try:
        with httpx.Client(transport=transport, base_url="http://fusionnav.test") as client:
            wait_for(lambda: client.get("/readyz").status_code == 200, 120, "the service")
            yield client
    finally:
        transport.close()


@pytest.fixture(scope="module")
def map_id(http: httpx.Client) -> str:
    grid = occupancy_from_grid(GridMap(np.zeros((20, 40), dtype=np.int8), 0.1))
    return http.post("/v1/maps", json=grid.model_dump(mode="json")).json()["id"]


@pytest.fixture
def peer(endpoint: str) -> Iterator[zenoh.Session]:
    with open_session(ZenohSettings(connect=endpoint)) as session:
        yield session


@pytest.fixture
def robot(peer: zenoh.Session) -> Iterator[Callable[..., Robot]]:
    robots: list[Robot] = []

    def make(robot_id: str, odometry: Payload | None, obstacles: Payload | None = None
             ) -> Robot:
        robots.append(Robot(peer, robot_id, odometry, obstacles))
        return robots[-1]

    yield make
    for r in robots:
        r.close()


def warning(http: httpx.Client, robot_id: str, reason: str) -> dict | None:
    """The robot's warning of ``reason`` (``None`` while there is none)."""
    response = http.get(f"/v1/robots/{robot_id}")
    if response.status_code != 200:
        return None
    return next((w for w in response.json()["warnings"] if w["reason"] == reason), None)


def logged(caplog: pytest.LogCaptureFixture, *words: str) -> bool:
    return any(all(w in r.getMessage() for w in words) for r in caplog.records)


@pytest.fixture(autouse=True)
def _logs(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, logger="service.control.registry")


def test_a_bare_list_of_obstacles_is_named_in_http_metrics_and_the_log(
        http: httpx.Client, robot, caplog: pytest.LogCaptureFixture) -> None:
    robot("bare", odom(), BARE_LIST)
    found = wait_for(lambda: warning(http, "bare", "undecodable"), 10, "the warning")
    assert found["key"] == "fusionnav/robots/bare/obstacles"
    assert "SensedObstacles" in found["message"] and found["count"] >= 1
    assert metric(http.get("/metrics").text, "fusionnav_zenoh_link_faults_total", robot="bare",
                  key="obstacles", reason="undecodable") >= 1
    assert logged(caplog, "robot bare", "obstacles", "SensedObstacles")


def test_undecodable_odometry_of_a_known_robot_is_named(http: httpx.Client, robot) -> None:
    r = robot("garbled", odom())
    wait_for(lambda: http.get("/v1/robots/garbled").status_code == 200)
    r.odometry = lambda: b"{not json"
    found = wait_for(lambda: warning(http, "garbled", "undecodable"), 10, "the warning")
    assert found["key"] == "fusionnav/robots/garbled/odom" and "json" in found["message"].lower()


def test_a_bad_robot_id_is_listed_with_the_rule(http: httpx.Client, robot,
                                               caplog: pytest.LogCaptureFixture) -> None:
    robot("a.b", odom())

    def listed() -> dict | None:
        return next((w for w in http.get("/v1/robots").json()["warnings"]
                     if w["key"] == "fusionnav/robots/a.b/odom"), None)

    found = wait_for(listed, 10, "the invalid id in GET /v1/robots")
    assert found["reason"] == "invalid_id" and "'.'" in found["message"]
    assert "a.b" not in [r["robot_id"] for r in http.get("/v1/robots").json()["robots"]]
    assert metric(http.get("/metrics").text, "fusionnav_zenoh_link_faults_total", robot="*",
                  key="odom", reason="invalid_id") >= 1
    assert logged(caplog, "fusionnav/robots/a.b/odom", "not a valid robot id")


def test_obstacles_in_another_frame_are_not_used(http: httpx.Client, robot, peer: zenoh.Session,
                                                 app: FastAPI) -> None:
    robot("framed", odom(), report(frame_id="base_link"))
    found = wait_for(lambda: warning(http, "framed", "unknown_frame"), 10, "the warning")
    assert found["key"] == "fusionnav/robots/framed/obstacles" and "'base_link'" in \
        found["message"]
    assert app.state.control.registry.get("framed").obstacles() is None  # never used
    token = peer.liveliness().declare_token(KEYS.robot_alive("framed"))  # the feed: online ones
    try:
        wait_for(lambda: app.state.control.registry.get("framed").online, 10, "online")
        live = {r.robot_id: r for r in LiveFeed(app.state.control).snapshot().wire.robots}
        assert live["framed"].warnings == ["obstacles: unknown_frame"]
    finally:
        token.undeclare()


def test_a_monotonic_stamp_is_used_with_a_warning_until_a_wall_clock_one(
        http: httpx.Client, robot) -> None:
    r = robot("mono", odom(stamp=time.monotonic), report())
    found = wait_for(lambda: warning(http, "mono", "clock_skew"), 10, "the warning")
    assert found["key"] == "fusionnav/robots/mono/odom" and "monotonic" in found["message"]
    assert http.get("/v1/robots/mono").json()["odometry"] is not None  # used all the same
    r.odometry = odom()
    wait_for(lambda: warning(http, "mono", "clock_skew") is None, 10, "the warning to clear")


def test_obstacles_before_odometry_are_listed(http: httpx.Client, robot) -> None:
    robot("early", None, report())

    def listed() -> dict | None:
        return next((w for w in http.get("/v1/robots").json()["warnings"]
                     if w["key"] == "fusionnav/robots/early/obstacles"), None)

    assert wait_for(listed, 10, "the listing")["reason"] == "unknown_robot"


def test_navigate_without_any_report_says_waiting_not_fresh(http: httpx.Client, robot,
                                                             map_id: str) -> None:
    robot("silent", odom())
    wait_for(lambda: http.get("/v1/robots/silent").status_code == 200)
    started = http.post("/v1/robots/silent/navigate",
                        json={"map_id": map_id, "goal": {"x": 3.5, "y": 0.5}})
    assert started.status_code == 202, started.text
    assert started.json()["status"]["sensing"] == "waiting"
    http.post("/v1/robots/silent/cancel")


def test_sensor_lost_on_undecodable_reports_says_why(http: httpx.Client, robot,
                                                     map_id: str) -> None:
    robot("lost", odom(), BARE_LIST)
    wait_for(lambda: warning(http, "lost", "undecodable"), 10, "the warning")
    started = http.post("/v1/robots/lost/navigate", json={
        "map_id": map_id, "goal": {"x": 3.5, "y": 0.5},
        "navigation": {"sensor_timeout": 0.2, "sensor_lost_timeout": 1.0}})
    assert started.status_code == 202, started.text

    def final() -> dict | None:
        nav = http.get("/v1/robots/lost").json()["navigation"]
        return nav if nav["state"] == "failed" else None

    nav = wait_for(final, 30, "SENSOR_LOST")
    assert nav["reason"] == "SENSOR_LOST"
    assert "obstacle reports arrive but cannot be used: undecodable" in nav["message"]
