"""A real ``fusionnav serve`` (HTTP, Zenoh, live feed, optionally Foxglove and recordings) and
``fusionnav sim`` robots as processes on loopback, for the viewer and Foxglove tests. Every
wait is bounded; :meth:`LiveService.close` kills what it started."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import httpx
import numpy as np
import pytest

from client.http import PlannerClient
from link.config import free_tcp_port
from service.core import GridMap
from service.core.mapfiles import save_map
from service.tokens import append_token

SPEED = 1.0  # [m/s] robot and controller, short runs
RADIUS = 0.2  # [m]


def wait_for(predicate: Callable[[], object], timeout: float = 60.0,
             what: str = "the condition", detail: Callable[[], str] | None = None) -> object:
    """Poll ``predicate`` until it returns a truthy value (returned); fail naming ``what`` after
    ``timeout`` s, followed by ``detail()`` (what was seen, read at the failure)."""
    deadline = time.monotonic() + timeout
    while not (value := predicate()):
        if time.monotonic() > deadline:
            seen = "" if detail is None else f":\n{detail()}"
            pytest.fail(f"timed out after {timeout} s waiting for {what}{seen}")
        time.sleep(0.05)
    return value


def room_grid() -> GridMap:
    """A 12 m x 8 m room at 0.1 m/cell with a wall from the bottom to y = 5 m at x = 6 m."""
    data = np.zeros((80, 120), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    data[:50, 59:61] = 100
    return GridMap(data, 0.1)


class Proc:
    """A child ``python -m service.cli`` whose output lines a thread collects (the pipe never
    fills)."""

    def __init__(self, args: list[str], env: dict[str, str] | None = None) -> None:
        self.popen = subprocess.Popen([sys.executable, "-m", "service.cli", *args],
                                      stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                      env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})})
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.popen.stdout is not None
        for line in self.popen.stdout:
            self.lines.append(line.rstrip())

    def output(self) -> str:
        return "\n".join(self.lines)

    def started(self, what: str, timeout: float = 60) -> None:
        """Wait until the process prints its ``ready`` line; fail with its output if it exits
        first."""
        wait_for(lambda: any("ready" in line for line in self.lines)
                 or self.popen.poll() is not None, timeout, what)
        assert self.popen.poll() is None, self.output()

    def serves(self, http: httpx.Client, what: str) -> bool:
        """Whether this process's service answers ``/readyz`` with 200 on ``http``; fails the
        test, naming ``what`` and with the output, once the process has exited."""
        if self.popen.poll() is not None:
            pytest.fail(f"{what} exited:\n{self.output()}")
        try:
            return http.get("/readyz").status_code == 200
        except httpx.TransportError:
            return False

    def kill(self, sig: int = signal.SIGKILL) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
        try:
            self.popen.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait(timeout=5)
        self._reader.join(timeout=5)


class LiveService:
    """``fusionnav serve`` on free loopback ports (HTTP, Zenoh and, when asked, Foxglove),
    with the room map uploaded (:attr:`map_id`); :meth:`add_robot` starts a simulated robot."""

    def __init__(self, work: Path, *, foxglove: bool = False, record: bool = False,
                 tokens: dict[str, list[str]] | None = None) -> None:
        """``tokens``: auth on, with a token per name and its scopes (:attr:`tokens` holds
        them in clear, the client uses the first)."""
        self.work = work
        self.port = free_tcp_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.zenoh = f"tcp/127.0.0.1:{free_tcp_port()}"
        self.foxglove_port = free_tcp_port() if foxglove else None
        self.record_dir = work / "recordings" if record else None
        env = {"FUSIONNAV_STORE": "memory", "FUSIONNAV_WORKERS": "1",
               "FUSIONNAV_LOG_LEVEL": "warning", "FUSIONNAV_ZENOH_MULTICAST": "false",
               "FUSIONNAV_ZENOH_LISTEN": self.zenoh}
        if self.foxglove_port is not None:
            env["FUSIONNAV_FOXGLOVE_PORT"] = str(self.foxglove_port)
        if self.record_dir is not None:
            env["FUSIONNAV_RECORD_DIR"] = str(self.record_dir)
        self.tokens: dict[str, str] = {}
        headers = {}
        if tokens:
            token_file = work / "tokens"
            self.tokens = {name: append_token(token_file, name, scopes)
                           for name, scopes in tokens.items()}
            env["FUSIONNAV_API_TOKENS_FILE"] = str(token_file)
            headers["Authorization"] = f"Bearer {next(iter(self.tokens.values()))}"
        self.robots: dict[str, Proc] = {}
        self.server = Proc(["serve", "--port", str(self.port)], env)
        self.http = httpx.Client(base_url=self.url, timeout=30, headers=headers)
        try:
            wait_for(self._ready, 120, "fusionnav serve")
            self.grid = room_grid()
            files = save_map(self.grid, work / "room.yaml")
            self.map_file = files[0]
            self.map_id = PlannerClient(self.url, http=self.http).upload_map_file(
                self.map_file, name="room").id
        except BaseException:
            self.close()
            raise

    def _ready(self) -> bool:
        return self.server.serves(self.http, "fusionnav serve")

    def add_robot(self, robot_id: str, start: tuple[float, float, float]) -> None:
        self.robots[robot_id] = Proc([
            "sim", "--robot-id", robot_id, "--map", str(self.map_file),
            "--start", ",".join(map(str, start)), "--max-speed", str(SPEED),
            "--radius", str(RADIUS), "--connect", self.zenoh])
        wait_for(lambda: self.robot(robot_id).get("odometry"), 60, f"odometry of {robot_id}")

    def robot(self, robot_id: str) -> dict:
        response = self.http.get(f"/v1/robots/{robot_id}")
        return response.json() if response.status_code == 200 else {}

    def navigate(self, robot_id: str, goal: tuple[float, float]) -> dict:
        limits = {"max_speed": SPEED, "robot_radius": RADIUS, "safety_margin": 0.05}
        response = self.http.post(f"/v1/robots/{robot_id}/navigate", json={
            "map_id": self.map_id, "goal": {"x": goal[0], "y": goal[1]},
            "options": {"robot_radius": RADIUS, "safety_margin": 0.05}, "controller": limits})
        assert response.status_code == 202, response.text
        return response.json()

    def wait_state(self, robot_id: str, states: set[str], timeout: float = 90) -> dict:
        def done() -> dict | None:  # a detail read while the status changes has no
            detail = self.robot(robot_id)  # trajectory (ControlPlane.detail): read again
            nav = detail.get("navigation") or {}
            return detail if nav.get("state") in states and detail.get("trajectory") else None

        return wait_for(done, timeout, f"{robot_id} in {states}")  # type: ignore[return-value]

    def close(self) -> None:
        for proc in self.robots.values():
            proc.kill(signal.SIGTERM)
        self.server.kill(signal.SIGTERM)
        self.http.close()
