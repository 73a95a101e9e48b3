"""The other robots on the key space, as a robot sees them: their odometry, as moving circles.

Used by ``fusionnav sim`` so that simulated robots sense (and can collide with) each other as
real ones would. The Zenoh callback only stores the latest payload per robot; decoding happens
when :meth:`PeerWatch.circles` is called, on the robot's own loop.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from types import TracebackType

import zenoh

from link.codec import CodecError, decode
from link.config import Declared
from link.keys import KeySpace
from schemas.robot import Odometry
from service.core import Obstacle

MAX_PEERS = 1000


class PeerWatch:
    """Subscribes to every robot's odometry under ``keys`` but ``own_id``'s; open with ``with``.

    A peer's circle is its footprint (``footprint`` in its odometry, else ``default_radius``
    [m]) at its last pose, moved at its velocity for the time since it was received, at most
    ``max_extrapolation`` [s]; a peer silent for ``stale_after`` [s] stands at its last pose (its
    velocity is no longer trusted); one silent for ``forget_after`` [s] is dropped (a robot that
    left the fleet)."""

    def __init__(self, session: zenoh.Session, own_id: str, *, keys: KeySpace | None = None,
                 default_radius: float = 0.25, max_extrapolation: float = 0.3,
                 stale_after: float = 1.0, forget_after: float = 30.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.session = session
        self.own_id = own_id
        self.keys = keys or KeySpace()
        self.default_radius = default_radius
        self.max_extrapolation = max_extrapolation
        self.stale_after = stale_after
        self.forget_after = forget_after
        self.clock = clock
        self._latest: dict[str, tuple[bytes, float]] = {}
        self._lock = threading.Lock()
        self._subscriber: Declared | None = None

    def __enter__(self) -> PeerWatch:
        self._subscriber = self.session.declare_subscriber(self.keys.odom("*"), self._on_odom)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None

    def _on_odom(self, sample: zenoh.Sample) -> None:
        rid = self.keys.robot_id_of(str(sample.key_expr))
        if rid is None or rid == self.own_id:
            return
        with self._lock:
            if rid in self._latest or len(self._latest) < MAX_PEERS:
                self._latest[rid] = (sample.payload.to_bytes(), self.clock())

    def circles(self) -> list[Obstacle]:
        """Every peer heard of lately, as a circle moving at its velocity, at the time now."""
        now = self.clock()
        with self._lock:
            latest = list(self._latest.items())
        out = []
        for rid, (payload, at) in latest:
            age = now - at
            if age > self.forget_after:
                with self._lock:
                    if self._latest.get(rid, (None, 0.0))[1] == at:
                        del self._latest[rid]
                continue
            try:
                odom = decode(payload, Odometry)
            except CodecError:
                continue
            v = 0.0 if age > self.stale_after else odom.v
            vx, vy = v * math.cos(odom.pose.theta), v * math.sin(odom.pose.theta)
            ahead = min(age, self.max_extrapolation)
            radius = self.default_radius if odom.footprint is None else odom.footprint
            out.append(Obstacle(odom.pose.x + vx * ahead, odom.pose.y + vy * ahead, radius,
                                vx, vy))
        return out
