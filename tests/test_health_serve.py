"""``fusionnav serve`` as a process: it logs its HTTP and Zenoh endpoints at start-up, and with
``FUSIONNAV_ZENOH_REQUIRED`` a Zenoh port already taken stops it with one clear line."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import httpx

from bench.processes import await_up
from link.config import free_tcp_port


def serve(port: int, zenoh_endpoint: str, **env: str) -> subprocess.Popen[str]:
    environ = {**os.environ, "FUSIONNAV_STORE": "memory", "FUSIONNAV_WORKERS": "1",
               "FUSIONNAV_ZENOH_LISTEN": zenoh_endpoint, **env}
    return subprocess.Popen([sys.executable, "-m", "service.cli", "serve", "--port", str(port)],
                            env=environ, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def test_a_taken_zenoh_port_is_fatal_when_required_in_one_line_without_traceback() -> None:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        endpoint = f"tcp/127.0.0.1:{sock.getsockname()[1]}"
        proc = serve(free_tcp_port(), endpoint, FUSIONNAV_ZENOH_REQUIRED="true")
        try:
            output, _ = proc.communicate(timeout=120)
        finally:
            proc.kill()
    assert proc.returncode == 3, output
    errors = [line for line in output.splitlines() if "zenoh could not open" in line]
    assert len(errors) == 1, output
    assert endpoint in errors[0] and "Address already in use" in errors[0]
    assert "Traceback" not in output and ".rs:" not in output


def test_the_start_up_log_names_the_http_and_zenoh_endpoints() -> None:
    port, endpoint = free_tcp_port(), f"tcp/127.0.0.1:{free_tcp_port()}"
    proc = serve(port, endpoint)
    try:
        await_up(proc, lambda: httpx.get(f"http://127.0.0.1:{port}/healthz",
                                         timeout=5).status_code == 200, "serve did not start")
    finally:
        proc.terminate()
        output, _ = proc.communicate(timeout=60)
    assert f"robot control on zenoh peer, listening on {endpoint}" in output, output
    assert f"http://127.0.0.1:{port}" in output, output
