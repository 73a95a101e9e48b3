"""Which controller drives a new navigation: the replica or control worker named as its owner.

:class:`LeastLoaded` is the rule of replicas on PostgreSQL: the live replica with the fewest
active navigations (ties: the receiving replica, then by id). :class:`MapAffinity` is the rule
of the control workers of one ``fusionnav serve --control-workers N`` (:mod:`service.control.
workers`): a local partition in which a map has a *home* worker (a stable hash of its id, the
robot's id for a map given inline), so the robots of one map are preferably driven by one
worker (its fleet view then reads its own sessions, not routes heard on Zenoh), unless the home
already drives its fair share, ``ceil((active + 1) / workers)``; then the least-loaded worker
takes it, so that one large map still spreads evenly over the workers.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol


class Placement(Protocol):
    """Chooses the owner of a new (or orphaned) navigation of ``robot_id`` on ``map_id``
    among the live replicas ``loads`` (id -> active navigations), asked by replica
    ``receiver``."""

    def owner(self, robot_id: str, map_id: str | None, loads: Mapping[str, int],
              receiver: str) -> str: ...


def least_loaded(loads: Mapping[str, int], receiver: str) -> str:
    """The live replica with the fewest active navigations; ties: ``receiver``, then by id;
    ``receiver`` when none is live."""
    return min(loads, key=lambda r: (loads[r], r != receiver, r), default=receiver)


@dataclass(frozen=True)
class LeastLoaded:
    """Replicas: :func:`least_loaded` (module docstring)."""

    def owner(self, robot_id: str, map_id: str | None, loads: Mapping[str, int],
              receiver: str) -> str:
        return least_loaded(loads, receiver)


def home(key: str, workers: Sequence[str]) -> str:
    """The worker of ``workers`` a key (a map id) belongs to: CRC-32 of the key modulo the
    number of workers (stable across processes and runs, unlike ``hash``)."""
    return workers[zlib.crc32(key.encode()) % len(workers)]


@dataclass(frozen=True)
class MapAffinity:
    """Control workers (module docstring): ``workers``, the ids of this host's workers in
    order. Workers not live yet (starting, restarting) still get their share when none of them
    is live: a worker takes the navigations named for it once it runs."""

    workers: tuple[str, ...]

    def __post_init__(self) -> None:
        if not self.workers:
            raise ValueError("MapAffinity needs at least one worker")

    def owner(self, robot_id: str, map_id: str | None, loads: Mapping[str, int],
              receiver: str) -> str:
        live = {w: loads[w] for w in self.workers if w in loads}
        candidates = live or dict.fromkeys(self.workers, 0)
        preferred = home(map_id or robot_id, self.workers)
        fair = math.ceil((sum(candidates.values()) + 1) / len(candidates))
        if preferred in candidates and candidates[preferred] < fair:
            return preferred
        return least_loaded(candidates, preferred)
