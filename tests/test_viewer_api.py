"""The viewer's HTTP side in-process: the page and its static files (nothing from outside), the
self-hosted docs, and the live feed and recordings when robot control or recording is off."""

from __future__ import annotations

import re
import signal
import socket
import time
from importlib.resources import files
from pathlib import Path

import httpx
import pytest

from client.inprocess import InProcessTransport
from link.config import free_tcp_port
from service.api import create_app
from service.api.control import create_robot_app
from service.settings import Settings
from tests.livekit import LiveService

STATIC = Path(str(files("service.viewer") / "static"))
ABSOLUTE_URL = re.compile(r"""["'(]\s*(https?:)?//""")


@pytest.fixture(scope="module")
def http() -> httpx.Client:
    transport = InProcessTransport(create_app(Settings(store="memory")))
    with httpx.Client(transport=transport, base_url="http://fusionnav.test") as client:
        yield client
    transport.close()


def test_root_redirects_to_the_viewer(http: httpx.Client) -> None:
    response = http.get("/", follow_redirects=False)
    assert response.status_code == 307 and response.headers["location"] == "viewer"
    page = http.get("/viewer")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert '<script type="module" src="viewer/static/js/main.js">' in page.text


def test_static_files_are_served_and_load_nothing_from_outside(http: httpx.Client) -> None:
    names = sorted(p.relative_to(STATIC).as_posix() for p in STATIC.rglob("*") if p.is_file())
    assert {"index.html", "viewer.css", "js/main.js", "js/api.js", "js/view.js",
            "js/charts.js"} <= set(names)
    for name in names:
        text = (STATIC / name).read_text()
        assert not ABSOLUTE_URL.search(text), f"{name} refers to another host"
        if name.endswith(".js"):
            for imported in re.findall(r'from "(\./[^"]+)"', text):
                assert (STATIC / name).parent.joinpath(imported).resolve().is_file()
        if name == "index.html":
            continue
        response = http.get(f"/viewer/static/{name}")
        assert response.status_code == 200 and response.content == (STATIC / name).read_bytes()
        kind = {"js": "javascript", "css": "text/css"}[name.rsplit(".", 1)[1]]
        assert kind in response.headers["content-type"]
    assert http.get("/viewer/static/../../settings.py").status_code == 404


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_docs_use_only_their_own_assets(http: httpx.Client, page: str) -> None:
    html = http.get(page).text
    urls = re.findall(r'(?:src|href)="([^"]+)"', html) + re.findall(r"url: '([^']+)'", html)
    assert urls and all(u.startswith("/") for u in urls), urls
    assert "https://" not in html and "fonts.googleapis" not in html
    for url in urls:
        assert http.get(url).status_code == 200, url
    if page == "/redoc":
        bundle = http.get("/docs-assets/redoc.standalone.js")
        assert b"cdn.redoc.ly" not in bundle.content and len(bundle.content) > 500_000


def test_live_feed_and_recordings_when_off() -> None:
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    port = taken.getsockname()[1]
    settings = Settings(store="memory", zenoh_listen=f"tcp/127.0.0.1:{port}")
    transport = InProcessTransport(create_robot_app(settings))  # zenoh cannot listen
    try:
        with httpx.Client(transport=transport, base_url="http://fusionnav.test") as client:
            live = client.get("/v1/live")
            assert live.status_code == 503 and live.json()["code"] == "NOT_READY"
            assert client.get("/v1/robots/r1/recordings").json() == {
                "enabled": False, "recordings": []}
            missing = client.get("/v1/robots/r1/recordings/r1-20000101T000000.000Z.mcap")
            assert missing.status_code == 404 and missing.json()["code"] == "RECORDING_NOT_FOUND"
            paths = client.get("/openapi.json").json()["paths"]
            assert {"/v1/live", "/v1/robots/{robot_id}/recordings",
                    "/v1/robots/{robot_id}/recordings/{name}"} <= set(paths)
    finally:
        transport.close()
        taken.close()


def test_a_taken_foxglove_port_leaves_the_service_running(tmp_path: Path) -> None:
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    blocked = tmp_path / "file"
    blocked.write_text("a file, not a directory")
    settings = Settings(store="memory", zenoh_listen=f"tcp/127.0.0.1:{free_tcp_port()}",
                        foxglove_port=taken.getsockname()[1], record_dir=blocked / "rec")
    app = create_robot_app(settings)
    transport = InProcessTransport(app)
    try:
        with httpx.Client(transport=transport, base_url="http://fusionnav.test") as client:
            assert client.get("/v1/robots").status_code == 200
            assert app.state.feed is not None
            assert app.state.foxglove is None and app.state.recorder is None
            assert client.get("/v1/robots/r1/recordings").json()["enabled"] is False
    finally:
        transport.close()
        taken.close()


def test_an_open_stream_does_not_hold_up_shutdown(tmp_path: Path) -> None:
    """SIGTERM with a viewer connected: ``fusionnav serve`` still exits, and promptly."""
    svc = LiveService(tmp_path)
    try:
        viewer = socket.create_connection(("127.0.0.1", svc.port), timeout=10)
        viewer.sendall(b"GET /v1/live HTTP/1.1\r\nHost: x\r\n\r\n")
        assert viewer.recv(4096).startswith(b"HTTP/1.1 200")
        started = time.monotonic()
        svc.server.popen.send_signal(signal.SIGTERM)
        code = svc.server.popen.wait(timeout=30)
        assert time.monotonic() - started < 15
        assert code in (0, -signal.SIGTERM)  # uvicorn re-raises the signal once it shut down
        assert "Traceback" not in svc.server.output()
        viewer.close()
    finally:
        svc.close()
