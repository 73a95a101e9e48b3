"""A hot route served before FastAPI's routing (``POST /v1/plan``).

Between the app's middleware and a route's endpoint FastAPI passes every request through its
exception middleware, its exit-stack middleware, the router (each route's path tried in turn)
and the route's request handler (dependencies solved, even none, the endpoint run in its
context); together about as much event-loop CPU as a small map's plan. :class:`DirectRoute`,
the app's innermost middleware, runs a route whose endpoint takes the ``Request`` alone and
answers a ``Response`` straight from there, with the app's own exception handlers, picked as
Starlette's exception middleware picks them (every answer the same, errors included, and the
route stays in the OpenAPI document and in FastAPI's router, which serves its other methods
as before: 405).

Measured (h13-http, load 22-28 on 2 cores): the den312d stored-map plan's server CPU per answer
0.91x the tree before (paired: both servers on core 0, ``hey`` on core 1, 12 alternating
rounds of 250 on one connection; ``GET /healthz``, which this does not touch, 0.96x: the
noise); in process 0.82-0.88 ms per request against 0.95-1.09 ms.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable, Mapping
from typing import Any

from fastapi.routing import APIRoute
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import Response
from starlette.types import ASGIApp, Receive, Scope, Send


class DirectRoute:
    """Serves ``route`` (``POST`` or the methods it declares, its exact path) without FastAPI's
    routing; ``handlers`` are the app's exception handlers (``app.exception_handlers``, read
    when the middleware stack is built: all installed by then). The 500 handler is left to
    FastAPI's outermost error middleware, as for any route. ``scope["route"]`` is set as the
    router sets it (the metrics label requests by it)."""

    def __init__(self, app: ASGIApp, route: APIRoute,
                 handlers: Mapping[Any, Callable[..., Any]]) -> None:
        dependant = route.dependant
        if dependant.dependencies or dependant.body_params or dependant.query_params \
                or dependant.header_params or dependant.path_params or dependant.cookie_params:
            raise TypeError(f"{route.path}: a direct route's endpoint takes the Request alone "
                            "(FastAPI's dependencies and parameters would be skipped)")
        self.app = app
        self.route = route
        self.path = route.path
        self.methods = frozenset(route.methods or ())
        self.endpoint: Callable[[Request], Awaitable[Response]] = route.endpoint
        self._status_handlers = {k: v for k, v in handlers.items()
                                 if isinstance(k, int) and k != 500}
        self._error_handlers = {k: v for k, v in handlers.items()
                                if isinstance(k, type) and k is not Exception}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if (scope["type"] != "http" or scope["path"] != self.path
                or scope["method"] not in self.methods):
            await self.app(scope, receive, send)
            return
        scope["route"] = self.route
        scope["endpoint"] = self.endpoint
        scope["path_params"] = {}
        request = Request(scope, receive, send)
        try:
            response = await self.endpoint(request)
        except Exception as exc:
            handler = self._handler(exc)
            if handler is None:
                raise
            response = await handler(request, exc)
            exc.__traceback__ = None  # as Starlette: a reused exception keeps no traceback
        await response(scope, receive, send)

    def _handler(self, exc: Exception) -> Callable[..., Any] | None:
        """The app's handler of ``exc`` as Starlette's exception middleware picks it: an
        ``HTTPException``'s status first, then the nearest class of its MRO."""
        if isinstance(exc, HTTPException) and exc.status_code in self._status_handlers:
            return self._status_handlers[exc.status_code]
        return next((self._error_handlers[c] for c in type(exc).__mro__
                     if c in self._error_handlers), None)
