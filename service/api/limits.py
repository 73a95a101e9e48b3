"""Request limits: body size (``413 PAYLOAD_TOO_LARGE``) and load shedding of plans and map
uploads (``429 TOO_MANY_REQUESTS``), as problem bodies."""

from __future__ import annotations

import asyncio

from starlette.datastructures import Headers
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from schemas import ErrorCode

from .errors import problem_response
from .runtime import Slots

_BODY_METHODS = frozenset({"POST", "PUT", "PATCH"})
RETRY_AFTER_S = 1
"""``Retry-After`` of a shed request [s]: plans take milliseconds and uploads well under a
second, so a second drains the queue."""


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


class AdmissionMiddleware:
    """Load shedding of ``POST path``: a request takes one of ``slots`` for its whole life
    (body, parsing, work, answer), or is answered ``429 TOO_MANY_REQUESTS`` with ``Retry-After``
    at once, before its body is read or parsed, so shedding costs the service almost nothing.
    ``busy`` says why (the detail of the 429). Other routes are not bounded here."""

    def __init__(self, app: ASGIApp, slots: Slots, path: str, busy: str) -> None:
        self.app = app
        self.slots = slots
        self.path = path
        self._shed = problem_response(
            ErrorCode.TOO_MANY_REQUESTS, f"{busy}; retry after {RETRY_AFTER_S} s",
            headers={"Retry-After": str(RETRY_AFTER_S)})
        """The one 429 every shed request gets (built once: a response is sent as often as
        called), so a shed costs the event loop no JSON encoding."""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] != "POST" or scope["path"] != self.path:
            await self.app(scope, receive, send)
            return
        if not self.slots.take():
            await self._shed(scope, receive, send)
            return
        try:
            # one turn of the event loop first, so the requests that arrived together all pass
            # admission before any goes on: a plan on the loop (a small map) is answered within
            # its first step, and without the turn the slots would never fill nor the excess
            # be shed, however many wait in the loop
            await asyncio.sleep(0)
            await self.app(scope, receive, send)
        finally:
            self.slots.give()
