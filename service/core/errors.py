"""Typed errors raised by the planning core.

The transport layers map each class to a stable code (``code`` attribute), modelled on Nav2's
``ComputePathToPose`` result codes; the core itself never prints and never returns ``None``.
"""

from __future__ import annotations


class CodedError(Exception):
    """An error with a stable ``code`` (class attribute), its ``message``, the input at fault
    (``field``) and the value at fault (``value``), so that an edge can report all three: the
    base of the core's errors and of the control plane's (:mod:`service.control.errors`)."""

    code = "ERROR"

    def __init__(self, message: str, *, field: str | None = None, value: object = None) -> None:
        super().__init__(message)
        self.message = message
        self.field = field
        self.value = value


class PlanningError(CodedError):
    """Base class of every error the core raises on purpose.

    ``field`` names the offending input (``"start"``, ``"goal"``, ``"map.resolution"``...) and
    ``value`` holds the value at fault.
    """

    code = "PLANNING_ERROR"


class InvalidMap(PlanningError):
    """The map is malformed: wrong shape or dtype, bad resolution, unreadable file, bad line..."""

    code = "INVALID_MAP"


class MapTooLarge(InvalidMap):
    """The map has (or its file's header declares) more cells than the caller's limit."""

    code = "MAP_TOO_LARGE"


class InvalidOptions(PlanningError):
    """A planner or controller option is out of range."""

    code = "VALIDATION_ERROR"


class StartOutsideMap(PlanningError):
    code = "START_OUTSIDE_MAP"


class GoalOutsideMap(PlanningError):
    code = "GOAL_OUTSIDE_MAP"


class StartOccupied(PlanningError):
    """The start cell is an obstacle or inside the inflation radius of one."""

    code = "START_OCCUPIED"


class GoalOccupied(PlanningError):
    """The goal cell is an obstacle or inside the inflation radius of one."""

    code = "GOAL_OCCUPIED"


class NoPathFound(PlanningError):
    code = "NO_VALID_PATH"


class PlanningTimeout(PlanningError):
    """The search ran past its time budget or was cancelled."""

    code = "TIMEOUT"


class PlanningCancelled(PlanningTimeout):
    """The caller cancelled the search (a cancel token was set)."""

    code = "CANCELLED"
