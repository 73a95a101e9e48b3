"""``POST /v1/plan`` reads its body with :func:`service.api.body.json_body` (pydantic from the
bytes) instead of a FastAPI model parameter: the same answers to bad bodies as a model parameter
gives, the same OpenAPI document, and the paths listed in their documented order although the
plan router is matched right after the probes."""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import pytest
from fastapi import APIRouter, FastAPI

from client.http import PlannerClient
from client.inprocess import InProcessTransport
from schemas import PlanRequest
from service.api.app import create_app
from service.api.errors import install_error_handlers
from service.api.openapi_text import markdown_descriptions
from service.settings import Settings
from tests.apikit import app_client

BAD_BODIES = {
    "empty": (b"", {"content-type": "application/json"}),
    "not JSON": (b'{"map_id": "x", ', {"content-type": "application/json"}),
    "not UTF-8": (b'{"map_id": "\xff"}', {"content-type": "application/json"}),
    "nested too deep": (b"[" * 3000 + b"]" * 3000, {"content-type": "application/json"}),
    "a list": (b"[1, 2]", {"content-type": "application/json"}),
    "missing fields": (b'{"map_id": "x"}', {"content-type": "application/json"}),
    "wrong types": (b'{"map_id": 3, "start": {"x": "a", "y": 0}, "goal": [1]}',
                    {"content-type": "application/json"}),
    "a form": (b"map_id=x", {"content-type": "application/x-www-form-urlencoded"}),
    "no content-type": (b'{"map_id": "x"}', {}),
    "+json": (b'{"start": {"x": 1}}', {"content-type": "application/problem+json"}),
}


@pytest.fixture(scope="module")
def reference() -> Iterator[httpx.Client]:
    """A FastAPI route reading the same model as a parameter, with the service's handlers."""
    app = FastAPI()
    install_error_handlers(app)

    @app.post("/v1/plan")
    async def plan(req: PlanRequest) -> dict[str, str]:
        return {"map_id": str(req.map_id)}

    transport = InProcessTransport(app)
    with httpx.Client(transport=transport, base_url="http://ref.test") as client:
        yield client
    transport.close()


@pytest.fixture(scope="module")
def service() -> Iterator[PlannerClient]:
    with app_client() as client:
        yield client


@pytest.mark.parametrize("case", sorted(BAD_BODIES))
def test_a_bad_body_gets_the_answer_of_a_model_parameter(
        case: str, reference: httpx.Client, service: PlannerClient) -> None:
    content, headers = BAD_BODIES[case]
    want = reference.post("/v1/plan", content=content, headers=headers)
    got = service._http.post("/v1/plan", content=content, headers=headers)
    assert want.status_code in (400, 415, 422)
    assert (got.status_code, got.headers["content-type"], got.json()) == (
        want.status_code, want.headers["content-type"], want.json())


def test_a_valid_body_is_planned(service: PlannerClient) -> None:
    got = service._http.post("/v1/plan", json={
        "map": {"width": 3, "height": 1, "resolution": 1.0, "data": [0, 0, 0]},
        "start": {"x": 0.5, "y": 0.5}, "goal": {"x": 2.5, "y": 0.5},
        "options": {"robot_radius": 0, "safety_margin": 0}})
    assert got.status_code == 200 and len(got.json()["path"]) == 3


def test_the_openapi_document_is_the_one_of_a_model_parameter() -> None:
    """The plan operation and components as FastAPI writes them for ``req: PlanRequest``, and
    the paths in the routers' documented order."""
    app = create_app(Settings(store="memory"))
    doc = app.openapi()
    probe = FastAPI()
    router = APIRouter(prefix="/v1")

    @router.post("/plan")
    async def plan(req: PlanRequest) -> None:
        del req

    probe.include_router(router)
    want = markdown_descriptions(probe.openapi())
    assert doc["paths"]["/v1/plan"]["post"]["requestBody"] == \
        want["paths"]["/v1/plan"]["post"]["requestBody"]
    schemas = doc["components"]["schemas"]
    assert set(want["components"]["schemas"]) - {"HTTPValidationError", "ValidationError"} \
        <= set(schemas)
    for name in ("PlanRequest", "OccupancyGrid", "GridOrigin"):  # used by this body alone
        assert schemas[name] == want["components"]["schemas"][name], name
    paths = list(doc["paths"])
    assert paths[0] == "/healthz"
    assert paths.index("/v1/maps") < paths.index("/v1/plan") < paths.index("/v1/defaults")


@pytest.mark.parametrize("seed", range(6))
def test_the_plan_body_is_written_as_the_dicts_would_be(seed: int) -> None:
    """``plan_response_json`` (polylines written from their arrays) gives the very bytes of
    ``to_json(plan_response_body(...))``, one-point paths and unlimited clearance included."""
    import numpy as np
    from pydantic_core import to_json

    from service import convert
    from service.core import GridMap, plan

    rng = np.random.default_rng(seed)
    data = np.where(rng.random((40, 50)) < 0.1 * (seed % 3), 100, 0).astype(np.int8)
    data[0, 0] = data[-1, -1] = 0
    grid = GridMap(data, 0.05 + 0.1 * seed, (rng.normal(), -rng.random(), 0.0))
    start = grid.cells_to_world(np.array([[0.0, 0.0]]))[0]
    goal = start if seed == 1 else grid.cells_to_world(np.array([[49.0, 39.0]]))[0]
    result = plan(grid, tuple(start), tuple(goal), any_angle=seed % 2 == 0)
    for map_id, planned_for in (("5f3a" * 6, (0.2, 0.05)), (None, None)):
        assert convert.plan_response_json(result, map_id, planned_for) == to_json(
            convert.plan_response_body(result, map_id, planned_for))
