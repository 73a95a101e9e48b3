"""Plans made beside the control steps: the navigator asks for a re-plan and accepts it at a
later step, driving on meanwhile.

A re-plan (a path blocked by new returns, a recovery's re-plan, a deadlock's way around the
others, the reachability check before giving up) takes from milliseconds to seconds; a control
step must not wait for it. The navigator hands the work to a :class:`PlanPool` (anything with
``submit(fn) -> concurrent.futures.Future``: a ``ThreadPoolExecutor`` in the service) and, at
each step, accepts the result once it is done. Until then it follows its current path with the
controller (a re-plan ahead of a blocked path, a deadlock's) or brakes (a recovery's re-plan,
the check before giving up): the last safe command keeps flowing.

:class:`Inline` runs every job at once on the caller's thread, so the result is accepted at the
step that asked for it: the offline simulation's default, with the same results as a navigator
that plans inside its step.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, Protocol


class PlanPool(Protocol):
    """Where the navigator's re-plans run."""

    def submit(self, fn: Callable[[], Any], /) -> Future[Any]: ...


class Inline:
    """A :class:`PlanPool` that runs each job at once on the caller's thread."""

    def submit(self, fn: Callable[[], Any], /) -> Future[Any]:
        future: Future[Any] = Future()
        try:
            future.set_result(fn())
        except Exception as exc:  # noqa: BLE001 - the navigator reads it from the future
            future.set_exception(exc)
        return future


class JobKind(StrEnum):
    """Why a plan was asked for: ``AHEAD`` (a blocked path or a deadlock: drive on when it
    fails), ``RECOVERY`` (a recovery's re-plan: the navigation fails when it does) or
    ``VERDICT`` (giving up: is the goal still reachable around what was seen?)."""

    AHEAD = "ahead"
    RECOVERY = "recovery"
    VERDICT = "verdict"


@dataclass
class PlanJob:
    """A plan asked for at ``asked_at`` [s] for ``kind``; ``message``: the blocked message of a
    verdict; ``shortcut_only``: a re-plan of the detour rule (followed only when clearly
    shorter)."""

    future: Future[Any]
    kind: JobKind
    asked_at: float
    message: str = ""
    shortcut_only: bool = False  # adopted only when it passes the detour rule

    @property
    def done(self) -> bool:
        return self.future.done()


@dataclass(slots=True)
class Pending:
    """The navigator's plans under way: a ``replan`` (ahead or a recovery's) and the
    ``verdict`` before giving up (``None``: none)."""

    replan: PlanJob | None = None
    verdict: PlanJob | None = None


class Delayed:
    """A :class:`PlanPool` in simulated time: each job runs at once, but its result is ready
    only ``delay`` [s] later on ``clock`` (a re-plan that takes that long, for the offline
    simulation)."""

    def __init__(self, clock: Callable[[], float], delay: float) -> None:
        self.clock = clock
        self.delay = delay

    def submit(self, fn: Callable[[], Any], /) -> Future[Any]:
        future = _ReadyAt(self.clock, self.clock() + self.delay)
        try:
            future.set_result(fn())
        except Exception as exc:  # noqa: BLE001 - the navigator reads it from the future
            future.set_exception(exc)
        return future


class _ReadyAt(Future[Any]):
    """A future whose result counts as done from ``at`` [s] on ``clock``."""

    def __init__(self, clock: Callable[[], float], at: float) -> None:
        super().__init__()
        self._clock, self._at = clock, at

    def done(self) -> bool:
        return super().done() and self._clock() >= self._at
