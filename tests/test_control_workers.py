"""Control workers end to end with real processes: ``fusionnav serve --control-workers 2`` on
the embedded SQLite store (the front serving HTTP, two worker processes driving), four
``fusionnav sim`` robots on real Zenoh (the front's endpoint, tcp/127.0.0.1:<free port>,
scouting off). The robots are navigated through the front's HTTP API: the workers split them
two and two, each robot is commanded by exactly one worker, the one the front recorded as the
navigation's owner, never by the front, and every robot reaches its goal.

The front's supervision of its workers is tested on stand-in processes: one that dies is
restarted, and closing the front's end of their stdin stops them all.

Every wait is bounded; every process is stopped in a finaliser.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest
import zenoh

from client.http import PlannerClient
from link.codec import decode
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from schemas.robot import VelocityCommand
from service.core.mapfiles import save_map
from service.settings import Settings
from service.store.sqlite import SqliteMapStore
from service.workers import ControlWorkers, worker_ids
from tests.test_e2e_navigation import Proc, wait_for
from tests.test_failover import MISSIONS, SPEED, lanes

pytestmark = pytest.mark.timeout(240)

KEYS = KeySpace()
FRONT = "front"
WORKERS = worker_ids(FRONT, 2)


@dataclass
class Fleet:
    front: Proc
    http: httpx.Client
    url: str
    store: SqliteMapStore
    sims: dict[str, Proc]
    sources: dict[str, list[str]] = field(default_factory=dict)  # robot -> command sources
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_command(self, sample: zenoh.Sample) -> None:
        rid = KEYS.robot_id_of(str(sample.key_expr))
        source = decode(sample.payload.to_bytes(), VelocityCommand).source
        with self.lock:
            self.sources.setdefault(str(rid), []).append(source)

    def robot(self, robot_id: str) -> dict:
        response = self.http.get(f"/v1/robots/{robot_id}")
        return response.json() if response.status_code == 200 else {}

    def ready(self) -> bool:
        if self.front.popen.poll() is not None:
            pytest.fail(f"the front exited:\n{self.front.output()}")
        try:
            return self.http.get("/readyz").status_code == 200
        except httpx.TransportError:
            return False


@pytest.fixture
def fleet(tmp_path: Path) -> Iterator[Fleet]:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    port = free_tcp_port()
    map_file = save_map(lanes(), tmp_path / "lanes.yaml")[0]
    front = Proc(["serve", "--port", str(port), "--data-dir", str(tmp_path / "data"),
                  "--replica-id", FRONT, "--control-workers", "2", "--zenoh-listen", endpoint,
                  "--no-zenoh-multicast", "--workers", "1", "--log-level", "warning"],
                 env={"FUSIONNAV_ODOM_TIMEOUT": "2.5"})  # 2 cores, 7 processes
    sims = {rid: Proc(["sim", "--robot-id", rid, "--map", str(map_file), "--start",
                       ",".join(map(str, start)), "--max-speed", str(SPEED), "--connect",
                       endpoint, "--listen", "", "--ignore-peers"])
            for rid, (start, _) in MISSIONS.items()}
    store = SqliteMapStore(tmp_path / "data" / "maps.sqlite3")
    watcher = None
    url = f"http://127.0.0.1:{port}"
    try:
        system = Fleet(front, httpx.Client(base_url=url, timeout=30), url, store, sims)
        wait_for(system.ready, 90, "the front to be ready")
        store.open()
        wait_for(lambda: set(WORKERS) <= set(store.replica_loads()), 120,
                 "both control workers to be live")
        watcher = open_session(ZenohSettings(mode="client", connect=endpoint, listen=""))
        watcher.declare_subscriber(KEYS.cmd_vel("*"), system.on_command)
        yield system
    finally:
        for proc in [*sims.values(), front]:
            if proc.popen.poll() is None:
                proc.popen.send_signal(signal.SIGTERM)
        for proc in [*sims.values(), front]:
            proc.kill(signal.SIGTERM)
        if watcher is not None:
            watcher.close()
        store.close()


def test_two_workers_split_the_robots_each_driven_by_its_recorded_owner(fleet: Fleet) -> None:
    with PlannerClient(fleet.url) as client:
        map_id = client.upload_map(lanes(), name="lanes").id
    for rid in MISSIONS:
        wait_for(lambda rid=rid: fleet.robot(rid).get("odometry"), 30, f"odometry of {rid}")
    for rid, (_, goal) in MISSIONS.items():
        response = fleet.http.post(f"/v1/robots/{rid}/navigate", json={
            "map_id": map_id, "goal": {"x": goal[0], "y": goal[1]},
            "controller": {"max_speed": SPEED}})
        assert response.status_code == 202, response.text

    def finished() -> bool:
        return all((fleet.robot(rid).get("navigation") or {}).get("state")
                   in ("succeeded", "failed", "cancelled") for rid in MISSIONS)

    try:
        wait_for(finished, 120, "every navigation to finish")
    except pytest.fail.Exception:
        pytest.fail(f"not every navigation finished:\n{fleet.front.output()[-4000:]}")
    for rid, (_, goal) in MISSIONS.items():
        detail = fleet.robot(rid)
        assert detail["navigation"]["state"] == "succeeded", detail["navigation"]
        pose = detail["odometry"]["pose"]
        assert math.hypot(pose["x"] - goal[0], pose["y"] - goal[1]) <= 0.3
    with fleet.lock:
        sources = {rid: set(heard) for rid, heard in fleet.sources.items()}
    owners = {}
    for rid in MISSIONS:
        assert len(sources.get(rid, ())) == 1, (rid, sources.get(rid))  # one source per robot
        nav = fleet.store.latest_navigation(rid)
        assert nav is not None
        owners[rid] = nav.owner
        assert sources[rid] == {nav.owner}, (rid, sources[rid], nav.owner)  # the right worker
    assert sorted(owners.values()) == sorted([*WORKERS, *WORKERS]), owners  # two each


SLEEPER = ("import json, sys; settings = json.loads(sys.stdin.readline()); "
           "print(settings['replica_id'], flush=True); sys.stdin.read()")
"""A stand-in worker: reads its settings line, says its id, runs until its stdin closes."""


def test_a_worker_that_dies_is_restarted_and_every_worker_stops_when_closed(
        tmp_path: Path) -> None:
    workers = ControlWorkers(Settings(control_workers=2, data_dir=tmp_path), FRONT,
                             command=(sys.executable, "-c", SLEEPER))
    workers.start()
    try:
        first = list(workers.procs)
        assert first[0] is not None and first[1] is not None
        first[0].kill()
        wait_for(lambda: workers.restarts == 1 and workers.procs[0] is not first[0], 30,
                 "the worker to be restarted")
        running = list(workers.procs)
    finally:
        workers.close()
    assert first[0].returncode == -signal.SIGKILL
    for proc in (running[0], first[1]):
        assert proc is not None and proc.returncode == 0  # stopped by the end of its stdin
