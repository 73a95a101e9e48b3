"""Typed navigation states, reason codes and event kinds (``StrEnum``: they compare equal to
their string values, which are the wire's).

Each value is its member's name (``auto()``: lower case for states and event kinds, as written
for reason codes). The wire's enums (``schemas.robot``) hold the same values and a few of the
session's own; the core cannot import them, so ``tests/test_codes.py`` keeps the two equal
instead of a second copy of the table here.
"""

from __future__ import annotations

from enum import StrEnum, auto

from ..errors import PlanningError


class _Code(StrEnum):
    """A ``StrEnum`` whose ``auto()`` value is the member's name as written (upper case)."""

    @staticmethod
    def _generate_next_value_(name: str, start: int, count: int, last_values: list[str]) -> str:
        return name


class NavState(StrEnum):
    """State of a navigation. ``paused``: holding still while the obstacle stream is stale;
    ``succeeded`` and ``failed`` are final."""

    PLANNING = auto()
    FOLLOWING = auto()
    PAUSED = auto()
    RECOVERING = auto()
    SUCCEEDED = auto()
    FAILED = auto()


class NavReason(_Code):
    """Why the navigator is recovering, paused or failed.

    Blocked (while recovering): ``NO_ADMISSIBLE_COMMAND``, ``NO_PROGRESS``, ``OSCILLATION``.
    Sensing: ``SENSOR_STALE`` (paused), ``SENSOR_LOST`` (failed). The navigator's failures:
    ``TOO_MANY_RECOVERIES``, ``TOO_MANY_REPLANS``, ``INVALID_STATE``, ``DEADLOCK`` (the fleet's
    traffic rule broke more than ``max_replans`` deadlocks of this robot). The planner's codes
    (``PlanningError.code``) when a (re-)plan fails.
    """

    NO_ADMISSIBLE_COMMAND = auto()
    NO_PROGRESS = auto()
    OSCILLATION = auto()
    SENSOR_STALE = auto()
    SENSOR_LOST = auto()
    YIELDING = auto()
    DEADLOCK = auto()
    TOO_MANY_RECOVERIES = auto()
    TOO_MANY_REPLANS = auto()
    INVALID_STATE = auto()
    NO_VALID_PATH = auto()
    START_OCCUPIED = auto()
    GOAL_OCCUPIED = auto()
    START_OUTSIDE_MAP = auto()
    GOAL_OUTSIDE_MAP = auto()
    TIMEOUT = auto()
    CANCELLED = auto()
    INVALID_MAP = auto()
    VALIDATION_ERROR = auto()
    PLANNING_ERROR = auto()

    @classmethod
    def of_error(cls, exc: PlanningError) -> NavReason:
        """The reason of a planner error (its ``code``)."""
        try:
            return cls(exc.code)
        except ValueError:
            return cls.PLANNING_ERROR


class EventKind(StrEnum):
    """What a :class:`~service.core.nav.state.NavEvent` reports."""

    PLANNED = auto()
    KEY_POINT = auto()
    BLOCKED = auto()
    RECOVERY = auto()
    REPLAN = auto()
    GUARD = auto()
    ROTATE = auto()
    SENSOR_STALE = auto()
    SENSOR_FRESH = auto()
    YIELDING = auto()
    YIELD_END = auto()
    DEADLOCK = auto()
    EVADE = auto()
    EVADE_END = auto()
    NO_ESCAPE = auto()
    SUCCEEDED = auto()
    FAILED = auto()
