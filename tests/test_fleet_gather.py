"""The service's fleet view on its fast paths (service/control/fleet.py) against brute-force
references: the agents a map's gathering keeps for robots not driven here (reused while their
messages are the same) equal the agents built afresh from the registry, and the sensed returns a
robot's view leaves as obstacles (the map's circles shared, the robot's own row skipped) equal
the returns farther than the margin from every other robot's footprint."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import zenoh

from bench.fleet_traffic import corridor_map
from link.codec import encode
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from schemas.robot import Odometry, Pose2D, RouteAhead
from service.control.fleet import FleetTraffic, FleetView, MapFleet
from service.control.registry import RobotRegistry
from service.core import Obstacle
from service.core.dwa.costmap import obstacle_array
from service.core.nav.memory import Returns
from service.core.traffic import Agent, as_obstacle, outside

from .tlskit import wait_until

GRID = corridor_map()
BLOCK = zenoh.CongestionControl.BLOCK
IDS = [f"r{i}" for i in range(12)]


class Fleet:
    """A registry filled by hand (no Zenoh, no session driven here) and its clock."""

    def __init__(self) -> None:
        self.now = 100.0
        self.registry = RobotRegistry(KeySpace(), clock=lambda: self.now)

    def traffic(self) -> FleetTraffic:
        return FleetTraffic(self.registry, dict, lambda rid: None, service_id="svc-a",
                            period=0.1, odom_timeout=0.5, clock=lambda: self.now)

    def hear(self, rid: str, name: str, payload: bytes) -> None:
        rec = self.registry.record(rid)
        assert rec is not None
        rec.store(name, payload, self.now)


def odometry(rng: np.random.Generator, map_id: str | None) -> bytes:
    return encode(Odometry(stamp=time.time(), pose=Pose2D(
        x=float(rng.uniform(0, 16)), y=float(rng.uniform(1, 5)),
        theta=float(rng.uniform(-3, 3))), v=float(rng.uniform(-0.2, 1.0)),
        footprint=float(rng.uniform(0.15, 0.3)), map_id=map_id))


def route(rng: np.random.Generator, epoch: int) -> bytes:
    points = [(float(x), float(y)) for x, y in rng.uniform(1, 15, (3, 2))]
    return encode(RouteAhead(seq=1, stamp=time.time(), source="svc-b", epoch=epoch,
                             session_id="nav-1", waypoints=points, speed=0.8,
                             distance_remaining=float(rng.uniform(1, 20)), map_id="corridor"))


def fields(agent: Agent) -> tuple[object, ...]:
    path = None if agent.path is None else agent.path.tolist()
    return (agent.robot_id, agent.x, agent.y, agent.theta, agent.v, agent.radius, path,
            agent.speed, agent.distance_remaining, agent.stale)


@pytest.mark.parametrize("seed", range(3))
def test_agents_kept_across_gatherings_equal_the_agents_built_afresh(seed: int) -> None:
    rng = np.random.default_rng(seed)
    fleet = Fleet()
    kept = fleet.traffic()
    for rid in IDS:
        fleet.hear(rid, "odom", odometry(rng, "corridor" if rng.random() < 0.7 else None))
    for tick in range(30):
        fleet.now += 0.1
        for rid in IDS:  # some robots report, some routes arrive, some robots fall silent
            if rng.random() < 0.5:
                fleet.hear(rid, "odom", odometry(rng, rng.choice(["corridor", "other", None])))
            if rng.random() < 0.3:
                fleet.hear(rid, "route", route(rng, int(rng.integers(1, 3))))
        kept.view(IDS[0], map_id="corridor", grid=GRID)
        fresh = fleet.traffic()
        fresh._epochs = dict(kept._epochs)  # the epochs heard so far (kept's before this tick)
        fresh.view(IDS[0], map_id="corridor", grid=GRID)
        got, want = kept.agents("corridor"), fresh.agents("corridor")
        assert [fields(a) for a in got.values()] == [fields(a) for a in want.values()], tick


def brute_force(sensed: list[Obstacle], others: list[Agent], margin: float) -> list[Obstacle]:
    """The returns farther than ``margin`` from the footprint of every robot in ``others``."""
    return [o for o in sensed
            if all(math.hypot(o.x - a.x, o.y - a.y) - a.radius > margin for a in others)]


@pytest.mark.parametrize("seed", range(4))
def test_a_robots_sensed_returns_left_as_obstacles_match_a_brute_force_reference(
        seed: int) -> None:
    rng = np.random.default_rng(seed)
    agents = [Agent(f"a{i:02d}", float(rng.uniform(0, 10)), float(rng.uniform(0, 10)),
                    radius=float(rng.uniform(0.15, 0.4)), stale=bool(rng.random() < 0.1 * seed))
              for i in range(40)]
    fleet = MapFleet.of({a.robot_id: a for a in agents})
    for me in agents:
        sensed = [Obstacle(float(x), float(y), 0.2) for x, y in rng.uniform(0, 10, (30, 2))]
        sensed += [Obstacle(me.x + 0.05, me.y, 0.2)]  # on its own footprint: not another robot
        sensed += [Obstacle(a.x, a.y + a.radius + 0.05, 0.2) for a in agents[:3]]  # on theirs
        known, row = fleet.known_of(me.robot_id)
        xy = np.array([(o.x, o.y) for o in sensed])
        got = FleetView(known=known, me=row).outside(sensed, xy)
        others = [agents[i] for i in fleet.others(me.robot_id, None, math.inf, 0.0)]
        assert got == brute_force(sensed, others, 0.1)
        assert outside(sensed, [as_obstacle(a) for a in others]) == got  # the core's twin
        as_array = FleetView(known=known, me=row).outside(Returns(obstacle_array(sensed)), xy)
        assert isinstance(as_array, Returns) and list(as_array) == got  # a report as one array


def test_only_the_odometry_of_a_robot_driven_here_wakes_the_control_loop() -> None:
    """On loopback Zenoh: odometry of a robot another worker drives is stored but does not wake
    the loop (it makes nothing due here); a driven robot's odometry and liveliness do."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    keys = KeySpace()
    registry = RobotRegistry(keys, driven=lambda rid: rid == "mine")
    wakes: list[str] = []
    registry.listener = lambda _rid: wakes.append("wake")

    def odom(seq: int) -> bytes:
        return encode(Odometry(seq=seq, stamp=time.time(), pose=Pose2D(x=1.0, y=1.0, theta=0.0)))

    def heard(rid: str, seq: int) -> bool:
        rec = registry.get(rid)
        latest = None if rec is None else rec.odometry()
        return latest is not None and latest.seq == seq

    def reached(seq: int) -> bool:  # the subscription has reached the peer
        peer.put(keys.odom("other"), odom(seq), congestion_control=BLOCK)
        return heard("other", seq)

    with open_session(ZenohSettings(listen=endpoint)) as service, \
            open_session(ZenohSettings(connect=endpoint)) as peer:
        declared = registry.attach(service)
        assert wait_until(lambda: reached(0), 30)
        for seq in range(1, 4):
            peer.put(keys.odom("other"), odom(seq), congestion_control=BLOCK)
            peer.put(keys.odom("mine"), odom(seq), congestion_control=BLOCK)
        assert wait_until(lambda: heard("other", 3) and heard("mine", 3) and len(wakes) >= 3, 30)
        assert len(wakes) == 3
        token = peer.liveliness().declare_token(keys.robot_alive("other"))
        assert wait_until(lambda: len(wakes) == 4, 30)
        token.undeclare()
        for sub in declared:
            sub.undeclare()
