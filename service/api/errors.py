"""Every error the service answers, as ``application/problem+json`` (:class:`schemas.Problem`).

One handler maps the core's typed errors (:class:`~service.core.PlanningError`, whose ``code``
is already a stable :class:`~schemas.ErrorCode`) to statuses; the others cover the store,
request validation, Starlette's HTTP errors and, as a last resort, bugs (500).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import compile_path

from schemas import PROBLEM_MEDIA_TYPE, ErrorCode, FieldError, Problem
from schemas.errors import problem_type
from service.convert import wire_field
from service.core import PlanningError
from service.store import MapNotFound, StorageFull, StoreUnavailable

log = logging.getLogger(__name__)

STATUS: dict[ErrorCode, int] = {
    ErrorCode.START_OUTSIDE_MAP: 422,
    ErrorCode.GOAL_OUTSIDE_MAP: 422,
    ErrorCode.START_OCCUPIED: 422,
    ErrorCode.GOAL_OCCUPIED: 422,
    ErrorCode.NO_VALID_PATH: 422,
    ErrorCode.TIMEOUT: 504,  # gRPC DEADLINE_EXCEEDED
    ErrorCode.CANCELLED: 499,  # client closed the request (gRPC CANCELLED)
    ErrorCode.INVALID_MAP: 422,
    ErrorCode.MAP_NOT_FOUND: 404,
    ErrorCode.MAP_TOO_LARGE: 413,
    ErrorCode.VALIDATION_ERROR: 422,
    ErrorCode.PAYLOAD_TOO_LARGE: 413,
    ErrorCode.UNSUPPORTED_MEDIA_TYPE: 415,
    ErrorCode.NOT_FOUND: 404,
    ErrorCode.METHOD_NOT_ALLOWED: 405,
    ErrorCode.NOT_READY: 503,
    ErrorCode.ROBOT_NOT_FOUND: 404,
    ErrorCode.NO_ODOMETRY: 409,
    ErrorCode.RECORDING_NOT_FOUND: 404,
    ErrorCode.INTERNAL_ERROR: 500,
    ErrorCode.UNAUTHORIZED: 401,
    ErrorCode.FORBIDDEN: 403,
    ErrorCode.TOO_MANY_REQUESTS: 429,
    ErrorCode.INSUFFICIENT_STORAGE: 507,  # WebDAV's: the store's disk is full
    ErrorCode.SENSOR_LOST: 409,
}

TITLE: dict[ErrorCode, str] = {
    ErrorCode.START_OUTSIDE_MAP: "Start outside the map",
    ErrorCode.GOAL_OUTSIDE_MAP: "Goal outside the map",
    ErrorCode.START_OCCUPIED: "Start occupied",
    ErrorCode.GOAL_OCCUPIED: "Goal occupied",
    ErrorCode.NO_VALID_PATH: "No valid path",
    ErrorCode.TIMEOUT: "Time budget exceeded",
    ErrorCode.CANCELLED: "Plan cancelled",
    ErrorCode.INVALID_MAP: "Invalid map",
    ErrorCode.MAP_NOT_FOUND: "Map not found",
    ErrorCode.MAP_TOO_LARGE: "Map too large",
    ErrorCode.VALIDATION_ERROR: "Invalid request",
    ErrorCode.PAYLOAD_TOO_LARGE: "Request body too large",
    ErrorCode.UNSUPPORTED_MEDIA_TYPE: "Unsupported media type",
    ErrorCode.NOT_FOUND: "Not found",
    ErrorCode.METHOD_NOT_ALLOWED: "Method not allowed",
    ErrorCode.NOT_READY: "Not ready",
    ErrorCode.ROBOT_NOT_FOUND: "Robot not found",
    ErrorCode.NO_ODOMETRY: "No odometry from the robot",
    ErrorCode.RECORDING_NOT_FOUND: "Recording not found",
    ErrorCode.INTERNAL_ERROR: "Internal error",
    ErrorCode.UNAUTHORIZED: "Authentication required",
    ErrorCode.FORBIDDEN: "Scope missing",
    ErrorCode.TOO_MANY_REQUESTS: "Too many requests",
    ErrorCode.INSUFFICIENT_STORAGE: "Insufficient storage",
    ErrorCode.SENSOR_LOST: "No obstacle reports from the robot",
}

_HTTP_CODES = {404: ErrorCode.NOT_FOUND, 405: ErrorCode.METHOD_NOT_ALLOWED,
               413: ErrorCode.PAYLOAD_TOO_LARGE, 415: ErrorCode.UNSUPPORTED_MEDIA_TYPE}
_LOCATIONS = ("body", "query", "path", "header", "cookie")


class ServiceError(Exception):
    """An error of the service layer itself (limits, media types, auth, ...); ``headers`` go
    into the response (``WWW-Authenticate``, ``Retry-After``)."""

    def __init__(self, code: ErrorCode, detail: str, *, field: str | None = None,
                 headers: dict[str, str] | None = None) -> None:
        super().__init__(detail)
        self.code = code
        self.detail = detail
        self.field = field
        self.headers = headers or {}


def problem_response(code: ErrorCode, detail: str, *, field: str | None = None,
                     errors: Sequence[FieldError] | None = None,
                     headers: dict[str, str] | None = None,
                     status: int | None = None) -> JSONResponse:
    """The ``application/problem+json`` response of ``code`` (``status``: its usual one)."""
    status = STATUS[code] if status is None else status
    body = Problem(type=problem_type(code), title=TITLE[code], status=status, detail=detail,
                   code=code, field=field, errors=list(errors) if errors is not None else None)
    return JSONResponse(body.model_dump(mode="json", exclude_none=True), status_code=status,
                        media_type=PROBLEM_MEDIA_TYPE, headers=headers)


def field_path(loc: Iterable[Any]) -> str:
    """``("body", "options", "robot_radius")`` -> ``"options.robot_radius"`` (``"body"`` for the
    whole body)."""
    parts = [str(p) for p in loc]
    if len(parts) > 1 and parts[0] in _LOCATIONS:
        parts = parts[1:]
    return ".".join(parts)


def _field_error(error: dict[str, Any]) -> FieldError:
    kind = str(error.get("type", "invalid"))
    message = str(error.get("msg", ""))
    if kind == "json_invalid":  # loc is ("body", character offset)
        pos = list(error.get("loc", ()))[-1:]
        reason = (error.get("ctx") or {}).get("error", "")
        return FieldError(field="body", type=kind,
                          message=f"{message}: {reason} at character {pos[0] if pos else '?'}")
    return FieldError(field=field_path(error.get("loc", ())), message=message, type=kind)


def validation_problem(errors: Sequence[dict[str, Any]]) -> JSONResponse:
    """422 ``VALIDATION_ERROR`` listing every invalid field (never echoing the input)."""
    fields = [_field_error(e) for e in errors]
    first = fields[0] if fields else None
    detail = "; ".join(f"{f.field}: {f.message}" for f in fields[:5]) or "invalid request"
    if len(fields) > 5:
        detail += f"; and {len(fields) - 5} more"
    return problem_response(ErrorCode.VALIDATION_ERROR, detail,
                            field=first.field if first else None, errors=fields)


async def _planning_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, PlanningError)
    try:
        code = ErrorCode(exc.code)
    except ValueError:  # a core error without a wire code yet: still the client's input
        code = ErrorCode.VALIDATION_ERROR
    return problem_response(code, exc.message, field=wire_field(exc.field))


async def _service_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, ServiceError)
    errors = None
    if exc.code == ErrorCode.VALIDATION_ERROR and exc.field is not None:
        errors = [FieldError(field=exc.field, message=exc.detail, type="value_error")]
    return problem_response(exc.code, exc.detail, field=exc.field, errors=errors,
                            headers=exc.headers or None)


async def _map_not_found(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, MapNotFound)
    return problem_response(ErrorCode.MAP_NOT_FOUND, str(exc.args[0]), field="map_id")


async def _store_unavailable(request: Request, exc: Exception) -> JSONResponse:
    return problem_response(ErrorCode.NOT_READY, f"the store is not available: {exc}")


async def _storage_full(request: Request, exc: Exception) -> JSONResponse:
    log.error("%s", exc)
    return problem_response(ErrorCode.INSUFFICIENT_STORAGE, str(exc))


def is_json(content_type: str) -> bool:
    """``application/json`` or ``application/<anything>+json`` (parameters ignored)."""
    media = content_type.split(";", 1)[0].strip().lower()
    return media == "application/json" or (media.startswith("application/")
                                            and media.endswith("+json"))


def media_error(request: Request) -> ServiceError | None:
    """``415 UNSUPPORTED_MEDIA_TYPE`` for a request to a JSON endpoint whose body is not
    declared ``application/json`` (curl ``-d`` without a content-type header sends
    ``application/x-www-form-urlencoded``; a body without a content-type is not read either),
    else ``None``."""
    declared = request.headers.get("content-type")
    sent = request.headers.get("content-length", "0") != "0" or \
        "transfer-encoding" in request.headers
    if not (not is_json(declared) if declared else sent):
        return None
    return ServiceError(
        ErrorCode.UNSUPPORTED_MEDIA_TYPE,
        f"this endpoint reads a JSON body: send it with 'content-type: application/json' "
        f"(got {(declared or 'no content-type')[:100]!r}; with curl: "
        f"-H 'content-type: application/json')", field="content-type")


async def _request_validation(request: Request, exc: Exception) -> JSONResponse:
    """422 naming the fields; the 415 of :func:`media_error` instead when a JSON endpoint got a
    body not declared JSON, which FastAPI then fails to read as an object."""
    assert isinstance(exc, RequestValidationError)
    media = media_error(request)
    if media is not None and getattr(request.scope.get("route"), "body_field", None) is not None:
        return problem_response(media.code, media.detail, field=media.field)
    return validation_problem(exc.errors())


async def _http_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    if exc.status_code == 400:  # FastAPI / Starlette could not parse the body (bad UTF-8, too
        # deep or too long a number for JSON, too many multipart parts): a validation error
        reason = str(exc.__cause__ or exc.detail)
        return validation_problem([{"loc": ("body",), "type": "body_unparsable",
                                    "msg": f"the request body cannot be parsed: {reason}"}])
    code = _HTTP_CODES.get(exc.status_code, ErrorCode.VALIDATION_ERROR)
    headers = dict(exc.headers or {})
    allowed = _allowed_methods(request) if exc.status_code == 405 else []
    if allowed:  # Starlette names the methods of one route; a path may have several
        headers["Allow"] = ", ".join(allowed)
    return problem_response(code, str(exc.detail), headers=headers or None,
                            status=exc.status_code)


def _allowed_methods(request: Request) -> list[str]:
    """The methods of the first OpenAPI path matching the request's (``Allow`` of a 405):
    ``/v1/maps`` has GET and POST, which Starlette's own 405 (one route's methods) misses."""
    for template, operations in request.app.openapi().get("paths", {}).items():
        if compile_path(template)[0].match(request.url.path):
            return sorted(m.upper() for m in operations)
    return []


async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
    log.exception("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    return problem_response(ErrorCode.INTERNAL_ERROR, "internal error (see the service log)")


def install_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(PlanningError, _planning_error)
    app.add_exception_handler(ServiceError, _service_error)
    app.add_exception_handler(MapNotFound, _map_not_found)
    app.add_exception_handler(StoreUnavailable, _store_unavailable)
    app.add_exception_handler(StorageFull, _storage_full)
    app.add_exception_handler(RequestValidationError, _request_validation)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(Exception, _unexpected)


def problem_responses(*codes: ErrorCode) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses=`` entries for ``codes``, grouped by status."""
    by_status: dict[int, list[ErrorCode]] = {}
    for code in codes:
        by_status.setdefault(STATUS[code], []).append(code)
    return {
        status: {
            "model": Problem,
            "content": {PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}},
            "description": "problem: " + ", ".join(c.value for c in group),
        }
        for status, group in sorted(by_status.items())
    }


def problem_openapi(doc: dict[str, Any]) -> dict[str, Any]:
    """Make every error response of an OpenAPI document a problem body: drop the duplicate
    ``application/json`` entries FastAPI adds next to ``application/problem+json``, replace its
    default ``HTTPValidationError`` 422, add the 415 ``UNSUPPORTED_MEDIA_TYPE`` to each one
    with a JSON body, the 500 ``INTERNAL_ERROR`` to each operation and
    the 401 ``UNAUTHORIZED`` / 403 ``FORBIDDEN`` to each one that declares a security
    requirement."""
    ref = {"$ref": "#/components/schemas/Problem"}
    validation = problem_responses(ErrorCode.VALIDATION_ERROR)[422]
    internal = problem_responses(ErrorCode.INTERNAL_ERROR)[500]
    media = problem_responses(ErrorCode.UNSUPPORTED_MEDIA_TYPE)[415]
    auth = problem_responses(ErrorCode.UNAUTHORIZED, ErrorCode.FORBIDDEN)
    for operations in doc.get("paths", {}).values():
        for operation in operations.values():
            responses = operation.get("responses", {})
            for status, response in list(responses.items()):
                content = response.get("content", {})
                if PROBLEM_MEDIA_TYPE in content:
                    content.pop("application/json", None)
                elif "HTTPValidationError" in str(content):
                    responses[status] = {"description": validation["description"],
                                         "content": {PROBLEM_MEDIA_TYPE: {"schema": ref}}}
            if operation.get("security"):
                for status, entry in auth.items():
                    responses.setdefault(str(status), {
                        "description": entry["description"],
                        "content": {PROBLEM_MEDIA_TYPE: {"schema": ref}}})
            if "application/json" in operation.get("requestBody", {}).get("content", {}):
                responses.setdefault("415", {"description": media["description"],
                                             "content": {PROBLEM_MEDIA_TYPE: {"schema": ref}}})
            responses.setdefault("500", {"description": internal["description"],
                                         "content": {PROBLEM_MEDIA_TYPE: {"schema": ref}}})
    schemas = doc.get("components", {}).get("schemas", {})
    for unused in ("HTTPValidationError", "ValidationError"):
        schemas.pop(unused, None)
    return doc
