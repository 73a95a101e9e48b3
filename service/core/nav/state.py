"""The fusion navigator's state, in a few typed parts (what it follows, what it counts, how it
recovers, why it holds, where it stands in its run); :class:`~.navigator.FusionNavigator` owns
one of each and changes them in place."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

from ..result import PlanResult
from .codes import EventKind, NavReason
from .follow import Route
from .recovery import Recovery
from .sensing import Freshness


@dataclass(frozen=True)
class NavEvent:
    """Something that happened at time ``t`` [s] (:class:`EventKind`; ``key_point``: the key
    point reached); ``reason`` a code (blocked, paused, failed) and ``message`` a sentence."""

    t: float
    kind: EventKind
    message: str
    reason: NavReason | None = None
    key_point: int = -1


class Mode(StrEnum):
    """The navigator's own modes: the :class:`~.codes.NavState` values (``paused`` aside, which
    is a hold over any of them) and ``arriving`` (braking and turning inside the goal tolerance,
    reported as ``following``)."""

    PLANNING = "planning"
    FOLLOWING = "following"
    ARRIVING = "arriving"
    RECOVERING = "recovering"
    SUCCEEDED = "succeeded"
    FAILED = "failed"


@dataclass(slots=True)
class Course:
    """What is followed: the current global ``plan``, its ``route``, the ``index`` of the local
    goal in the route's waypoints and the ``remaining`` distance along them [m]."""

    plan: PlanResult | None = None
    route: Route | None = None
    index: int = 0
    remaining: float = math.inf


@dataclass(slots=True)
class Counts:
    """What a run has counted: ``replans`` (all of them), ``deadlocks`` (re-plans around other
    robots, the traffic rule's deadlocks), ``recoveries`` started and ``guard_interventions``."""

    replans: int = 0
    deadlocks: int = 0
    recoveries: int = 0
    guard_interventions: int = 0


@dataclass(slots=True)
class Recovering:
    """The recovery bookkeeping: the running ``recovery`` (``None`` when none), ``attempt``:
    recoveries since the last progress, ``replans``: those of recoveries (bounded by
    ``max_replans``), ``progress_mark``: the distance remaining [m] when the recoveries last
    started over, ``last_replan`` [s] (the last re-plan but the detour rule's),
    ``last_shortcut`` [s] (the detour rule's last), ``memory_seen``: remembered cells when
    the path was last checked for new returns, and ``stale``: the detour went round returns
    forgotten since (a mover's)."""

    recovery: Recovery | None = None
    attempt: int = 0
    replans: int = 0
    progress_mark: float = math.inf
    last_replan: float = -math.inf
    last_shortcut: float = -math.inf
    memory_seen: int = 0
    stale: bool = False


@dataclass(slots=True)
class Holds:
    """Why the robot holds still: the obstacle stream's ``freshness``, since when it is
    ``paused_at`` for a stale stream [s] and why, and since when it is ``yield_at`` for another
    robot [s] and why (``None``: not holding)."""

    freshness: Freshness = Freshness.FRESH
    paused_at: float | None = None
    pause_message: str = ""
    yield_at: float | None = None
    yield_message: str = ""


@dataclass(slots=True)
class Phase:
    """Where the run stands: its ``mode``, the ``reason``, ``message`` and input ``field`` of a
    failure or of the blockage being recovered from, and the ``events`` of the current step."""

    mode: Mode = Mode.PLANNING
    reason: NavReason | None = None
    message: str | None = None
    events: list[NavEvent] = field(default_factory=list)
    field: str | None = None  # after ``events``: the name shadows ``dataclasses.field``
