"""Sensor dropouts: windows of time in which the simulated robot reports no obstacles (a
crashed driver, a dropped link, a frozen sensor process), to exercise the service's stale-sensing
rule reproducibly."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from service.core import InvalidOptions


@dataclass(frozen=True)
class Dropout:
    """No obstacle report from ``start`` [s] for ``duration`` [s] (both finite, ``>= 0`` and
    ``> 0``; the clock is the run's: simulated time offline, time since the first motion
    command for ``fusionnav sim``)."""

    start: float
    duration: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start) and self.start >= 0):
            raise InvalidOptions(f"a dropout's start must be >= 0 s, got {self.start!r}",
                                 field="sensor_dropout", value=self.start)
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise InvalidOptions(f"a dropout's duration must be > 0 s, got {self.duration!r}",
                                 field="sensor_dropout", value=self.duration)

    @classmethod
    def parse(cls, text: str) -> Dropout:
        """``"START:DURATION"`` [s] -> :class:`Dropout` (raises ``InvalidOptions``)."""
        try:
            start, duration = (float(p) for p in text.split(":"))
        except ValueError:
            raise InvalidOptions(f"expected START:DURATION in seconds, got {text!r}",
                                 field="sensor_dropout", value=text) from None
        return cls(start, duration)

    def covers(self, t: float) -> bool:
        return self.start <= t < self.start + self.duration


def silent(dropouts: Sequence[Dropout], t: float) -> bool:
    """Whether the sensor is silent at ``t`` [s]."""
    return any(d.covers(t) for d in dropouts)
