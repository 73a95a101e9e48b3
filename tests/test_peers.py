"""Simulated robots see each other: the peer watch over real Zenoh sessions, the sensor's view
of a peer, and robot-robot contact as a collision."""

from __future__ import annotations

import math

import numpy as np
import pytest
import zenoh

from client.robot_link import RobotLink
from link.codec import decode
from link.keys import KeySpace
from schemas.robot import SensedObstacles
from service.core import GridMap, Obstacle, Twist
from service.sim import DiffDriveSim, RangeSensor, SensorOptions, SimOptions
from service.sim.peers import PeerWatch
from service.sim.process import SimRobot

from .test_robot_link import FakeClock
from .tlskit import wait_until


def open_grid(size: int = 20) -> GridMap:
    return GridMap(np.zeros((size, size), dtype=np.int8), 1.0)


def test_driving_into_a_peer_is_a_robot_collision() -> None:
    sim = DiffDriveSim(open_grid(), (5.0, 5.0, 0.0), options=SimOptions(radius=0.25))
    peer = Obstacle(6.0, 5.0, 0.25)  # 0.5 m of free gap between the two footprints
    hits = [sim.step(Twist(0.5, 0.0), 0.1, [peer]).collision for _ in range(20)]
    hit = next(h for h in hits if h is not None)
    assert hit.what == "robot" and hit.index == 0
    assert hit.x == pytest.approx(5.5, abs=0.02)  # stopped at the last free pose


def test_a_peer_moving_into_a_standing_robot_is_a_collision() -> None:
    sim = DiffDriveSim(open_grid(), (5.0, 5.0, 0.0), options=SimOptions(radius=0.25))
    for _ in range(40):  # the gap of 2.5 m closes at 1 m/s
        step = sim.step(Twist(), 0.1, [Obstacle(8.0 - 1.0 * sim.time, 5.0, 0.25, -1.0, 0.0)])
        if step.collision is not None:
            break
    assert step.collision is not None and step.collision.what == "robot"
    assert sim.state.x == pytest.approx(5.0)


def test_without_peers_nothing_is_hit() -> None:
    sim = DiffDriveSim(open_grid(), (5.0, 5.0, 0.0))
    for _ in range(20):
        assert sim.step(Twist(0.5, 0.0), 0.1).collision is None


def test_peer_watch_sees_the_others_with_their_footprint_not_itself(
        sessions: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = sessions
    clock = FakeClock()
    with RobotLink(a, "r1", footprint=0.4) as r1, RobotLink(b, "r2") as r2, \
            PeerWatch(b, "r2", default_radius=0.3, clock=clock) as watch:
        r2.publish_odometry(0.0, 0.0, 0.0, 0.0, 0.0)
        assert wait_until(lambda: (r1.publish_odometry(2.0, 3.0, math.pi / 2, 0.5, 0.0)
                                   and bool(watch.circles())))
        (c,) = watch.circles()
        assert (c.x, c.y, c.radius) == (pytest.approx(2.0), pytest.approx(3.0), 0.4)
        assert c.vx == pytest.approx(0.0, abs=1e-9) and c.vy == pytest.approx(0.5)
        clock.now += 0.2  # extrapolated at its velocity
        (c,) = watch.circles()
        assert c.y == pytest.approx(3.1)
        clock.now += 5.0  # stale: at its last pose, standing
        (c,) = watch.circles()
        assert (c.y, c.vy) == (pytest.approx(3.0), 0.0)
        clock.now += 60.0  # gone from the fleet
        assert watch.circles() == []


def test_the_sim_robot_senses_and_reports_a_peer(
        sessions: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = sessions
    reports: list[SensedObstacles] = []
    sub = b.declare_subscriber(KeySpace().obstacles("r1"),
                               lambda s: reports.append(decode(s.payload.to_bytes(),
                                                               SensedObstacles)))
    try:
        with RobotLink(a, "r1") as link:
            sim = DiffDriveSim(open_grid(), (5.0, 5.0, 0.0))
            robot = SimRobot(link, sim, RangeSensor(SensorOptions(max_range=3.0)), scan_every=1,
                             peers=lambda: [Obstacle(6.5, 5.0, 0.3)])
            assert wait_until(lambda: (robot.step(), bool(reports))[1])
    finally:
        sub.undeclare()
    seen = reports[-1].obstacles
    nearest = min(seen, key=lambda o: math.hypot(o.x - 6.2, o.y - 5.0))
    assert math.hypot(nearest.x - 6.2, nearest.y - 5.0) < 0.05  # the peer's near surface
