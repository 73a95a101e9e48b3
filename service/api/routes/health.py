"""``GET /healthz``, ``GET /readyz`` and ``GET /metrics``."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from schemas import Health, Readiness, ZenohReadiness

from ..auth import require
from ..deps import Runtime
from ..metrics import CONTENT_TYPE
from ..responses import model_response

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, summary="The process is alive")
async def healthz() -> Response:
    return model_response(Health())


def readiness(store_open: bool, planner_warm: bool, zenoh: ZenohReadiness | None) -> Readiness:
    """The parts' states -> :class:`Readiness`: ready when every part is, with one reason per
    part that is not."""
    reasons = [reason for ok, reason in (
        (store_open, "the map store is not open"),
        (planner_warm, "the planner kernels are still warming up (compiling or loading numba's "
                       "cache)"),
        (zenoh is None or zenoh.open,
         f"robot control is down: {zenoh.error if zenoh is not None else ''}"),
    ) if not ok]
    return Readiness(ready=not reasons, store_open=store_open, planner_warm=planner_warm,
                     zenoh=zenoh, reasons=reasons)


@router.get("/readyz", response_model=Readiness,
            summary="Store open, planner warm and, with robot control, Zenoh open",
            responses={503: {"model": Readiness,
                             "description": "not ready: reasons says which part and why"}})
async def readyz(request: Request, runtime: Runtime) -> Response:
    """200 when every part the service runs is ready, else 503; the body says which parts are
    ready (the Zenoh session with its endpoints, when the service has robot control) and, in
    reasons, why the others are not."""
    body = readiness(runtime.store.is_open, runtime.planner_warm,
                     getattr(request.app.state, "zenoh_readiness", None))
    return model_response(body, 200 if body.ready else 503)


@router.get("/metrics", summary="Prometheus metrics (text format 0.0.4)",
            response_class=Response,
            responses={200: {"content": {CONTENT_TYPE: {"schema": {"type": "string"}}},
                             "description": "request counts and latencies, plans by outcome"}},
            dependencies=[require("metrics")])
async def metrics(runtime: Runtime) -> Response:
    return Response(runtime.metrics.render(), media_type=CONTENT_TYPE)
