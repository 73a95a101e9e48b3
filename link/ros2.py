"""ROS 2 messages as CDR, the bytes ``zenoh-bridge-ros2dds`` forwards unchanged, via ``rosbags``.

Decoders turn a payload into a small frozen value of plain floats (and one numpy array for a
scan's ranges) once, on arrival: the service never holds ``rosbags`` message objects. Every
decoder raises :class:`~link.codec.CodecError` with the reason on a payload that is not the
message it expects: truncated or trailing bytes, a big-endian or unknown encapsulation header,
a non-finite number, a quaternion that is not a unit rotation, an empty or non-printable frame
id, a scan whose beam count disagrees with its angles. The service counts and logs them.

Planar use (REP-103: x forward, y left, z up): a pose or transform is reduced to ``x``, ``y``
[m] and ``yaw`` [rad, CCW about z]; roll and pitch are dropped (see :func:`planar_yaw`).

Stamps are ``header.stamp`` as seconds [s] (``sec + nanosec * 1e-9``), the robot's clock.

Encoders: ``geometry_msgs/msg/Twist`` (52 bytes) and ``TwistStamped`` for the commands, and the
messages a robot publishes (``Odometry``, ``LaserScan``, ``TFMessage``,
``PoseWithCovarianceStamped``) for the simulated ROS 2 robot and the tests.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

from .codec import CDR_LE_HEADER, CodecError

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
"""Message definitions of ROS 2 Humble; those used here are unchanged in Jazzy and Kilted."""

ODOMETRY = "nav_msgs/msg/Odometry"
LASER_SCAN = "sensor_msgs/msg/LaserScan"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
POSE_WITH_COVARIANCE = "geometry_msgs/msg/PoseWithCovarianceStamped"
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"

MAX_BEAMS = 20_000
"""Most ranges a scan may carry (3D lidars flattened to a scan stay far below)."""
MAX_TRANSFORMS = 1_000
"""Most transforms one ``TFMessage`` may carry."""
MAX_FRAME_ID = 128
"""Longest frame id accepted [characters]."""
UNIT_QUATERNION_TOLERANCE = 1e-3
"""``| |q| - 1 |`` above this is not a rotation."""

_T = TYPESTORE.types
_Time = _T["builtin_interfaces/msg/Time"]
_Header = _T["std_msgs/msg/Header"]
_Vector3 = _T["geometry_msgs/msg/Vector3"]
_Point = _T["geometry_msgs/msg/Point"]
_Quaternion = _T["geometry_msgs/msg/Quaternion"]
_Pose = _T["geometry_msgs/msg/Pose"]
_Twist = _T[TWIST]
_NO_COVARIANCE = np.zeros(36, dtype=np.float64)


# ------------------------------------------------------------------------------- values
@dataclass(frozen=True, slots=True)
class Pose2:
    """A planar pose or transform: ``x``, ``y`` [m], ``yaw`` [rad]."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True, slots=True)
class OdometryIn:
    """``nav_msgs/Odometry``: the pose of ``child_frame_id`` in ``frame_id`` at ``stamp`` [s],
    forward speed ``v`` [m/s] and yaw rate ``omega`` [rad/s] (the twist, in the child frame)."""

    stamp: float
    frame_id: str
    child_frame_id: str
    pose: Pose2
    v: float
    omega: float


@dataclass(frozen=True, slots=True)
class ScanIn:
    """``sensor_msgs/LaserScan`` in ``frame_id`` at ``stamp`` [s] (its first beam): beam ``i`` at
    ``angle_min + i * angle_increment`` [rad], ``ranges`` [m] (float32, as sent: returns outside
    ``[range_min, range_max]``, ``inf`` and ``nan`` are no returns)."""

    stamp: float
    frame_id: str
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: np.ndarray


@dataclass(frozen=True, slots=True)
class TransformIn:
    """One ``geometry_msgs/TransformStamped``: ``child`` frame in ``parent`` at ``stamp``."""

    stamp: float
    parent: str
    child: str
    transform: Pose2


@dataclass(frozen=True, slots=True)
class PoseIn:
    """``geometry_msgs/PoseWithCovarianceStamped`` (e.g. ``amcl_pose``): a pose in
    ``frame_id`` at ``stamp`` [s]."""

    stamp: float
    frame_id: str
    pose: Pose2


# ------------------------------------------------------------------------------- decoding
def planar_yaw(qx: float, qy: float, qz: float, qw: float) -> float:
    """The yaw [rad] of the unit quaternion ``(qx, qy, qz, qw)`` (z-y-x Euler angles)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _deserialize(payload: bytes | bytearray | memoryview, typename: str) -> Any:
    data = bytes(payload)
    if len(data) < 8 or data[:4] != CDR_LE_HEADER:
        raise CodecError(f"not a little-endian CDR {typename}: {len(data)} bytes, header "
                         f"{data[:4].hex(' ') or 'none'}")
    try:
        return TYPESTORE.deserialize_cdr(data, typename)
    except Exception as exc:  # rosbags raises assorted errors on bytes that do not fit
        raise CodecError(f"not a CDR {typename} ({len(data)} bytes): "
                         f"{type(exc).__name__}: {exc}"[:300]) from None


def _frame(value: str, what: str) -> str:
    if not value or len(value) > MAX_FRAME_ID or not value.isprintable():
        raise CodecError(f"{what} must be 1 to {MAX_FRAME_ID} printable characters, got "
                         f"{value[:MAX_FRAME_ID]!r}")
    return value.lstrip("/")  # tf2 ignores a leading slash


def _finite(what: str, *values: float) -> None:
    if not all(math.isfinite(v) for v in values):
        raise CodecError(f"{what} must be finite, got {values}")


def _stamp(header: Any) -> float:
    stamp = header.stamp
    if not 0 <= stamp.nanosec < 1_000_000_000:
        raise CodecError(f"header.stamp.nanosec must be in [0, 1e9), got {stamp.nanosec}")
    return float(stamp.sec + stamp.nanosec * 1e-9)


def _pose(position: Any, orientation: Any, what: str) -> Pose2:
    q = orientation
    _finite(what, position.x, position.y, position.z, q.x, q.y, q.z, q.w)
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if abs(norm - 1.0) > UNIT_QUATERNION_TOLERANCE:
        raise CodecError(f"{what} orientation is not a unit quaternion (norm {norm:.4g})")
    return Pose2(float(position.x), float(position.y), planar_yaw(q.x, q.y, q.z, q.w))


def decode_odometry(payload: bytes | bytearray | memoryview) -> OdometryIn:
    """``nav_msgs/msg/Odometry`` CDR -> :class:`OdometryIn`."""
    msg = _deserialize(payload, ODOMETRY)
    twist = msg.twist.twist
    _finite("odometry twist", twist.linear.x, twist.angular.z)
    return OdometryIn(_stamp(msg.header), _frame(msg.header.frame_id, "header.frame_id"),
                      _frame(msg.child_frame_id, "child_frame_id"),
                      _pose(msg.pose.pose.position, msg.pose.pose.orientation, "odometry pose"),
                      float(twist.linear.x), float(twist.angular.z))


def decode_scan(payload: bytes | bytearray | memoryview) -> ScanIn:
    """``sensor_msgs/msg/LaserScan`` CDR -> :class:`ScanIn` (the ranges stay a float32 array)."""
    msg = _deserialize(payload, LASER_SCAN)
    ranges = np.asarray(msg.ranges)
    n = len(ranges)
    _finite("scan angles and limits", msg.angle_min, msg.angle_max, msg.angle_increment,
            msg.range_min, msg.range_max)
    if not 1 <= n <= MAX_BEAMS:
        raise CodecError(f"a scan must have 1 to {MAX_BEAMS} ranges, got {n}")
    if not 0 <= msg.range_min < msg.range_max:
        raise CodecError(f"range_min must be >= 0 and below range_max, got "
                         f"[{msg.range_min}, {msg.range_max}]")
    if n > 1 and (msg.angle_increment == 0 or abs(
            msg.angle_min + (n - 1) * msg.angle_increment - msg.angle_max)
            > max(abs(msg.angle_increment), 1e-4)):
        raise CodecError(f"{n} ranges do not span angle_min {msg.angle_min:.4f} to angle_max "
                         f"{msg.angle_max:.4f} in steps of {msg.angle_increment:.6f} rad")
    return ScanIn(_stamp(msg.header), _frame(msg.header.frame_id, "header.frame_id"),
                  float(msg.angle_min), float(msg.angle_increment), float(msg.range_min),
                  float(msg.range_max), ranges)


def decode_tf(payload: bytes | bytearray | memoryview) -> list[TransformIn]:
    """``tf2_msgs/msg/TFMessage`` CDR -> its transforms (``tf`` and ``tf_static``)."""
    msg = _deserialize(payload, TF_MESSAGE)
    if len(msg.transforms) > MAX_TRANSFORMS:
        raise CodecError(f"a TFMessage may carry {MAX_TRANSFORMS} transforms, got "
                         f"{len(msg.transforms)}")
    out = []
    for i, t in enumerate(msg.transforms):
        what = f"transforms[{i}]"
        parent = _frame(t.header.frame_id, f"{what}.header.frame_id")
        child = _frame(t.child_frame_id, f"{what}.child_frame_id")
        if parent == child:
            raise CodecError(f"{what} maps frame {child!r} to itself")
        out.append(TransformIn(_stamp(t.header), parent, child,
                               _pose(t.transform.translation, t.transform.rotation, what)))
    return out


def decode_pose_with_covariance(payload: bytes | bytearray | memoryview) -> PoseIn:
    """``geometry_msgs/msg/PoseWithCovarianceStamped`` CDR -> :class:`PoseIn`."""
    msg = _deserialize(payload, POSE_WITH_COVARIANCE)
    return PoseIn(_stamp(msg.header), _frame(msg.header.frame_id, "header.frame_id"),
                  _pose(msg.pose.pose.position, msg.pose.pose.orientation, "pose"))


def _twist_values(twist: Any) -> tuple[float, float]:
    _finite("twist", twist.linear.x, twist.angular.z)
    return float(twist.linear.x), float(twist.angular.z)


def decode_twist(payload: bytes | bytearray | memoryview) -> tuple[float, float]:
    """``geometry_msgs/msg/Twist`` CDR -> ``(linear.x [m/s], angular.z [rad/s])``."""
    return _twist_values(_deserialize(payload, TWIST))


def decode_twist_stamped(payload: bytes | bytearray | memoryview) -> tuple[float, float]:
    """``geometry_msgs/msg/TwistStamped`` CDR -> ``(linear.x [m/s], angular.z [rad/s])``."""
    return _twist_values(_deserialize(payload, TWIST_STAMPED).twist)


# ------------------------------------------------------------------------------- re-stamping
def _headers(msg: Any) -> list[Any]:
    """Every ``std_msgs/Header`` of ``msg``: its own, and those of a ``TFMessage``'s
    transforms."""
    out = [msg.header] if hasattr(msg, "header") else []
    return out + [t.header for t in getattr(msg, "transforms", ())]


def restamp(payload: bytes | bytearray | memoryview, typename: str,
            to_ns: Callable[[int], int]) -> bytes:
    """The ``typename`` CDR ``payload`` with every header stamp ``t`` [ns] replaced by
    ``to_ns(t)`` (a replay in today's time); raises :class:`CodecError` when it does not
    decode."""
    msg = _deserialize(payload, typename)
    for header in _headers(msg):
        ns = to_ns(header.stamp.sec * 1_000_000_000 + header.stamp.nanosec)
        header.stamp.sec, header.stamp.nanosec = divmod(max(ns, 0), 1_000_000_000)
    return _serialize(msg, typename)


# ------------------------------------------------------------------------------- encoding
def _time(stamp: float) -> Any:
    sec = math.floor(stamp)
    nanosec = min(int(round((stamp - sec) * 1e9)), 999_999_999)
    return _Time(sec=int(sec), nanosec=nanosec)


def _header(stamp: float, frame_id: str) -> Any:
    return _Header(stamp=_time(stamp), frame_id=frame_id)


def _ros_pose(pose: Pose2) -> Any:
    half = 0.5 * pose.yaw
    return _Pose(position=_Point(x=pose.x, y=pose.y, z=0.0),
                 orientation=_Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half)))


def _serialize(message: Any, typename: str) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(message, typename))


def _twist(v: float, omega: float) -> Any:
    return _Twist(linear=_Vector3(x=v, y=0.0, z=0.0), angular=_Vector3(x=0.0, y=0.0, z=omega))


def encode_twist(v: float, omega: float) -> bytes:
    """``geometry_msgs/msg/Twist`` CDR: ``linear.x`` = ``v`` [m/s], ``angular.z`` = ``omega``
    [rad/s], the rest 0 (52 bytes)."""
    return _serialize(_twist(v, omega), TWIST)


def encode_twist_stamped(v: float, omega: float, stamp: float, frame_id: str) -> bytes:
    """``geometry_msgs/msg/TwistStamped`` CDR (Nav2 from Jazzy on): the twist of
    :func:`encode_twist` with ``header`` (``stamp`` [s], ``frame_id``, the robot's base)."""
    msg = _T[TWIST_STAMPED](header=_header(stamp, frame_id), twist=_twist(v, omega))
    return _serialize(msg, TWIST_STAMPED)


def encode_odometry(stamp: float, frame_id: str, child_frame_id: str, pose: Pose2, v: float,
                    omega: float) -> bytes:
    """``nav_msgs/msg/Odometry`` CDR with zero covariances."""
    T = _T
    msg = T[ODOMETRY](
        header=_header(stamp, frame_id), child_frame_id=child_frame_id,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=_ros_pose(pose),
                                                       covariance=_NO_COVARIANCE),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=_twist(v, omega),
                                                         covariance=_NO_COVARIANCE))
    return _serialize(msg, ODOMETRY)


def encode_scan(stamp: float, frame_id: str, angle_min: float, angle_increment: float,
                range_min: float, range_max: float, ranges: np.ndarray,
                scan_time: float = 0.0) -> bytes:
    """``sensor_msgs/msg/LaserScan`` CDR (no intensities; ``inf`` for no return, REP-117)."""
    values = np.asarray(ranges, dtype=np.float32)
    msg = _T[LASER_SCAN](
        header=_header(stamp, frame_id), angle_min=angle_min,
        angle_max=angle_min + (len(values) - 1) * angle_increment,
        angle_increment=angle_increment, time_increment=0.0, scan_time=scan_time,
        range_min=range_min, range_max=range_max, ranges=values,
        intensities=np.zeros(0, dtype=np.float32))
    return _serialize(msg, LASER_SCAN)


def encode_tf(transforms: Sequence[TransformIn]) -> bytes:
    """``tf2_msgs/msg/TFMessage`` CDR of ``transforms`` (z = 0, roll = pitch = 0)."""
    T = _T
    items = []
    for t in transforms:
        p = _ros_pose(t.transform)
        items.append(T["geometry_msgs/msg/TransformStamped"](
            header=_header(t.stamp, t.parent), child_frame_id=t.child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=_Vector3(x=p.position.x, y=p.position.y, z=0.0),
                rotation=p.orientation)))
    return _serialize(T[TF_MESSAGE](transforms=items), TF_MESSAGE)


def encode_pose_with_covariance(stamp: float, frame_id: str, pose: Pose2) -> bytes:
    """``geometry_msgs/msg/PoseWithCovarianceStamped`` CDR with a zero covariance."""
    T = _T
    msg = T[POSE_WITH_COVARIANCE](
        header=_header(stamp, frame_id),
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=_ros_pose(pose),
                                                       covariance=_NO_COVARIANCE))
    return _serialize(msg, POSE_WITH_COVARIANCE)
