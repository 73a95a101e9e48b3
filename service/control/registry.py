"""What the service knows of each robot, fed by Zenoh callbacks.

The callbacks only store (the raw payload and the receive time) and wake the robot's session;
decoding happens on the reader's thread, so a burst of odometry never delays the session's
receive thread, and only the latest value of each stream is kept.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh

from client.transport.codec import CodecError, decode
from client.transport.keys import KeySpace
from schemas.robot import Odometry, SensedObstacles

log = logging.getLogger(__name__)


@dataclass
class RobotRecord:
    """Latest odometry and obstacle payloads of one robot, their monotonic receive times
    [s], whether its liveliness token is there (``online``) or was there and disappeared
    (``gone``; a robot that never declared one is neither), and ``wake``, set on new odometry
    and on liveliness changes."""

    robot_id: str
    odom_payload: bytes | None = None
    odom_at: float = 0.0
    obstacles_payload: bytes | None = None
    obstacles_at: float = 0.0
    online: bool = False
    gone: bool = False
    wake: threading.Event = field(default_factory=threading.Event)
    _decoded: dict[str, tuple[bytes, object]] = field(default_factory=dict)

    def odometry(self) -> Odometry | None:
        """The latest valid odometry (``None`` before any)."""
        return self._decode("odom", self.odom_payload, Odometry)  # type: ignore[return-value]

    def obstacles(self) -> SensedObstacles | None:
        """The latest valid obstacle report (``None`` before any)."""
        return self._decode("obstacles", self.obstacles_payload,  # type: ignore[return-value]
                            SensedObstacles)

    def _decode(self, name: str, payload: bytes | None, model: type) -> object | None:
        cached = self._decoded.get(name)
        if payload is None or (cached is not None and cached[0] is payload):
            return None if cached is None else cached[1]
        try:
            value = decode(payload, model)
        except CodecError as exc:
            log.warning("robot %s: ignoring a bad %s payload: %s", self.robot_id, name, exc)
            return None if cached is None else cached[1]
        self._decoded[name] = (payload, value)
        return value


class RobotRegistry:
    """Every robot heard of on the key space; declare its subscriptions with :meth:`attach`."""

    def __init__(self, keys: KeySpace, clock: Callable[[], float] = time.monotonic) -> None:
        self.keys = keys
        self.clock = clock
        self._robots: dict[str, RobotRecord] = {}
        self._lock = threading.Lock()

    def attach(self, session: zenoh.Session) -> list[object]:
        """Declare the odometry, obstacle and robot-liveliness subscribers on ``session``."""
        k = self.keys
        return [
            session.declare_subscriber(k.odom("*"), self._on_odom),
            session.declare_subscriber(k.obstacles("*"), self._on_obstacles),
            session.liveliness().declare_subscriber(k.robot_alive("*"), self._on_liveliness,
                                                    history=True),
        ]

    def get(self, robot_id: str) -> RobotRecord | None:
        return self._robots.get(robot_id)

    def all(self) -> list[RobotRecord]:
        with self._lock:
            return sorted(self._robots.values(), key=lambda r: r.robot_id)

    def record(self, robot_id: str) -> RobotRecord:
        """The record of ``robot_id``, created when first heard of."""
        rec = self._robots.get(robot_id)
        if rec is None:
            with self._lock:
                rec = self._robots.setdefault(robot_id, RobotRecord(robot_id))
        return rec

    # ------------------------------------------------------------------ zenoh callbacks
    def _robot(self, sample: zenoh.Sample) -> RobotRecord | None:
        rid = self.keys.robot_id_of(str(sample.key_expr))
        return None if rid is None else self.record(rid)

    def _on_odom(self, sample: zenoh.Sample) -> None:
        rec = self._robot(sample)
        if rec is not None:
            rec.odom_payload, rec.odom_at = sample.payload.to_bytes(), self.clock()
            rec.wake.set()

    def _on_obstacles(self, sample: zenoh.Sample) -> None:
        rec = self._robot(sample)
        if rec is not None:
            rec.obstacles_payload, rec.obstacles_at = sample.payload.to_bytes(), self.clock()

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        rec = self._robot(sample)
        if rec is not None:
            rec.online = sample.kind == zenoh.SampleKind.PUT
            rec.gone = not rec.online
            rec.wake.set()
            log.info("robot %s is %s", rec.robot_id, "online" if rec.online else "gone")
