"""The service's side of ROS 2 robots behind ``zenoh-bridge-ros2dds``: their topics in, their
commands out, on the bridge's key space (``{namespace}/{topic}``, CDR payloads).

Per configured robot (:class:`~service.ros2.options.Ros2Robot`) it subscribes to ``odom``,
``scan``, ``tf``, ``tf_static`` (with history: the bridge keeps the latched, transient-local
``tf_static`` for late subscribers) and, with ``localisation: amcl_pose``, ``amcl_pose``. Each
message is decoded once, on arrival, and turned into the map frame
(:class:`~service.ros2.robot.Ros2RobotState`); the results feed the robot's record in the
:class:`~service.control.registry.RobotRegistry` exactly as the native JSON keys do, so the
navigation sessions, statuses and fail-safes (a stale scan brakes and holds the robot, a lost
one fails it ``SENSOR_LOST``, stale odometry ``ROBOT_LOST``) are the same.

A message that cannot be used (bad CDR, another message type, a frame with no transform to the
map frame, a stamp too old or ahead, a TF loop, an all-NaN scan...) is counted per robot, topic
and :class:`~service.ros2.robot.Rejection` reason and logged at most once per robot per the
registry's ``log_interval``, and kept as a standing warning of the robot's record (``warnings``
of ``GET /v1/robots/{id}``, and the reason a held or failed navigation gives) until a message of
that stream is used; the stream's age is not refreshed, so a robot sending only garbage goes
stale as if silent.

Liveliness: the bridge declares no token per robot, so a ROS 2 robot is ``online`` while its
messages arrive: set on every usable odometry, cleared after ``liveliness_timeout`` [s]
without one (never ``gone``: the navigation of a silent robot fails ``ROBOT_LOST`` by its
odometry age, as for a native robot).

Commands: the service's own ``VelocityCommand`` on ``{prefix}/robots/{id}/cmd_vel`` (those this
service sent, ``source`` = its id, so each command goes out once however many replicas run) are
re-published as ``geometry_msgs/Twist`` or ``TwistStamped`` CDR on ``{namespace}/cmd_vel``.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh
import zenoh.ext

from link.codec import CDR, CodecError, decode
from link.config import Declared
from link.keys import KeySpace
from link.ros2 import encode_twist, encode_twist_stamped
from schemas.robot import LinkFault, VelocityCommand
from service.control.background import Background
from service.control.registry import RobotRecord, RobotRegistry

from .options import CommandType, Localisation, Ros2Robot, Ros2Robots
from .robot import Rejected, Rejection, Ros2RobotState

log = logging.getLogger(__name__)

INPUTS = ("odom", "scan", "tf", "tf_static", "amcl_pose")
STREAM = {"odom": "odom", "tf": "odom", "amcl_pose": "odom", "scan": "obstacles",
          "tf_static": "obstacles"}
"""The record's stream a topic's refusal is a warning of (what it keeps from being used)."""
FAULT = {Rejection.DECODE: LinkFault.UNDECODABLE, Rejection.ALL_NAN: LinkFault.UNDECODABLE,
         Rejection.OUT_OF_ORDER: LinkFault.UNDECODABLE, Rejection.STAMP_OLD: LinkFault.CLOCK_SKEW,
         Rejection.STAMP_AHEAD: LinkFault.CLOCK_SKEW}
"""The record's warning reason of a refusal (the message names the ROS 2 reason); the others
(frame, no localisation, no pose at the stamp, TF loop) are ``unknown_frame``: the data cannot
be put in the map frame."""


@dataclass
class _Robot:
    config: Ros2Robot
    state: Ros2RobotState
    lock: threading.Lock = field(default_factory=threading.Lock)
    heard_at: float = float("-inf")  # monotonic time of the last usable odometry
    last_rejection: str | None = None


class Ros2Bridge:
    """ROS 2 ``robots`` on ``registry``'s records; :meth:`open` on the service's Zenoh session.
    ``service_id``: the commands of this service are the ones re-published."""

    def __init__(self, robots: Ros2Robots, registry: RobotRegistry, keys: KeySpace,
                 service_id: str, *, liveliness_timeout: float = 1.0,
                 clock: Callable[[], float] = time.monotonic,
                 wall_clock: Callable[[], float] = time.time) -> None:
        self.registry = registry
        self.keys = keys
        self.service_id = service_id
        self.liveliness_timeout = liveliness_timeout
        self.clock = clock
        self._robots = {r.robot_id: _Robot(r, Ros2RobotState(r, wall_clock))
                        for r in robots.robots}
        self.rejected: dict[tuple[str, str, str], int] = defaultdict(int)
        """(robot id, topic, reason) -> messages not used."""
        self._count_lock = threading.Lock()
        self._declared: list[Declared] = []
        self._watch = Background(self._watch_liveliness, "ros2-liveliness")

    def last_rejection(self, robot_id: str) -> str | None:
        """Why the robot's latest refused message was refused (``None``: none so far)."""
        robot = self._robots.get(robot_id)
        return None if robot is None else robot.last_rejection

    # ------------------------------------------------------------------ life
    def open(self, session: zenoh.Session) -> Ros2Bridge:
        for robot in self._robots.values():
            cfg = robot.config
            topics = [t for t in INPUTS if t != "amcl_pose"
                      or cfg.localisation is Localisation.AMCL_POSE]
            for topic in topics:
                callback = self._callback(robot, topic)
                if topic == "tf_static":
                    self._declared.append(zenoh.ext.declare_advanced_subscriber(
                        session, cfg.key(topic), callback,
                        history=zenoh.ext.HistoryConfig(detect_late_publishers=True)))
                else:
                    self._declared.append(session.declare_subscriber(cfg.key(topic), callback))
            self._declared.append(self._relay(session, cfg))
            log.info("ROS 2 robot %s on keys %s (localisation %s, commands %s on %s)",
                     cfg.robot_id, f"{cfg.ns}/*" if cfg.ns else "*",
                     cfg.localisation.value, cfg.command.value, cfg.key("cmd_vel"))
        self._watch.start()
        return self

    def close(self) -> None:
        self._watch.stop()
        for entity in reversed(self._declared):
            entity.undeclare()
        self._declared = []

    # ------------------------------------------------------------------ inputs
    def _callback(self, robot: _Robot, topic: str) -> Callable[[zenoh.Sample], None]:
        def on_sample(sample: zenoh.Sample) -> None:
            size = len(sample.payload)
            limit = self.registry.limits.max_payload_bytes
            if size > limit:
                self._reject(robot, topic, Rejection.DECODE,
                             f"a {size}-byte payload (limit {limit} bytes) dropped unread")
                return
            try:
                self.handle(robot.config.robot_id, topic, sample.payload.to_bytes())
            except Rejected as exc:
                self._reject(robot, topic, exc.reason, str(exc))
        return on_sample

    def handle(self, robot_id: str, topic: str, payload: bytes) -> None:
        """One ``topic`` message (an :data:`INPUTS` name) of ``robot_id``; raises
        :class:`Rejected` when it is not used."""
        robot = self._robots[robot_id]
        state = robot.state
        at = self.clock()
        with robot.lock:
            if topic == "odom":
                odom = state.on_odometry(payload)
                rec = self.registry.record(robot_id)
                if rec is None:  # the registry is full (counted and logged there)
                    return
                rec.store("odom", payload, at, odom)
                robot.heard_at = at
                if not rec.online:
                    self._online(rec, True)
                rec.wake.set()
            elif topic == "scan":
                report = state.on_scan(payload)
                rec = self.registry.get(robot_id)
                if rec is not None:
                    rec.store("obstacles", payload, at, report)
            elif topic in ("tf", "tf_static"):
                state.on_tf(payload, static=topic == "tf_static")
            elif topic == "amcl_pose":
                state.on_amcl_pose(payload)
            else:
                raise ValueError(f"unknown ROS 2 input {topic!r}; choose from {INPUTS}")

    def _reject(self, robot: _Robot, topic: str, reason: Rejection, message: str) -> None:
        rid = robot.config.robot_id
        with self._count_lock:
            self.rejected[(rid, topic, reason.value)] += 1
        robot.last_rejection = f"{topic}: {message}"
        rec = self.registry.get(rid)
        if rec is not None:
            rec.flag(STREAM[topic], FAULT.get(reason, LinkFault.UNKNOWN_FRAME),
                     f"ROS 2 {topic} on {robot.config.key(topic)!r} not used ({reason.value}): "
                     f"{message[:300]}")
        self.registry.faults.warn(rid, "robot %s: ROS 2 %s message on %r not used (%s): %s",
                                  rid, topic, robot.config.key(topic), reason.value,
                                  message[:300])

    # ------------------------------------------------------------------ liveliness
    def _online(self, rec: RobotRecord, online: bool) -> None:
        rec.online = online
        log.info("ROS 2 robot %s is %s", rec.robot_id, "online (messages arrive)" if online
                 else f"silent (no usable odometry for {self.liveliness_timeout} s)")

    def _watch_liveliness(self) -> None:
        while not self._watch.stopping.wait(min(0.25, self.liveliness_timeout / 2)):
            now = self.clock()
            for rid, robot in self._robots.items():
                rec = self.registry.get(rid)
                if rec is not None and rec.online and now - robot.heard_at > \
                        self.liveliness_timeout:
                    self._online(rec, False)

    # ------------------------------------------------------------------ commands
    def _relay(self, session: zenoh.Session, cfg: Ros2Robot) -> zenoh.Subscriber:
        """Re-publish this service's commands to ``cfg``'s robot as ROS 2 CDR."""
        publisher = session.declare_publisher(
            cfg.key("cmd_vel"), encoding=CDR, express=True,
            congestion_control=zenoh.CongestionControl.DROP, priority=zenoh.Priority.REAL_TIME)
        stamped = cfg.command is CommandType.TWIST_STAMPED
        base = cfg.frames.base

        def on_command(sample: zenoh.Sample) -> None:
            try:
                cmd = decode(sample.payload.to_bytes(), VelocityCommand)
            except CodecError:
                return  # not ours to judge: the robot side counts bad commands
            if cmd.source != self.service_id:
                return
            v, w = cmd.linear.x, cmd.angular.z
            publisher.put(encode_twist_stamped(v, w, cmd.stamp, base) if stamped
                          else encode_twist(v, w))

        subscriber = session.declare_subscriber(self.keys.cmd_vel(cfg.robot_id), on_command)
        self._declared.append(publisher)
        return subscriber

    def snapshot(self) -> dict[tuple[str, str, str], int]:
        """A copy of :attr:`rejected`."""
        with self._count_lock:
            return dict(self.rejected)
