"""Two replicas' coordinators in one process, on one PostgreSQL database and one Zenoh network,
and a robot that stands still publishing odometry: a new goal or a cancel sent to the replica
that does not drive the robot reaches the one that does; a closing replica hands its robot over
at once (well before its lease would expire); an orphan whose owner was lost long ago is failed,
not resumed; what a newer replica stored is read."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest

from client.robot_link import RobotLink
from link.config import ZenohSettings, free_tcp_port, open_session
from schemas.robot import Goal, NavigateRequest, NavigationStatus, NavState
from service.control import ControlPlane
from service.control.coordination import OWNER_LOST, CoordinationOptions, Coordinator
from service.core import GridMap
from service.store.navigations import NavigationRecord
from service.store.postgres import PostgresMapStore
from tests.test_compat import newer_json
from tests.test_e2e_navigation import wait_for

pytestmark = pytest.mark.timeout(120)

LEASE_TTL = 5.0  # [s] long: a takeover sooner than this was no lease expiry


@dataclass
class World:
    stores: list[PostgresMapStore]
    planes: list[ControlPlane]
    link: RobotLink
    map_id: str
    grid: GridMap

    def coordinator(self, i: int, **options: float) -> Coordinator:
        coord = Coordinator(self.planes[i], self.stores[i], self.stores[i].load,
                            options=CoordinationOptions(**{"lease_ttl": LEASE_TTL, **options}))
        coord.open()
        return coord

    def request(self, goal: tuple[float, float]) -> NavigateRequest:
        return NavigateRequest(map_id=self.map_id, goal=Goal(x=goal[0], y=goal[1]))

    def submit(self, coord: Coordinator, goal: tuple[float, float]) -> str:
        prepared = coord.plane.prepare("r1", self.grid, goal)
        return coord.submit(prepared, self.request(goal)).session_id


@pytest.fixture
def world(pg_url: str) -> Iterator[World]:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    grid = GridMap(np.zeros((40, 40), dtype=np.int8), 0.25)
    stores = [PostgresMapStore(pg_url), PostgresMapStore(pg_url)]
    # a's session is the router of b and the robot (clients)
    planes = [ControlPlane(ZenohSettings(mode="router", listen=(endpoint,)), service_id="svc-a"),
              ControlPlane(ZenohSettings(mode="client", connect=(endpoint,)), service_id="svc-b")]
    stop = threading.Event()
    for s in stores:
        s.open()
    map_id = stores[0].put(grid)[0].id
    for plane in planes:
        plane.open()
    robot = open_session(ZenohSettings(mode="client", connect=(endpoint,)))
    link = RobotLink(robot, "r1").__enter__()

    def odometry() -> None:  # standing still at (1, 1)
        while not stop.wait(0.05):
            link.publish_odometry(1.0, 1.0, 0.0, 0.0, 0.0)

    thread = threading.Thread(target=odometry, daemon=True)
    thread.start()
    try:
        for plane in planes:
            wait_for(lambda p=plane: (r := p.registry.get("r1")) and r.odometry(), 10,
                     "the robot's odometry")
        yield World(stores, planes, link, map_id, grid)
    finally:
        stop.set()
        thread.join()
        link.close()
        robot.close()
        for plane in planes:
            plane.close()
        for s in stores:
            s.close()


def test_goal_and_cancel_sent_to_the_other_replica_reach_the_owner(world: World) -> None:
    a, b = world.coordinator(0), world.coordinator(1)
    try:
        first = world.submit(a, (8.0, 8.0))
        assert a.robots == ["r1"] and b.robots == []
        wait_for(lambda: world.link.command().stop_reason is None, 5, "the robot to be driven")
        second = world.submit(b, (8.0, 2.0))  # b plans to check it, a drives it
        wait_for(lambda: (s := a.plane.session_of("r1")) and s.session_id == second, 5,
                 "the owner to take the new goal")
        assert b.robots == [] and b.plane.session_of("r1") is None
        old = world.stores[0].navigation(first)
        assert old is not None and (old.state, old.reason) == ("cancelled", "REPLACED")
        lease = world.stores[0].lease("r1")
        assert lease is not None and (lease.owner, lease.epoch) == ("svc-a", 1)
        status = b.status_of("r1")  # the owner's, heard on Zenoh
        assert status is not None and status.session_id == second

        b.cancel("r1")
        wait_for(lambda: a.robots == [], 5, "the owner to stop")
        assert a.plane.session_of("r1").status.state == "cancelled"
        row = world.stores[0].navigation(second)
        assert row is not None and (row.state, row.reason) == ("cancelled", "CANCELLED")
        wait_for(lambda: world.link.command().linear_x == 0.0, 5, "a zero command")
        assert b.status_of("r1").state == "cancelled"
    finally:
        a.close()
        b.close()


def test_a_closing_replica_hands_its_robot_over_at_once(world: World) -> None:
    a, b = world.coordinator(0), world.coordinator(1)
    try:
        nav_id = world.submit(a, (8.0, 8.0))
        assert a.robots == ["r1"]
        wait_for(lambda: world.link.epoch == 1, 5, "commands of epoch 1")
        closed = time.monotonic()
        a.close(handover=True)
        wait_for(lambda: b.robots == ["r1"], LEASE_TTL - 1, "the handover")
        assert time.monotonic() - closed < LEASE_TTL  # it did not wait for the lease
        lease = world.stores[1].lease("r1")
        assert lease is not None and (lease.owner, lease.epoch) == ("svc-b", 2)
        row = world.stores[1].navigation(nav_id)
        assert row is not None and row.active and (row.owner, row.epoch) == ("svc-b", 2)
        assert b.plane.session_of("r1").session_id == nav_id  # the same navigation, re-planned
        wait_for(lambda: world.link.epoch == 2 and world.link.command().stop_reason is None, 5,
                 "commands of epoch 2")
    finally:
        b.close()


def test_an_orphan_whose_owner_was_lost_long_ago_is_failed_not_resumed(world: World) -> None:
    store = world.stores[0]
    assert store.acquire_lease("r1", "ghost", ttl=0.01) == 1
    nav = store.add_navigation(NavigationRecord(
        id="old-goal", robot_id="r1", map_id=world.map_id, goal_x=8.0, goal_y=8.0,
        goal_yaw=None, request=world.request((8.0, 8.0)).model_dump_json(), state="following",
        owner="ghost"))
    time.sleep(0.3)
    a = world.coordinator(0, resume_window=0.2)
    try:
        wait_for(lambda: not store.navigation(nav.id).active, 5, "the orphan to be failed")
        row = store.navigation(nav.id)
        assert (row.state, row.reason) == ("failed", OWNER_LOST)
        assert a.robots == [] and world.link.command().stop_reason == "NO_COMMAND"
    finally:
        a.close()


def test_a_navigation_a_newer_replica_stored_is_resumed_and_its_status_read(
        world: World) -> None:
    """Mixed versions (a rolling upgrade): the request and the status a newer replica stored
    carry fields this version does not know, at every depth; they are ignored."""
    store = world.stores[0]
    status = NavigationStatus(robot_id="r1", session_id="done-v2", seq=9, stamp=1.0,
                              state=NavState.SUCCEEDED, goal=Goal(x=2.0, y=2.0),
                              current_key_point=2, waypoints=3, elapsed=4.0, travelled=1.4)
    store.add_navigation(NavigationRecord(
        id="done-v2", robot_id="r1", map_id=world.map_id, goal_x=2.0, goal_y=2.0,
        goal_yaw=None, request=newer_json(world.request((2.0, 2.0))).decode(),
        state="succeeded", owner="svc-v2", status=newer_json(status).decode()))
    a = world.coordinator(0)
    try:
        assert a.status_of("r1") == status
    finally:
        a.close()
    assert store.acquire_lease("r1", "svc-v2", ttl=0.01) == 1
    nav = store.add_navigation(NavigationRecord(
        id="from-v2", robot_id="r1", map_id=world.map_id, goal_x=8.0, goal_y=8.0,
        goal_yaw=None, request=newer_json(world.request((8.0, 8.0))).decode(),
        state="following", owner="svc-v2"))
    b = world.coordinator(1)
    try:
        wait_for(lambda: b.robots == ["r1"], 10, "the orphan to be resumed")
        assert b.plane.session_of("r1").session_id == nav.id
        wait_for(lambda: world.link.command().stop_reason is None, 5, "the robot to be driven")
    finally:
        b.close()
