"""Scale-out end to end with real processes: a Zenoh router, three ``fusionnav serve`` replicas
on one PostgreSQL database, four ``fusionnav sim`` robots, in one run (one start-up for both
failures, to keep CI short). Mid-navigation the replica that drives two of the robots is frozen
(``SIGSTOP``): the others take its robots over after the lease expires; woken (``SIGCONT``) it
finds it lost them and sends them nothing more. Then a replica that drives two robots is killed
(``kill -9``): the same. Every robot reaches its goal; an independent Zenoh watcher sees, per
robot, one replica at a time with increasing epochs; a command of an old epoch sent by hand is
ignored by the robot.

Every wait is bounded; every process is killed in a finaliser.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import numpy as np
import pytest
import zenoh

from client.http import PlannerClient
from link.codec import decode, encode
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from schemas.robot import Vector3, VelocityCommand
from service.core import GridMap
from service.core.mapfiles import save_map
from tests.test_e2e_navigation import Proc, wait_for

pytestmark = pytest.mark.timeout(240)

SPEED = 1.0  # [m/s] controller and robots
KEYS = KeySpace()
# robot -> start pose and goal: four lanes 2 m apart, 9 m each
MISSIONS = {f"r{i + 1}": ((1.5, 1.5 + 2.0 * i, 0.0), (10.5, 1.5 + 2.0 * i)) for i in range(4)}
REPLICAS = ("svc-a", "svc-b", "svc-c")


def lanes() -> GridMap:
    """A 12 m x 9 m room of 0.5 m cells inside a one-cell wall."""
    data = np.zeros((18, 24), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    return GridMap(data, 0.5)


@dataclass
class Heard:
    """A command the watcher received: when (monotonic), from which replica, its epoch."""

    at: float
    source: str
    epoch: int
    stamp: float


class Replica:
    """``fusionnav serve`` on the shared database, a Zenoh client of the router."""

    def __init__(self, replica_id: str, database_url: str, router: str) -> None:
        self.id = replica_id
        port = free_tcp_port()
        self.url = f"http://127.0.0.1:{port}"
        self.proc = Proc(["serve", "--port", str(port), "--store", "postgres",
                          "--database-url", database_url, "--replica-id", replica_id,
                          "--zenoh-mode", "client", "--zenoh-connect", router,
                          "--zenoh-listen", "", "--no-zenoh-multicast", "--workers", "1",
                          "--log-level", "warning"],
                         # three replicas, a router and four robots share the CI machine's two
                         # cores: a robot's odometry can stall for a second around the freeze,
                         # which is not what this test is about (ROBOT_LOST has its own tests)
                         env={"FUSIONNAV_ODOM_TIMEOUT": "2.5"})
        self.http = httpx.Client(base_url=self.url, timeout=30)

    def ready(self) -> bool:
        return self.proc.serves(self.http, f"replica {self.id}")

    def robot(self, robot_id: str) -> dict:
        response = self.http.get(f"/v1/robots/{robot_id}")
        return response.json() if response.status_code == 200 else {}

    def close(self) -> None:
        self.http.close()
        self.proc.kill(signal.SIGTERM)


@dataclass
class System:
    replicas: dict[str, Replica]
    sims: dict[str, Proc]
    watcher: zenoh.Session
    heard: dict[str, list[Heard]] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_command(self, sample: zenoh.Sample) -> None:
        rid = KEYS.robot_id_of(str(sample.key_expr))
        cmd = decode(sample.payload.to_bytes(), VelocityCommand)
        with self.lock:
            self.heard.setdefault(rid, []).append(
                Heard(time.monotonic(), cmd.source, cmd.epoch, cmd.stamp))

    def commands(self, robot_id: str) -> list[Heard]:
        with self.lock:
            return list(self.heard.get(robot_id, []))

    def owner(self, robot_id: str) -> str | None:
        heard = self.commands(robot_id)
        return heard[-1].source if heard else None


@pytest.fixture
def system(pg_url: str, tmp_path: Path) -> Iterator[System]:
    router = f"tcp/127.0.0.1:{free_tcp_port()}"
    procs: list[Proc] = []
    replicas: dict[str, Replica] = {}
    map_file = save_map(lanes(), tmp_path / "lanes.yaml")[0]
    sims: dict[str, Proc] = {}
    watcher = None
    try:  # everything starts at once (the robots and replicas connect when the router is up)
        procs.append(Proc(["router", "--listen", router]))
        for rid in REPLICAS:
            replicas[rid] = Replica(rid, pg_url, router)
        for rid, (start, _) in MISSIONS.items():
            sims[rid] = Proc(["sim", "--robot-id", rid, "--map", str(map_file), "--start",
                              ",".join(map(str, start)), "--max-speed", str(SPEED),
                              "--connect", router, "--listen", "", "--ignore-peers"])
        for rid, sim in sims.items():
            sim.started(f"robot {rid} to start")
        for replica in replicas.values():
            wait_for(replica.ready, 90, f"replica {replica.id} to be ready")
        watcher = open_session(ZenohSettings(mode="client", connect=router, listen=""))
        system = System(replicas, sims, watcher)
        watcher.declare_subscriber(KEYS.cmd_vel("*"), system.on_command)
        yield system
    finally:
        everything = [*sims.values(), *(r.proc for r in replicas.values()), *procs]
        for proc in everything:  # signal all, then wait for each
            if proc.popen.poll() is None:
                proc.popen.send_signal(signal.SIGCONT)
                proc.popen.send_signal(signal.SIGTERM)
        for replica in replicas.values():
            replica.http.close()
        for proc in everything:
            proc.kill(signal.SIGTERM)
        if watcher is not None:
            watcher.close()


def _start_navigations(system: System) -> dict[str, str]:
    """Upload the map, send the four goals to the replicas in turn (svc-a gets two), wait until
    every robot drives; the owner of each robot."""
    replicas = list(system.replicas.values())
    with PlannerClient(replicas[0].url) as client:
        map_id = client.upload_map(lanes(), name="lanes").id
    for rid in MISSIONS:
        for replica in replicas:
            wait_for(lambda rid=rid, r=replica: r.robot(rid).get("odometry"), 30,
                     f"odometry of {rid} on {replica.id}")
    for i, (rid, (_, goal)) in enumerate(MISSIONS.items()):
        replica = replicas[i % len(replicas)]
        response = replica.http.post(f"/v1/robots/{rid}/navigate", json={
            "map_id": map_id, "goal": {"x": goal[0], "y": goal[1]},
            "controller": {"max_speed": SPEED}})
        assert response.status_code == 202, response.text
    for rid in MISSIONS:
        wait_for(lambda rid=rid: (replicas[0].robot(rid).get("odometry") or {}).get("v", 0)
                 > 0.3, 30, f"{rid} to drive")
    return _owners(system)


def _owners(system: System) -> dict[str, str]:
    owners = {rid: system.owner(rid) for rid in MISSIONS}
    assert None not in owners.values(), owners
    return owners  # type: ignore[return-value]


def _wait_goals(replica: Replica) -> None:
    def finished() -> bool:
        return all((replica.robot(rid).get("navigation") or {}).get("state")
                   in ("succeeded", "failed", "cancelled") for rid in MISSIONS)

    wait_for(finished, 90, f"every navigation to finish (seen from {replica.id})")
    for rid, (_, goal) in MISSIONS.items():
        detail = replica.robot(rid)
        nav = detail["navigation"]
        assert nav["state"] == "succeeded", (rid, nav["reason"], nav["message"], nav["events"])
        pose = detail["odometry"]["pose"]
        assert math.hypot(pose["x"] - goal[0], pose["y"] - goal[1]) <= 0.3


def _takeover(system: System, victim: str, since: float) -> dict[str, Heard]:
    """The victim drives two robots or more: wait until other replicas command them all; their
    first command each, under a higher epoch, while the robot's watchdog kept it stopped. How
    soon after the lease expiry is not asserted here (a wall-clock margin fails on a loaded
    machine: CI once waited more than 15 s); leases, epochs and expiry are checked without a
    clock margin in tests/test_coordination_races.py and tests/test_store_navigations.py."""
    taken = [rid for rid, owner in _owners(system).items() if owner == victim]
    assert len(taken) >= 2, _owners(system)

    def first_new() -> dict[str, Heard] | None:
        firsts = {}
        for rid in taken:
            new = [h for h in system.commands(rid) if h.at > since and h.source != victim]
            if not new:
                return None
            firsts[rid] = new[0]
        return firsts

    try:
        firsts: dict[str, Heard] = wait_for(first_new, 90,  # type: ignore[assignment]
                                            f"the takeover of {taken}")
    except pytest.fail.Exception:
        logs = "\n".join(f"--- {r.id}\n{r.proc.output()[-3000:]}"
                         for r in system.replicas.values())
        pytest.fail(f"no takeover of {taken} from {victim}:\n{logs}")
    for rid, first in firsts.items():
        old_epoch = max(h.epoch for h in system.commands(rid) if h.source == victim)
        assert first.epoch > old_epoch
        assert any(s in system.sims[rid].output() for s in ("CONTROLLER_LOST", "COMMAND_TIMEOUT"))
    return firsts


def _check_one_controller_at_a_time(system: System) -> None:
    """Per robot, in arrival order: runs of commands of one replica under one epoch, each run's
    epoch higher than the one before (so epochs never decrease and no two replicas share an
    epoch or interleave)."""
    for rid in MISSIONS:
        heard = system.commands(rid)
        assert heard, rid
        runs: list[tuple[str, int]] = []
        for h in heard:
            if not runs or runs[-1] != (h.source, h.epoch):
                runs.append((h.source, h.epoch))
        epochs = [e for _, e in runs]
        assert epochs == sorted(set(epochs)), (rid, runs)


def test_frozen_then_killed_owner_its_robots_are_taken_over_and_reach_their_goals(
        system: System) -> None:
    owners = _start_navigations(system)
    frozen_id = owners["r1"]
    frozen = system.replicas[frozen_id].proc.popen
    stopped_at = time.monotonic()
    frozen.send_signal(signal.SIGSTOP)
    try:
        thawed = _takeover(system, frozen_id, stopped_at)
    finally:
        woke_wall = time.time()
        frozen.send_signal(signal.SIGCONT)
    owners = _owners(system)
    assert frozen_id not in owners.values()
    # the replica that now drives the most robots (two, or three when one replica was quicker to
    # take both orphans than the other to take its share)
    killed_id = max(REPLICAS, key=lambda r: list(owners.values()).count(r))
    time.sleep(0.5)
    killed_at = time.monotonic()
    system.replicas[killed_id].proc.kill(signal.SIGKILL)
    _takeover(system, killed_id, killed_at)
    survivor = next(r for r in system.replicas.values() if r.id != killed_id)
    _wait_goals(survivor)
    for rid in thawed:  # the woken replica found it lost them: nothing more from before
        late = [h for h in system.commands(rid) if h.source == frozen_id
                and h.stamp >= woke_wall and h.epoch <= thawed[rid].epoch]
        assert late == [], (rid, late)
    _check_one_controller_at_a_time(system)
    _old_epoch_is_ignored(system, "r1", survivor)


def _odom(replica: Replica, robot_id: str) -> dict:
    return replica.robot(robot_id)["odometry"]


def _at_rest(replica: Replica, robot_id: str) -> dict:
    """The robot's pose once it has come to rest: the same pose and speed 0 in two odometry
    messages of different stamps (after its goal the robot may still be braking)."""
    seen: list[dict] = []

    def still() -> bool:
        odom = _odom(replica, robot_id)
        last = seen[-1] if seen else None
        seen.append(odom)
        return (last is not None and odom["stamp"] != last["stamp"] and odom["v"] == 0.0
                and odom["pose"] == last["pose"])

    wait_for(still, 10, f"{robot_id} to come to rest")
    return seen[-1]["pose"]


def _old_epoch_is_ignored(system: System, robot_id: str, replica: Replica) -> None:
    """A command of an older epoch than the robot's, sent by hand, does not move it; the same
    command under the current epoch does."""
    current = system.commands(robot_id)[-1].epoch
    pub = system.watcher.declare_publisher(KEYS.cmd_vel(robot_id))
    start = _at_rest(replica, robot_id)

    def push(epoch: int, seq0: int) -> None:
        for i in range(10):
            pub.put(encode(VelocityCommand(seq=seq0 + i, stamp=time.time(), source="by-hand",
                                           epoch=epoch, linear=Vector3(x=0.5))))
            time.sleep(0.05)

    push(current - 1, 1)
    time.sleep(0.2)
    after = _odom(replica, robot_id)
    assert after["pose"] == start and after["v"] == 0.0
    push(current, 100)
    wait_for(lambda: _odom(replica, robot_id)["v"] > 0.05, 5, "the current epoch's command")
    pub.undeclare()
