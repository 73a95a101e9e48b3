"""Typed navigation states, reason codes and event kinds (``StrEnum``: they compare equal to
their string values, which are the wire's)."""

from __future__ import annotations

from enum import StrEnum

from ..errors import PlanningError


class NavState(StrEnum):
    """State of a navigation. ``paused``: holding still while the obstacle stream is stale;
    ``succeeded`` and ``failed`` are final."""

    PLANNING = "planning"
    FOLLOWING = "following"
    PAUSED = "paused"
    RECOVERING = "recovering"
    SUCCEEDED = "succeeded"
    FAILED = "failed"


class NavReason(StrEnum):
    """Why the navigator is recovering, paused or failed.

    Blocked (while recovering): ``NO_ADMISSIBLE_COMMAND``, ``NO_PROGRESS``, ``OSCILLATION``.
    Sensing: ``SENSOR_STALE`` (paused), ``SENSOR_LOST`` (failed). The navigator's failures:
    ``TOO_MANY_RECOVERIES``, ``TOO_MANY_REPLANS``, ``INVALID_STATE``, ``DEADLOCK`` (the fleet's
    traffic rule broke more than ``max_replans`` deadlocks of this robot). The planner's codes
    (``PlanningError.code``) when a (re-)plan fails.
    """

    NO_ADMISSIBLE_COMMAND = "NO_ADMISSIBLE_COMMAND"
    NO_PROGRESS = "NO_PROGRESS"
    OSCILLATION = "OSCILLATION"
    SENSOR_STALE = "SENSOR_STALE"
    SENSOR_LOST = "SENSOR_LOST"
    YIELDING = "YIELDING"
    DEADLOCK = "DEADLOCK"
    TOO_MANY_RECOVERIES = "TOO_MANY_RECOVERIES"
    TOO_MANY_REPLANS = "TOO_MANY_REPLANS"
    INVALID_STATE = "INVALID_STATE"
    NO_VALID_PATH = "NO_VALID_PATH"
    START_OCCUPIED = "START_OCCUPIED"
    GOAL_OCCUPIED = "GOAL_OCCUPIED"
    START_OUTSIDE_MAP = "START_OUTSIDE_MAP"
    GOAL_OUTSIDE_MAP = "GOAL_OUTSIDE_MAP"
    TIMEOUT = "TIMEOUT"
    CANCELLED = "CANCELLED"
    INVALID_MAP = "INVALID_MAP"
    VALIDATION_ERROR = "VALIDATION_ERROR"
    PLANNING_ERROR = "PLANNING_ERROR"

    @classmethod
    def of_error(cls, exc: PlanningError) -> NavReason:
        """The reason of a planner error (its ``code``)."""
        try:
            return cls(exc.code)
        except ValueError:
            return cls.PLANNING_ERROR


class EventKind(StrEnum):
    """What a :class:`~service.core.nav.state.NavEvent` reports."""

    PLANNED = "planned"
    KEY_POINT = "key_point"
    BLOCKED = "blocked"
    RECOVERY = "recovery"
    REPLAN = "replan"
    GUARD = "guard"
    ROTATE = "rotate"
    SENSOR_STALE = "sensor_stale"
    SENSOR_FRESH = "sensor_fresh"
    YIELDING = "yielding"
    YIELD_END = "yield_end"
    DEADLOCK = "deadlock"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
