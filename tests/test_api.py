"""The HTTP service through the typed client, in-process: every endpoint and error code."""

from __future__ import annotations

import contextlib
import io
import json
import math
from collections.abc import AsyncIterator, Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from fastapi import APIRouter, FastAPI, Request, Response
from PIL import Image

from client.errors import PlanRejected
from client.http import PlannerClient
from client.inprocess import InProcessTransport
from schemas import PROBLEM_MEDIA_TYPE, ErrorCode
from service.api import create_app
from service.core import GridMap, NoPathFound
from service.core import plan as core_plan
from service.settings import Settings
from service.store import SqliteMapStore, content_id
from tests.apikit import app_client, boxed_grid, wait_ready, walled_grid

START, GOAL = (0.05, 0.05), (2.55, 1.55)


@pytest.fixture(scope="module")
def client() -> Iterator[PlannerClient]:
    with app_client() as c:
        yield c


@pytest.fixture(scope="module")
def walled_id(client: PlannerClient) -> str:
    return client.upload_map(walled_grid(), name="walled").id


def _rejected(call, *args, **kwargs) -> PlanRejected:  # noqa: ANN001
    with pytest.raises(PlanRejected) as exc:
        call(*args, **kwargs)
    return exc.value


def _raw(client: PlannerClient, method: str, url: str, **kwargs) -> httpx.Response:  # noqa: ANN003
    return client._http.request(method, url, **kwargs)


def _problem(response: httpx.Response) -> dict:
    assert response.headers["content-type"] == PROBLEM_MEDIA_TYPE
    body = response.json()
    assert body["status"] == response.status_code
    assert body["type"].startswith("urn:fusionnav:problem:")
    return body


# ------------------------------------------------------------------------- health
def test_health_and_readiness(client: PlannerClient) -> None:
    assert client.health().status == "ok"
    ready = client.ready()
    assert ready.ready and ready.store_open and ready.planner_warm


def test_metrics_count_requests_and_plans_by_outcome(client: PlannerClient,
                                                     walled_id: str) -> None:
    client.plan(START, GOAL, map_id=walled_id)
    _rejected(client.plan, START, (1.05, 1.05), map_id=walled_id)
    client.get_map(walled_id)
    text = client.metrics()
    lines = text.splitlines()
    assert "# TYPE fusionnav_http_requests_total counter" in lines
    for outcome in ("ok", "GOAL_OCCUPIED"):
        prefix = f'fusionnav_plans_total{{planner="jps",outcome="{outcome}"}} '
        assert any(line.startswith(prefix) for line in lines), outcome
    get_map = [line for line in lines if line.startswith(
        'fusionnav_http_requests_total{method="GET",route="/v1/maps/{map_id}",status="200"}')]
    assert get_map and int(get_map[0].split()[-1]) >= 1
    assert 'fusionnav_http_request_duration_seconds_bucket{route="/v1/plan",le="+Inf"}' in text
    assert "fusionnav_planner_warm 1" in lines


# --------------------------------------------------------------------------- maps
def test_upload_get_list_png_delete(client: PlannerClient) -> None:
    grid = boxed_grid()
    info = client.upload_map(grid, name="boxed")
    assert info.id == content_id(grid)
    assert (info.width, info.height, info.resolution, info.name) == (30, 20, 0.1, "boxed")
    assert client.get_map(info.id) == info
    assert info.id in [m.id for m in client.list_maps()]
    png = Image.open(io.BytesIO(client.map_png(info.id)))
    assert png.size == (30, 20) and png.mode == "L"
    pixels = np.asarray(png)[::-1]  # image rows run top-down, grid rows bottom-up
    assert pixels[8, 13] == 0 and pixels[10, 15] == 254 and pixels[0, 0] == 254
    client.delete_map(info.id)
    assert info.id not in [m.id for m in client.list_maps()]
    for call in (client.get_map, client.map_png, client.delete_map):
        err = _rejected(call, info.id)
        assert (err.code, err.status, err.field) == ("MAP_NOT_FOUND", 404, "map_id")


def test_same_map_twice_gives_the_same_id(client: PlannerClient) -> None:
    first = client.upload_map(walled_grid())
    second = client.upload_map(walled_grid(), name="other name")
    assert first.id == second.id and first.created_at == second.created_at


def test_upload_answers_201_with_location(client: PlannerClient) -> None:
    grid = walled_grid()
    response = _raw(client, "POST", "/v1/maps", content=grid.data.tobytes(),
                    params={"width": 30, "height": 20, "resolution": 0.1},
                    headers={"content-type": "application/octet-stream"})
    assert response.status_code == 201
    assert response.headers["location"] == f"/v1/maps/{content_id(grid)}"


def test_stored_maps_survive_a_restart(tmp_path: Path) -> None:
    with app_client(store=SqliteMapStore(tmp_path / "maps.sqlite3")) as first:
        map_id = first.upload_map(walled_grid(), name="kept").id
    with app_client(store=SqliteMapStore(tmp_path / "maps.sqlite3")) as second:
        assert [m.id for m in second.list_maps()] == [map_id]
        assert second.get_map(map_id).name == "kept"
        assert second.plan(START, GOAL, map_id=map_id).map_id == map_id


# --------------------------------------------------------------------------- plans
def _free(grid, points: list) -> bool:  # noqa: ANN001
    xy = np.array([[p.x, p.y] for p in points])
    cx, cy = grid.world_to_cell(xy[:, 0], xy[:, 1])
    return not grid.occupied[cy, cx].any()


@pytest.mark.parametrize("planner", ["jps", "improved_astar", "astar"])
def test_plan_on_stored_map_equals_the_in_process_plan(client: PlannerClient, walled_id: str,
                                                       planner: str) -> None:
    got = client.plan(START, GOAL, map_id=walled_id, planner=planner)
    want = core_plan(walled_grid(), START, GOAL, planner=planner, robot_radius=0.2,
                     safety_margin=0.05)  # the service's default footprint (GET /v1/defaults)
    assert got.planner == planner and got.map_id == walled_id
    assert (got.robot_radius, got.safety_margin) == (0.2, 0.05)
    np.testing.assert_allclose([[p.x, p.y] for p in got.path], want.path)
    np.testing.assert_allclose([[p.x, p.y] for p in got.smoothed], want.smoothed)
    assert got.raw_length == pytest.approx(want.raw_length)
    assert got.smoothed_length == pytest.approx(want.smoothed_stats.length)
    assert got.stats.key_points.length == pytest.approx(want.key_points_stats.length)
    assert got.expanded == want.expanded and got.fallback == want.fallback
    assert (got.path[0].x, got.path[0].y) == pytest.approx(START)
    assert (got.path[-1].x, got.path[-1].y) == pytest.approx(GOAL)
    assert _free(walled_grid(), got.path)
    assert got.planning_time_ms == pytest.approx(got.search_time_ms + got.postprocess_time_ms)


def test_plan_with_robot_radius_keeps_clear_of_obstacles(client: PlannerClient,
                                                         walled_id: str) -> None:
    got = client.plan(START, GOAL, map_id=walled_id, robot_radius=0.2, safety_margin=0.05)
    grid = walled_grid()
    xy = np.array([[p.x, p.y] for p in got.path])
    cx, cy = grid.world_to_cell(xy[:, 0], xy[:, 1])
    assert (grid.clearance[cy, cx] >= 0.25 - 1e-9).all()
    narrow = client.plan(START, GOAL, map_id=walled_id, robot_radius=0, safety_margin=0)
    assert got.raw_length > narrow.raw_length
    assert (narrow.robot_radius, narrow.safety_margin) == (0, 0)


def test_a_plan_without_options_keeps_the_default_footprint_clear(client: PlannerClient,
                                                                   walled_id: str) -> None:
    """Not a point robot: the footprint navigate drives (0.2 m + 0.05 m), stated in the
    response."""
    got = client.plan(START, GOAL, map_id=walled_id)
    assert (got.robot_radius, got.safety_margin) == (0.2, 0.05)
    grid = walled_grid()
    xy = np.array([[p.x, p.y] for p in got.path])
    cx, cy = grid.world_to_cell(xy[:, 0], xy[:, 1])
    assert (grid.clearance[cy, cx] >= 0.25 - 1e-9).all()
    point = client.plan(START, GOAL, map_id=walled_id, robot_radius=0, safety_margin=0)
    assert point.min_clearance < got.min_clearance


def test_plan_on_an_inline_map(client: PlannerClient) -> None:
    got = client.plan(START, GOAL, map=walled_grid(), direction_mode=8, heuristic_factor=0.0)
    want = core_plan(walled_grid(), START, GOAL, direction_mode=8, heuristic_factor=0.0,
                     robot_radius=0.2, safety_margin=0.05)
    assert got.map_id is None and got.raw_length == pytest.approx(want.raw_length)
    as_list = _raw(client, "POST", "/v1/plan", json={
        "map": {"width": 30, "height": 20, "resolution": 0.1,
                "data": walled_grid().data.ravel().tolist()},
        "start": {"x": START[0], "y": START[1]}, "goal": {"x": GOAL[0], "y": GOAL[1]},
        "options": {"direction_mode": 8, "heuristic_factor": 0.0}})
    assert as_list.status_code == 200 and as_list.json()["length"] == pytest.approx(want.raw_length)


@pytest.mark.parametrize(("start", "goal", "code", "field"), [
    ((-0.5, 0.5), GOAL, "START_OUTSIDE_MAP", "start"),
    ((1e308, 0.5), GOAL, "START_OUTSIDE_MAP", "start"),
    (START, (3.05, 0.5), "GOAL_OUTSIDE_MAP", "goal"),
    ((1.05, 1.05), GOAL, "START_OCCUPIED", "start"),
    (START, (1.05, 0.55), "GOAL_OCCUPIED", "goal"),
    (START, (2.95, 1.95), "GOAL_OCCUPIED", "goal"),  # the unknown cell counts as an obstacle
])
def test_planning_errors_name_code_and_field(client: PlannerClient, walled_id: str,
                                             start: tuple, goal: tuple, code: str,
                                             field: str) -> None:
    err = _rejected(client.plan, start, goal, map_id=walled_id)
    assert (err.code, err.status, err.field) == (code, 422, field)
    assert err.problem is not None and err.problem.title and err.detail


def test_goal_within_the_inflation_radius_is_occupied(client: PlannerClient,
                                                      walled_id: str) -> None:
    err = _rejected(client.plan, START, (0.85, 1.05), map_id=walled_id, robot_radius=0.2)
    assert err.code == "GOAL_OCCUPIED" and "inflation radius" in err.detail


def test_no_valid_path(client: PlannerClient) -> None:
    map_id = client.upload_map(boxed_grid()).id
    for planner in ("jps", "improved_astar", "astar"):
        err = _rejected(client.plan, START, (1.55, 1.05), map_id=map_id, planner=planner,
                        robot_radius=0, safety_margin=0)
        assert (err.code, err.status) == ("NO_VALID_PATH", 422)


def test_time_budget_expiry_is_a_timeout(client: PlannerClient, walled_id: str) -> None:
    err = _rejected(client.plan, START, GOAL, map_id=walled_id, time_budget_ms=1e-6)
    assert (err.code, err.status, err.field) == ("TIMEOUT", 504, "options.time_budget_ms")


@pytest.mark.anyio
async def test_client_disconnect_cancels_the_search() -> None:
    """The client goes away as soon as its request is sent: the search stops (499 CANCELLED)."""
    app = create_app(Settings(store="memory"))
    async with app.router.lifespan_context(app):
        data = np.zeros((1000, 1000), dtype=np.int8)
        data[400:600, 400] = data[400:600, 600] = data[400, 400:601] = data[600, 400:601] = 100
        transport = httpx.ASGITransport(app)
        async with httpx.AsyncClient(transport=transport, base_url="http://t") as http:
            stored = await http.post("/v1/maps", content=data.tobytes(),
                                     params={"width": 1000, "height": 1000, "resolution": 1},
                                     headers={"content-type": "application/octet-stream"})
        body = json.dumps({"map_id": stored.json()["id"], "start": {"x": 5, "y": 5},
                           "goal": {"x": 500.5, "y": 500.5},  # boxed in: the search is long
                           "planner": "astar"}).encode()
        messages = [{"type": "http.request", "body": body, "more_body": False}]
        sent: list[dict] = []

        async def receive() -> dict:
            return messages.pop(0) if messages else {"type": "http.disconnect"}

        async def send(message: dict) -> None:
            sent.append(message)

        scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1",
                 "method": "POST", "scheme": "http", "path": "/v1/plan", "raw_path": b"/v1/plan",
                 "root_path": "", "query_string": b"", "server": ("t", 80),
                 "client": ("127.0.0.1", 1), "headers": [(b"content-type", b"application/json"),
                                                         (b"host", b"t")]}
        await app(scope, receive, send)
        problem = json.loads(b"".join(m.get("body", b"") for m in sent[1:]))
        assert (sent[0]["status"], problem["code"]) == (499, "CANCELLED")
        metrics = app.state.runtime.metrics.render()
        assert 'fusionnav_plans_total{planner="astar",outcome="CANCELLED"} 1' in metrics


# ---------------------------------------------------------------------- validation
@pytest.mark.parametrize(("overrides", "field"), [
    ({"planner": "dijkstra"}, "planner"),
    ({"options": {"turbo": True}}, "options.turbo"),
    ({"options": {"robot_radius": -1}}, "options.robot_radius"),
    ({"options": {"robot_radius": "wide"}}, "options.robot_radius"),
    ({"options": {"direction_mode": 4}}, "options.direction_mode"),
    ({"options": {"time_budget_ms": 0}}, "options.time_budget_ms"),
    ({"options": {"time_budget_ms": 1e9}}, "options.time_budget_ms"),  # above the bound
    ({"options": {"robot_radius": 0.4, "safety_margin": 0.2}}, "options.robot_radius"),
    ({"start": {"x": math.nan, "y": 0.5}}, "start.x"),
    ({"start": {"x": math.inf, "y": 0.5}}, "start.x"),
    ({"start": {"x": 0.5}}, "start.y"),
    ({"start": [0.5, 0.5]}, "start"),
    ({"goal": "here"}, "goal"),
    ({"map_id": 17}, "map_id"),
    ({"colour": "red"}, "colour"),
])
def test_invalid_plan_requests_are_422_naming_the_field(client: PlannerClient, walled_id: str,
                                                        overrides: dict, field: str) -> None:
    body = {"map_id": walled_id, "start": {"x": 0.05, "y": 0.05}, "goal": {"x": 2.55, "y": 1.55},
            **overrides}
    response = _raw(client, "POST", "/v1/plan", content=json.dumps(body),
                    headers={"content-type": "application/json"})
    problem = _problem(response)
    assert (response.status_code, problem["code"], problem["field"]) == (
        422, "VALIDATION_ERROR", field)
    assert field in [e["field"] for e in problem["errors"]]


@pytest.mark.parametrize("content", [
    b"{not json", b"", b"[]", b"null", b'{"start": 1e999999}', b"\xff\xfe",
    b'{"map_id": "x", "start": {"x": ' + b"9" * 5000 + b', "y": 0}, "goal": {"x": 0, "y": 0}}',
])
def test_malformed_plan_bodies_are_4xx_problems(client: PlannerClient, content: bytes) -> None:
    response = _raw(client, "POST", "/v1/plan", content=content,
                    headers={"content-type": "application/json"})
    assert 400 <= response.status_code < 500
    assert _problem(response)["code"] == "VALIDATION_ERROR"


def test_plan_needs_exactly_one_map(client: PlannerClient, walled_id: str) -> None:
    err = _rejected(client.plan, START, GOAL)
    assert err.code == "VALIDATION_ERROR" and "exactly one of map_id or map" in err.detail
    err = _rejected(client.plan, START, GOAL, map_id=walled_id, map=walled_grid())
    assert err.code == "VALIDATION_ERROR"


def test_plan_on_an_unknown_map(client: PlannerClient) -> None:
    err = _rejected(client.plan, START, GOAL, map_id="0" * 24)
    assert (err.code, err.status, err.field) == ("MAP_NOT_FOUND", 404, "map_id")


def test_inline_map_limits_and_validity(client: PlannerClient) -> None:
    big = np.zeros((80, 80), dtype=np.int8)  # 6400 cells > the 5000-cell test limit
    err = _rejected(client.plan, START, GOAL, map=GridMap(big, 0.1))
    assert (err.code, err.status, err.field) == ("MAP_TOO_LARGE", 413, "map.data")
    response = _raw(client, "POST", "/v1/plan", json={
        "map": {"width": 2, "height": 1, "resolution": 1, "origin": {"yaw": 0.5}, "data": [0, 0]},
        "start": {"x": 0.5, "y": 0.5}, "goal": {"x": 1.5, "y": 0.5}})
    problem = _problem(response)
    assert (problem["code"], problem["field"]) == ("INVALID_MAP", "map.origin.yaw")


def test_unknown_routes_and_methods_are_problems(client: PlannerClient) -> None:
    missing = _raw(client, "GET", "/v2/everything")
    assert missing.status_code == 404 and _problem(missing)["code"] == "NOT_FOUND"
    wrong = _raw(client, "PUT", "/v1/plan", json={})
    assert wrong.status_code == 405 and _problem(wrong)["code"] == "METHOD_NOT_ALLOWED"


def test_plan_with_a_non_json_body_is_rejected(client: PlannerClient, walled_id: str) -> None:
    response = _raw(client, "POST", "/v1/plan", content=b"map_id=x",
                    headers={"content-type": "application/x-www-form-urlencoded"})
    assert response.status_code == 415
    assert (_problem(response)["code"], _problem(response)["field"]) == (
        "UNSUPPORTED_MEDIA_TYPE", "content-type")


# ------------------------------------------------------------------------- OpenAPI
def test_openapi_describes_every_body_and_error(client: PlannerClient) -> None:
    doc = _raw(client, "GET", "/openapi.json").json()
    problem_ref = {"$ref": "#/components/schemas/Problem"}
    for path, operations in doc["paths"].items():
        for method, op in operations.items():
            errors = {s: r for s, r in op["responses"].items() if s[0] in "45"}
            assert "500" in errors, (method, path)
            for status, response in errors.items():
                if path == "/readyz":
                    continue
                assert response["content"] == {PROBLEM_MEDIA_TYPE: {"schema": problem_ref}}, (
                    method, path, status)
    upload = doc["paths"]["/v1/maps"]["post"]
    assert set(upload["requestBody"]["content"]) == {
        "application/json", "application/octet-stream", "multipart/form-data"}
    assert {"413", "415", "422"} <= set(upload["responses"])
    plan_op = doc["paths"]["/v1/plan"]["post"]
    assert {"404", "413", "422", "499", "504"} <= set(plan_op["responses"])
    codes = doc["components"]["schemas"]["ErrorCode"]["enum"]
    assert set(codes) == {c.value for c in ErrorCode}
    assert "PlanResponse" in doc["components"]["schemas"]
    docs = _raw(client, "GET", "/docs")
    assert docs.status_code == 200 and "swagger" in docs.text.lower()


# ------------------------------------------------------------------- app factory
def test_readiness_is_503_when_the_store_is_closed() -> None:
    app = create_app(Settings(store="memory"))
    transport = InProcessTransport(app)
    try:
        client = PlannerClient("http://t", transport=transport)
        wait_ready(client)
        app.state.runtime.store.close()
        response = _raw(client, "GET", "/readyz")
        assert response.status_code == 503
        assert response.json() == {"ready": False, "store_open": False, "planner_warm": True,
                                   "zenoh": None, "reasons": ["the map store is not open"]}
    finally:
        transport.close()


def test_extra_routers_and_lifespan_hooks() -> None:
    """What the robot endpoints plug in: their routes share the problem bodies, their hooks run
    inside the service's life with the runtime available."""
    events: list[str] = []
    router = APIRouter(prefix="/v1/robots")

    @router.get("/{robot_id}")
    async def robot(robot_id: str) -> dict:
        raise NoPathFound(f"robot {robot_id} is boxed in", field="goal")

    @contextlib.asynccontextmanager
    async def hook(app: FastAPI) -> AsyncIterator[None]:
        events.append(f"start store_open={app.state.runtime.store.is_open}")
        yield
        events.append("stop")

    app = create_app(Settings(store="memory"), extra_routers=[router], lifespan_hooks=[hook])
    transport = InProcessTransport(app)
    try:
        response = httpx.Client(transport=transport, base_url="http://t").get("/v1/robots/r1")
        assert response.status_code == 422 and _problem(response)["code"] == "NO_VALID_PATH"
        assert "/v1/robots/{robot_id}" in app.openapi()["paths"]
    finally:
        transport.close()
    assert events == ["start store_open=True", "stop"]


@pytest.mark.parametrize(("body", "field"), [
    ({"start": {"x": "0.25", "y": 0.25}}, "start.x"),
    ({"start": {"x": True, "y": 0.25}}, "start.x"),
    ({"goal": {"x": 2.55, "y": False}}, "goal.y"),
    ({"options": {"robot_radius": "0.1"}}, "options.robot_radius"),
    ({"options": {"time_budget_ms": "100"}}, "options.time_budget_ms"),
    ({"options": {"weight": True}}, "options.weight"),
])
def test_numbers_must_be_json_numbers(client: PlannerClient, walled_id: str, body: dict,
                                      field: str) -> None:
    """``"5"`` and ``true`` are no coordinates (pydantic's lax mode took them for 5.0 and 1.0);
    an integer still is."""
    request = {"map_id": walled_id, "start": {"x": 0.25, "y": 0.25},
               "goal": {"x": 2.55, "y": 1.55}, **body}
    problem = _problem(_raw(client, "POST", "/v1/plan", json=request))
    assert (problem["status"], problem["code"], problem["field"]) == (422, "VALIDATION_ERROR",
                                                                       field), problem
    assert "number" in problem["detail"]
    assert _raw(client, "POST", "/v1/plan", json={
        "map_id": walled_id, "start": {"x": 0, "y": 0}, "goal": {"x": 2, "y": 1},
        "options": {"robot_radius": 0, "weight": 2}}).status_code == 200  # integers are numbers


def test_navigate_numbers_must_be_json_numbers() -> None:
    """The navigate body's numbers too (validated by the same wire types; the route itself needs
    a control plane, so the model is checked here)."""
    from pydantic import ValidationError

    from schemas.robot import NavigateRequest

    base = {"map_id": "m", "goal": {"x": 1, "y": 1}}
    assert NavigateRequest.model_validate_json(json.dumps(base)).goal.x == 1.0
    for patch, loc in (({"controller": {"max_speed": "1"}}, ("controller", "max_speed")),
                       ({"controller": {"v_samples": True}}, ("controller", "v_samples")),
                       ({"goal": {"x": "1", "y": 1}}, ("goal", "x"))):
        with pytest.raises(ValidationError) as exc:
            NavigateRequest.model_validate_json(json.dumps({**base, **patch}))
        assert exc.value.errors()[0]["loc"] == loc


@pytest.mark.anyio
async def test_a_direct_route_answers_before_fastapis_router_with_the_apps_handlers() -> None:
    """``DirectRoute`` serves its route's method itself (FastAPI's router, which sets
    ``scope["router"]``, never sees the request), turns the endpoint's errors into the app's
    answers, labels the scope with the route, and leaves other methods to the router (405)."""
    from fastapi import HTTPException
    from fastapi.routing import APIRoute

    from service.api.direct import DirectRoute

    router = APIRouter()

    @router.post("/x")
    async def endpoint(request: Request) -> Response:
        if request.query_params.get("fail"):
            raise HTTPException(418, "teapot")
        seen = (request.scope["route"].path, "router" in request.scope)
        return Response(json.dumps(seen), media_type="application/json")

    app = FastAPI()
    app.include_router(router)
    route = next(r for r in router.routes if isinstance(r, APIRoute))
    app.add_middleware(DirectRoute, route=route, handlers=app.exception_handlers)
    async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app),
                                 base_url="http://t") as http:
        assert (await http.post("/x")).json() == ["/x", False]
        failed = await http.post("/x?fail=1")
        assert (failed.status_code, failed.json()) == (418, {"detail": "teapot"})
        assert (await http.put("/x")).status_code == 405


def test_a_direct_route_refuses_an_endpoint_with_fastapi_parameters() -> None:
    """A dependency (a scope check, say) or a parameter FastAPI would solve is not silently
    skipped: the direct route refuses the endpoint when the app's middleware stack is built."""
    from fastapi import Depends
    from fastapi.routing import APIRoute

    from service.api.direct import DirectRoute

    router = APIRouter()

    @router.post("/x", dependencies=[Depends(lambda: None)])
    async def endpoint() -> None:
        return None

    route = next(r for r in router.routes if isinstance(r, APIRoute))
    with pytest.raises(TypeError, match="takes the Request alone"):
        DirectRoute(FastAPI(), route, {})


def test_fastapi_telemetry_is_off_unless_its_variable_asks(monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    """FastAPI's OpenTelemetry checks cost every request; the service runs them only when
    ``FASTAPI_OTEL_AUTO_CONFIGURE=true`` asks for OpenTelemetry."""
    from service.api.app import OTEL_AUTO, fastapi_telemetry

    monkeypatch.delenv(OTEL_AUTO, raising=False)
    assert fastapi_telemetry() == {"tracing": False, "metrics": False, "logs": False}
    assert create_app(Settings(store="memory"))._native_telemetry.enabled() is False
    monkeypatch.setenv(OTEL_AUTO, "True")
    assert fastapi_telemetry() == {}


def test_the_runtime_keeps_one_planner_per_planner_and_options() -> None:
    """The same (planner, options) gets the same checked GridPlanner; a value of another type
    (``1`` for ``True``) or another planner is another entry; bad options raise every time."""
    from service.api.metrics import Metrics
    from service.api.runtime import PLANNERS_KEPT, PlanningRuntime
    from service.core import InvalidOptions
    from service.store import MemoryMapStore

    runtime = PlanningRuntime(Settings(store="memory"), MemoryMapStore(), Metrics())
    first = runtime.planner("jps", {"weight": 1.0, "floyd": True})
    assert runtime.planner("jps", {"weight": 1.0, "floyd": True}) is first
    assert runtime.planner("jps", {"weight": 1.0, "floyd": 1}) is not first
    assert runtime.planner("astar", {"weight": 1.0, "floyd": True}).name == "astar"
    for _ in range(2):
        with pytest.raises(InvalidOptions):
            runtime.planner("jps", {"weight": 0.5})
    for k in range(PLANNERS_KEPT + 1):  # bounded: the oldest are dropped
        runtime.planner("jps", {"weight": 1.0 + k})
    assert len(runtime._planners) <= PLANNERS_KEPT
