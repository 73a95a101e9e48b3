"""End to end, in separate processes on loopback: ``fusionnav serve`` (HTTP + Zenoh control
plane) and ``fusionnav sim`` robots. HTTP navigate -> commands over Zenoh -> the simulated robot
drives around obstacles only it knows of; cancel stops it; a killed robot is ``ROBOT_LOST``; a
killed service leaves the robot stopped by its watchdog; two robots drive at once.

Every wait is bounded; every process is killed in a fixture finaliser.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest

from client.errors import NotFound, NotReady, ServiceUnreachable
from client.http import PlannerClient
from link.codec import decode
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from schemas.robot import NavigateResponse, Odometry, RobotDetail
from service.core import GridMap
from tests.livekit import Proc, wait_for

pytestmark = pytest.mark.timeout(240)

SPEED = 1.0  # [m/s] controller and robot, to keep the runs short
RADIUS = 0.2  # [m] robot footprint (the controller's default)
GOAL_TOLERANCE = 0.25  # [m] the navigator's default xy_goal_tolerance
OBSTACLE = (6.5, 3.0, 0.3)
"""[m] x, y, radius: on the straight way from START to GOAL in the room, unknown to the map (the
fail-safe and ROS 2 end-to-end tests)."""
START, GOAL = (3.0, 3.0, 0.0), (10.5, 3.0)


class Service:
    """``fusionnav serve`` on free loopback ports (``store``: its store arguments): the typed
    ``client`` and, for requests the client does not make, the raw ``http`` client."""

    def __init__(self, store: tuple[str, ...] = ("--store", "memory"),
                 extra: tuple[str, ...] = ()) -> None:
        self.port = free_tcp_port()
        self.zenoh = f"tcp/127.0.0.1:{free_tcp_port()}"
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc = Proc(["serve", "--port", str(self.port), *store,
                          "--zenoh-listen", self.zenoh, "--no-zenoh-multicast",
                          "--log-level", "warning", *extra])
        self.http = httpx.Client(base_url=self.url, timeout=60)
        wait_for(self._ready, 90, f"the service to be ready:\n{self.proc.output()}")

    @property
    def client(self) -> PlannerClient:
        """The typed client on :attr:`http` (subclasses set only ``http``)."""
        return PlannerClient(self.url, http=self.http)

    def _ready(self) -> bool:
        if self.proc.popen.poll() is not None:
            pytest.fail(f"the service exited:\n{self.proc.output()}")
        try:
            return self.client.ready().ready
        except ServiceUnreachable:
            return False

    def robot(self, robot_id: str) -> dict:
        """The robot as JSON (``{}`` when unknown), for the tests that read it raw."""
        response = self.http.get(f"/v1/robots/{robot_id}")
        return response.json() if response.status_code == 200 else {}

    def navigate(self, robot_id: str, map_id: str, goal: tuple[float, float]) -> httpx.Response:
        """The raw answer, for the tests that read it raw; :func:`drive` is the typed call."""
        return self.http.post(f"/v1/robots/{robot_id}/navigate", json={
            "map_id": map_id, "goal": {"x": goal[0], "y": goal[1]},
            "controller": {"max_speed": SPEED}})

    def close(self) -> None:
        self.http.close()
        self.proc.kill(signal.SIGTERM)


class Fleet:
    """Simulated robots started for one test."""

    def __init__(self, map_file: Path, tmp: Path) -> None:
        self.map_file = map_file
        self.tmp = tmp
        self.robots: dict[str, Proc] = {}

    def start(self, robot_id: str, start: tuple[float, float, float], connect: str,
              obstacles: list[tuple[float, float, float]] = (), listen: str = "",
              extra: tuple[str, ...] = ()) -> Proc:
        """Launch the robot and wait until it is ready."""
        self.launch(robot_id, start, connect, obstacles, listen, extra)
        return self.ready(robot_id)

    def launch(self, robot_id: str, start: tuple[float, float, float], connect: str,
               obstacles: list[tuple[float, float, float]] = (), listen: str = "",
               extra: tuple[str, ...] = ()) -> Proc:
        """Launch the robot without waiting (:meth:`ready` waits), so that several start at
        once."""
        obstacles_file = self.tmp / f"{robot_id}-obstacles.json"
        obstacles_file.write_text(json.dumps([{"x": x, "y": y, "radius": r}
                                              for x, y, r in obstacles]))
        args = ["sim", "--robot-id", robot_id, "--map", str(self.map_file),
                "--start", ",".join(map(str, start)), "--obstacles", str(obstacles_file),
                "--max-speed", str(SPEED), "--connect", connect, "--listen", listen, *extra]
        proc = Proc(args)
        self.robots[robot_id] = proc
        return proc

    def ready(self, robot_id: str) -> Proc:
        """Wait until the launched robot says it is ready (fails when it exits)."""
        proc = self.robots[robot_id]
        proc.started(f"robot {robot_id} to start")
        return proc

    def close(self) -> None:
        """Stop every robot: all signalled at once, then each waited for."""
        for proc in self.robots.values():
            if proc.popen.poll() is None:
                proc.popen.send_signal(signal.SIGTERM)
        for proc in self.robots.values():
            proc.kill(signal.SIGTERM)


def room() -> GridMap:
    """A 12 m x 6 m room of 0.5 m cells inside a one-cell wall."""
    data = np.zeros((12, 24), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    return GridMap(data, 0.5)


def gap(x: float, y: float) -> float:
    """Distance [m] between the footprint at (x, y) and the :data:`OBSTACLE`."""
    ox, oy, orad = OBSTACLE
    return math.hypot(x - ox, y - oy) - orad - RADIUS


def robot_detail(service: Service, robot_id: str) -> RobotDetail | None:
    try:
        return service.client.get_robot(robot_id)
    except NotFound:
        return None


def drive(service: Service, robot_id: str, map_id: str,
          goal: tuple[float, float]) -> NavigateResponse:
    return service.client.navigate(robot_id, goal, map_id=map_id,
                                   controller={"max_speed": SPEED})


def heard(service: Service, robot_id: str) -> bool:
    robot = robot_detail(service, robot_id)
    return robot is not None and robot.odometry is not None


def moving(service: Service, robot_id: str) -> bool:
    robot = robot_detail(service, robot_id)
    return robot is not None and robot.odometry is not None and robot.odometry.v > 0.3


def test_two_robots_reach_their_goals_around_unknown_obstacles(service, map_id, fleet) -> None:
    # each obstacle blocks its robot's straight global path (0.3 m off its line, 0.4 m radius)
    missions = {"r1": ((1.5, 2.0, 0.0), (10.5, 2.0), (6.0, 2.3, 0.4)),
                "r2": ((1.5, 4.0, 0.0), (10.5, 4.0), (6.0, 3.7, 0.4))}
    procs = {rid: fleet.start(rid, start, service.zenoh, [obstacle])
             for rid, (start, _, obstacle) in missions.items()}
    for rid in missions:
        wait_for(lambda rid=rid: heard(service, rid), 30, f"odometry of {rid}")
    for rid, (_, goal, _) in missions.items():
        started = drive(service, rid, map_id, goal)
        assert (started.path[-1].x, started.path[-1].y) == goal

    finals = {rid: service.client.wait(rid, timeout=120) for rid in missions}
    for rid, (_, goal, (ox, oy, orad)) in missions.items():
        assert finals[rid].state == "succeeded", finals[rid]
        detail = robot_detail(service, rid)
        assert detail is not None and detail.odometry is not None
        pose = detail.odometry.pose
        assert math.hypot(pose.x - goal[0], pose.y - goal[1]) <= GOAL_TOLERANCE + 0.05
        # it went around the obstacle it alone knew of, never through it
        gaps = [math.hypot(p.x - ox, p.y - oy) - orad - RADIUS for p in detail.trajectory]
        assert min(gaps) > 0.0
        assert any(abs(p.y - oy) > orad for p in detail.trajectory if abs(p.x - ox) < 0.1)
        assert "COLLISION" not in procs[rid].output()


def test_cancel_stops_the_robot(service, map_id, fleet) -> None:
    fleet.start("r3", (1.5, 3.0, 0.0), service.zenoh)
    wait_for(lambda: heard(service, "r3"), 30, "odometry of r3")
    drive(service, "r3", map_id, (10.5, 3.0))
    wait_for(lambda: moving(service, "r3"), 30, "r3 to drive")
    summary = service.client.cancel("r3")
    assert summary.navigation is not None and summary.navigation.state == "cancelled"
    assert service.client.wait("r3", timeout=5).state == "cancelled"

    def odometry() -> Odometry:
        robot = robot_detail(service, "r3")
        assert robot is not None and robot.odometry is not None
        return robot.odometry

    wait_for(lambda: odometry().v == 0.0, 10, "r3 to stop")
    x = odometry().pose.x
    assert x < 10.0  # stopped on the way, not at the goal
    time.sleep(0.3)
    assert odometry().pose.x == x


def test_killed_robot_is_robot_lost_and_the_service_carries_on(service, map_id, fleet) -> None:
    proc = fleet.start("r4", (1.5, 3.0, 0.0), service.zenoh)
    wait_for(lambda: heard(service, "r4"), 30, "odometry of r4")
    drive(service, "r4", map_id, (10.5, 3.0))
    wait_for(lambda: moving(service, "r4"), 30, "r4 to drive")
    proc.kill(signal.SIGKILL)
    final = service.client.wait("r4", timeout=5)
    assert (final.state, final.reason) == ("failed", "ROBOT_LOST")
    detail = robot_detail(service, "r4")
    assert detail is not None and detail.online is False
    assert service.client.health().status == "ok"
    # a new goal for the lost robot is refused clearly
    with pytest.raises(NotReady) as refused:
        drive(service, "r4", map_id, (10.5, 3.0))
    assert (refused.value.status, refused.value.code) == (409, "NO_ODOMETRY")


@contextlib.contextmanager
def driven_by_its_own_service(fleet: Fleet, robot_id: str
                              ) -> Iterator[tuple[Service, Proc, list[Odometry]]]:
    """A service of the test's own driving ``robot_id`` across the room, the robot's process,
    and its odometry as a watcher on the robot's own endpoint receives it (so it outlives the
    service); the service is closed at the end."""
    svc = Service()
    try:
        with PlannerClient(svc.url) as client:
            mid = client.upload_map(room(), name="room").id
        robot_ep = f"tcp/127.0.0.1:{free_tcp_port()}"
        proc = fleet.start(robot_id, (1.5, 3.0, 0.0), svc.zenoh, listen=robot_ep)
        wait_for(lambda: heard(svc, robot_id), 30, f"odometry of {robot_id}")
        drive(svc, robot_id, mid, (10.5, 3.0))
        wait_for(lambda: moving(svc, robot_id), 30, f"{robot_id} to drive")
        odoms: list[Odometry] = []
        with open_session(ZenohSettings(connect=robot_ep)) as watcher:
            watcher.declare_subscriber(KeySpace().odom(robot_id), lambda s: odoms.append(
                decode(s.payload.to_bytes(), Odometry)))
            yield svc, proc, odoms
    finally:
        svc.close()


def test_killed_service_leaves_the_robot_stopped(map_file, fleet) -> None:
    with driven_by_its_own_service(fleet, "r5") as (svc, proc, odoms):
        wait_for(lambda: odoms, 10, "odometry on the watcher")
        svc.proc.kill(signal.SIGKILL)
        wait_for(lambda: odoms[-1].v == 0.0 and odoms[-1].omega == 0.0, 10, "r5 to stop")
        stopped = odoms[-1].pose
        time.sleep(0.3)
        assert odoms[-1].pose == stopped
    assert "CONTROLLER_LOST" in proc.output()


def test_frozen_service_stops_the_robot_by_its_command_timeout(map_file, fleet) -> None:
    with driven_by_its_own_service(fleet, "r6") as (svc, proc, odoms):
        svc.proc.popen.send_signal(signal.SIGSTOP)  # mute; its token stays until the lease
        try:
            wait_for(lambda: any("COMMAND_TIMEOUT" in line for line in proc.lines), 5,
                     "the command watchdog")
            wait_for(lambda: odoms and odoms[-1].v == 0.0, 10, "r6 to stop")
            wait_for(lambda: any("CONTROLLER_LOST" in line for line in proc.lines), 10,
                     "the service's lease to expire")
        finally:
            svc.proc.popen.send_signal(signal.SIGCONT)
    states = [line.split(": ", 1)[1].split(" ")[0] for line in proc.lines
              if line.startswith("sim r6 t=")]
    assert states[states.index("DRIVING"):][1] == "COMMAND_TIMEOUT"  # driving, then watchdog
