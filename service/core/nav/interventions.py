"""Counting the safety layers' interventions, with rate-limited events."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Interventions:
    """How often the safety layers took over during a navigation: ``guard`` commands replaced by
    the collision guard's braking, ``rotations`` takeovers of the rotation shim, ``recoveries``
    started, and ``sensor_stale_seconds`` [s] held because the obstacle stream was stale."""

    guard: int = 0
    rotations: int = 0
    recoveries: int = 0
    sensor_stale_seconds: float = 0.0

    def __add__(self, other: Interventions) -> Interventions:
        return Interventions(self.guard + other.guard, self.rotations + other.rotations,
                             self.recoveries + other.recoveries,
                             self.sensor_stale_seconds + other.sensor_stale_seconds)


class EventThrottle:
    """At most one event per ``interval`` [s] for each key; :meth:`due` says whether one may be
    emitted now and how many occurrences it stands for (those since the last emitted one)."""

    def __init__(self, interval: float) -> None:
        self.interval = interval
        self._last: dict[str, float] = {}
        self._pending: dict[str, int] = {}

    def due(self, key: str, now: float) -> int:
        """Count one occurrence of ``key`` at ``now``; the number of occurrences the event
        stands for when one is due, else 0."""
        self._pending[key] = self._pending.get(key, 0) + 1
        last = self._last.get(key)
        if last is not None and now - last < self.interval:
            return 0
        self._last[key] = now
        return self._pending.pop(key)
