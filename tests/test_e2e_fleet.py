"""Fleet awareness end to end, in separate processes on loopback: ``fusionnav serve`` and
``fusionnav sim`` robots that sense each other; an independent Zenoh watcher of the odometry
checks that no two footprints ever overlap while every robot reaches its goal."""

from __future__ import annotations

import math
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from client.transport.codec import decode
from client.transport.config import ZenohSettings, free_tcp_port, open_session
from client.transport.keys import KeySpace
from schemas.robot import Odometry
from service.core import GridMap
from service.core.mapfiles import save_map

from .test_e2e_navigation import Fleet, Service, heard, wait_for

pytestmark = pytest.mark.timeout(300)


class Separation:
    """Subscribes to every robot's odometry and keeps the smallest gap between two footprints
    (each robot's latest pose against the others' latest, when both are fresh). It listens on
    its own loopback endpoint, which the robots connect to besides the service's (peers do not
    forward each other's samples)."""

    def __init__(self) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        self.session = open_session(ZenohSettings(listen=self.endpoint))
        self.latest: dict[str, tuple[float, float, float, float]] = {}
        self.min_gap = math.inf
        self._lock = threading.Lock()
        self._sub = self.session.declare_subscriber(KeySpace().odom("*"), self._on_odom)

    def _on_odom(self, sample) -> None:
        rid = KeySpace().robot_id_of(str(sample.key_expr))
        odom = decode(sample.payload.to_bytes(), Odometry)
        radius = odom.footprint if odom.footprint is not None else 0.2
        with self._lock:
            self.latest[rid] = (odom.pose.x, odom.pose.y, radius, odom.stamp)
            x, y = odom.pose.x, odom.pose.y
            for other, (ox, oy, orad, stamp) in self.latest.items():
                if other != rid and abs(stamp - odom.stamp) < 0.2:
                    self.min_gap = min(self.min_gap, math.hypot(x - ox, y - oy) - radius - orad)

    def close(self) -> None:
        self._sub.undeclare()
        self.session.close()


def corridor_world() -> GridMap:
    """16 m x 6 m at 0.1 m: open ends joined by a 2 m wide, 10 m long corridor along y = 3."""
    data = np.zeros((60, 160), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    data[:20, 30:130] = 100
    data[40:, 30:130] = 100
    return GridMap(data, 0.1)


@pytest.fixture(scope="module")
def service() -> Iterator[Service]:
    svc = Service()
    try:
        yield svc
    finally:
        svc.close()


@pytest.fixture(scope="module")
def corridor(service: Service, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    grid = corridor_world()
    path = tmp_path_factory.mktemp("maps") / "corridor.yaml"
    save_map(grid, path)
    return service.client.upload_map(grid, name="corridor").id, path


@pytest.fixture
def watcher() -> Iterator[Separation]:
    sep = Separation()
    try:
        yield sep
    finally:
        sep.close()


def drive(service: Service, fleet: Fleet, watcher: Separation, map_id: str,
          missions: dict[str, tuple[tuple[float, float, float], tuple[float, float] | None]]
          ) -> dict[str, str]:
    """Start every robot, then send the ones with a goal there at once; their final states."""
    for rid, (start, _) in missions.items():
        fleet.start(rid, start, f"{service.zenoh},{watcher.endpoint}")
    for rid in missions:
        wait_for(lambda rid=rid: heard(service, rid), 30, f"odometry of {rid}")
    goals = {rid: goal for rid, (_, goal) in missions.items() if goal is not None}
    for rid, goal in goals.items():
        service.navigate(rid, map_id, goal)
    return {rid: str(service.client.wait(rid, timeout=150).state) for rid in goals}


def no_collision(fleet: Fleet) -> None:
    for rid, proc in fleet.robots.items():
        assert not any("COLLISION" in line for line in proc.lines), f"{rid}:\n{proc.output()}"


def test_head_on_in_a_corridor_both_arrive_and_never_touch(service, corridor, watcher,
                                                           tmp_path) -> None:
    map_id, path = corridor
    fleet = Fleet(path, tmp_path)
    try:
        states = drive(service, fleet, watcher, map_id, {"a": ((1.0, 3.0, 0.0), (15.0, 3.0)),
                                                "b": ((15.0, 3.0, math.pi), (1.0, 3.0))})
        assert states == {"a": "succeeded", "b": "succeeded"}, states
        no_collision(fleet)
    finally:
        fleet.close()
    assert 0.0 < watcher.min_gap < math.inf


def test_a_robot_standing_in_the_corridor_is_passed(service, corridor, watcher,
                                                    tmp_path) -> None:
    map_id, path = corridor
    fleet = Fleet(path, tmp_path)
    try:
        states = drive(service, fleet, watcher, map_id, {"idle": ((8.0, 2.6, 0.0), None),
                                                "a": ((1.0, 3.0, 0.0), (15.0, 3.0))})
        assert states == {"a": "succeeded"}, states
        no_collision(fleet)
        listed = {r.robot_id: r.map_id for r in service.client.list_robots()}
        assert listed["a"] == map_id  # the map of its navigation
    finally:
        fleet.close()
    assert 0.0 < watcher.min_gap < math.inf
