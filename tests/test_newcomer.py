"""A newcomer's first mistakes get named: a JSON endpoint posted with another content type is
``415`` naming ``content-type``, a taken Zenoh port's reason in ``/readyz`` and a taken HTTP
port's line name the flag to change, ``fusionnav sim`` says when no service has been seen, and
the README makes no stale claims about the test suite."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest

from client.robot_link import RobotLink
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from service.core import GridMap
from service.settings import Settings
from service.sim import DiffDriveSim, RangeSensor, SensorOptions
from service.sim.process import SimRobot
from tests.apikit import app_http, robot_http
from tests.livekit import wait_for

ROOT = Path(__file__).resolve().parent.parent
PLAN = '{"map": {"width": 2, "height": 1, "resolution": 1.0, "data": [0, 0]}, ' \
       '"start": {"x": 0.5, "y": 0.5}, "goal": {"x": 1.5, "y": 0.5}, ' \
       '"options": {"robot_radius": 0, "safety_margin": 0}}'


@pytest.fixture(scope="module")
def http(endpoint: str) -> Iterator[httpx.Client]:
    with robot_http(endpoint) as client:
        yield client


@pytest.mark.parametrize(("method", "path"), [
    ("POST", "/v1/plan"), ("POST", "/v1/robots/r1/navigate"), ("PUT", "/v1/robots/r1/config")])
def test_a_json_endpoint_posted_as_a_form_is_415(http: httpx.Client, method: str,
                                                 path: str) -> None:
    got = http.request(method, path, content=PLAN,  # what curl -d sends without -H
                       headers={"content-type": "application/x-www-form-urlencoded"})
    body = got.json()
    assert (got.status_code, body["code"], body["field"]) == (415, "UNSUPPORTED_MEDIA_TYPE",
                                                              "content-type")
    assert "application/json" in body["detail"]


def test_json_without_a_content_type_is_415_and_with_a_json_one_is_read(
        http: httpx.Client) -> None:
    got = http.post("/v1/plan", content=PLAN)
    assert (got.status_code, got.json()["field"]) == (415, "content-type")
    assert "no content-type" in got.json()["detail"]
    for media in ("application/json; charset=utf-8", "application/merge-patch+json"):
        assert http.post("/v1/plan", content=PLAN, headers={"content-type": media}
                         ).status_code == 200, media
    empty = http.post("/v1/robots/r1/navigate")  # no body at all: the body is missing
    assert (empty.status_code, empty.json()["code"]) == (422, "VALIDATION_ERROR")


def test_the_openapi_document_lists_415_for_json_bodies(http: httpx.Client) -> None:
    paths = http.get("/openapi.json").json()["paths"]
    assert "415" in paths["/v1/plan"]["post"]["responses"]
    assert "415" in paths["/v1/robots/{robot_id}/config"]["put"]["responses"]


def test_a_taken_zenoh_port_names_the_flag_in_readyz() -> None:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        taken = f"tcp/127.0.0.1:{sock.getsockname()[1]}"
        with app_http(Settings(store="memory", zenoh_listen=taken)) as client:
            got = wait_for(lambda: (r := client.get("/readyz")).status_code == 503
                           and r.json().get("zenoh", {}).get("error") and r, 60, "/readyz")
    body = got.json()
    assert "--zenoh-listen" in body["zenoh"]["error"] and taken in body["zenoh"]["error"]
    assert any("--zenoh-listen" in reason for reason in body["reasons"])


def test_a_taken_http_port_names_the_flag_and_starts_nothing() -> None:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        port = sock.getsockname()[1]
        zenoh_port = free_tcp_port()
        env = {**os.environ, "FUSIONNAV_STORE": "memory",
               "FUSIONNAV_ZENOH_LISTEN": f"tcp/127.0.0.1:{zenoh_port}"}
        done = subprocess.run([sys.executable, "-m", "service.cli", "serve", "--port",
                               str(port)], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stdout + done.stderr
    assert f"127.0.0.1:{port} is taken" in done.stderr and "--port" in done.stderr
    assert "robot control on" not in done.stdout + done.stderr  # Zenoh never opened


def test_the_sim_says_when_no_service_was_seen_and_when_one_comes(endpoint: str) -> None:
    events: list[str] = []
    grid = GridMap(np.zeros((20, 20), dtype=np.int8), 0.5)
    with open_session(ZenohSettings(connect=endpoint)) as session, \
            RobotLink(session, "lonely", keys=KeySpace("nobody-here")) as link:
        robot = SimRobot(link, DiffDriveSim(grid, (5.0, 5.0, 0.0)),
                         RangeSensor(SensorOptions(max_range=3.0)), tick=0.05,
                         on_event=events.append, service_timeout=2.0)
        for _ in range(38):  # 1.9 s of simulated time
            robot.step()
        assert not [e for e in events if e.startswith("NO_SERVICE")]
        for _ in range(4):  # past 2 s
            robot.step()
        (warning,) = [e for e in events if e.startswith("NO_SERVICE")]
        assert "no fusionnav service seen for 2 s" in warning and "--connect" in warning
        for _ in range(100):
            robot.step()
        assert len([e for e in events if e.startswith("NO_SERVICE")]) == 1  # once
        token = session.liveliness().declare_token(KeySpace("nobody-here").service_alive("s1"))
        try:
            wait_for(lambda: (robot.step(), any(e == "service s1 seen" for e in events))[1],
                     10, "the service to be seen")
        finally:
            token.undeclare()


def test_the_readme_makes_no_stale_claims_about_the_suite() -> None:
    readme = (ROOT / "README.md").read_text()
    assert not re.search(r"about [\d,]+ tests", readme)
    assert "about 8 min" not in readme
