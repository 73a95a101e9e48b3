"""The freshness rule of a robot's obstacle stream, shared by the online session and the offline
simulation (after Nav2's collision monitor, where a source that times out forces a stop).

Chosen here (a safety engineer's reading of "stale"):

* ``sensing="required"`` (default): the robot is expected to report what its sensor sees. The
  age of the stream is the time since its latest report or, before any report, since the
  navigation started. Age ``<= sensor_timeout``: fresh, the navigator drives on the report
  (before any report: ``waiting``, driven on the map alone; a status never says fresh before a
  report came).
  Older: stale, the navigator brakes to zero inside the dynamic window and holds (``paused``,
  reason ``SENSOR_STALE``) until a fresh report comes; older than ``sensor_lost_timeout``: the
  navigation fails with ``SENSOR_LOST``. So a robot that never reports gets ``sensor_timeout``
  of grace from the start and is then held like one whose stream stopped, and a navigation
  started on a stream that died long ago fails at once.
* ``sensing="none"``: the robot has declared that it has no obstacle sensor. It is driven on the
  map and the obstacle memory alone (with a warning in the status); a report it sends anyway is
  used while fresh, and never stops it.
"""

from __future__ import annotations

import math
from enum import StrEnum


class Sensing(StrEnum):
    """What the robot declares about its obstacle sensor."""

    REQUIRED = "required"
    NONE = "none"


class Freshness(StrEnum):
    """The obstacle stream's state at one step."""

    WAITING = "waiting"  # no report yet, within the timeout of the start (driven on the map)
    FRESH = "fresh"
    STALE = "stale"
    LOST = "lost"
    NONE = "none"  # no sensor declared


NO_SENSOR_WARNING = "no obstacle sensor declared: driving on the map and the obstacle memory alone"


class SensorWatch:
    """Applies the rule of the module docstring step by step and adds up the time spent stale
    (``stale_seconds``: from when the stream turned stale to the report that made it fresh).

    ``timeout`` / ``lost_timeout`` [s]; :meth:`check` is called once per control period.
    """

    def __init__(self, sensing: Sensing, timeout: float, lost_timeout: float) -> None:
        self.sensing = Sensing(sensing)
        self.timeout = timeout
        self.lost_timeout = lost_timeout
        self.started: float | None = None
        self.stale_seconds = 0.0
        self._last = -math.inf  # the previous check's time
        self._stale = False  # at the previous check

    def age(self, now: float, report_at: float | None) -> float:
        """Seconds since the latest report (before any: since the first check)."""
        if self.started is None:
            self.started = now
        return now - (self.started if report_at is None else report_at)

    def usable(self, now: float, report_at: float | None) -> bool:
        """Whether a report at ``report_at`` is recent enough to drive on."""
        return report_at is not None and now - report_at <= self.timeout

    def check(self, now: float, report_at: float | None) -> Freshness:
        """The stream's freshness at ``now`` [s] given its latest report's time (``None``:
        none yet; same clock as ``now``)."""
        age = self.age(now, report_at)
        if self.sensing is Sensing.NONE:
            return Freshness.NONE
        last, self._last = self._last, now
        if age <= self.timeout:
            if self._stale and report_at is not None:  # stale until this report came
                self.stale_seconds += max(0.0, report_at - last)
            self._stale = False
            return Freshness.FRESH if report_at is not None else Freshness.WAITING
        onset = now - age + self.timeout  # when the stream turned stale
        self.stale_seconds += max(0.0, now - max(last, onset))
        self._stale = True
        return Freshness.LOST if age > self.lost_timeout else Freshness.STALE
