"""The robot's end of the Zenoh link: commands in, odometry and obstacles out, and a watchdog.

Safety rules (the robot stops, i.e. gets a zero command, unless all hold):

* a command has arrived within ``command_timeout`` [s] (default 0.5 s) of the robot's clock;
* the service that sent it still holds its liveliness token (``{prefix}/services/{source}``):
  when the token disappears (the service died or closed) the robot stops at once, without
  waiting for the timeout; a frozen service is caught by the timeout or by the 1 s lease;
* the command is newer than the last one applied from the same source (``seq``) and its stamp
  is at most ``max_age`` [s] old (wall clock; ``None`` disables the check when the two clocks
  are not synchronised). Other commands are dropped and counted. A command from another source
  is accepted as a change of controller;
* its ``epoch`` (the controller lease of a replicated service) is not lower than the highest
  seen: a replica that lost the robot to another (it froze, or was cut off) and wakes up cannot
  steer it. Such commands are dropped and counted as ``fenced``.

The zenoh callbacks only validate and store; the robot's own loop calls :meth:`RobotLink.command`
at its own rate and applies what it returns.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import TracebackType

import zenoh

from link.codec import JSON, CodecError, decode, encode
from link.config import Declared
from link.keys import KeySpace, check_chunk
from schemas.robot import Odometry, Pose2D, SensedObstacle, SensedObstacles, VelocityCommand

log = logging.getLogger(__name__)

NO_COMMAND = "NO_COMMAND"
COMMAND_TIMEOUT = "COMMAND_TIMEOUT"
CONTROLLER_LOST = "CONTROLLER_LOST"


@dataclass(frozen=True, slots=True)
class LinkCommand:
    """What the robot must apply now: ``linear_x`` [m/s], ``angular_z`` [rad/s]; ``stop_reason``
    is ``None`` for a fresh command, else why the watchdog commands a stop."""

    linear_x: float
    angular_z: float
    stop_reason: str | None = None
    seq: int | None = None


@dataclass
class LinkCounters:
    """Commands ``accepted``, dropped as ``out_of_order``, ``stale``, ``invalid``, from a lost
    controller (``orphaned``) or of an old epoch (``fenced``)."""

    accepted: int = 0
    out_of_order: int = 0
    stale: int = 0
    invalid: int = 0
    orphaned: int = 0
    fenced: int = 0


class RobotLink:
    """Open with ``with RobotLink(session, "r1") as link:``; declares the robot's liveliness
    token, the ``cmd_vel`` subscriber, the odometry and obstacle publishers and the watch of the
    controlling services' liveliness. Every odometry carries ``footprint`` (radius [m], for the
    other robots' navigation) and ``map_id`` (set the attribute when the robot knows its map)
    when they are set."""

    def __init__(
        self,
        session: zenoh.Session,
        robot_id: str,
        *,
        keys: KeySpace | None = None,
        command_timeout: float = 0.5,
        max_age: float | None = 0.5,
        footprint: float | None = None,
        clock: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        if not command_timeout > 0:
            raise ValueError(f"command_timeout must be > 0 s, got {command_timeout!r}")
        if max_age is not None and not max_age > 0:
            raise ValueError(f"max_age must be > 0 s or None, got {max_age!r}")
        self.session = session
        self.robot_id = check_chunk(robot_id, "robot id")
        self.keys = keys or KeySpace()
        self.command_timeout = float(command_timeout)
        self.max_age = max_age
        self.footprint = footprint
        self.map_id: str | None = None
        self.clock = clock
        self.wall_clock = wall_clock
        self.counters = LinkCounters()
        self._lock = threading.Lock()
        self._latest: VelocityCommand | None = None
        self._received_at = 0.0
        self._last_seq: dict[str, int] = {}
        self._lost_sources: set[str] = set()
        self._services: set[str] = set()  # controlling services whose token is there
        self._controller_lost = False
        self.epoch = 0  # the highest command epoch seen
        self._odom_seq = 0
        self._obstacles_seq = 0
        self._declared: list[Declared] = []

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> RobotLink:
        s, k = self.session, self.keys
        self._declared = [
            s.liveliness().declare_subscriber(k.service_alive("*"), self._on_service_liveliness,
                                              history=True),
            s.declare_subscriber(k.cmd_vel(self.robot_id), self._on_command),
        ]
        self._odom_pub = s.declare_publisher(k.odom(self.robot_id), encoding=JSON, express=True,
                                             congestion_control=zenoh.CongestionControl.DROP)
        self._obstacles_pub = s.declare_publisher(k.obstacles(self.robot_id), encoding=JSON,
                                                  congestion_control=zenoh.CongestionControl.DROP)
        self._declared += [self._odom_pub, self._obstacles_pub,
                           s.liveliness().declare_token(k.robot_alive(self.robot_id))]
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        """Undeclare everything (the robot's liveliness token disappears)."""
        for entity in reversed(self._declared):
            entity.undeclare()
        self._declared = []

    # ------------------------------------------------------------------ robot side API
    @property
    def services(self) -> frozenset[str]:
        """The ids of the fusionnav services whose liveliness token this link sees now."""
        with self._lock:
            return frozenset(self._services)

    def command(self) -> LinkCommand:
        """The command to apply now: the latest accepted one while fresh, else a zero command
        with the reason (``NO_COMMAND``, ``COMMAND_TIMEOUT`` or ``CONTROLLER_LOST``)."""
        with self._lock:
            latest, received_at, lost = self._latest, self._received_at, self._controller_lost
        if lost:
            return LinkCommand(0.0, 0.0, CONTROLLER_LOST)
        if latest is None:
            return LinkCommand(0.0, 0.0, NO_COMMAND)
        if self.clock() - received_at > self.command_timeout:
            return LinkCommand(0.0, 0.0, COMMAND_TIMEOUT, latest.seq)
        return LinkCommand(latest.linear.x, latest.angular.z, None, latest.seq)

    def publish_odometry(self, x: float, y: float, theta: float, v: float, omega: float,
                         stamp: float | None = None, frame_id: str = "map") -> Odometry:
        """Publish the robot's pose [m, rad] and velocity [m/s, rad/s] (stamp defaults to now)."""
        self._odom_seq += 1
        msg = Odometry(seq=self._odom_seq, stamp=self.wall_clock() if stamp is None else stamp,
                       frame_id=frame_id, pose=Pose2D(x=x, y=y, theta=theta), v=v, omega=omega,
                       footprint=self.footprint, map_id=self.map_id)
        self._odom_pub.put(encode(msg))
        return msg

    def publish_obstacles(self, obstacles: Sequence[SensedObstacle], stamp: float | None = None,
                          frame_id: str = "map") -> SensedObstacles:
        """Publish everything the sensor sees now (an empty sequence: nothing in range)."""
        self._obstacles_seq += 1
        msg = SensedObstacles(seq=self._obstacles_seq, frame_id=frame_id,
                              stamp=self.wall_clock() if stamp is None else stamp,
                              obstacles=list(obstacles))
        self._obstacles_pub.put(encode(msg))
        return msg

    # ------------------------------------------------------------------ zenoh callbacks
    def _on_command(self, sample: zenoh.Sample) -> None:
        try:
            cmd = decode(sample.payload.to_bytes(), VelocityCommand)
        except CodecError as exc:
            self.counters.invalid += 1
            log.warning("robot %s: dropped command: %s", self.robot_id, exc)
            return
        now = self.clock()
        with self._lock:
            if cmd.source in self._lost_sources:
                self.counters.orphaned += 1
                return
            if cmd.epoch < self.epoch:
                self.counters.fenced += 1
                return
            if cmd.seq <= self._last_seq.get(cmd.source, -1):
                self.counters.out_of_order += 1
                return
            if self.max_age is not None and self.wall_clock() - cmd.stamp > self.max_age:
                self.counters.stale += 1
                return
            self.epoch = cmd.epoch
            self._last_seq[cmd.source] = cmd.seq
            self._latest, self._received_at = cmd, now
            self._controller_lost = False
            self.counters.accepted += 1

    def _on_service_liveliness(self, sample: zenoh.Sample) -> None:
        sid = self.keys.service_id_of(str(sample.key_expr))
        if sid is None:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.DELETE:
                self._services.discard(sid)
                self._lost_sources.add(sid)
                if self._latest is not None and self._latest.source == sid:
                    self._controller_lost = True
                    log.warning("robot %s: controlling service %s is gone; stopping",
                                self.robot_id, sid)
            else:
                self._services.add(sid)
                self._lost_sources.discard(sid)
