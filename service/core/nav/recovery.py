"""Recovery behaviours, after Nav2's behaviour server: small steppable behaviours the navigator
runs in sequence when the way is blocked.

* :class:`BackUp`: reverse up to ``backoff_distance`` at ``backoff_speed`` while the space
  behind is clear (even when DWA's own ``min_speed`` is 0).
* :class:`Wait`: brake and hold for ``wait_time`` (something moving may clear the way).
* :class:`ClearMemory`: forget the remembered obstacle returns (a return that was a moving
  obstacle, or noise, may block a way that is open now); the sensor fills the memory again.
* :class:`Replan`: plan again from here with the remembered returns in the map (around what was
  seen), braking until the plan is accepted (it is made beside the control steps); when no
  path is left, the navigation fails with ``NO_VALID_PATH``.
* :class:`Spin`: rotate in place towards the (new) path until within ``align_tolerance``. A
  circular footprint always fits to turn where it stands, so this is how the robot turns around
  in a dead end of a corridor as wide as the robot plus its margin.

Each behaviour is bounded by ``recovery_timeout``.

The detour rule (:func:`takes_shortcut`): while the robot follows a re-planned path (a detour
around what it sensed) and sees new returns that do not block it, the navigator plans again from
where the robot stands and switches only when that way is shorter than the rest of the detour by
``detour_switch_margin`` [m] and ``detour_switch_fraction`` of it, whichever is more: a margin
(hysteresis), so that two ways of about the same length do not make it switch back and forth on
every new return, and a detour chosen when the block was first seen at sensor range is left as
soon as a clearly shorter way shows up. The sequence escalates with the number of
recoveries since the robot last made progress (:func:`sequence`): first back up, re-plan and
spin (a new obstacle blocks the way); then wait, re-plan and spin (it may move); then back up,
clear the memory, re-plan and spin (the memory may be wrong); and over again.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

from ..dwa import DWAOptions
from ..types import Obstacle, RobotState, Twist
from .motion import brake, ramp, turn_rate, wrap
from .options import NavigatorOptions


class Host(Protocol):
    """What the behaviours use of the navigator."""

    dwa_options: DWAOptions
    options: NavigatorOptions

    def rear_clear(self, state: RobotState, sensed: Sequence[Obstacle]) -> bool: ...

    def replan(self, state: RobotState, now: float) -> bool: ...

    @property
    def replanning(self) -> bool: ...

    def clear_memory(self, now: float) -> None: ...

    def path_heading(self, state: RobotState) -> float: ...

    @property
    def done(self) -> bool: ...


class Behaviour:
    """One recovery behaviour: :meth:`begin`, then :meth:`tick` once per period until it returns
    ``None`` (done; the next behaviour takes over in the same period)."""

    name = "behaviour"

    def begin(self, host: Host, state: RobotState, now: float) -> None:
        self.started = now
        self.origin = (state.x, state.y)

    def tick(self, host: Host, state: RobotState, sensed: Sequence[Obstacle],
             now: float) -> Twist | None:
        raise NotImplementedError

    def timed_out(self, host: Host, now: float) -> bool:
        return now - self.started >= host.options.recovery_timeout


class BackUp(Behaviour):
    name = "back up"

    def tick(self, host: Host, state: RobotState, sensed: Sequence[Obstacle],
             now: float) -> Twist | None:
        o = host.options
        moved = math.hypot(state.x - self.origin[0], state.y - self.origin[1])
        if moved >= o.backoff_distance or self.timed_out(host, now) or \
                not host.rear_clear(state, sensed):
            return None
        return ramp(state, -o.backoff_speed, 0.0, host.dwa_options)


class Wait(Behaviour):
    name = "wait"

    def tick(self, host: Host, state: RobotState, sensed: Sequence[Obstacle],
             now: float) -> Twist | None:
        if now - self.started >= min(host.options.wait_time, host.options.recovery_timeout):
            return None
        return brake(state, host.dwa_options)


class ClearMemory(Behaviour):
    name = "clear memory"

    def tick(self, host: Host, state: RobotState, sensed: Sequence[Obstacle],
             now: float) -> Twist | None:
        host.clear_memory(now)
        return None


class Replan(Behaviour):
    """Ask for the plan, then brake until it is accepted (:mod:`.planning`)."""

    name = "re-plan"

    def begin(self, host: Host, state: RobotState, now: float) -> None:
        super().begin(host, state, now)
        self.asked = False

    def tick(self, host: Host, state: RobotState, sensed: Sequence[Obstacle],
             now: float) -> Twist | None:
        if not self.asked:
            self.asked = True
            host.replan(state, now)
        return brake(state, host.dwa_options) if host.replanning and not host.done else None


class Spin(Behaviour):
    name = "spin"

    def tick(self, host: Host, state: RobotState, sensed: Sequence[Obstacle],
             now: float) -> Twist | None:
        err = wrap(host.path_heading(state) - state.theta)
        if abs(err) <= host.options.align_tolerance or self.timed_out(host, now):
            return None
        return ramp(state, 0.0, turn_rate(err, host.options.recovery_yaw_rate, host.dwa_options),
                    host.dwa_options)


def takes_shortcut(remaining: float, replanned: float, options: NavigatorOptions) -> bool:
    """Whether to leave the detour being followed (``remaining`` [m] to the goal along it) for a
    way re-planned from here of ``replanned`` [m]: shorter by at least ``detour_switch_margin``
    and ``detour_switch_fraction * remaining`` (never with the margin ``None``)."""
    margin = options.detour_switch_margin
    if margin is None:
        return False
    return replanned <= remaining - max(margin, options.detour_switch_fraction * remaining)


def sequence(attempt: int) -> list[Behaviour]:
    """The behaviours of the ``attempt``-th recovery (1-based) since the last progress."""
    level = (attempt - 1) % 3
    if level == 0:
        return [BackUp(), Replan(), Spin()]
    if level == 1:
        return [Wait(), Replan(), Spin()]
    return [BackUp(), ClearMemory(), Replan(), Spin()]


class Recovery:
    """A running sequence of behaviours; :meth:`tick` gives the command, ``None`` when all are
    done (or the navigation failed inside one)."""

    def __init__(self, behaviours: list[Behaviour]) -> None:
        self.behaviours = behaviours
        self._i = -1

    @property
    def names(self) -> str:
        return ", ".join(b.name for b in self.behaviours)

    def tick(self, host: Host, state: RobotState, sensed: Sequence[Obstacle],
             now: float) -> Twist | None:
        while self._i < len(self.behaviours):
            if self._i >= 0:
                command = self.behaviours[self._i].tick(host, state, sensed, now)
                if command is not None:
                    return command
            if host.done:
                return None
            self._i += 1
            if self._i < len(self.behaviours):
                self.behaviours[self._i].begin(host, state, now)
        return None
