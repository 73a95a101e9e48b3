"""The simulated robot as a ROS 2 robot behind ``zenoh-bridge-ros2dds``: exactly the keys and CDR
bytes the bridge would put on Zenoh for a robot in ROS 2 namespace ``ns`` (no fusionnav key,
no liveliness token).

* ``{ns}/odom``: ``nav_msgs/Odometry`` of ``base`` in ``odom``, every tick;
* ``{ns}/tf``: ``map -> odom`` (drifting: the odometry frame moves away from the map as wheel
  odometry does, :class:`Drift`) and ``odom -> base``, every tick, before the odometry;
* ``{ns}/tf_static``: ``base -> laser``, the laser mounted ``laser_x`` [m] ahead of the base,
  once, latched (an advanced publisher with a cache, as the bridge serves a transient-local
  topic to late subscribers; the session needs timestamping);
* ``{ns}/scan``: ``sensor_msgs/LaserScan`` in ``laser`` cast from the mount, every
  ``scan_every`` ticks (``inf`` for no return);
* ``{ns}/cmd_vel``: ``geometry_msgs/Twist`` (or ``TwistStamped``) commands in, with the
  watchdog of a careful robot: a zero command when none came for ``command_timeout`` [s].

Stamps are wall-clock seconds (``time.time()``) at publication.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Any

import numpy as np
import zenoh
import zenoh.ext

from client.robot_link import COMMAND_TIMEOUT, NO_COMMAND, LinkCommand
from link.codec import CDR, CodecError
from link.config import Declared
from link.ros2 import (
    Pose2,
    TransformIn,
    decode_twist,
    decode_twist_stamped,
    encode_odometry,
    encode_scan,
    encode_tf,
)
from service.core import Obstacle, RobotState
from service.ros2.frames import compose, inverse
from service.ros2.options import Ros2Robot
from service.ros2.robot import Ros2RobotState

from .process import SimLoop
from .sensor import Scan


@dataclass(frozen=True)
class Drift:
    """``map -> odom`` at sim time ``t`` [s]: ``(x0 + vx t, y0 + vy t, yaw0 + w t)`` [m, rad]."""

    x0: float = 0.3
    y0: float = -0.2
    yaw0: float = 0.05
    vx: float = 0.01
    vy: float = 0.005
    w: float = 0.002

    def at(self, t: float) -> Pose2:
        return Pose2(self.x0 + self.vx * t, self.y0 + self.vy * t, self.yaw0 + self.w * t)


def odom_pose(drift: Drift, state: RobotState, t: float) -> Pose2:
    """The base at the true ``state`` in the odometry frame, ``map -> odom`` being the drift at
    sim time ``t`` [s]."""
    return compose(inverse(drift.at(t)), Pose2(state.x, state.y, state.theta))


def mounted(state: RobotState, mount: Pose2) -> tuple[float, float, float]:
    """The laser's pose (x, y [m], heading [rad]) in the map with the base at ``state``."""
    p = compose(Pose2(state.x, state.y, state.theta), mount)
    return p.x, p.y, p.yaw


@dataclass(frozen=True)
class Ros2Frames:
    """Frame ids the simulated robot uses."""

    map: str = "map"
    odom: str = "odom"
    base: str = "base_link"
    laser: str = "laser"


class Ros2SimLink:
    """Open with ``with Ros2SimLink(session, "tb3") as link:``."""

    def __init__(self, session: zenoh.Session, namespace: str, *,
                 frames: Ros2Frames = Ros2Frames(), laser_x: float = 0.1,
                 drift: Drift = Drift(), command_timeout: float = 0.5,
                 twist_stamped: bool = False,
                 clock: Callable[[], float] = time.monotonic,
                 wall_clock: Callable[[], float] = time.time) -> None:
        if not command_timeout > 0:
            raise ValueError(f"command_timeout must be > 0 s, got {command_timeout!r}")
        self.session = session
        self.ns = namespace.strip("/")
        self.frames = frames
        self.mount = Pose2(laser_x, 0.0, 0.0)
        self.drift = drift
        self.command_timeout = command_timeout
        self._decode = decode_twist_stamped if twist_stamped else decode_twist
        self.clock = clock
        self.wall_clock = wall_clock
        self.bad_commands = 0
        self._lock = threading.Lock()
        self._latest: tuple[float, float, float] | None = None  # (received at, v, omega)
        self._seq = 0
        self._declared: list[Declared] = []

    def key(self, topic: str) -> str:
        return f"{self.ns}/{topic}" if self.ns else topic

    def __enter__(self) -> Ros2SimLink:
        s = self.session
        pub: dict[str, Any] = {"encoding": CDR, "congestion_control": zenoh.CongestionControl.DROP}
        self._odom = s.declare_publisher(self.key("odom"), express=True, **pub)
        self._scan = s.declare_publisher(self.key("scan"), **pub)
        self._tf = s.declare_publisher(self.key("tf"), express=True, **pub)
        self._static = zenoh.ext.declare_advanced_publisher(
            s, self.key("tf_static"), encoding=CDR, cache=zenoh.ext.CacheConfig(1),
            publisher_detection=True)
        f = self.frames
        self._static.put(encode_tf([TransformIn(self.wall_clock(), f.base, f.laser,
                                                self.mount)]))
        self._declared = [s.declare_subscriber(self.key("cmd_vel"), self._on_command),
                          self._odom, self._scan, self._tf, self._static]
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        for entity in reversed(self._declared):
            entity.undeclare()
        self._declared = []

    def _on_command(self, sample: zenoh.Sample) -> None:
        try:
            v, omega = self._decode(sample.payload.to_bytes())
        except CodecError:
            self.bad_commands += 1
            return
        with self._lock:
            self._seq += 1
            self._latest = (self.clock(), v, omega)

    def command(self) -> LinkCommand:
        """The latest command while fresh, else a zero command and why."""
        with self._lock:
            latest, seq = self._latest, self._seq
        if latest is None:
            return LinkCommand(0.0, 0.0, NO_COMMAND)
        at, v, omega = latest
        if self.clock() - at > self.command_timeout:
            return LinkCommand(0.0, 0.0, COMMAND_TIMEOUT, seq)
        return LinkCommand(v, omega, None, seq)

    def publish_state(self, state: RobotState, sim_time: float) -> None:
        """tf (``map -> odom``, ``odom -> base``), then the odometry."""
        now, f = self.wall_clock(), self.frames
        base = odom_pose(self.drift, state, sim_time)
        self._tf.put(encode_tf([TransformIn(now, f.map, f.odom, self.drift.at(sim_time)),
                                TransformIn(now, f.odom, f.base, base)]))
        self._odom.put(encode_odometry(now, f.odom, f.base, base, state.v, state.omega))

    def publish_scan(self, scan: Scan, max_range: float, range_min: float = 0.05) -> None:
        """A full-circle ``LaserScan`` of ``scan`` (beam 0 pointing backwards, CCW)."""
        n = len(scan.ranges)
        self._scan.put(encode_scan(self.wall_clock(), self.frames.laser, -np.pi, 2 * np.pi / n,
                                   range_min, max_range, scan.ranges))


class Ros2SimRobot(SimLoop):
    """The simulated robot on a :class:`Ros2SimLink` (its range sensor must cover the full
    circle)."""

    link: Ros2SimLink

    def sensor_pose(self, state: RobotState) -> tuple[float, float, float]:
        return mounted(state, self.link.mount)

    def emit(self, state: RobotState, scan: Scan | None) -> None:
        if scan is not None:
            self.link.publish_scan(scan, self.sensor.options.max_range)
        self.link.publish_state(state, self.sim.time)


class Ros2Perception:
    """The offline run's robot seen through the ROS 2 path (:class:`service.offline.Perception`,
    simulated time): its odometry in a drifting ``odom`` frame, ``tf`` with the drift and
    ``tf_static`` with the laser ``laser_x`` [m] ahead of the base, the scan (full circle,
    ``max_range`` [m]) cast from that laser; each encoded as CDR and read back by the service's
    :class:`~service.ros2.robot.Ros2RobotState`, as a bridged robot's messages are. Stamps are
    ``epoch`` [s] plus the simulated time."""

    def __init__(self, laser_x: float = 0.1, drift: Drift = Drift(), max_range: float = 3.0,
                 frames: Ros2Frames = Ros2Frames(), epoch: float = 1_800_000_000.0) -> None:
        self.frames, self.drift, self.epoch = frames, drift, epoch
        self.max_range = max_range
        self.mount = Pose2(laser_x, 0.0, 0.0)
        self.now = epoch
        self.state = Ros2RobotState(
            Ros2Robot(robot_id="sim", frames={"map": frames.map, "odom": frames.odom,
                                              "base": frames.base, "laser": frames.laser}),
            wall_clock=lambda: self.now)
        self.state.on_tf(encode_tf([TransformIn(epoch, frames.base, frames.laser, self.mount)]),
                         static=True)

    def sensor_pose(self, state: RobotState) -> tuple[float, float, float]:
        return mounted(state, self.mount)

    def perceive(self, state: RobotState, scan: Scan | None,
                 t: float) -> tuple[RobotState, list[Obstacle] | None]:
        self.now = stamp = self.epoch + t
        f, map_odom = self.frames, self.drift.at(t)
        base = odom_pose(self.drift, state, t)
        self.state.on_tf(encode_tf([TransformIn(stamp, f.map, f.odom, map_odom)]), static=False)
        odom = self.state.on_odometry(encode_odometry(stamp, f.odom, f.base, base, state.v,
                                                      state.omega))
        seen = RobotState(odom.pose.x, odom.pose.y, odom.pose.theta, odom.v, odom.omega,
                          state.stamp)
        if scan is None:
            return seen, None
        n = len(scan.ranges)
        payload = encode_scan(stamp, f.laser, -np.pi, 2 * np.pi / n, 0.0, self.max_range,
                              scan.ranges)
        return seen, [Obstacle(*c) for c in self.state.on_scan(payload).circles.tolist()]
