"""Fail-safe control end to end, in separate processes on loopback (``fusionnav serve`` and
``fusionnav sim`` robots, the helpers of :mod:`tests.test_e2e_navigation`): a robot whose
obstacle stream drops out short of an unknown obstacle brakes, holds clear of it and drives on
when the stream returns; a dropout longer than ``sensor_lost_timeout`` ends ``SENSOR_LOST`` with
the robot stopped; the hold and the interventions show in the status and on ``/metrics``."""

from __future__ import annotations

import math
import re
import time

import pytest

from tests.livekit import wait_for
from tests.test_e2e_navigation import GOAL, OBSTACLE, START, Fleet, Service, gap, heard

pytestmark = pytest.mark.timeout(240)

SPEED = 0.5  # [m/s]
DECEL = 1.0  # [m/s^2] the controller's (and the sim's) braking deceleration
PERIOD = 0.1  # [s] the service's control period
TICK = 0.05  # [s] the sim's period
SENSOR_TIMEOUT = 0.5  # [s] the default
DROPOUT_AT = 4.0  # [s after the first motion command]: about 1 m before the obstacle


def navigate(service: Service, robot_id: str, map_id: str, **navigation) -> None:
    service.client.navigate(robot_id, GOAL, map_id=map_id, controller={"max_speed": SPEED},
                            navigation=navigation)


def navigation(service: Service, robot_id: str) -> dict:
    """The robot's navigation status as JSON (``{}`` before one)."""
    return service.robot(robot_id).get("navigation") or {}


def detail(service: Service, robot_id: str) -> dict:
    robot = service.robot(robot_id)
    assert robot
    return robot


def dropout_pose(lines: list[str]) -> tuple[float, float, float]:
    """Where the sim was (x, y, v) when its obstacle stream went silent."""
    for line in lines:
        found = re.search(r"SENSOR_DROPOUT begins at \((\S+), (\S+)\) v=(\S+)", line)
        if found:
            return tuple(float(v) for v in found.groups())  # type: ignore[return-value]
    pytest.fail("the sim reported no dropout:\n" + "\n".join(lines))


def test_a_dropout_short_of_an_obstacle_stops_the_robot_clear_and_it_drives_on(
        service: Service, map_id: str, fleet: Fleet) -> None:
    proc = fleet.start("f1", START, service.zenoh, [OBSTACLE],
                       extra=("--max-speed", str(SPEED), "--sensor-dropout", f"{DROPOUT_AT}:3"))
    wait_for(lambda: heard(service, "f1"), 30, "odometry of f1")
    navigate(service, "f1", map_id)
    paused = wait_for(lambda: (nav := navigation(service, "f1")).get("state") == "paused"
                      and nav, 60, "the robot to be held")
    assert paused["reason"] == "SENSOR_STALE" and paused["sensing"] == "stale"
    wait_for(lambda: navigation(service, "f1")["state"] in ("succeeded", "failed"), 90,
             "the navigation to end")
    robot = detail(service, "f1")
    nav = robot["navigation"]
    assert nav["state"] == "succeeded", nav
    kinds = [e["kind"] for e in nav["events"]]
    assert kinds.index("sensor_stale") < kinds.index("sensor_fresh") < kinds.index("succeeded")
    assert nav["sensor_stale_seconds"] > 2.0 and nav["sensing"] == "fresh"

    x0, y0, v0 = dropout_pose(proc.lines)
    # the stream went silent before it: about 1 m before on a quiet machine, further back when
    # a loaded one starts the robot slower (the dropout is timed from the first command)
    assert gap(x0, y0) > 0.5, (x0, y0)
    trajectory = robot["trajectory"]
    assert min(gap(p["x"], p["y"]) for p in trajectory) > 0.0  # never touched it
    first = min(range(len(trajectory)), key=lambda i: math.hypot(trajectory[i]["x"] - x0,
                                                                 trajectory[i]["y"] - y0))
    stop = next(i for i in range(first, len(trajectory)) if trajectory[i]["v"] == 0.0)
    travelled = sum(math.hypot(b["x"] - a["x"], b["y"] - a["y"])
                    for a, b in zip(trajectory[first:stop], trajectory[first + 1:stop + 1],
                                    strict=True))
    # blind for sensor_timeout, then at most a control period (+ a sim tick and the link's
    # latency, generously 0.1 s) until the brake, then the braking distance
    bound = SPEED * (SENSOR_TIMEOUT + PERIOD + TICK + 0.1) + SPEED ** 2 / (2 * DECEL)
    assert travelled <= bound, (travelled, bound)
    held = [p for p in trajectory[stop:] if p["t"] < trajectory[stop]["t"] + 1.5]
    assert all(p["v"] == 0.0 for p in held)  # holding until the stream came back
    assert "COLLISION" not in proc.output()
    metrics = service.client.metrics()
    stale = re.search(r'fusionnav_sensor_stale_seconds_total\{robot="f1"\} (\S+)', metrics)
    assert stale and float(stale.group(1)) == pytest.approx(nav["sensor_stale_seconds"])
    assert 'fusionnav_guard_interventions_total{robot="f1"}' in metrics


def test_a_dropout_longer_than_the_lost_timeout_fails_with_the_robot_stopped(
        service: Service, map_id: str, fleet: Fleet) -> None:
    proc = fleet.start("f2", START, service.zenoh, [OBSTACLE],
                       extra=("--max-speed", str(SPEED), "--sensor-dropout", "2:60"))
    wait_for(lambda: heard(service, "f2"), 30, "odometry of f2")
    navigate(service, "f2", map_id, sensor_lost_timeout=2.0)
    wait_for(lambda: navigation(service, "f2").get("state") == "failed", 60,
             "the navigation to fail")
    robot = detail(service, "f2")
    assert robot["navigation"]["reason"] == "SENSOR_LOST", robot["navigation"]
    assert robot["navigation"]["events"][-1]["kind"] == "failed"
    assert robot["trajectory"][-1]["v"] == 0.0  # held still before it gave up
    wait_for(lambda: detail(service, "f2")["odometry"]["v"] == 0.0, 10, "f2 to be stopped")
    pose = detail(service, "f2")["odometry"]["pose"]
    time.sleep(0.3)
    assert detail(service, "f2")["odometry"]["pose"] == pose  # and it stays where it stopped
    assert "COLLISION" not in proc.output()
