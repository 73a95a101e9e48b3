"""The floor of the framework for ``bench http``: a bare FastAPI app served by uvicorn with the
settings ``fusionnav serve`` uses (no middleware of its own, no store, no planner), run as
``python -m bench.bare_app PORT``. That includes FastAPI's telemetry setting (off unless
``FASTAPI_OTEL_AUTO_CONFIGURE`` is ``true``, :func:`service.api.app.fastapi_telemetry`: on, it
costs every request about 20 us) and the HTTP protocol: the service's h11 protocol
with its request timeout (:mod:`service.api.connections`) and its connection and header limits,
not uvicorn's default (httptools, cheaper per request), so the two differ only by the app.

``POST /v1/plan`` parses the JSON body and answers a small JSON object; ``GET /healthz`` answers
``{"status": "ok"}``: the same request and answer sizes as the service's, without the work.
"""

from __future__ import annotations

import sys

import uvicorn
from fastapi import FastAPI, Request

from service.api.app import fastapi_telemetry
from service.api.connections import request_timeout_protocol
from service.api.logs import log_config
from service.cli.serve import SHUTDOWN_GRACE
from service.settings import Settings

app = FastAPI(telemetry=fastapi_telemetry())


@app.post("/v1/plan")
async def plan(request: Request) -> dict[str, object]:
    body = await request.json()
    return {"start": body.get("start"), "goal": body.get("goal"), "waypoints": []}


@app.get("/healthz")
async def healthz() -> dict[str, str]:
    return {"status": "ok"}


def main(port: int) -> None:
    """Serve on loopback with ``fusionnav serve``'s uvicorn options (log level warning)."""
    settings = Settings()
    uvicorn.run(app, host="127.0.0.1", port=port, log_level="warning",
                log_config=log_config("warning"), proxy_headers=False, server_header=False,
                timeout_graceful_shutdown=SHUTDOWN_GRACE,
                http=request_timeout_protocol(settings.http_request_timeout),
                limit_concurrency=settings.http_limit_concurrency,
                timeout_keep_alive=settings.http_keep_alive_timeout,  # type: ignore[arg-type]
                h11_max_incomplete_event_size=settings.http_max_header_bytes)


if __name__ == "__main__":
    main(int(sys.argv[1]))
