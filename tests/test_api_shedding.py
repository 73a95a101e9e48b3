"""Load shedding of ``POST /v1/plan`` (429 with ``Retry-After``) and the bodies FastAPI cannot
parse (a documented 422, never an undocumented 400)."""

from __future__ import annotations

import asyncio
import contextlib
import threading
from collections.abc import AsyncIterator

import anyio
import httpx
import pytest
from fastapi import FastAPI

from schemas import PROBLEM_MEDIA_TYPE
from service.api import create_app
from service.api.routes.robots import router as robots_router
from service.settings import Settings
from tests.apikit import TEST_LIMITS, walled_grid

UNPARSABLE = [b'{"start": "\xff"}', b"[" * 100_000 + b"]" * 100_000,
              b'{"start": {"x": ' + b"9" * 5000 + b', "y": 0}}']


@contextlib.asynccontextmanager
async def serving(**settings: object) -> AsyncIterator[tuple[FastAPI, httpx.AsyncClient]]:
    """The app (with the robot routes, no Zenoh) running, and an async client on it."""
    app = create_app(Settings(**{"store": "memory", **TEST_LIMITS, **settings}),
                     extra_routers=[robots_router])
    async with app.router.lifespan_context(app):
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app),
                                     base_url="http://t") as http:
            yield app, http


async def ready_plan_body(http: httpx.AsyncClient) -> dict:
    """Once the service is ready: a plan request on a stored walled map."""
    while (await http.get("/readyz")).status_code != 200:
        await anyio.sleep(0.02)
    grid = walled_grid()
    stored = await http.post("/v1/maps", content=grid.data.tobytes(), params={
        "width": grid.width, "height": grid.height, "resolution": grid.resolution},
        headers={"content-type": "application/octet-stream"})
    return {"map_id": stored.json()["id"], "start": {"x": 0.05, "y": 0.05},
            "goal": {"x": 2.55, "y": 1.55}}


@pytest.mark.anyio
async def test_a_full_queue_sheds_plans_with_retry_after() -> None:
    async with serving(workers=1, plan_queue=1, loop_plan_cells=0) as (app, http):
        runtime = app.state.runtime
        body = await ready_plan_body(http)
        gate = threading.Event()
        blocker = asyncio.ensure_future(runtime._in_pool(gate.wait))  # the one worker
        admitted = [asyncio.ensure_future(http.post("/v1/plan", json=body))
                    for _ in range(2)]  # one for the worker, one for the queue of 1
        while runtime.plans.taken < 2:
            await anyio.sleep(0.01)
        shed = await http.post("/v1/plan", json=body)
        assert shed.status_code == 429 and shed.headers["retry-after"] == "1"
        assert shed.headers["content-type"] == PROBLEM_MEDIA_TYPE
        assert shed.json()["code"] == "TOO_MANY_REQUESTS"
        gate.set()
        await blocker
        assert [r.status_code for r in await asyncio.gather(*admitted)] == [200, 200]
        assert runtime.plans.taken == 0
        assert (await http.post("/v1/plan", json=body)).status_code == 200
        metrics = (await http.get("/metrics")).text
        assert "# TYPE fusionnav_plans_shed_total counter" in metrics
        assert "\nfusionnav_plans_shed_total 1\n" in metrics
        doc = (await http.get("/openapi.json")).json()
        assert "429" in doc["paths"]["/v1/plan"]["post"]["responses"]


@pytest.mark.anyio
async def test_plans_beyond_the_default_admission_bound_get_429_before_their_body_is_read() -> None:
    """Default admission: with both workers held (planners blocked on an event) and every slot
    taken by an admitted plan, the next plan is answered 429 with Retry-After while its body has
    not even arrived, and the robot list and the liveness probe answer as they did before."""
    async with serving(loop_plan_cells=0) as (app, http):
        runtime = app.state.runtime
        assert runtime.plans.size == runtime.settings.workers + Settings().plan_queue
        body = await ready_plan_body(http)
        robots = (await http.get("/v1/robots")).status_code  # 503 here: no control plane
        gate = threading.Event()
        blockers = [asyncio.ensure_future(runtime._in_pool(gate.wait))
                    for _ in range(runtime.settings.workers)]
        try:
            admitted = [asyncio.ensure_future(http.post("/v1/plan", json=body))
                        for _ in range(runtime.plans.size)]
            while runtime.plans.taken < runtime.plans.size:
                await anyio.sleep(0.01)
            never = asyncio.Event()

            async def unsent_body() -> AsyncIterator[bytes]:
                await never.wait()
                yield b"{}"

            shed = await http.post("/v1/plan", content=unsent_body(),
                                   headers={"content-type": "application/json"})
            assert shed.status_code == 429 and shed.headers["retry-after"] == "1"
            assert shed.json()["code"] == "TOO_MANY_REQUESTS"
            assert (await http.get("/healthz")).status_code == 200
            assert (await http.get("/v1/robots")).status_code == robots
            assert runtime.plans.shed == 1
        finally:
            gate.set()
        await asyncio.gather(*blockers)
        assert {r.status_code for r in await asyncio.gather(*admitted)} == {200}
        assert runtime.plans.taken == 0


@pytest.mark.anyio
async def test_a_plan_on_a_small_map_is_answered_on_the_event_loop_as_a_worker_answers() -> None:
    """With every planning worker held, a plan on a map of at most ``loop_plan_cells`` cells is
    still answered (on the event loop), with the very body a worker gives (``loop_plan_cells``
    0); a larger map waits for a worker."""
    answers = {}
    for cells in (0, walled_grid().width * walled_grid().height):
        async with serving(loop_plan_cells=cells) as (app, http):
            runtime = app.state.runtime
            body = await ready_plan_body(http)
            gate = threading.Event()
            blockers = [asyncio.ensure_future(runtime._in_pool(gate.wait))
                        for _ in range(runtime.settings.workers)]
            try:
                plan = asyncio.ensure_future(http.post("/v1/plan", json=body))
                await asyncio.wait([plan], timeout=0.5)
                assert plan.done() == (cells > 0)
            finally:
                gate.set()
            await asyncio.gather(*blockers)
            answer = await plan
            assert answer.status_code == 200
            answers[cells] = {k: v for k, v in answer.json().items() if not k.endswith("_time_ms")}
    assert answers[0] == answers[cells]


@pytest.mark.anyio
async def test_uploads_beyond_the_concurrency_bound_are_shed_before_their_body_is_read() -> None:
    """With ``max_concurrent_uploads=1``, an upload whose body is still arriving holds the one
    slot: a second one is answered 429 with Retry-After at once (its body unread), the first
    then completes and the slot is free again."""
    async with serving(max_concurrent_uploads=1) as (app, http):
        uploads = app.state.runtime.uploads
        grid = walled_grid()
        cells = grid.data.tobytes()
        params = {"width": grid.width, "height": grid.height, "resolution": grid.resolution}
        headers = {"content-type": "application/octet-stream"}
        more = asyncio.Event()

        async def slow_body() -> AsyncIterator[bytes]:
            yield cells[:100]
            await more.wait()
            yield cells[100:]

        first = asyncio.ensure_future(http.post("/v1/maps", content=slow_body(), params=params,
                                                headers=headers))
        while uploads.taken < 1:
            await anyio.sleep(0.01)
        shed = await http.post("/v1/maps", content=cells, params=params, headers=headers)
        assert shed.status_code == 429 and shed.headers["retry-after"] == "1"
        assert shed.json()["code"] == "TOO_MANY_REQUESTS"
        more.set()
        assert (await first).status_code == 201
        assert uploads.taken == 0
        again = await http.post("/v1/maps", content=cells, params=params, headers=headers)
        assert again.status_code == 201
        assert "\nfusionnav_uploads_shed_total 1\n" in (await http.get("/metrics")).text
        doc = (await http.get("/openapi.json")).json()
        assert "429" in doc["paths"]["/v1/maps"]["post"]["responses"]


def assert_body_rejected(response: httpx.Response, detail: str) -> None:
    """``response`` is a 422 validation error of the body, its detail saying ``detail``."""
    assert response.status_code == 422, response.text
    problem = response.json()
    assert (problem["code"], problem["field"]) == ("VALIDATION_ERROR", "body")
    assert detail in problem["detail"]


@pytest.mark.anyio
@pytest.mark.parametrize("path", ["/v1/plan", "/v1/robots/r1/navigate"])
async def test_unparsable_json_bodies_are_documented_validation_errors(path: str) -> None:
    async with serving(max_body_bytes=1 << 20) as (_, http):
        documented = (await http.get("/openapi.json")).json()["paths"]
        operation = documented[path.replace("r1", "{robot_id}")]["post"]
        for content in UNPARSABLE:
            response = await http.post(path, content=content,
                                       headers={"content-type": "application/json"})
            assert_body_rejected(response, "cannot be parsed")
            assert "422" in operation["responses"]


@pytest.mark.anyio
async def test_too_many_form_parts_are_a_validation_error() -> None:
    async with serving() as (_, http):
        response = await http.post("/v1/maps", files={"file": ("m.map", b"type octile\n")},
                                   data={"format": "map", "colour": "red"})
        assert_body_rejected(response, "Too many fields")


@pytest.mark.anyio
async def test_method_not_allowed_lists_every_method_of_the_path() -> None:
    async with serving() as (_, http):
        for path, allowed in (("/v1/maps", "GET, POST"), ("/v1/maps/m1", "DELETE, GET"),
                              ("/v1/maps/m1.png", "GET"),
                              ("/v1/plan", "POST")):
            response = await http.request("OPTIONS", path)
            assert response.status_code == 405
            assert response.headers["allow"] == allowed
