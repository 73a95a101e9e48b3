"""The viewer page in a real browser: Debian's headless chromium driven by Playwright against a
real ``fusionnav serve`` with two ``fusionnav sim`` robots on loopback. Screenshots go to
``out/viewer_*.png``."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlparse

import httpx
import numpy as np
import pytest

from schemas.live import LiveFrame
from service.core import GridMap
from service.core.dwa import DWAOptions
from service.core.mapfiles import save_map
from tests.livekit import LiveService

pytestmark = pytest.mark.timeout(300)

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run"]
OUT = Path(__file__).resolve().parents[1] / "out"
LOOPBACK = {"127.0.0.1", "localhost", "::1"}

if shutil.which(CHROMIUM) is None:  # .ci/run installs it
    pytest.skip("Debian's chromium is not installed (apt-get install chromium)",
                allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api")


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveService]:
    svc = LiveService(tmp_path_factory.mktemp("viewer"))
    try:
        svc.add_robot("r1", (1.0, 1.0, 0.0))
        svc.add_robot("r2", (1.0, 6.5, 0.0))
        yield svc
    finally:
        svc.close()


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[object]:
    OUT.mkdir(exist_ok=True)
    with sync_api.sync_playwright() as pw:
        profile = tmp_path_factory.mktemp("chromium-profile")
        context = pw.chromium.launch_persistent_context(
            str(profile), executable_path=CHROMIUM, headless=True, args=FLAGS,
            viewport={"width": 1280, "height": 800})
        try:
            yield context
        finally:
            context.close()


class Watched:
    """A page with its console errors, uncaught exceptions, failed and non-2xx requests."""

    def __init__(self, context: object) -> None:
        self.page = context.new_page()  # type: ignore[attr-defined]
        self.problems: list[str] = []
        self.page.on("console", lambda m: m.type == "error" and self.problems.append(
            f"console: {m.text}"))
        self.page.on("pageerror", lambda e: self.problems.append(f"page error: {e}"))
        self.page.on("requestfailed", lambda r: self.problems.append(
            f"failed: {r.url} {r.failure}"))
        self.page.on("response", lambda r: r.status >= 400 and self.problems.append(
            f"HTTP {r.status}: {r.url}"))

    def screen(self, x: float, y: float) -> tuple[float, float]:
        """The page coordinates of the world point (x, y) [m]."""
        sx, sy = self.page.evaluate("([x, y]) => window.fusionnav.view.worldToScreen(x, y)",
                                    [x, y])
        box = self.page.locator("#view").bounding_box()
        return box["x"] + sx, box["y"] + sy

    def pixel(self, x: float, y: float) -> list[int]:
        """RGBA of the canvas at the world point (x, y) [m]."""
        return self.page.evaluate("""([x, y]) => {
            const v = window.fusionnav.view; v.draw();
            const [sx, sy] = v.worldToScreen(x, y);
            return Array.from(v.ctx.getImageData(Math.round(sx), Math.round(sy), 1, 1).data);
        }""", [x, y])

    def robot(self, robot_id: str) -> dict | None:
        return self.page.evaluate(
            "(id) => { const e = window.fusionnav.state.robots.get(id); return e ? e.robot "
            ": null; }", robot_id)

    def close(self) -> list[str]:
        problems = list(self.problems)
        self.page.close()
        return problems


@pytest.fixture
def viewer(service: LiveService, browser: object) -> Iterator[Watched]:
    watched = Watched(browser)
    watched.page.goto(service.url + "/")  # redirects to /viewer
    watched.page.wait_for_function("window.fusionnav && window.fusionnav.state.mapId")
    watched.page.select_option("#map-select", service.map_id)
    watched.page.wait_for_function(f"window.fusionnav.state.mapId === {service.map_id!r}")
    watched.page.wait_for_function("window.fusionnav.state.robots.size >= 2", timeout=20_000)
    yield watched
    watched.close()


def test_page_loads_cleanly_and_draws_the_map(service: LiveService, viewer: Watched) -> None:
    page = viewer.page
    assert urlparse(page.url).path == "/viewer"
    free, wall, outside = viewer.pixel(3.0, 6.0), viewer.pixel(6.0, 2.0), viewer.pixel(-1, -1)
    assert min(free[:3]) > 240, free  # free cells white
    assert max(wall[:3]) < 30, wall  # obstacle cells black
    assert free[:3] != outside[:3]  # the background is not the map
    assert "120×80 cells of 0.1 m" in page.locator("#map-info").inner_text()
    rows = page.locator("#robots tbody tr")
    assert sorted(rows.nth(i).get_attribute("data-robot") for i in range(rows.count())) == [
        "r1", "r2"]
    before = page.evaluate("window.fusionnav.state.seq")
    page.wait_for_timeout(3000)
    assert page.evaluate("window.fusionnav.state.seq") - before >= 5  # frames keep coming
    page.screenshot(path=str(OUT / "viewer_map.png"))
    assert viewer.close() == []


def test_click_planned_path_shows_its_metrics(service: LiveService, viewer: Watched) -> None:
    page = viewer.page
    page.mouse.click(*viewer.screen(1.0, 1.0))
    page.mouse.click(*viewer.screen(10.0, 1.0))
    page.locator("#plan-metrics").wait_for(state="visible")
    rows = page.locator("#plan-metrics tbody tr")
    assert rows.count() == 3
    names = [rows.nth(i).locator("td").first.inner_text() for i in range(3)]
    assert names == ["raw path", "key points", "smoothed"]
    smoothed = float(rows.nth(2).locator("td").nth(1).inner_text())
    assert 9.0 < smoothed < 20.0  # around the wall, longer than the straight 9 m
    assert "planned in" in page.locator("#plan-extra").inner_text()
    result = page.evaluate("window.fusionnav.state.plan.result")
    assert result["smoothed_length"] == pytest.approx(smoothed, abs=0.006)
    a, b = result["smoothed"][:2]
    r, g, blue, _ = viewer.pixel((a["x"] + b["x"]) / 2, (a["y"] + b["y"]) / 2)
    assert blue > 150 and r < 100  # the blue smoothed path is drawn
    page.screenshot(path=str(OUT / "viewer_plan.png"))
    assert viewer.close() == []


def test_a_sim_robot_moves_on_the_page_and_cancels(service: LiveService,
                                                   viewer: Watched) -> None:
    page = viewer.page
    page.locator("#robots tbody tr[data-robot=r1]").click()
    page.locator("#mode-goal").click()
    page.mouse.click(*viewer.screen(10.0, 1.0))
    page.wait_for_function(
        "(() => { const e = window.fusionnav.state.robots.get('r1');"
        " return e && e.robot.state === 'following'; })()", timeout=30_000)
    first = viewer.robot("r1")["pose"]
    page.wait_for_function(
        f"(() => {{ const p = window.fusionnav.state.robots.get('r1').robot.pose;"
        f" return Math.hypot(p.x - {first['x']}, p.y - {first['y']}) > 0.5; }})()",
        timeout=30_000)
    robot = viewer.robot("r1")
    assert robot["path"] and robot["goal"] == [pytest.approx(10.0), pytest.approx(1.0)]
    assert robot["limits"]["max_speed"] == DWAOptions().max_speed  # the page sends no limit
    assert robot["distance_remaining"] > 0
    trail = page.evaluate("window.fusionnav.state.robots.get('r1').trail.length")
    assert trail >= 2
    pose = robot["pose"]
    footprint = viewer.pixel(pose["x"], pose["y"] - 0.1)
    assert footprint[1] > footprint[0]  # the green footprint where the robot is
    page.screenshot(path=str(OUT / "viewer_robot.png"))
    page.locator("#cancel").click()
    page.wait_for_function(
        "window.fusionnav.state.robots.get('r1').robot.state === 'cancelled'", timeout=20_000)
    assert service.robot("r1")["navigation"]["state"] == "cancelled"
    assert viewer.close() == []


def test_upload_a_map_file_from_the_page(service: LiveService, viewer: Watched,
                                         tmp_path: Path) -> None:
    data = np.zeros((30, 50), dtype=np.int8)
    data[10:20, 20:30] = 100
    files = save_map(GridMap(data, 0.05), tmp_path / "box.yaml")  # YAML + its PGM
    page = viewer.page
    page.set_input_files("#upload-file", [str(f) for f in files])
    page.locator("#upload button[type=submit]").click()
    page.wait_for_function(f"window.fusionnav.state.mapId !== {service.map_id!r}")
    info = page.evaluate("window.fusionnav.state.maps.find("
                         "m => m.id === window.fusionnav.state.mapId)")
    assert (info["width"], info["height"], info["resolution"]) == (50, 30, 0.05)
    assert "uploaded" in page.locator("#message").inner_text()
    assert min(viewer.pixel(0.2, 0.2)[:3]) > 240 and max(viewer.pixel(1.25, 0.75)[:3]) < 30
    assert viewer.close() == []


def test_docs_render_without_internet(service: LiveService, browser: object) -> None:
    watched = Watched(browser)
    page, outside = watched.page, []

    def route(r: object) -> None:
        host = urlparse(r.request.url).hostname  # type: ignore[attr-defined]
        if r.request.url.startswith("data:") or host in LOOPBACK:  # type: ignore[attr-defined]
            r.continue_()  # type: ignore[attr-defined]
        else:
            outside.append(r.request.url)  # type: ignore[attr-defined]
            r.abort()  # type: ignore[attr-defined]

    page.route("**/*", route)
    operations = len([op for ops in service.http.get("/openapi.json").json()["paths"].values()
                      for op in ops])
    page.goto(service.url + "/docs")
    page.wait_for_function(f"document.querySelectorAll('.opblock').length >= {operations}")
    assert "Plan a path from start to goal" in page.locator(".swagger-ui").inner_text()
    page.screenshot(path=str(OUT / "viewer_docs.png"))
    page.goto(service.url + "/redoc")
    page.locator("h2", has_text="Plan a path from start to goal").wait_for()
    page.screenshot(path=str(OUT / "viewer_redoc.png"))
    assert outside == []
    assert watched.close() == []



@pytest.fixture(scope="module")
def secured(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveService]:
    svc = LiveService(tmp_path_factory.mktemp("viewer-auth"),
                      tokens={"viewer": ["all"], "mapper": ["maps:read"]})
    try:
        yield svc
    finally:
        svc.close()


def test_live_feed_needs_robots_read(secured: LiveService) -> None:
    anonymous = httpx.get(secured.url + "/v1/live", timeout=10)
    assert anonymous.status_code == 401 and anonymous.json()["code"] == "UNAUTHORIZED"
    mapper = httpx.get(secured.url + "/v1/live", timeout=10,
                       headers={"Authorization": f"Bearer {secured.tokens['mapper']}"})
    assert mapper.status_code == 403 and "robots:read" in mapper.json()["detail"]
    assert httpx.get(secured.url + "/v1/robots/r1/recordings", timeout=10).status_code == 401
    with secured.http.stream("GET", "/v1/live") as stream:  # the "viewer" token
        assert stream.status_code == 200
        assert stream.headers["content-type"].startswith("text/event-stream")
        frame = next(line for line in stream.iter_lines() if line.startswith("data:"))
    assert LiveFrame.model_validate_json(frame[5:]).robots == []


def test_viewer_sends_its_token(secured: LiveService, browser: object) -> None:
    watched = Watched(browser)
    page, sent = watched.page, []
    page.on("request", lambda r: "/v1/" in r.url and sent.append(
        (urlparse(r.url).path, r.headers.get("authorization"))))
    token = secured.tokens["viewer"]
    page.goto(f"{secured.url}/viewer#token={token}")
    page.wait_for_function(f"window.fusionnav.state.mapId === {secured.map_id!r}")
    page.wait_for_function("window.fusionnav.state.seq > 0")  # frames over the stream
    assert urlparse(page.url).fragment == ""  # the token left the address bar
    assert page.evaluate("sessionStorage.getItem('fusionnav.token')") == token
    assert page.locator("#token").input_value() == token
    assert {"/v1/maps", "/v1/live"} <= {path for path, _ in sent}
    assert {auth for _, auth in sent} == {f"Bearer {token}"}
    assert watched.problems == []
    page.reload()  # the tab keeps its token (the reload aborts the old page's stream)
    page.wait_for_function("window.fusionnav.state.seq > 0")
    assert all("/v1/live net::ERR_ABORTED" in p for p in watched.close())
    anonymous = Watched(browser)  # another tab: no token, the page says so
    anonymous.page.goto(f"{secured.url}/viewer")
    anonymous.page.wait_for_function(
        "document.getElementById('message').textContent.startsWith('401')")
    assert "error" in anonymous.page.locator("#live-status").inner_text()
    anonymous.page.fill("#token", token)
    anonymous.page.locator("#token").dispatch_event("change")
    anonymous.page.wait_for_function(f"window.fusionnav.state.mapId === {secured.map_id!r}")
    anonymous.page.wait_for_function("window.fusionnav.state.seq > 0")
    problems = anonymous.close()
    assert problems and all("401" in p for p in problems)  # only the calls before the token
