"""The FastAPI app factory of the planning service."""

from __future__ import annotations

import contextlib
import os
from collections.abc import AsyncIterator, Callable, Sequence
from contextlib import AbstractAsyncContextManager
from typing import Any

from fastapi import APIRouter, FastAPI
from fastapi.routing import APIRoute
from fastapi.telemetry import TelemetryConfig

from schemas import PlanRequest
from service.settings import Settings
from service.store import MapStore, MemoryMapStore, SqliteMapStore

from .auth import AuthMiddleware, authenticator_for
from .body import add_body_schemas
from .direct import DirectRoute
from .docs import install_docs
from .errors import install_error_handlers, problem_openapi
from .limits import AdmissionMiddleware, BodyLimitMiddleware
from .metrics import Metrics, MetricsMiddleware
from .openapi_text import markdown_descriptions
from .routes import defaults, health, maps, plan, schemas, viewer
from .runtime import PlanningRuntime

LifespanHook = Callable[[FastAPI], AbstractAsyncContextManager[object]]
"""Extra startup/shutdown work: entered after the runtime started (``app.state.runtime`` is
there), exited before it stops, in reverse order."""


def make_store(settings: Settings) -> MapStore:
    """The store ``settings.store`` names (SQLite under ``settings.data_dir`` by default,
    PostgreSQL at ``settings.database_url``)."""
    if settings.store == "memory":
        return MemoryMapStore()
    if settings.store == "postgres":
        from service.store.postgres import PostgresMapStore

        assert settings.database_url is not None  # the settings check it
        return PostgresMapStore(settings.database_url, pool_size=settings.database_pool_size)
    return SqliteMapStore(settings.store_path)


OTEL_AUTO = "FASTAPI_OTEL_AUTO_CONFIGURE"
"""FastAPI's variable asking it to configure OpenTelemetry (``true``): then its telemetry is on."""


def fastapi_telemetry() -> TelemetryConfig:
    """FastAPI's OpenTelemetry spans, metrics and logs: off, unless ``FASTAPI_OTEL_AUTO_CONFIGURE``
    is ``true``. The service's metrics are its own (``/metrics``, :mod:`.metrics`); on,
    FastAPI asks the three OpenTelemetry providers per request whether one is configured (each
    a read of the environment), about 20 us of a request's event-loop time, which exports
    nothing unless an OpenTelemetry SDK is set up."""
    if os.getenv(OTEL_AUTO, "").lower() == "true":
        return {}
    return {"tracing": False, "metrics": False, "logs": False}


def in_order(doc: dict[str, Any], routers: Sequence[APIRouter]) -> dict[str, Any]:
    """``doc`` with its paths in the order of the routes of ``routers`` (others after)."""
    order = {path: i for i, path in enumerate(dict.fromkeys(
        getattr(route, "path", "") for router in routers for route in router.routes))}
    doc["paths"] = dict(sorted(doc.get("paths", {}).items(),
                               key=lambda item: order.get(item[0], len(order))))
    return doc


def _route(router: APIRouter, path: str) -> APIRoute:
    """The route of ``path`` in ``router`` (the object FastAPI's router matches)."""
    return next(r for r in router.routes if isinstance(r, APIRoute) and r.path == path)


def create_app(settings: Settings | None = None, *, store: MapStore | None = None,
               extra_routers: Sequence[APIRouter] = (),
               lifespan_hooks: Sequence[LifespanHook] = ()) -> FastAPI:
    """Build the service. ``store`` replaces the one the settings name; ``extra_routers`` are
    mounted next to ``/v1/maps`` and ``/v1/plan`` (their errors use the same problem bodies).
    Raises :class:`~service.api.auth.AuthConfigError` when the settings forbid starting
    (protected mode: a non-loopback ``host`` without API tokens)."""
    settings = settings or Settings()
    auth = authenticator_for(settings)
    metrics = Metrics()
    runtime = PlanningRuntime(settings, store or make_store(settings), metrics)

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        await runtime.start()
        try:
            async with contextlib.AsyncExitStack() as hooks:
                for hook in lifespan_hooks:
                    await hooks.enter_async_context(hook(app))
                yield
        finally:
            await runtime.stop()

    app = FastAPI(
        title="fusionnav planning service",
        version="0.1.0",
        summary="Improved A* path planning over HTTP",
        description="Upload occupancy grids, then plan collision-free paths on them. SI units, "
                    "REP-103 frames, nav_msgs/OccupancyGrid semantics. Every error is an "
                    "application/problem+json body with a stable `code`.",
        lifespan=lifespan,
        docs_url=None, redoc_url=None,  # self-hosted below (install_docs)
        telemetry=fastapi_telemetry(),
    )
    app.state.runtime = runtime
    app.state.auth = auth
    install_error_handlers(app)
    documented = (health.router, maps.router, plan.router, defaults.router, schemas.router,
                  *extra_routers)
    # routes are matched in order, router by router: the hot POST /v1/plan right after the
    # probes (each router passed costs a route a few percent of a cheap request's time); the
    # OpenAPI document keeps the documented order
    served = (health.router, plan.router, *(r for r in documented
                                           if r not in (health.router, plan.router)))
    for router in served:
        app.include_router(router)
    install_docs(app)
    viewer.install_page(app)
    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            doc = add_body_schemas(in_order(FastAPI.openapi(app), documented), PlanRequest)
            doc = schemas.add_message_schemas(doc)
            doc = defaults.add_defaults(doc, settings)
            app.openapi_schema = problem_openapi(markdown_descriptions(doc))
        return app.openapi_schema

    # FastAPI's documented way to extend the OpenAPI document: replace the method
    app.openapi = openapi  # type: ignore[method-assign]
    # innermost: the hot plan route answered before FastAPI's routing (direct.py)
    app.add_middleware(DirectRoute, route=_route(plan.router, "/v1/plan"),
                       handlers=app.exception_handlers)
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_body_bytes)
    # shed before reading the body
    app.add_middleware(AdmissionMiddleware, slots=runtime.plans, path="/v1/plan",
                       busy=f"the planner is busy: {settings.workers} plan(s) running and "
                            f"{settings.plan_queue} waiting")
    app.add_middleware(AdmissionMiddleware, slots=runtime.uploads, path="/v1/maps",
                       busy=f"{settings.max_concurrent_uploads} map upload(s) are being read "
                            "and decoded (FUSIONNAV_MAX_CONCURRENT_UPLOADS)")
    app.add_middleware(AuthMiddleware, auth=auth)  # outside the body limit: 401 before reading
    app.add_middleware(MetricsMiddleware, metrics=metrics)
    return app
