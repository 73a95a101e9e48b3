"""The ``/v1/robots`` endpoints in-process (the app with its lifespan and its own Zenoh session on a
loopback port) against a scripted robot on a second session: errors, the command and status
streams, the ROS 2 CDR copy of the commands, replace, cancel and ROBOT_LOST."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from client.errors import InvalidRequest, NotFound, NotReady, PlanningFailed, ProblemError
from client.http import PlannerClient
from client.robot_link import RobotLink
from link.codec import decode, twist_from_cdr
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from schemas.robot import NavigateResponse, NavigationStatus, VelocityCommand
from service.convert import occupancy_from_grid
from service.core import GridMap
from service.settings import Settings
from tests.apikit import app_http
from tests.livekit import wait_for

KEYS = KeySpace()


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

    def __enter__(self) -> ScriptedRobot:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@contextlib.contextmanager
def app_client(settings: Settings) -> Iterator[PlannerClient]:
    """The typed client on the robot app in-process."""
    with app_http(settings) as http:
        yield PlannerClient("http://fusionnav.test", http=http)


@pytest.fixture(scope="module")
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_tcp_port()}"


@pytest.fixture(scope="module")
def api(endpoint: str) -> Iterator[PlannerClient]:
    settings = Settings(store="memory", zenoh_listen=endpoint, ros2_namespace="fleet/{robot_id}")
    with app_client(settings) as client:
        wait_for(lambda: client.ready().ready, 120)
        yield client


@pytest.fixture(scope="module")
def map_id(api: PlannerClient) -> str:
    data = np.zeros((20, 40), dtype=np.int8)
    data[:, 20] = 100
    data[15:, 20] = 0  # a wall at x = 2.0-2.1 m with a gap at the top
    return api.upload_map(occupancy_from_grid(GridMap(data, 0.1))).id


@pytest.fixture
def robot_session(endpoint: str) -> Iterator:
    with open_session(ZenohSettings(connect=endpoint)) as session:
        yield session


def navigate(api: PlannerClient, robot_id: str, map_id: str, goal=(3.5, 0.5),
             **extra) -> NavigateResponse:
    return api.navigate(robot_id, goal, map_id=map_id, **extra)


def problem(call: Callable[[], object], cls: type[ProblemError], status: int, code: str,
            field: str | None = None) -> None:
    with pytest.raises(cls) as exc:
        call()
    assert (exc.value.status, exc.value.code) == (status, code), exc.value
    if field is not None:
        assert exc.value.field == field


def odometry(api: PlannerClient, robot_id: str) -> bool:
    try:
        return api.get_robot(robot_id).odometry is not None
    except NotFound:
        return False


def test_unknown_robot_is_404(api, map_id) -> None:
    problem(lambda: api.get_robot("nobody"), NotFound, 404, "ROBOT_NOT_FOUND")
    problem(lambda: navigate(api, "nobody", map_id), NotFound, 404, "ROBOT_NOT_FOUND")
    problem(lambda: api.cancel("nobody"), NotFound, 404, "ROBOT_NOT_FOUND")
    problem(lambda: api.get_robot("bad/id"), NotFound, 404, "NOT_FOUND")


def test_no_odometry_is_409(api, map_id, robot_session) -> None:
    with ScriptedRobot(robot_session, "mute", odometry=False):
        wait_for(lambda: "mute" in [r.robot_id for r in api.list_robots()])
        assert api.get_robot("mute").online is True
        problem(lambda: navigate(api, "mute", map_id), NotReady, 409, "NO_ODOMETRY",
                "robot_id")


def test_bad_requests_name_the_field(api, map_id, robot_session) -> None:
    with ScriptedRobot(robot_session, "picky") as robot:
        wait_for(lambda: odometry(api, "picky"))
        for extra, cls, status, code, field in [
            ({"controller": {"max_speed": -1}}, InvalidRequest, 422, "VALIDATION_ERROR",
             "controller.max_speed"),
            ({"controller": {"predict_time": 0.05}}, InvalidRequest, 422, "VALIDATION_ERROR",
             "controller.sim_step"),
            ({"goal": (2.05, 0.5)}, PlanningFailed, 422, "GOAL_OCCUPIED", "goal"),
            ({"goal": (9.0, 0.5)}, PlanningFailed, 422, "GOAL_OUTSIDE_MAP", None),
            ({"map_id": "no-such-map"}, NotFound, 404, "MAP_NOT_FOUND", None),
            ({"options": {"time_budget_ms": 1e9}}, InvalidRequest, 422, "VALIDATION_ERROR",
             "options.time_budget_ms"),
        ]:
            problem(lambda extra=extra: navigate(api, "picky", **{"map_id": map_id, **extra}),
                    cls, status, code, field)
        assert robot.commands == []  # nothing rejected ever moved the robot


def test_navigate_streams_commands_status_and_cdr_then_robot_lost(api, map_id,
                                                                   robot_session) -> None:
    statuses: list[NavigationStatus] = []
    cdr: list[tuple] = []
    robot_session.declare_subscriber(KEYS.status("r1"), lambda s: statuses.append(
        decode(s.payload.to_bytes(), NavigationStatus)))
    robot_session.declare_subscriber("fleet/r1/cmd_vel", lambda s: cdr.append(
        twist_from_cdr(s.payload.to_bytes())))
    with ScriptedRobot(robot_session, "r1") as robot:
        wait_for(lambda: odometry(api, "r1"))
        started = navigate(api, "r1", map_id, goal=(3.5, 0.5))
        assert [(p.x, p.y) for p in (started.path[0], started.path[-1])] == [(0.5, 0.5),
                                                                            (3.5, 0.5)]
        assert max(p.y for p in started.plan.smoothed) > 1.5  # through the gap
        wait_for(lambda: len(robot.commands) >= 5 and len(statuses) >= 5 and len(cdr) >= 5)
        assert robot.link.counters.accepted >= 5
        assert [c.seq for c in robot.commands] == sorted({c.seq for c in robot.commands})
        first = robot.commands[0]
        assert ((first.linear.x, 0.0, 0.0), (0.0, 0.0, first.angular.z)) in cdr
        assert {s.session_id for s in statuses} == {started.session_id}
        assert statuses[-1].state in ("following", "recovering")
        assert statuses[-1].waypoints == len(started.path)
        robot.close()  # the robot's liveliness token goes
        final = api.wait("r1", timeout=10, poll_interval=0.02)
        assert (final.state, final.reason) == ("failed", "ROBOT_LOST")
        assert final.events[-1].kind == "robot_lost"
        assert api.get_robot("r1").online is False
        assert statuses[-1].reason == "ROBOT_LOST"


def test_new_goal_replaces_the_session_and_cancel_stops(api, map_id, robot_session) -> None:
    with ScriptedRobot(robot_session, "r2") as robot:
        wait_for(lambda: odometry(api, "r2"))
        first = navigate(api, "r2", map_id, goal=(3.5, 0.5)).session_id
        wait_for(lambda: len(robot.commands) >= 3)
        second = navigate(api, "r2", map_id, goal=(1.5, 1.0))
        assert second.session_id != first
        r2 = next(r for r in api.list_robots() if r.robot_id == "r2")
        assert r2.navigation is not None and r2.navigation.session_id == second.session_id
        assert (r2.navigation.goal.x, r2.navigation.goal.y, r2.navigation.goal.theta) == (
            1.5, 1.0, None)
        n = len(robot.commands)
        wait_for(lambda: len(robot.commands) >= n + 3)
        cancelled = api.cancel("r2").navigation
        assert cancelled is not None
        assert (cancelled.state, cancelled.reason) == ("cancelled", "CANCELLED")
        wait_for(lambda: robot.link.counters.accepted == len(robot.commands)  # the zero arrived
                 and (robot.commands[-1].linear.x, robot.commands[-1].angular.z) == (0.0, 0.0))
        last = robot.commands[-1]
        assert (last.linear.x, last.angular.z) == (0.0, 0.0)
        assert robot.link.command().linear_x == 0.0
        # cancelling again is an idempotent stop: one more zero command
        n = len(robot.commands)
        api.cancel("r2")
        wait_for(lambda: len(robot.commands) == n + 1)
        assert robot.commands[-1].linear.x == 0.0


def test_each_robots_ros2_commands_go_to_its_own_namespace(api, map_id, robot_session) -> None:
    """Two robots driven at once: each ``fleet/{id}/cmd_vel`` carries exactly that robot's
    commands, in order (one namespace for the service sent both to one key, interleaved)."""
    cdr: dict[str, list[tuple]] = {}
    robot_session.declare_subscriber("fleet/*/cmd_vel", lambda s: cdr.setdefault(
        str(s.key_expr), []).append(twist_from_cdr(s.payload.to_bytes())))
    robots = {rid: ScriptedRobot(robot_session, rid, pose=pose)
              for rid, pose in (("ns_a", (0.5, 0.5, 0.0)), ("ns_b", (0.5, 1.5, 0.0)))}
    try:
        for rid in robots:
            wait_for(lambda rid=rid: odometry(api, rid))
        for rid in robots:
            navigate(api, rid, map_id, goal=(3.5, 0.5))
        wait_for(lambda: all(len(r.commands) >= 5 for r in robots.values()))
        for rid in robots:
            api.cancel(rid)
        for rid, robot in robots.items():
            wait_for(lambda rid=rid, robot=robot: len(cdr.get(f"fleet/{rid}/cmd_vel", []))
                     >= len(robot.commands) and robot.commands[-1].linear.x == 0.0)
        assert set(cdr) == {"fleet/ns_a/cmd_vel", "fleet/ns_b/cmd_vel"}
        for rid, robot in robots.items():
            json_cmds = [((c.linear.x, 0.0, 0.0), (0.0, 0.0, c.angular.z))
                         for c in robot.commands]
            assert cdr[f"fleet/{rid}/cmd_vel"][:len(json_cmds)] == json_cmds
    finally:
        for robot in robots.values():
            robot.close()


def test_one_ros2_namespace_for_every_robot_is_refused() -> None:
    with pytest.raises(ValueError, match=r"must contain \{robot_id\}"):
        Settings(store="memory", ros2_namespace="bot1")
    assert Settings(store="memory", ros2_namespace="{robot_id}").ros2_namespace == "{robot_id}"


def test_robot_endpoints_answer_503_when_zenoh_cannot_open() -> None:
    settings = Settings(store="memory", zenoh_listen="bogus-endpoint")
    with app_client(settings) as client:
        problem(client.list_robots, NotReady, 503, "NOT_READY")
        with pytest.raises(NotReady, match="zenoh"):
            client.list_robots()
        assert client.health().status == "ok"


def test_a_robot_already_at_its_goal_succeeds_and_stays_stopped(api, map_id,
                                                                 robot_session) -> None:
    with ScriptedRobot(robot_session, "home", pose=(3.5, 0.5, 0.0)) as robot:
        wait_for(lambda: odometry(api, "home"))
        navigate(api, "home", map_id, goal=(3.5, 0.5))
        assert api.wait("home", timeout=10, poll_interval=0.02).state == "succeeded"
        wait_for(lambda: len(robot.commands) >= 2)  # the first step's and the final stop
        time.sleep(0.3)
        assert len(robot.commands) == 2  # the session has ended: no more commands
        assert all((c.linear.x, c.angular.z) == (0.0, 0.0) for c in robot.commands)


def test_wire_options_name_core_options() -> None:
    """Every controller / navigation option of the wire exists in the core's option objects."""
    from dataclasses import fields

    from schemas.robot import ControllerOptions, NavigationOptions
    from service.core.dwa import DWAOptions
    from service.core.nav.options import NavigatorOptions

    assert set(ControllerOptions.model_fields) <= {f.name for f in fields(DWAOptions)}
    assert set(NavigationOptions.model_fields) <= {f.name for f in fields(NavigatorOptions)}
