"""Yield negotiation across replicas, end to end with real processes on loopback: a Zenoh
router, two ``fusionnav serve`` replicas on one PostgreSQL database and two ``fusionnav sim``
robots head-on in the 2 m wide, 10 m long corridor, each robot driven by a DIFFERENT replica
(each goal is sent to the replica that should drive it: the least-loaded live replica, ties to
the receiving one). Each replica hears the other's route ahead for its robot, so both yield
rules agree: one robot yields, both arrive, and an independent watcher of the odometry and the
statuses (``FleetWatch``, a Zenoh peer of the router) sees the footprints never overlap nor
touch a wall. The sims are Zenoh clients of the router, so that they sense each other (and
would report a contact): Zenoh 1.x routes no samples between two peer sessions.

Every wait is bounded; every process is killed in a finaliser.
"""

from __future__ import annotations

import math
import signal
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import zenoh

from bench.fleet_traffic import corridor_map
from client.http import PlannerClient
from link.codec import decode
from link.config import free_tcp_port
from link.keys import KeySpace
from schemas.robot import RouteAhead
from service.core.mapfiles import save_map
from service.core.traffic import TrafficOptions

from .livekit import wait_for
from .test_e2e_fleet import FINAL, FleetWatch
from .test_e2e_navigation import Proc
from .test_failover import Replica

pytestmark = pytest.mark.timeout(240)

KEYS = KeySpace()
SPEED = 1.0  # [m/s] controller and robots
RADIUS = 0.3  # [m] footprint: two robots cannot pass each other in the 2 m corridor
# head-on through the corridor, from the lower corners of its open ends to the upper ones, so
# that the robot that yields waits off the other's way (with starts and goals on the centre
# line each one's goal is where the other stands, and only deadlock re-plans untangle them)
MISSIONS = {"a": ((1.0, 1.5, 0.0), (15.0, 4.5)), "b": ((15.0, 1.5, math.pi), (1.0, 4.5))}
DRIVER = {"a": "svc-a", "b": "svc-b"}


@dataclass(frozen=True)
class RouterAt:
    """What :class:`FleetWatch` reads of a service: the Zenoh endpoint to connect to."""

    zenoh: str


@dataclass
class Routes:
    """The sources (service ids) of each robot's routes heard on Zenoh."""

    sources: dict[str, set[str]] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_route(self, sample: zenoh.Sample) -> None:
        route = decode(sample.payload.to_bytes(), RouteAhead)
        with self.lock:
            self.sources.setdefault(KEYS.robot_id_of(str(sample.key_expr)) or "?",
                                    set()).add(route.source)


@dataclass
class System:
    replicas: dict[str, Replica]
    sims: dict[str, Proc]
    watch: FleetWatch
    routes: Routes


@pytest.fixture
def system(pg_url: str, tmp_path: Path) -> Iterator[System]:
    router = f"tcp/127.0.0.1:{free_tcp_port()}"
    map_file = save_map(corridor_map(), tmp_path / "corridor.yaml")[0]
    procs: list[Proc] = []
    replicas: dict[str, Replica] = {}
    sims: dict[str, Proc] = {}
    watch = None
    try:  # everything starts at once (the robots and replicas connect when the router is up)
        procs.append(Proc(["router", "--listen", router]))
        for rid in DRIVER.values():
            replicas[rid] = Replica(rid, pg_url, router)
        for rid, (start, _) in MISSIONS.items():
            sims[rid] = Proc(["sim", "--robot-id", rid, "--map", str(map_file), "--start",
                              ",".join(map(str, start)), "--max-speed", str(SPEED),
                              "--radius", str(RADIUS), "--mode", "client", "--connect", router,
                              "--listen", ""])
        for rid, sim in sims.items():
            sim.started(f"robot {rid} to start")
        for replica in replicas.values():
            wait_for(replica.ready, 90, f"replica {replica.id} to be ready")
        watch = FleetWatch(RouterAt(router))  # type: ignore[arg-type]
        routes = Routes()
        watch.session.declare_subscriber(KEYS.route("*"), routes.on_route)
        yield System(replicas, sims, watch, routes)
    finally:
        everything = [*sims.values(), *(r.proc for r in replicas.values()), *procs]
        for proc in everything:  # signal all, then wait for each
            if proc.popen.poll() is None:
                proc.popen.send_signal(signal.SIGTERM)
        for replica in replicas.values():
            replica.close()
        for proc in everything:
            proc.kill(signal.SIGTERM)
        if watch is not None:
            watch.close()


def test_robots_driven_by_different_replicas_yield_to_each_other_in_a_corridor(
        system: System) -> None:
    half_width = 1.0  # [m] the corridor's clearance on its centre line
    assert half_width < 3 * RADIUS + TrafficOptions().margin, "not a narrow passage: no yield"
    replicas = system.replicas
    with PlannerClient(replicas["svc-a"].url) as client:
        map_id = client.upload_map(corridor_map(), name="corridor").id
    for rid in MISSIONS:
        for replica in replicas.values():
            wait_for(lambda rid=rid, r=replica: r.robot(rid).get("odometry"), 30,
                     f"odometry of {rid} on {replica.id}")
    for rid, (_, goal) in MISSIONS.items():  # a to svc-a (a tie: the receiving replica), then
        response = replicas[DRIVER[rid]].http.post(  # b to svc-b (the one with fewer)
            f"/v1/robots/{rid}/navigate", json={
                "map_id": map_id, "goal": {"x": goal[0], "y": goal[1]},
                "controller": {"max_speed": SPEED, "robot_radius": RADIUS}})
        assert response.status_code == 202, response.text

    def finished() -> bool:
        return all((replicas[DRIVER[rid]].robot(rid).get("navigation") or {}).get("state")
                   in FINAL for rid in MISSIONS)

    wait_for(finished, 150, "both navigations to end")
    for rid, (_, goal) in MISSIONS.items():
        detail = replicas[DRIVER[rid]].robot(rid)
        nav = detail["navigation"]
        assert nav["state"] == "succeeded", (rid, nav["reason"], nav["message"])
        pose = detail["odometry"]["pose"]
        assert math.hypot(pose["x"] - goal[0], pose["y"] - goal[1]) <= 0.3
    for rid, sim in system.sims.items():
        assert not any("COLLISION" in line for line in sim.lines), f"{rid}:\n{sim.output()}"
    watch = system.watch
    gap, where = watch.min_gap()
    assert 0.0 < gap < math.inf, where
    walls = watch.wall_clearance(corridor_map())
    assert all(clearance > 0.0 for clearance in walls.values()), walls
    with system.routes.lock:
        routes = {rid: set(sources) for rid, sources in system.routes.sources.items()}
    assert routes == {rid: {DRIVER[rid]} for rid in MISSIONS}, routes  # one driver each
    kinds = {rid: watch.kinds(rid) for rid in MISSIONS}
    assert any("yielding" in k for k in kinds.values()), kinds  # (two robots: to the other)
