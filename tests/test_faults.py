"""Faults, with real processes: ``fusionnav serve`` killed with SIGKILL in the middle of a large map
upload, a full disk under the map store (a small tmpfs), and SIGTERM while it drives a robot.
(The read-only, capability-less container is ``make docker-check``'s, tests/test_docker_files.py
checks the compose file asks for it.)

Every process is killed in a ``finally``; the tmpfs is unmounted even when a test fails.
"""

from __future__ import annotations

import contextlib
import signal
import socket
import sqlite3
import subprocess
import threading
import time
import zlib
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest

from link.codec import decode
from link.config import ZenohSettings, open_session
from schemas.robot import NavigationStatus
from service.convert import occupancy_from_grid
from service.core import GridMap
from service.store import SqliteMapStore, content_id
from tests.apikit import walled_grid
from tests.test_e2e_navigation import Service, room, wait_for
from tests.test_zenoh_robots_api import KEYS, ScriptedRobot

pytestmark = pytest.mark.timeout(240)

BIG_SIDE = 2000  # cells: a 4 MB map of incompressible cells (random occupancy values)


class StoreService(Service):
    """``fusionnav serve`` with the SQLite store in ``data_dir``, on free loopback ports."""

    def __init__(self, data_dir: Path) -> None:
        super().__init__(("--data-dir", str(data_dir)), ("--workers", "1"))

    def upload(self, grid: GridMap) -> httpx.Response:
        return self.http.post("/v1/maps", content=raw_cells(grid), params=raw_params(grid),
                              headers={"content-type": "application/octet-stream"})


@contextlib.contextmanager
def serving(data_dir: Path) -> Iterator[StoreService]:
    service = None
    try:
        service = StoreService(data_dir)
        yield service
    finally:
        if service is not None:
            service.close()


def raw_cells(grid: GridMap) -> bytes:
    return grid.data.tobytes()


def raw_params(grid: GridMap) -> dict[str, object]:
    return {"width": grid.width, "height": grid.height, "resolution": grid.resolution}


def noise_grid(side: int, seed: int) -> GridMap:
    """Random occupancy values 0..100 (incompressible) with a free first row and column."""
    data = np.random.default_rng(seed).integers(0, 101, (side, side), dtype=np.int8)
    data[0, :] = data[:, 0] = 0
    return GridMap(data, 0.05)


def stored_maps(path: Path) -> dict[str, int]:
    """``{id: cells}`` of every map in the SQLite file, after ``PRAGMA integrity_check``; each
    map must load whole and hash to its id (no partial map)."""
    with contextlib.closing(sqlite3.connect(path)) as db:
        assert db.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
        for map_id, width, height, cells in db.execute(
                "SELECT id, width, height, cells FROM maps"):
            assert len(zlib.decompress(cells)) == width * height, map_id
    store = SqliteMapStore(path)
    store.open()
    try:
        found = {}
        for record in store.list():
            grid = store.load(record.id)
            assert content_id(grid) == record.id
            found[record.id] = grid.width * grid.height
        return found
    finally:
        store.close()


# ----------------------------------------------------------------------------- kill -9
def upload_and_kill(service: StoreService, grid: GridMap, after_body: float | None) -> int | None:
    """POST ``grid`` as raw cells and SIGKILL the service halfway through the body
    (``after_body=None``) or ``after_body`` s after its last byte; the status if it answered
    first, else ``None``."""
    body = raw_cells(grid)
    chunks = [body[i:i + 256 * 1024] for i in range(0, len(body), 256 * 1024)]
    sent = threading.Event()

    def stream() -> Iterator[bytes]:
        for i, chunk in enumerate(chunks):
            if after_body is None and i == len(chunks) // 2:
                service.proc.popen.send_signal(signal.SIGKILL)
            yield chunk
        sent.set()

    def kill_after_body() -> None:
        if sent.wait(60):
            time.sleep(after_body or 0.0)
        service.proc.popen.send_signal(signal.SIGKILL)

    killer = threading.Thread(target=kill_after_body) if after_body is not None else None
    if killer is not None:
        killer.start()
    try:
        status: int | None = service.http.post(
            "/v1/maps", content=stream(), params=raw_params(grid),
            headers={"content-type": "application/octet-stream"}).status_code
    except httpx.TransportError:
        status = None
    if killer is not None:
        killer.join(60)
    assert service.proc.popen.wait(30) == -signal.SIGKILL
    return status


def test_kill_9_during_a_large_upload_leaves_no_partial_map(tmp_path: Path) -> None:
    data = tmp_path / "data"
    big = noise_grid(BIG_SIDE, seed=1)
    kept_id, big_id = content_id(walled_grid()), content_id(big)
    maps = {kept_id}
    for after_body in (None, 0.05):  # killed while receiving, then while storing
        with serving(data) as service:  # starts on what the last kill left
            listed = service.http.get("/v1/maps").json()["maps"]
            assert {m["id"] for m in listed} == (maps if after_body is not None else set())
            if after_body is None:
                assert service.upload(walled_grid()).status_code == 201
            status = upload_and_kill(service, big, after_body)
        maps = set(stored_maps(data / "maps.sqlite3"))
        assert kept_id in maps and maps <= {kept_id, big_id}
        if status == 201:  # the service was quicker than the kill
            assert big_id in maps
    with serving(data) as service:  # and takes the upload whole
        assert {m["id"] for m in service.http.get("/v1/maps").json()["maps"]} == maps
        again = service.upload(big)
        assert again.status_code in (200, 201), again.text
        assert again.json()["id"] == big_id
        assert service.http.get(f"/v1/maps/{kept_id}").status_code == 200
    assert set(stored_maps(data / "maps.sqlite3")) == {kept_id, big_id}


# ----------------------------------------------------------------------------- full disk
@contextlib.contextmanager
def small_tmpfs(path: Path, size: str) -> Iterator[Path]:
    """A tmpfs of ``size`` mounted on ``path`` (skips the test when mounting is not allowed)."""
    path.mkdir(parents=True, exist_ok=True)
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size},mode=0755", "tmpfs",
                              str(path)], capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"a full disk needs a small tmpfs, and mounting one is not permitted here "
                    f"(root with CAP_SYS_ADMIN): {mounted.stderr.strip()}")
    try:
        yield path
    finally:
        if subprocess.run(["umount", str(path)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(path)], check=True)


def test_full_disk_is_507_and_the_stored_maps_stay_readable(tmp_path: Path) -> None:
    with small_tmpfs(tmp_path / "data", "3m") as data, serving(data) as service:
        first = service.upload(walled_grid())
        assert first.status_code == 201, first.text
        stored = [first.json()["id"]]
        for seed in range(40):  # 250 kB each: the disk is full after about 10
            response = service.upload(noise_grid(500, seed))
            if response.status_code != 201:
                break
            stored.append(response.json()["id"])
        assert response.status_code == 507, response.text
        problem = response.json()
        assert problem["code"] == "INSUFFICIENT_STORAGE"
        assert "out of disk space" in problem["detail"]
        assert response.headers["content-type"].startswith("application/problem+json")
        assert len(stored) >= 2
        # what was stored stays readable, and the service keeps serving
        assert [m["id"] for m in service.http.get("/v1/maps").json()["maps"]] == stored
        for map_id in stored:
            assert service.http.get(f"/v1/maps/{map_id}").status_code == 200
        plan = service.http.post("/v1/plan", json={
            "map_id": stored[0], "start": {"x": 0.05, "y": 0.05}, "goal": {"x": 2.55, "y": 1.55}})
        assert plan.status_code == 200, plan.text
        assert service.http.get("/readyz").status_code == 200
        again = service.upload(noise_grid(500, 99))
        assert again.status_code == 507
        service.close()
        assert set(stored_maps(data / "maps.sqlite3")) == set(stored)


# ----------------------------------------------------------------------------- SIGTERM
def test_sigterm_while_driving_stops_the_robot_and_exits_within_2_s() -> None:
    """Even with an HTTP request still open (``SHUTDOWN_GRACE`` of service/cli/serve.py)."""
    service = Service()
    statuses: list[NavigationStatus] = []
    try:
        map_id = service.http.post(
            "/v1/maps", json=occupancy_from_grid(room()).model_dump(mode="json")).json()["id"]
        with open_session(ZenohSettings(connect=service.zenoh)) as session:
            session.declare_subscriber(KEYS.status("r1"), lambda s: statuses.append(
                decode(s.payload.to_bytes(), NavigationStatus)))
            with ScriptedRobot(session, "r1", pose=(1.0, 1.0, 0.0)) as robot:
                wait_for(lambda: service.robot("r1").get("odometry"), 30, "the robot's odometry")
                response = service.navigate("r1", map_id, (10.0, 4.0))
                assert response.status_code == 202, response.text
                wait_for(lambda: any(c.linear.x or c.angular.z for c in robot.commands), 30,
                         "a driving command")
                # an upload that never ends must not hold the shutdown up
                stalled = socket.create_connection(("127.0.0.1", service.port))
                stalled.sendall(b"POST /v1/maps?width=1000&height=1000 HTTP/1.1\r\n"
                                b"host: x\r\ncontent-type: application/octet-stream\r\n"
                                b"content-length: 1000000\r\n\r\n" + bytes(1000))
                time.sleep(0.2)
                before = len(robot.commands)
                signalled = time.monotonic()
                service.proc.popen.send_signal(signal.SIGTERM)
                code = service.proc.popen.wait(30)
                exited = time.monotonic() - signalled
                time.sleep(0.3)  # the last messages in flight
                stalled.close()
                assert code in (0, -signal.SIGTERM), service.proc.output()
                assert exited < 2.0, f"exited {exited:.2f} s after SIGTERM"
                after = robot.commands[before:]
                assert after, "no command after SIGTERM: the robot was not told to stop"
                # a step under way when the signal came may still drive; then the zero command
                moving = [i for i, c in enumerate(after) if c.linear.x or c.angular.z]
                stops = [i for i, c in enumerate(after) if not (c.linear.x or c.angular.z)]
                assert stops, f"no zero command after SIGTERM: {after}"
                assert not moving or max(moving) < stops[0], f"driving after the stop: {after}"
                assert stops[-1] == len(after) - 1
                final = statuses[-1]
                assert final.state == "cancelled", final
    finally:
        service.close()
