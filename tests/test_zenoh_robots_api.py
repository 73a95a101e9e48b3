"""The ``/v1/robots`` endpoints in-process (the app with its lifespan and its own Zenoh session on a
loopback port) against a scripted robot on a second session: errors, the command and status
streams, the ROS 2 CDR copy of the commands, replace, cancel and ROBOT_LOST."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator

import httpx
import numpy as np
import pytest

from client.inprocess import InProcessTransport
from client.robot_link import RobotLink
from client.transport.codec import decode, twist_from_cdr
from client.transport.config import ZenohSettings, free_tcp_port, open_session
from client.transport.keys import KeySpace
from schemas.robot import NavigationStatus, VelocityCommand
from service.api.robots import create_robot_app
from service.convert import occupancy_from_grid
from service.core import GridMap
from service.settings import Settings

KEYS = KeySpace()


def wait_for(predicate: Callable[[], object], timeout: float = 10.0) -> object:
    deadline = time.monotonic() + timeout
    while not (value := predicate()):
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout} s")
        time.sleep(0.02)
    return value


class ScriptedRobot:
    """A robot link that publishes a fixed pose and an empty obstacle report (its sensor sees
    nothing) at 20 Hz and records what it is sent."""

    def __init__(self, session, robot_id: str, pose=(0.5, 0.5, 0.0), odometry: bool = True):
        self.link = RobotLink(session, robot_id).__enter__()
        self.pose = pose
        self.commands: list[VelocityCommand] = []
        session.declare_subscriber(KEYS.cmd_vel(robot_id), lambda s: self.commands.append(
            decode(s.payload.to_bytes(), VelocityCommand)))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(odometry,), daemon=True)
        self._thread.start()

    def _run(self, odometry: bool) -> None:
        while odometry and not self._stop.wait(0.05):
            self.link.publish_obstacles([])
            self.link.publish_odometry(*self.pose, 0.0, 0.0)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.link.close()


@contextlib.contextmanager
def app_http(settings: Settings) -> Iterator[httpx.Client]:
    """An httpx client on the robot app in-process (its lifespan runs)."""
    transport = InProcessTransport(create_robot_app(settings))
    try:
        with httpx.Client(transport=transport, base_url="http://fusionnav.test") as client:
            yield client
    finally:
        transport.close()


@pytest.fixture(scope="module")
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_tcp_port()}"


@pytest.fixture(scope="module")
def http(endpoint: str) -> Iterator[httpx.Client]:
    settings = Settings(store="memory", zenoh_listen=endpoint, ros2_namespace="bot1")
    with app_http(settings) as client:
        wait_for(lambda: client.get("/readyz").status_code == 200, 120)
        yield client


@pytest.fixture(scope="module")
def map_id(http: httpx.Client) -> str:
    data = np.zeros((20, 40), dtype=np.int8)
    data[:, 20] = 100
    data[15:, 20] = 0  # a wall at x = 2.0-2.1 m with a gap at the top
    grid = GridMap(data, 0.1)
    response = http.post("/v1/maps", json=occupancy_from_grid(grid).model_dump(mode="json"))
    assert response.status_code == 201, response.text
    return response.json()["id"]


@pytest.fixture
def robot_session(endpoint: str) -> Iterator:
    with open_session(ZenohSettings(connect=endpoint)) as session:
        yield session


def navigate(http: httpx.Client, robot_id: str, map_id: str, goal=(3.5, 0.5), **extra):
    return http.post(f"/v1/robots/{robot_id}/navigate",
                     json={"map_id": map_id, "goal": {"x": goal[0], "y": goal[1]}, **extra})


def problem(response, status: int, code: str, field: str | None = None) -> None:
    assert response.status_code == status, response.text
    body = response.json()
    assert body["code"] == code
    if field is not None:
        assert body["field"] == field


def test_unknown_robot_is_404(http, map_id) -> None:
    problem(http.get("/v1/robots/nobody"), 404, "ROBOT_NOT_FOUND")
    problem(navigate(http, "nobody", map_id), 404, "ROBOT_NOT_FOUND")
    problem(http.post("/v1/robots/nobody/cancel"), 404, "ROBOT_NOT_FOUND")
    problem(http.get("/v1/robots/bad%2Fid"), 404, "NOT_FOUND")


def test_no_odometry_is_409(http, map_id, robot_session) -> None:
    robot = ScriptedRobot(robot_session, "mute", odometry=False)
    try:
        wait_for(lambda: http.get("/v1/robots/mute").status_code == 200)
        assert http.get("/v1/robots/mute").json()["online"] is True
        problem(navigate(http, "mute", map_id), 409, "NO_ODOMETRY", "robot_id")
    finally:
        robot.close()


def test_bad_requests_name_the_field(http, map_id, robot_session) -> None:
    robot = ScriptedRobot(robot_session, "picky")
    try:
        wait_for(lambda: http.get("/v1/robots/picky").json().get("odometry"))
        problem(navigate(http, "picky", map_id, controller={"max_speed": -1}), 422,
                "VALIDATION_ERROR", "controller.max_speed")
        problem(navigate(http, "picky", map_id, controller={"predict_time": 0.05}), 422,
                "VALIDATION_ERROR", "controller.sim_step")
        problem(navigate(http, "picky", map_id, goal=(2.05, 0.5)), 422, "GOAL_OCCUPIED", "goal")
        problem(navigate(http, "picky", map_id, goal=(9.0, 0.5)), 422, "GOAL_OUTSIDE_MAP")
        problem(navigate(http, "picky", "no-such-map"), 404, "MAP_NOT_FOUND")
        problem(navigate(http, "picky", map_id, options={"time_budget_ms": 1e9}), 422,
                "VALIDATION_ERROR", "options.time_budget_ms")
        assert robot.commands == []  # nothing rejected ever moved the robot
    finally:
        robot.close()


def test_navigate_streams_commands_status_and_cdr_then_robot_lost(http, map_id,
                                                                   robot_session) -> None:
    statuses: list[NavigationStatus] = []
    cdr: list[tuple] = []
    robot_session.declare_subscriber(KEYS.status("r1"), lambda s: statuses.append(
        decode(s.payload.to_bytes(), NavigationStatus)))
    robot_session.declare_subscriber("bot1/cmd_vel", lambda s: cdr.append(
        twist_from_cdr(s.payload.to_bytes())))
    robot = ScriptedRobot(robot_session, "r1")
    try:
        wait_for(lambda: http.get("/v1/robots/r1").json().get("odometry"))
        response = navigate(http, "r1", map_id, goal=(3.5, 0.5))
        assert response.status_code == 202, response.text
        body = response.json()
        assert body["path"][0] == {"x": 0.5, "y": 0.5} and body["path"][-1] == {"x": 3.5, "y": 0.5}
        assert max(p["y"] for p in body["plan"]["smoothed"]) > 1.5  # through the gap
        wait_for(lambda: len(robot.commands) >= 5 and len(statuses) >= 5 and len(cdr) >= 5)
        assert robot.link.counters.accepted >= 5
        assert [c.seq for c in robot.commands] == sorted({c.seq for c in robot.commands})
        first = robot.commands[0]
        assert ((first.linear.x, 0.0, 0.0), (0.0, 0.0, first.angular.z)) in cdr
        assert {s.session_id for s in statuses} == {body["session_id"]}
        assert statuses[-1].state in ("following", "recovering")
        assert statuses[-1].waypoints == len(body["path"])
        robot.close()  # the robot's liveliness token goes
        wait_for(lambda: http.get("/v1/robots/r1").json()["navigation"]["state"] == "failed")
        detail = http.get("/v1/robots/r1").json()
        assert detail["navigation"]["reason"] == "ROBOT_LOST"
        assert detail["navigation"]["events"][-1]["kind"] == "robot_lost"
        assert detail["online"] is False
        assert statuses[-1].reason == "ROBOT_LOST"
    finally:
        robot.close()


def test_new_goal_replaces_the_session_and_cancel_stops(http, map_id, robot_session) -> None:
    robot = ScriptedRobot(robot_session, "r2")
    try:
        wait_for(lambda: http.get("/v1/robots/r2").json().get("odometry"))
        first = navigate(http, "r2", map_id, goal=(3.5, 0.5)).json()["session_id"]
        wait_for(lambda: len(robot.commands) >= 3)
        second = navigate(http, "r2", map_id, goal=(1.5, 1.0))
        assert second.status_code == 202
        assert second.json()["session_id"] != first
        listed = http.get("/v1/robots").json()["robots"]
        r2 = next(r for r in listed if r["robot_id"] == "r2")
        assert r2["navigation"]["session_id"] == second.json()["session_id"]
        assert r2["navigation"]["goal"] == {"x": 1.5, "y": 1.0, "theta": None}
        n = len(robot.commands)
        wait_for(lambda: len(robot.commands) >= n + 3)
        response = http.post("/v1/robots/r2/cancel")
        assert response.status_code == 200
        assert response.json()["navigation"]["state"] == "cancelled"
        assert response.json()["navigation"]["reason"] == "CANCELLED"
        wait_for(lambda: robot.link.counters.accepted == len(robot.commands))
        last = robot.commands[-1]
        assert (last.linear.x, last.angular.z) == (0.0, 0.0)
        assert robot.link.command().linear_x == 0.0
        # cancelling again is an idempotent stop: one more zero command
        n = len(robot.commands)
        assert http.post("/v1/robots/r2/cancel").status_code == 200
        wait_for(lambda: len(robot.commands) == n + 1)
        assert robot.commands[-1].linear.x == 0.0
    finally:
        robot.close()


def test_robot_endpoints_answer_503_when_zenoh_cannot_open() -> None:
    settings = Settings(store="memory", zenoh_listen="bogus-endpoint")
    with app_http(settings) as client:
        problem(client.get("/v1/robots"), 503, "NOT_READY")
        assert "zenoh" in client.get("/v1/robots").json()["detail"]
        assert client.get("/healthz").status_code == 200


def test_a_robot_already_at_its_goal_succeeds_and_stays_stopped(http, map_id,
                                                                 robot_session) -> None:
    robot = ScriptedRobot(robot_session, "home", pose=(3.5, 0.5, 0.0))
    try:
        wait_for(lambda: http.get("/v1/robots/home").json().get("odometry"))
        response = navigate(http, "home", map_id, goal=(3.5, 0.5))
        assert response.status_code == 202, response.text
        wait_for(lambda: http.get("/v1/robots/home").json()["navigation"]["state"]
                 == "succeeded")
        wait_for(lambda: len(robot.commands) >= 2)  # the first step's and the final stop
        time.sleep(0.3)
        assert len(robot.commands) == 2  # the session has ended: no more commands
        assert all((c.linear.x, c.angular.z) == (0.0, 0.0) for c in robot.commands)
    finally:
        robot.close()


def test_wire_options_name_core_options() -> None:
    """Every controller / navigation option of the wire exists in the core's option objects."""
    from dataclasses import fields

    from schemas.robot import ControllerOptions, NavigationOptions
    from service.core.dwa import DWAOptions
    from service.core.navigator import NavigatorOptions

    assert set(ControllerOptions.model_fields) <= {f.name for f in fields(DWAOptions)}
    assert set(NavigationOptions.model_fields) <= {f.name for f in fields(NavigatorOptions)}
