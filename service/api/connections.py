"""HTTP connections of ``fusionnav serve``: uvicorn's h11 protocol with a request timeout.

uvicorn closes an idle keep-alive connection (``timeout_keep_alive``) and bounds connections
(``limit_concurrency``, 503 beyond) and header bytes (``h11_max_incomplete_event_size``), but a
client that sends half a request, or stops in the middle of a body, holds its connection (and
an upload slot) forever. :func:`request_timeout_protocol` closes such a connection: the request
line and headers must arrive within ``timeout`` [s] of the connection (or of its first byte
after a keep-alive pause), and a body must not pause longer than ``timeout`` between two
chunks. The app of a request cut off mid-body sees ``http.disconnect`` and gives its slot back.
"""

from __future__ import annotations

import asyncio

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

RECEIVING = (h11.IDLE, h11.SEND_BODY)
"""The client's h11 states in which it owes the server bytes of a request."""


class RequestTimeoutProtocol(H11Protocol):
    """:class:`H11Protocol` closing a connection whose client stalls while sending a request
    (see the module docstring); ``timeout`` [s] is set by :func:`request_timeout_protocol`."""

    timeout = 10.0
    _stall: asyncio.TimerHandle | None = None

    # uvicorn's H11Protocol narrows asyncio's BaseTransport to Transport the same way
    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm()

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        state = self.conn.their_state
        if state is h11.SEND_BODY:
            self._disarm()  # each chunk of a body restarts its idle time
            self._arm()
        elif state is h11.IDLE:
            self._arm()  # headers arriving: one deadline for all of them
        else:
            self._disarm()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def _arm(self) -> None:
        if self._stall is None:
            self._stall = self.loop.call_later(self.timeout, self._on_stall)

    def _disarm(self) -> None:
        if self._stall is not None:
            self._stall.cancel()
            self._stall = None

    def _on_stall(self) -> None:
        self._stall = None
        if self.conn.their_state in RECEIVING and not self.transport.is_closing():
            if self.conn.their_state is h11.IDLE and self.timeout_keep_alive_task is not None:
                return  # between requests, with no byte of the next: keep-alive's business
            self.logger.info("closing a connection that stalled while sending its request")
            self.transport.close()


def request_timeout_protocol(timeout: float) -> type[RequestTimeoutProtocol]:
    """The protocol class to give uvicorn (``http=``) for a request timeout of ``timeout`` s."""
    if not timeout > 0:
        raise ValueError(f"the request timeout must be > 0 s, got {timeout!r}")
    return type("RequestTimeoutProtocol", (RequestTimeoutProtocol,), {"timeout": timeout})
