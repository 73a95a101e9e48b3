"""Errors raised by the HTTP clients: one tree rooted at :class:`FusionNavError`.

::

    FusionNavError
    ├── ServiceUnreachable        no answer (raised from httpx's error; also an
    │                             httpx.TransportError)
    ├── InvalidResponse           a 2xx answer whose body is not what the API documents
    ├── WaitTimeout               wait() ran out of time (also a TimeoutError)
    └── ProblemError              an error answer (PlanRejected is the same class)
        ├── NotFound              MAP_NOT_FOUND, ROBOT_NOT_FOUND, RECORDING_NOT_FOUND,
        │                         NOT_FOUND
        ├── InvalidRequest        VALIDATION_ERROR, INVALID_MAP, MAP_TOO_LARGE,
        │                         PAYLOAD_TOO_LARGE, UNSUPPORTED_MEDIA_TYPE, METHOD_NOT_ALLOWED
        ├── PlanningFailed        START_/GOAL_OUTSIDE_MAP, START_/GOAL_OCCUPIED, NO_VALID_PATH,
        │                         TIMEOUT, CANCELLED
        ├── Unauthorized          UNAUTHORIZED (401)
        ├── Forbidden             FORBIDDEN (403)
        ├── TooManyRequests       TOO_MANY_REQUESTS (429), with retry_after [s]
        └── NotReady              NOT_READY (503), NO_ODOMETRY and SENSOR_LOST (409: the
                                  robot is not publishing fresh odometry or obstacle reports),
                                  INSUFFICIENT_STORAGE (507)

Codes not listed (``INTERNAL_ERROR``, an answer that is not a problem body such as a proxy's
502) raise :class:`ProblemError` itself; a non-problem answer picks its class by status.
"""

from __future__ import annotations

import httpx

from schemas import ErrorCode, Problem


class FusionNavError(Exception):
    """Root of every error the clients raise."""


class ServiceUnreachable(FusionNavError, httpx.TransportError):
    """No answer: connection refused, DNS, TLS or timeout (``__cause__`` is httpx's error). It
    is also an ``httpx.TransportError``, so code written for the clients before this tree (which
    let httpx's errors through) keeps working."""


class InvalidResponse(FusionNavError):
    """A success answer whose body does not parse as the documented model."""

    def __init__(self, status: int, detail: str) -> None:
        super().__init__(f"{status}: the answer does not match the API: {detail}")
        self.status = status
        self.detail = detail


class WaitTimeout(FusionNavError, TimeoutError):
    """:meth:`PlannerClient.wait` ended before the navigation did (``last``: the latest
    status seen, or ``None``)."""

    def __init__(self, message: str, last: object | None = None) -> None:
        super().__init__(message)
        self.last = last


class ProblemError(FusionNavError):
    """The service answered with an error (an ``application/problem+json`` body).

    ``code`` is the stable error code (``"START_OCCUPIED"``, ``"MAP_NOT_FOUND"``, ...; see
    :class:`schemas.ErrorCode`; ``"HTTP_<status>"`` when the answer was not a problem body),
    ``status`` the HTTP status, ``field`` the input at fault (dotted path) or ``None``,
    ``detail`` the service's explanation and ``problem`` the whole body (``None`` when the answer
    was not a problem body, e.g. from a proxy).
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


PlanRejected = ProblemError
"""The former name of :class:`ProblemError` (kept as an alias)."""


class NotFound(ProblemError):
    """The map, robot or route does not exist."""


class InvalidRequest(ProblemError):
    """The request itself is wrong (``field`` says where); sending it again will not help."""


class PlanningFailed(ProblemError):
    """The planner could not plan this start and goal on this map (or ran out of time)."""


class Unauthorized(ProblemError):
    """No token, or the token is not valid (unknown or revoked)."""


class Forbidden(ProblemError):
    """The token is valid but lacks the scope the endpoint needs (named in ``detail``)."""


class TooManyRequests(ProblemError):
    """The service sheds load; try again after ``retry_after`` seconds (``None``: not said)."""

    def __init__(self, code: str, status: int, detail: str, field: str | None = None,
                 problem: Problem | None = None, retry_after: float | None = None) -> None:
        super().__init__(code, status, detail, field, problem)
        self.retry_after = retry_after


class NotReady(ProblemError):
    """The service (or the robot) cannot do it now; it may later."""


_E = ErrorCode
BY_CODE: dict[str, type[ProblemError]] = {
    **dict.fromkeys((_E.MAP_NOT_FOUND, _E.ROBOT_NOT_FOUND, _E.RECORDING_NOT_FOUND, _E.NOT_FOUND),
                    NotFound),
    **dict.fromkeys((_E.VALIDATION_ERROR, _E.INVALID_MAP, _E.MAP_TOO_LARGE, _E.PAYLOAD_TOO_LARGE,
                     _E.UNSUPPORTED_MEDIA_TYPE, _E.METHOD_NOT_ALLOWED), InvalidRequest),
    **dict.fromkeys((_E.START_OUTSIDE_MAP, _E.GOAL_OUTSIDE_MAP, _E.START_OCCUPIED, _E.GOAL_OCCUPIED,
                     _E.NO_VALID_PATH, _E.TIMEOUT, _E.CANCELLED), PlanningFailed),
    _E.UNAUTHORIZED: Unauthorized,
    _E.FORBIDDEN: Forbidden,
    _E.TOO_MANY_REQUESTS: TooManyRequests,
    **dict.fromkeys((_E.NOT_READY, _E.NO_ODOMETRY, _E.SENSOR_LOST, _E.INSUFFICIENT_STORAGE),
                    NotReady),
}
"""The class raised for each problem code."""

BY_STATUS: dict[int, type[ProblemError]] = {
    401: Unauthorized, 403: Forbidden, 404: NotFound, 429: TooManyRequests, 503: NotReady}
"""The class raised for an answer that is not a problem body."""


def problem_error(code: str, status: int, detail: str, field: str | None = None,
                  problem: Problem | None = None,
                  retry_after: float | None = None) -> ProblemError:
    """The error of one answer: its class by code (by status when there is no problem body)."""
    cls = BY_CODE.get(code) if problem is not None else BY_STATUS.get(status)
    cls = cls or ProblemError
    if cls is TooManyRequests:
        return TooManyRequests(code, status, detail, field, problem, retry_after)
    return cls(code, status, detail, field, problem)
