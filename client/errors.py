"""Errors raised by the HTTP client."""

from __future__ import annotations

from schemas import Problem


class PlanRejected(Exception):
    """The service answered with an error (an ``application/problem+json`` body).

    ``code`` is the stable error code (``"START_OCCUPIED"``, ``"MAP_NOT_FOUND"``, ...; see
    :class:`schemas.ErrorCode`), ``status`` the HTTP status, ``field`` the input at fault (dotted
    path) or ``None``, ``detail`` the service's explanation and ``problem`` the whole body (``None``
    when the answer was not a problem body, e.g. from a proxy).
    """

    def __init__(self, code: str, status: int, detail: str, field: str | None = None,
                 problem: Problem | None = None) -> None:
        where = f" [{field}]" if field else ""
        super().__init__(f"{status} {code}{where}: {detail}")
        self.code = code
        self.status = status
        self.detail = detail
        self.field = field
        self.problem = problem
