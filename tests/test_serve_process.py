"""``fusionnav serve`` as a real uvicorn process on a free loopback port."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest

from client.errors import PlanRejected
from client.http import PlannerClient
from tests.apikit import wait_ready, walled_grid


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def _serve(data_dir: Path, port: int) -> Iterator[subprocess.Popen[bytes]]:
    """Run the service with the port from the command line and the rest from FUSIONNAV_*."""
    env = {**os.environ, "FUSIONNAV_DATA_DIR": str(data_dir), "FUSIONNAV_WORKERS": "1",
           "FUSIONNAV_LOG_LEVEL": "warning", "FUSIONNAV_ZENOH_MULTICAST": "false",
           "FUSIONNAV_ZENOH_LISTEN": f"tcp/127.0.0.1:{_free_port()}"}
    proc = subprocess.Popen([sys.executable, "-m", "service.cli", "serve", "--port", str(port)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=30)


def _client(port: int, proc: subprocess.Popen[bytes]) -> PlannerClient:
    client = PlannerClient(f"http://127.0.0.1:{port}", timeout=10)
    deadline = time.monotonic() + 120
    while True:
        try:
            wait_ready(client, timeout=120)
            return client
        except httpx.TransportError:
            if proc.poll() is not None:
                output = proc.stdout.read().decode() if proc.stdout else ""
                pytest.fail(f"fusionnav serve exited with {proc.returncode}:\n{output}")
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def test_serve_process_plans_and_keeps_maps_across_a_restart(tmp_path: Path) -> None:
    port = _free_port()
    with _serve(tmp_path / "data", port) as proc:
        client = _client(port, proc)
        info = client.upload_map(walled_grid(), name="walled")
        plan = client.plan((0.05, 0.05), (2.55, 1.55), map_id=info.id)
        assert plan.path[-1].x == pytest.approx(2.55)
        with pytest.raises(PlanRejected) as exc:
            client.plan((0.05, 0.05), (9.0, 9.0), map_id=info.id)
        assert (exc.value.code, exc.value.status) == ("GOAL_OUTSIDE_MAP", 422)
        client.close()
        proc.send_signal(signal.SIGTERM)
        # uvicorn shuts down gracefully, then re-raises the signal it caught
        assert proc.wait(timeout=30) in (0, -signal.SIGTERM)
    assert (tmp_path / "data" / "maps.sqlite3").is_file()
    # the store was closed: the last connection's close checkpoints and removes the WAL
    assert not (tmp_path / "data" / "maps.sqlite3-wal").exists()

    port = _free_port()
    with _serve(tmp_path / "data", port) as proc:
        client = _client(port, proc)
        assert [m.id for m in client.list_maps()] == [info.id]
        again = client.plan((0.05, 0.05), (2.55, 1.55), map_id=info.id)
        assert again.raw_length == pytest.approx(plan.raw_length)
        assert "fusionnav_http_requests_total" in client.metrics()
        client.close()
