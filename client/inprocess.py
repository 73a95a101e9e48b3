"""A synchronous httpx transport running an ASGI app in-process (tests, embedding).

httpx's own ``ASGITransport`` is async only; this one runs the app, with its lifespan, on an
event loop in a private thread (an anyio blocking portal), so ``PlannerClient`` can talk to
``create_app()`` without a server.
"""

from __future__ import annotations

import httpx
from anyio.from_thread import start_blocking_portal
from starlette.applications import Starlette


class InProcessTransport(httpx.BaseTransport):
    """Serves requests with ``app``; its lifespan starts here and ends at :meth:`close`."""

    def __init__(self, app: Starlette) -> None:
        self._portal_cm = start_blocking_portal()
        self._portal = self._portal_cm.__enter__()
        self._asgi = httpx.ASGITransport(app)
        self._lifespan = self._portal.wrap_async_context_manager(
            app.router.lifespan_context(app))
        try:
            self._lifespan.__enter__()
        except BaseException:
            self._portal_cm.__exit__(None, None, None)
            raise
        self._closed = False

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        content = request.read()

        async def serve() -> tuple[int, httpx.Headers, bytes]:
            inner = httpx.Request(request.method, request.url, headers=request.headers,
                                  content=content)
            response = await self._asgi.handle_async_request(inner)
            return response.status_code, response.headers, await response.aread()

        status, headers, body = self._portal.call(serve)
        return httpx.Response(status, headers=headers, content=body, request=request)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._lifespan.__exit__(None, None, None)
        finally:
            self._portal_cm.__exit__(None, None, None)
