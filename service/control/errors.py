"""Errors of the robot control plane (the HTTP edge maps their ``code`` to a status)."""

from __future__ import annotations

from service.core.errors import CodedError


class ControlError(CodedError):
    """Base class; ``code`` is a stable error code, ``field`` the input at fault if any."""

    code = "CONTROL_ERROR"


class RobotNotFound(ControlError):
    """No odometry nor liveliness token of this robot has ever been seen."""

    code = "ROBOT_NOT_FOUND"


class NoOdometry(ControlError):
    """The robot's odometry is missing or older than the odometry timeout."""

    code = "NO_ODOMETRY"


class NavigationRejected(ControlError):
    """The navigator could not start (its first step failed: the planner's code, e.g.
    ``NO_VALID_PATH`` or ``START_OCCUPIED``, or ``INVALID_STATE``)."""

    def __init__(self, code: str, message: str, *, field: str | None = None) -> None:
        super().__init__(message, field=field)
        self.code = code
