"""The core's names for states, reasons and event kinds have the wire's values.

``service/core`` cannot import ``schemas`` (nor the reverse), so each keeps its own enum; this
test is what keeps them one table: every core value is a wire value, and the wire adds only the
session's own (a navigation ended from outside the navigator).
"""

from __future__ import annotations

from enum import StrEnum

from schemas.errors import ErrorCode
from schemas.robot import EventKind, NavReason, NavState, SensingState
from service.core.nav import codes
from service.core.nav.sensing import Freshness


def values(enum: type[StrEnum]) -> set[str]:
    return {str(m) for m in enum}


def test_states_are_the_wires_but_cancelled() -> None:
    assert values(NavState) - values(codes.NavState) == {"cancelled"}
    assert values(codes.NavState) <= values(NavState)


def test_event_kinds_are_the_wires_but_the_sessions_own() -> None:
    assert values(EventKind) - values(codes.EventKind) == {"cancelled", "robot_lost",
                                                           "odom_stale", "odom_fresh"}
    assert values(codes.EventKind) <= values(EventKind)


def test_reasons_are_the_wires_or_the_planners() -> None:
    wire = values(NavReason) | values(ErrorCode)
    # PLANNING_ERROR: the base class's code of a planner error no subclass names
    assert values(codes.NavReason) - wire == {"PLANNING_ERROR"}
    assert values(NavReason) - values(codes.NavReason) == {
        "ODOM_STALE", "ROBOT_LOST", "OWNER_LOST", "REPLACED", "INTERNAL_ERROR"}


def test_the_obstacle_streams_states_are_the_wires() -> None:
    assert values(Freshness) == values(SensingState)
