"""Error bodies: RFC 9457 ``application/problem+json`` with a stable ``code``."""

from __future__ import annotations

from enum import StrEnum

from pydantic import Field

from .base import WireModel

PROBLEM_MEDIA_TYPE = "application/problem+json"


class ErrorCode(StrEnum):
    """Stable error codes (the planning ones follow Nav2's ComputePathToPose results)."""

    START_OUTSIDE_MAP = "START_OUTSIDE_MAP"
    GOAL_OUTSIDE_MAP = "GOAL_OUTSIDE_MAP"
    START_OCCUPIED = "START_OCCUPIED"
    GOAL_OCCUPIED = "GOAL_OCCUPIED"
    NO_VALID_PATH = "NO_VALID_PATH"
    TIMEOUT = "TIMEOUT"
    CANCELLED = "CANCELLED"
    INVALID_MAP = "INVALID_MAP"
    MAP_NOT_FOUND = "MAP_NOT_FOUND"
    MAP_TOO_LARGE = "MAP_TOO_LARGE"
    VALIDATION_ERROR = "VALIDATION_ERROR"
    PAYLOAD_TOO_LARGE = "PAYLOAD_TOO_LARGE"
    UNSUPPORTED_MEDIA_TYPE = "UNSUPPORTED_MEDIA_TYPE"
    NOT_FOUND = "NOT_FOUND"
    METHOD_NOT_ALLOWED = "METHOD_NOT_ALLOWED"
    NOT_READY = "NOT_READY"
    ROBOT_NOT_FOUND = "ROBOT_NOT_FOUND"
    NO_ODOMETRY = "NO_ODOMETRY"
    INTERNAL_ERROR = "INTERNAL_ERROR"
    UNAUTHORIZED = "UNAUTHORIZED"
    FORBIDDEN = "FORBIDDEN"
    TOO_MANY_REQUESTS = "TOO_MANY_REQUESTS"
    RECORDING_NOT_FOUND = "RECORDING_NOT_FOUND"
    INSUFFICIENT_STORAGE = "INSUFFICIENT_STORAGE"
    # -- fail-safe control (issue 14): the robot's obstacle stream is gone
    SENSOR_LOST = "SENSOR_LOST"


def problem_type(code: str) -> str:
    """The ``type`` URI of a code (a URN: the problem types need no web page)."""
    return f"urn:fusionnav:problem:{code.lower().replace('_', '-')}"


class FieldError(WireModel):
    """One invalid input."""

    field: str = Field(description="dotted path of the field, e.g. options.robot_radius")
    message: str
    type: str = Field(description="machine-readable reason, e.g. greater_than_equal")


class Problem(WireModel):
    """An error. ``field`` names the input at fault (dotted path) when there is one; ``errors``
    lists every invalid field of a validation error."""

    type: str = Field(description="URN of the problem type, derived from code")
    title: str = Field(description="short summary of the code")
    status: int = Field(description="HTTP status")
    detail: str = Field(description="what was wrong, for a human")
    code: ErrorCode
    field: str | None = None
    errors: list[FieldError] | None = None
