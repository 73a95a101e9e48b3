"""A ROS 2 robot end to end, in separate processes on loopback: ``fusionnav serve`` with the
robot in ``FUSIONNAV_ROS2_ROBOTS`` and ``fusionnav sim --ros2``, which speaks only what
zenoh-bridge-ros2dds would put on Zenoh (CDR odometry in ``odom`` with a drifting ``map ->
odom`` on ``tf``, a LaserScan from a laser 0.1 m ahead of the base on ``tf_static``, Twist
commands in). The robot reaches its goal past an obstacle only its scan sees, and is stopped
(then failed ``SENSOR_LOST``) when its scan stops."""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterator

import pytest

from tests.livekit import wait_for
from tests.test_e2e_navigation import GOAL, OBSTACLE, RADIUS, START, Fleet, Service, gap, heard

pytestmark = pytest.mark.timeout(240)

SPEED = 0.5  # [m/s]
ROBOTS = [{"robot_id": "ros1", "frames": {"laser": "laser"}, "footprint": RADIUS},
          {"robot_id": "ros2", "namespace": "fleet/ros2"}]


@pytest.fixture(scope="module")
def service() -> Iterator[Service]:
    with pytest.MonkeyPatch.context() as env:
        env.setenv("FUSIONNAV_ROS2_ROBOTS", json.dumps(ROBOTS))
        svc = Service()
    try:
        yield svc
    finally:
        svc.close()


def navigation(service: Service, robot_id: str) -> dict:
    return service.robot(robot_id).get("navigation") or {}


def test_ros2_robot_reaches_its_goal_past_an_obstacle_only_its_scan_sees(
        service: Service, map_id: str, fleet: Fleet) -> None:
    proc = fleet.start("ros1", START, service.zenoh, [OBSTACLE],
                       extra=("--ros2", "--max-speed", str(SPEED), "--radius", str(RADIUS)))
    assert "ROS 2, keys ros1/*" in proc.output()
    wait_for(lambda: heard(service, "ros1"), 30, "odometry of ros1")
    robot = service.robot("ros1")
    pose = robot["odometry"]["pose"]
    # the odometry is 0.3 m and more off the map (the drifting map -> odom): in the map frame
    # the service puts the robot where it stands
    assert (pose["x"], pose["y"]) == pytest.approx(START[:2], abs=0.02)
    assert robot["online"] and robot["odometry"]["frame_id"] == "map"
    service.client.navigate("ros1", GOAL, map_id=map_id, controller={"max_speed": SPEED})
    wait_for(lambda: navigation(service, "ros1").get("state") in ("succeeded", "failed"), 120,
             "the navigation to end")
    robot = service.robot("ros1")
    nav = robot["navigation"]
    assert nav["state"] == "succeeded", nav
    assert nav["sensing"] == "fresh"
    trajectory = robot["trajectory"]
    assert min(gap(p["x"], p["y"]) for p in trajectory) > 0.0  # never touched it
    # it went around the obstacle: somewhere beside it, off the straight line
    beside = [p for p in trajectory if abs(p["x"] - OBSTACLE[0]) < 0.3]
    assert beside and min(abs(p["y"] - OBSTACLE[1]) for p in beside) > OBSTACLE[2] + RADIUS
    end = trajectory[-1]
    assert math.hypot(end["x"] - GOAL[0], end["y"] - GOAL[1]) < 0.3
    assert "COLLISION" not in proc.output()
    rejected = re.findall(r'fusionnav_ros2_rejected_total\{robot="ros1"[^}]*\} (\S+)',
                          service.client.metrics())
    assert sum(float(n) for n in rejected) < 5  # at most a start-up message or two


def test_ros2_robot_is_stopped_when_its_scan_stops(service: Service, map_id: str,
                                                   fleet: Fleet) -> None:
    proc = fleet.start("ros2", START, service.zenoh, [OBSTACLE],
                       extra=("--ros2", "--namespace", "fleet/ros2", "--max-speed", str(SPEED),
                              "--sensor-dropout", "2:60"))
    wait_for(lambda: heard(service, "ros2"), 30, "odometry of ros2")
    service.client.navigate("ros2", GOAL, map_id=map_id, controller={"max_speed": SPEED},
                            navigation={"sensor_lost_timeout": 2.0})
    paused = wait_for(lambda: (nav := navigation(service, "ros2")).get("state") == "paused"
                      and nav, 60, "the robot to be held")
    assert paused["reason"] == "SENSOR_STALE" and paused["sensing"] == "stale"
    wait_for(lambda: navigation(service, "ros2").get("state") == "failed", 60,
             "the navigation to fail")
    robot = service.robot("ros2")
    assert robot["navigation"]["reason"] == "SENSOR_LOST", robot["navigation"]
    assert robot["trajectory"][-1]["v"] == 0.0  # held still before it gave up
    wait_for(lambda: service.robot("ros2")["odometry"]["v"] == 0.0, 10, "ros2 to be stopped")
    assert any("SENSOR_DROPOUT begins" in line for line in proc.lines)
    assert "COLLISION" not in proc.output()
