"""Request limits: body size (``413 PAYLOAD_TOO_LARGE``) and planning load shedding (``429
TOO_MANY_REQUESTS``), as problem bodies."""

from __future__ import annotations

from starlette.datastructures import Headers
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from schemas import ErrorCode

from .errors import problem_response
from .runtime import PlanningRuntime

_BODY_METHODS = frozenset({"POST", "PUT", "PATCH"})
RETRY_AFTER_S = 1
"""``Retry-After`` of a shed plan [s]: plans take milliseconds, so a second drains the queue."""


class BodyLimitMiddleware:
    """Reads the whole body of POST/PUT/PATCH requests up to ``max_bytes`` before the app runs,
    answering 413 as soon as the ``Content-Length`` or the bytes received exceed it. The app then
    sees the body as one message; later ``receive()`` calls (disconnect) pass through."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def _too_large(self, scope: Scope, receive: Receive, send: Send, size: str) -> None:
        response = problem_response(
            ErrorCode.PAYLOAD_TOO_LARGE,
            f"the request body is {size} bytes, more than the limit of {self.max_bytes}",
            field="body", headers={"Connection": "close"})
        await response(scope, receive, send)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] not in _BODY_METHODS:
            await self.app(scope, receive, send)
            return
        declared = Headers(scope=scope).get("content-length", "")
        if declared.isdigit() and int(declared) > self.max_bytes:
            await self._too_large(scope, receive, send, declared)
            return
        chunks: list[bytes] = []
        total = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return
            chunk = message.get("body", b"")
            total += len(chunk)
            if total > self.max_bytes:
                await self._too_large(scope, receive, send, f"at least {total}")
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = chunks[0] if len(chunks) == 1 else b"".join(chunks)
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if replayed:
                return await receive()
            replayed = True
            return {"type": "http.request", "body": body, "more_body": False}

        await self.app(scope, replay, send)


class PlanAdmissionMiddleware:
    """Load shedding of ``POST /v1/plan``: a request takes one of ``workers + plan_queue``
    planning slots (:meth:`PlanningRuntime.admit`) for its whole life, or is answered
    ``429 TOO_MANY_REQUESTS`` with ``Retry-After`` at once, before its body is read or parsed,
    so shedding costs the service almost nothing. Other routes are not bounded here."""

    def __init__(self, app: ASGIApp, runtime: PlanningRuntime, path: str = "/v1/plan") -> None:
        self.app = app
        self.runtime = runtime
        self.path = path

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] != "POST" or scope["path"] != self.path:
            await self.app(scope, receive, send)
            return
        if not self.runtime.admit():
            settings = self.runtime.settings
            response = problem_response(
                ErrorCode.TOO_MANY_REQUESTS,
                f"the planner is busy: {settings.workers} plan(s) running and "
                f"{settings.plan_queue} waiting; retry after {RETRY_AFTER_S} s",
                headers={"Retry-After": str(RETRY_AFTER_S)})
            await response(scope, receive, send)
            return
        try:
            await self.app(scope, receive, send)
        finally:
            self.runtime.release()
