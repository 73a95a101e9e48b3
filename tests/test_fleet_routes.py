"""Yield negotiation across replicas (service/control/fleet.py): the route ahead a replica
publishes for each robot it drives makes that robot take part in the other replicas' traffic
rule exactly like one of their own. Unit tests of FleetTraffic on a registry filled by hand
(no Zenoh), then on real Zenoh sessions over loopback: the route's bounds in the registry, and
two control planes that each drive one robot reaching the same decisions."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np
import pytest
import zenoh

from bench.fleet_traffic import corridor_map
from client.robot_link import RobotLink
from link.codec import decode, encode
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from schemas.robot import MAX_ROUTE_POINTS, Odometry, Pose2D, RouteAhead
from service import convert
from service.control import ControlOptions, ControlPlane
from service.control.fleet import FleetTraffic
from service.control.registry import RegistryLimits, RobotRegistry
from service.core import RobotState
from service.core.dwa import DWAOptions
from service.core.nav.navigator import FusionNavigator
from service.core.options import PlannerOptions
from service.core.traffic import PASSAGE, Agent, route_of

from .tlskit import wait_until

KEYS = KeySpace()
RADIUS = 0.3  # [m]: two robots cannot pass each other in the 2 m corridor (a passage)
STARTS = {"a": ((1.0, 3.0, 0.0), (15.0, 3.0)), "b": ((15.0, 3.0, math.pi), (1.0, 3.0))}
GRID = corridor_map()
BLOCK = zenoh.CongestionControl.BLOCK


@dataclass
class Driven:
    """What FleetTraffic reads of a session driving a robot here."""

    navigator: FusionNavigator
    final: bool = False


def navigator(robot_id: str) -> FusionNavigator:
    (x, y, theta), goal = STARTS[robot_id]
    nav = FusionNavigator(GRID, goal,
                          planner_options=PlannerOptions(robot_radius=RADIUS, safety_margin=0.1),
                          dwa_options=DWAOptions(robot_radius=RADIUS, max_speed=1.0))
    nav.step(RobotState(x, y, theta, 0.0, 0.0, 0.0), [], 0.0, None)
    assert nav.waypoints is not None
    return nav


def odometry(robot_id: str) -> bytes:
    (x, y, theta), _ = STARTS[robot_id]
    return encode(Odometry(stamp=time.time(), pose=Pose2D(x=x, y=y, theta=theta),
                           footprint=RADIUS))


def route(nav: FusionNavigator, *, source: str = "svc-b", epoch: int = 1,
          map_id: str | None = "corridor") -> bytes:
    return encode(convert.route_ahead(*route_of(nav), seq=1, stamp=time.time(), source=source,
                                      epoch=epoch, session_id="nav-1", map_id=map_id))


class Replica:
    """One replica's fleet view: its registry (filled by hand), the robots it drives, a clock."""

    def __init__(self, service_id: str, drives: dict[str, FusionNavigator]) -> None:
        self.now = 100.0
        self.registry = RobotRegistry(KEYS, clock=lambda: self.now)
        self.drives = {rid: Driven(nav) for rid, nav in drives.items()}
        self.fleet = FleetTraffic(self.registry, lambda: self.drives,
                                  lambda rid: "corridor" if rid in self.drives else None,
                                  service_id=service_id, period=0.1, odom_timeout=0.5,
                                  clock=lambda: self.now)

    def hear(self, robot_id: str, name: str, payload: bytes) -> None:
        rec = self.registry.record(robot_id)
        assert rec is not None
        rec.store(name, payload, self.now)

    def tick(self, dt: float = 0.1) -> None:
        self.now += dt
        for rid in STARTS:
            self.hear(rid, "odom", odometry(rid))

    def decisions(self) -> dict[str, tuple[str | None, str | None, float]]:
        out = {}
        for rid in STARTS:
            d = self.fleet.view(rid, map_id="corridor", grid=GRID).decision
            out[rid] = (d.yield_to, d.kind, round(d.hold_at, 6))
        return out

    def agent(self, robot_id: str) -> Agent:
        """The robot as this replica's traffic rule sees it now."""
        self.fleet.view(robot_id, map_id="corridor", grid=GRID)
        return self.fleet.agents("corridor")[robot_id]


@pytest.fixture
def navs() -> dict[str, FusionNavigator]:
    return {rid: navigator(rid) for rid in STARTS}


def test_two_replicas_see_the_same_agents_and_reach_the_same_decision(navs) -> None:
    a_side, b_side = Replica("svc-a", {"a": navs["a"]}), Replica("svc-b", {"b": navs["b"]})
    for side in (a_side, b_side):
        side.tick()
    a_side.hear("b", "route", route(navs["b"], source="svc-b"))
    b_side.hear("a", "route", route(navs["a"], source="svc-a"))
    for rid in STARTS:
        here, there = a_side.agent(rid), b_side.agent(rid)
        assert there.navigating and here.navigating
        assert np.array_equal(here.path, there.path)
        assert (here.speed, here.distance_remaining) == (there.speed, there.distance_remaining)
    decisions = a_side.decisions()
    assert decisions == b_side.decisions()
    yielding = [rid for rid, (to, _, _) in decisions.items() if to is not None]
    assert len(yielding) == 1, decisions  # exactly one gives way, on both replicas
    loser = yielding[0]
    assert decisions[loser][:2] == ("b" if loser == "a" else "a", PASSAGE)


def test_without_a_route_the_other_replicas_robot_is_only_an_obstacle(navs) -> None:
    side = Replica("svc-a", {"a": navs["a"]})
    side.tick()
    view = side.fleet.view("a", map_id="corridor", grid=GRID)
    assert not side.agent("b").navigating
    assert not view.decision.yielding
    assert [(o.x, o.y) for o in view.obstacles] == [(15.0, 3.0)]


def test_a_route_older_than_the_odometry_timeout_is_no_route(navs) -> None:
    side = Replica("svc-a", {"a": navs["a"]})
    side.tick()
    side.hear("b", "route", route(navs["b"]))
    assert side.agent("b").navigating
    side.tick(0.6)  # odometry keeps coming, the route does not
    assert not side.agent("b").navigating
    assert side.agent("b").path is None


def test_an_ended_navigation_route_is_empty(navs) -> None:
    side = Replica("svc-a", {"a": navs["a"]})
    side.tick()
    ended = encode(convert.route_ahead(None, 1.0, 0.0, seq=2, stamp=time.time(), source="svc-b",
                                       epoch=1, session_id="nav-1", map_id="corridor"))
    side.hear("b", "route", ended)
    assert decode(ended, RouteAhead).waypoints == []
    assert not side.agent("b").navigating


def test_its_own_routes_and_its_live_sessions_come_first(navs) -> None:
    side = Replica("svc-a", {"a": navs["a"]})
    side.tick()
    side.hear("b", "route", route(navs["b"], source="svc-a"))  # heard back from itself
    assert not side.agent("b").navigating
    side.hear("a", "route", route(navs["b"], source="svc-b"))  # a stray route of robot a
    assert np.array_equal(side.agent("a").path, route_of(navs["a"])[0])  # the session wins
    side.drives["a"].final = True  # the session ended here: the other replica's route counts
    side.tick()
    side.hear("a", "route", route(navs["b"], source="svc-b"))
    assert np.array_equal(side.agent("a").path, route_of(navs["b"])[0])


def test_a_lower_epoch_is_ignored_while_a_higher_one_is_fresh(navs) -> None:
    side = Replica("svc-a", {"a": navs["a"]})
    side.tick()
    side.hear("b", "route", route(navs["b"], source="svc-c", epoch=5))
    assert side.agent("b").navigating
    side.tick()
    side.hear("b", "route", route(navs["b"], source="svc-b", epoch=4))  # the robot's old owner
    assert not side.agent("b").navigating
    side.tick()
    side.hear("b", "route", route(navs["b"], source="svc-c", epoch=6))
    assert side.agent("b").navigating
    side.tick(1.0)  # epoch 6 went stale: a lower epoch counts again (e.g. a store reset)
    side.hear("b", "route", route(navs["b"], source="svc-b", epoch=1))
    assert side.agent("b").navigating


def test_the_route_names_the_map_and_robots_on_other_maps_do_not_interact(navs) -> None:
    side = Replica("svc-a", {"a": navs["a"]})
    side.tick()
    side.hear("b", "route", route(navs["b"], map_id="elsewhere"))
    rec = side.registry.get("b")
    assert rec is not None and side.fleet.robot_map(rec) == "elsewhere"
    view = side.fleet.view("a", map_id="corridor", grid=GRID)
    assert view.obstacles == [] and not view.decision.yielding
    side.tick(1.0)  # the route went stale: unknown map again, so present on every map
    assert side.fleet.robot_map(rec) is None
    assert len(side.fleet.view("a", map_id="corridor", grid=GRID).obstacles) == 1


def test_a_newer_replicas_route_with_fields_unknown_here_still_counts(navs) -> None:
    side = Replica("svc-a", {"a": navs["a"]})
    side.tick()
    newer = route(navs["b"])[:-1] + b', "reservations": [[1, 2]]}'
    side.hear("b", "route", newer)
    assert side.agent("b").navigating
    assert side.registry.faults.snapshot()[0] == {}


def test_a_long_route_is_cut_to_the_schema_limit() -> None:
    path = np.column_stack([np.linspace(0, 100, MAX_ROUTE_POINTS + 50), np.zeros(
        MAX_ROUTE_POINTS + 50)])
    msg = convert.route_ahead(path, 0.5, math.inf, seq=1, stamp=0.0, source="s",
                              session_id="n")
    assert len(msg.waypoints) == MAX_ROUTE_POINTS and msg.distance_remaining == 0.0
    back, speed, remaining = convert.route_path(decode(encode(msg), RouteAhead))
    assert back is not None and np.array_equal(back, path[:MAX_ROUTE_POINTS])
    assert (speed, remaining) == (0.5, 0.0)


# ----------------------------------------------------------------------------- real Zenoh
@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_tcp_port()}"


class StandingRobot:
    """Robot ``robot_id`` of :data:`STARTS` on its own client session of ``endpoint``,
    publishing odometry at its start at 20 Hz from a thread (nothing executes the commands)."""

    def __init__(self, robot_id: str, endpoint: str, mode: str = "client") -> None:
        self.session = open_session(ZenohSettings(mode=mode, connect=(endpoint,)))
        self.link = RobotLink(self.session, robot_id, footprint=RADIUS).__enter__()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=STARTS[robot_id][0], daemon=True)
        self._thread.start()

    def _run(self, x: float, y: float, theta: float) -> None:
        while not self._stop.wait(0.05):
            self.link.publish_odometry(x, y, theta, 0.0, 0.0)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.link.close()
        self.session.close()


def heard_of(plane: ControlPlane, robots: list[str]) -> bool:
    """The plane has odometry of every robot of ``robots``."""
    return all((rec := plane.registry.get(rid)) is not None and rec.odometry() is not None
               for rid in robots)


def test_routes_are_bounded_like_the_other_robot_inputs(endpoint: str, navs) -> None:
    limit = 4096
    with ControlPlane(ZenohSettings(listen=endpoint), service_id="svc-a",
                      limits=RegistryLimits(max_payload_bytes=limit)) as plane, \
            open_session(ZenohSettings(connect=endpoint)) as peer:
        good = route(navs["b"])
        peer.put(KEYS.route("ghost"), good, congestion_control=BLOCK)  # no record: dropped
        assert wait_until(lambda: plane.registry.faults.snapshot()[2].get("unknown") == 1)
        assert plane.registry.get("ghost") is None
        assert wait_until(lambda: (peer.put(KEYS.odom("b"), odometry("b")),
                                   plane.registry.get("b"))[1])
        rec = plane.registry.get("b")
        assert rec is not None
        peer.put(KEYS.route("b"), good, congestion_control=BLOCK)
        assert wait_until(lambda: rec.route() is not None)
        peer.put(KEYS.route("b"), b"x" * (limit + 1), congestion_control=BLOCK)
        peer.put(KEYS.route("b"), b'{"seq": -1}', congestion_control=BLOCK)
        assert wait_until(lambda: plane.registry.faults.snapshot()[1] == {"route": 1})
        assert wait_until(lambda: rec.route() is not None
                          and plane.registry.faults.snapshot()[0] == {("b", "route"): 1})
        assert rec.route() == decode(good, RouteAhead)  # the last good one


def test_two_planes_each_driving_one_robot_reach_the_same_decisions(endpoint: str) -> None:
    """Replica a drives robot a, replica b robot b, through one Zenoh network; the robots
    stand still, so both planes judge the same scene."""
    planes = {"a": ControlPlane(ZenohSettings(mode="router", listen=(endpoint,)),
                                service_id="svc-a"),
              "b": ControlPlane(ZenohSettings(mode="client", connect=(endpoint,)),
                                service_id="svc-b")}
    robots: list[StandingRobot] = []
    routes: list[RouteAhead] = []
    watcher = None
    try:
        for plane in planes.values():
            plane.open()
        watcher = open_session(ZenohSettings(mode="client", connect=(endpoint,)))
        watcher.declare_subscriber(KEYS.route("a"), lambda s: routes.append(
            decode(s.payload.to_bytes(), RouteAhead)))
        robots.extend(StandingRobot(rid, endpoint) for rid in STARTS)
        for plane in planes.values():
            assert wait_until(lambda p=plane: heard_of(p, list(STARTS)))
        dwa = DWAOptions(robot_radius=RADIUS, max_speed=1.0, dt=0.1)
        planner = PlannerOptions(robot_radius=RADIUS, safety_margin=0.1)
        for rid, plane in planes.items():
            plane.navigate(rid, GRID, STARTS[rid][1], map_id="corridor", dwa_options=dwa,
                           planner_options=planner)

        def decisions(plane: ControlPlane) -> dict[str, tuple[str | None, str | None]]:
            views = {rid: plane.fleet.view(rid, map_id="corridor", grid=GRID) for rid in STARTS}
            return {rid: (v.decision.yield_to, v.decision.kind) for rid, v in views.items()}

        assert wait_until(lambda: any(to is not None for to, _ in decisions(planes["a"]).values())
                          and decisions(planes["a"]) == decisions(planes["b"])), (
            decisions(planes["a"]), decisions(planes["b"]))
        seen = decisions(planes["a"])
        assert sum(to is not None for to, _ in seen.values()) == 1, seen
        assert routes and {r.source for r in routes} == {"svc-a"}
        assert routes[-1].waypoints and routes[-1].map_id == "corridor"
        assert routes[-1].epoch == 0 and routes[-1].speed == 1.0
        planes["a"].cancel("a")
        assert wait_until(lambda: routes[-1].waypoints == [])  # the navigation ended
    finally:
        for robot in robots:
            robot.close()
        if watcher is not None:
            watcher.close()
        for plane in planes.values():
            plane.close()


def test_a_plane_without_fleet_awareness_publishes_no_routes(endpoint: str) -> None:
    """Its robots do not follow the rule, so they must not look to the others as if they did
    (they stay moving obstacles); its statuses are the positive control."""
    heard: dict[str, int] = {"status": 0, "route": 0}
    options = ControlOptions(fleet_awareness=False)
    with ControlPlane(ZenohSettings(listen=endpoint), options=options) as plane, \
            open_session(ZenohSettings(connect=endpoint)) as watcher:
        for topic in heard:
            watcher.declare_subscriber(KEYS.robot_topic("a", topic), lambda s, t=topic: heard.
                                       __setitem__(t, heard[t] + 1))
        robot = StandingRobot("a", endpoint, mode="peer")
        try:
            assert wait_until(lambda: heard_of(plane, ["a"]), 10)
            plane.navigate("a", GRID, STARTS["a"][1])
            assert wait_until(lambda: heard["status"] >= 5, 10), (
                heard, plane.session_of("a").status)
            plane.cancel("a")
        finally:
            robot.close()
    assert heard["route"] == 0
