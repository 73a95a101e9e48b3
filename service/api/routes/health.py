"""``GET /healthz``, ``GET /readyz`` and ``GET /metrics``."""

from __future__ import annotations

from fastapi import APIRouter, Response

from schemas import Health, Readiness

from ..auth import require
from ..deps import Runtime
from ..metrics import CONTENT_TYPE
from ..responses import model_response

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, summary="The process is alive")
async def healthz() -> Response:
    return model_response(Health())


@router.get("/readyz", response_model=Readiness, summary="Store open and planner warm",
            responses={503: {"model": Readiness, "description": "not ready yet"}})
async def readyz(runtime: Runtime) -> Response:
    body = Readiness(ready=runtime.ready, store_open=runtime.store.is_open,
                     planner_warm=runtime.planner_warm)
    return model_response(body, 200 if body.ready else 503)


@router.get("/metrics", summary="Prometheus metrics (text format 0.0.4)",
            response_class=Response,
            responses={200: {"content": {CONTENT_TYPE: {"schema": {"type": "string"}}},
                             "description": "request counts and latencies, plans by outcome"}},
            dependencies=[require("metrics")])
async def metrics(runtime: Runtime) -> Response:
    return Response(runtime.metrics.render(), media_type=CONTENT_TYPE)
