"""The typed clients: the async client against the app, answers that are not problem bodies,
and the requests the sync client builds."""

from __future__ import annotations

import json
from collections.abc import Callable

import anyio
import httpx
import numpy as np
import pytest

from client.errors import PlanRejected
from client.http import AsyncPlannerClient, PlannerClient
from schemas import PlanOptions
from service.api import create_app
from service.core import GridMap
from service.settings import Settings
from tests.apikit import walled_grid

PLAN_ANSWER = {
    "planner": "astar", "map_id": "m1", "path": [{"x": 0.5, "y": 0.5}, {"x": 1.5, "y": 0.5}],
    "key_points": [{"x": 0.5, "y": 0.5}, {"x": 1.5, "y": 0.5}],
    "smoothed": [{"x": 0.5, "y": 0.5}, {"x": 1.5, "y": 0.5}], "raw_length": 1.0, "length": 1.0,
    "smoothed_length": 1.0, "min_clearance": 0.5,
    "stats": {k: {"length": 1.0, "turns": 0, "turning_angle": 0.0, "min_clearance": 0.5}
              for k in ("path", "key_points", "smoothed")},
    "expanded": 2, "fallback": False, "planning_time_ms": 0.1, "search_time_ms": 0.05,
    "postprocess_time_ms": 0.05,
}


@pytest.mark.anyio
async def test_async_client_against_the_app() -> None:
    app = create_app(Settings(store="memory"))
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app)
        async with AsyncPlannerClient("http://t", transport=transport) as client:
            assert (await client.health()).status == "ok"
            while not (await client.ready()).ready:
                await anyio.sleep(0.02)
            info = await client.upload_map(walled_grid(), name="w")
            assert [m.id for m in await client.list_maps()] == [info.id]
            assert (await client.get_map(info.id)).name == "w"
            assert (await client.map_png(info.id)).startswith(b"\x89PNG")
            plan = await client.plan((0.05, 0.05), (2.55, 1.55), map_id=info.id,
                                     options=PlanOptions(direction_mode=8))
            assert plan.path[-1].x == pytest.approx(2.55)
            with pytest.raises(PlanRejected) as exc:
                await client.plan((0.05, 0.05), (1.05, 1.05), map_id=info.id)
            assert (exc.value.code, exc.value.field) == ("GOAL_OCCUPIED", "goal")
            assert "fusionnav_plans_total" in await client.metrics()
            await client.delete_map(info.id)
            with pytest.raises(PlanRejected) as exc:
                await client.get_map(info.id)
            assert exc.value.code == "MAP_NOT_FOUND"


def _mock(handler: Callable[[httpx.Request], httpx.Response]) -> PlannerClient:
    return PlannerClient("http://mock", transport=httpx.MockTransport(handler))


def test_answers_that_are_not_problems_still_raise_plan_rejected() -> None:
    client = _mock(lambda r: httpx.Response(502, text="<html>bad gateway</html>",
                                            headers={"content-type": "text/html"}))
    with pytest.raises(PlanRejected) as exc:
        client.health()
    assert (exc.value.code, exc.value.status, exc.value.problem) == ("HTTP_502", 502, None)
    assert "bad gateway" in exc.value.detail
    weird = _mock(lambda r: httpx.Response(400, json={"error": "nope"}))
    with pytest.raises(PlanRejected) as exc:
        weird.list_maps()
    assert exc.value.code == "HTTP_400"


def test_not_ready_is_an_answer_not_an_error() -> None:
    client = _mock(lambda r: httpx.Response(503, json={"ready": False, "store_open": True,
                                                       "planner_warm": False}))
    ready = client.ready()
    assert not ready.ready and not ready.planner_warm


def test_plan_request_body_merges_options_and_keywords() -> None:
    seen: list[dict] = []

    def answer(request: httpx.Request) -> httpx.Response:
        seen.append(json.loads(request.content))
        return httpx.Response(200, json=PLAN_ANSWER)

    client = _mock(answer)
    result = client.plan((0.5, 0.5), {"x": 1.5, "y": 0.5}, map_id="m1", planner="astar",
                         options=PlanOptions(robot_radius=0.2), floyd=False)
    assert result.raw_length == 1.0 and result.stats.path.turns == 0
    client.plan((0.5, 0.5), (1.5, 0.5), map_id="m1", options={"direction_mode": 3})
    client.plan((0.5, 0.5), (1.5, 0.5), map=GridMap(np.zeros((2, 3), dtype=np.int8), 0.5))
    first, second, third = seen
    assert first == {"start": {"x": 0.5, "y": 0.5}, "goal": {"x": 1.5, "y": 0.5},
                     "planner": "astar", "map_id": "m1",
                     "options": {"robot_radius": 0.2, "floyd": False}}
    assert second["options"] == {"direction_mode": 3} and second["planner"] == "jps"
    assert "options" not in third and third["map"]["data_base64"] == "AAAAAAAA"
    assert (third["map"]["width"], third["map"]["height"], third["map"]["resolution"]) == (
        3, 2, 0.5)


def test_grids_upload_as_compact_binary_and_a_ready_http_client_is_used() -> None:
    seen: list[httpx.Request] = []

    def answer(request: httpx.Request) -> httpx.Response:
        seen.append(request)
        return httpx.Response(201, json={
            "id": "abc", "width": 3, "height": 2, "resolution": 0.5,
            "origin": {"x": 1.0, "y": 2.0, "yaw": 0.0}, "created_at": "2026-01-01T00:00:00Z",
            "stored_bytes": 6})

    http = httpx.Client(base_url="http://mock", transport=httpx.MockTransport(answer))
    client = PlannerClient(http=http)
    data = np.array([[0, 100, -1], [0, 0, 50]], dtype=np.int8)
    info = client.upload_map(GridMap(data, 0.5, (1.0, 2.0, 0.0)), name="tiny")
    assert info.id == "abc"
    (request,) = seen
    assert request.headers["content-type"] == "application/octet-stream"
    assert request.content == data.tobytes()
    assert dict(request.url.params) == {"width": "3", "height": "2", "resolution": "0.5",
                                        "origin_x": "1.0", "origin_y": "2.0", "name": "tiny"}
    client.close()
    assert not http.is_closed  # the caller's client stays the caller's
    with pytest.raises(TypeError, match="cannot upload"):
        client.upload_map(42)  # type: ignore[arg-type]
