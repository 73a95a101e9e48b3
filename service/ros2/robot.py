"""One ROS 2 robot's messages -> the service's odometry and obstacle reports in the map frame.

* Odometry (``header.frame_id`` must be the robot's ``frames.odom``, ``child_frame_id`` its
  ``frames.base``) is kept in a :class:`~service.ros2.history.PoseHistory` and turned into the
  map frame through the latest ``map -> odom`` (from ``tf``, from ``amcl_pose`` or fixed, per
  :class:`~service.ros2.options.Localisation`; the identity when the two frames are one).
* A scan is turned into obstacles with the base pose at the scan's stamp (from the history)
  and the laser's mount (``tf_static``'s chain from the base to the scan's frame, else the
  settings' ``laser_mount``): ``T_map_laser = T_map_odom * T_odom_base(stamp) * T_base_laser``.
* ``amcl_pose`` (in ``frames.map``) gives ``T_map_odom = T_map_base(stamp) *
  T_odom_base(stamp)^-1``.

Whatever cannot be put in the map frame is rejected with a :class:`Rejection` reason and a
message, never used as map coordinates. Not thread-safe: the caller holds the robot's lock.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from enum import StrEnum
from typing import TypeVar

from link.codec import CodecError
from link.reports import ObstacleReport, obstacle_report
from link.ros2 import (
    Pose2,
    decode_odometry,
    decode_pose_with_covariance,
    decode_scan,
    decode_tf,
)
from schemas.robot import Odometry, Pose2D

from .frames import FrameTree, NoPath, TfLoop, compose, inverse
from .history import OutOfHistory, PoseHistory
from .options import Localisation, Ros2Robot
from .scan import AllNaN, ScanConverter


class Rejection(StrEnum):
    """Why a ROS 2 message was not used (the ``reason`` label of its counter)."""

    DECODE = "decode"
    """Not the message expected on the key (truncated, another type, non-finite...)."""
    FRAME = "frame"
    """In a frame the service cannot transform to the map frame."""
    NO_LOCALISATION = "no_localisation"
    """No ``map -> odom`` yet."""
    STAMP_OLD = "stamp_old"
    STAMP_AHEAD = "stamp_ahead"
    OUT_OF_ORDER = "out_of_order"
    """Odometry not newer than the previous one."""
    NO_POSE_AT_STAMP = "no_pose_at_stamp"
    """No odometry around the stamp of a scan or an ``amcl_pose``."""
    TF_LOOP = "tf_loop"
    ALL_NAN = "all_nan"


T = TypeVar("T")


def _decoded(decode: Callable[[bytes], T], payload: bytes) -> T:
    try:
        return decode(payload)
    except CodecError as exc:
        raise Rejected(Rejection.DECODE, str(exc)) from None


class Rejected(Exception):
    """A message not used: ``reason`` and a message saying why."""

    def __init__(self, reason: Rejection, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class Ros2RobotState:
    """The frames, odometry history and localisation of one robot (``config``);
    ``wall_clock`` [s] is the clock the message stamps are checked against."""

    def __init__(self, config: Ros2Robot, wall_clock: Callable[[], float] = time.time) -> None:
        self.config = config
        self.wall_clock = wall_clock
        self.tree = FrameTree()
        self.history = PoseHistory()
        self.converter = ScanConverter(config.scan.voxel_size, config.scan.max_obstacles)
        frames = config.frames
        self.map_odom: Pose2 | None = (
            Pose2(*config.map_to_odom_fixed) if config.localisation is Localisation.FIXED
            else Pose2(0.0, 0.0, 0.0) if frames.map == frames.odom else None)
        self._odom_seq = 0
        self._scan_seq = 0

    # ------------------------------------------------------------------ checks
    def _check_stamp(self, stamp: float, what: str) -> None:
        age = self.wall_clock() - stamp
        if age > self.config.stamp_max_age:
            raise Rejected(Rejection.STAMP_OLD, f"{what} stamped {age:.1f} s ago (at most "
                           f"stamp_max_age = {self.config.stamp_max_age} s; robot clock not "
                           "synchronised, or use_sim_time?)")
        if -age > self.config.stamp_max_ahead:
            raise Rejected(Rejection.STAMP_AHEAD, f"{what} stamped {-age:.1f} s in the future "
                           f"(at most stamp_max_ahead = {self.config.stamp_max_ahead} s)")

    def _map_odom(self) -> Pose2:
        """The latest ``T_map_odom``."""
        f = self.config.frames
        if self.config.localisation is Localisation.TF and self.map_odom is None:
            try:
                return self.tree.lookup(f.map, f.odom)
            except NoPath:
                pass
        if self.map_odom is None:
            source = {Localisation.TF: f"a {f.map} -> {f.odom} transform on "
                      f"{self.config.key('tf')}",
                      Localisation.AMCL_POSE: f"a pose on {self.config.key('amcl_pose')}"}
            raise Rejected(Rejection.NO_LOCALISATION, f"no {f.map} -> {f.odom} yet (waiting "
                           f"for {source.get(self.config.localisation, 'localisation')})")
        return self.map_odom


    # ------------------------------------------------------------------ messages
    def on_odometry(self, payload: bytes) -> Odometry:
        """``nav_msgs/Odometry`` CDR -> the robot's odometry in the map frame."""
        odom = _decoded(decode_odometry, payload)
        frames = self.config.frames
        if (odom.frame_id, odom.child_frame_id) != (frames.odom, frames.base):
            raise Rejected(Rejection.FRAME, f"odometry of {odom.child_frame_id!r} in "
                           f"{odom.frame_id!r}, expected {frames.base!r} in {frames.odom!r} "
                           "(frames.odom, frames.base)")
        self._check_stamp(odom.stamp, "odometry")
        try:
            self.history.add(odom.stamp, odom.pose, odom.v, odom.omega)
        except ValueError as exc:
            raise Rejected(Rejection.OUT_OF_ORDER, str(exc)) from None
        pose = compose(self._map_odom(), odom.pose)
        self._odom_seq += 1
        return Odometry(seq=self._odom_seq, stamp=odom.stamp, frame_id="map",
                        pose=Pose2D(x=pose.x, y=pose.y, theta=pose.yaw), v=odom.v,
                        omega=odom.omega, footprint=self.config.footprint,
                        map_id=self.config.map_id)

    def on_scan(self, payload: bytes) -> ObstacleReport:
        """``sensor_msgs/LaserScan`` CDR -> obstacle circles in the map frame."""
        scan = _decoded(decode_scan, payload)
        frames = self.config.frames
        if frames.laser is not None and scan.frame_id != frames.laser:
            raise Rejected(Rejection.FRAME, f"scan in {scan.frame_id!r}, expected "
                           f"{frames.laser!r} (frames.laser)")
        self._check_stamp(scan.stamp, "scan")
        try:
            mount = self.tree.lookup(frames.base, scan.frame_id)
        except NoPath:
            if self.config.laser_mount is None:
                raise Rejected(Rejection.FRAME, f"scan in {scan.frame_id!r}: no transform to "
                               f"{frames.base!r} on {self.config.key('tf_static')} and no "
                               "laser_mount set") from None
            m = self.config.laser_mount
            mount = Pose2(m.x, m.y, m.yaw)
        map_odom = self._map_odom()
        try:
            base = self.history.at(scan.stamp)
        except OutOfHistory as exc:
            raise Rejected(Rejection.NO_POSE_AT_STAMP, f"scan: {exc}") from None
        try:
            result = self.converter.convert(scan, compose(compose(map_odom, base), mount))
        except AllNaN as exc:
            raise Rejected(Rejection.ALL_NAN, f"scan: {exc}") from None
        self._scan_seq += 1
        return obstacle_report(self._scan_seq, scan.stamp, result.circles)

    def on_tf(self, payload: bytes, static: bool) -> None:
        """``tf2_msgs/TFMessage`` CDR (``tf_static`` when ``static``): every transform that
        neither closes a loop nor (on ``tf``) has a bad stamp is stored; raises
        :class:`Rejected` for the first refused one (the others are stored)."""
        transforms = _decoded(decode_tf, payload)
        first: Rejected | None = None
        refused = 0
        for t in transforms:
            try:
                if not static:
                    self._check_stamp(t.stamp, f"transform {t.parent} -> {t.child}")
                self.tree.set(t.parent, t.child, t.transform)
            except TfLoop as exc:
                refused, first = refused + 1, first or Rejected(Rejection.TF_LOOP, str(exc))
            except Rejected as exc:
                refused, first = refused + 1, first or exc
        if first is not None:
            raise Rejected(first.reason, f"{first} ({refused} of {len(transforms)} transforms "
                           "refused)")

    def on_amcl_pose(self, payload: bytes) -> None:
        """``geometry_msgs/PoseWithCovarianceStamped`` CDR in the map frame -> ``map ->
        odom``."""
        msg = _decoded(decode_pose_with_covariance, payload)
        if msg.frame_id != self.config.frames.map:
            raise Rejected(Rejection.FRAME, f"pose in {msg.frame_id!r}, expected "
                           f"{self.config.frames.map!r} (frames.map)")
        self._check_stamp(msg.stamp, "pose")
        try:
            odom_base = self.history.at(msg.stamp)
        except OutOfHistory as exc:
            raise Rejected(Rejection.NO_POSE_AT_STAMP, f"pose: {exc}") from None
        self.map_odom = compose(msg.pose, inverse(odom_base))
