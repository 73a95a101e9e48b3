"""link/ros2.py against messages built and serialised by ``rosbags`` itself (and a Twist packed
by hand), and every kind of bad payload: a clear CodecError, never another exception."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from link.codec import CodecError, twist_to_cdr
from link.ros2 import (
    LASER_SCAN,
    ODOMETRY,
    TF_MESSAGE,
    Pose2,
    TransformIn,
    decode_odometry,
    decode_pose_with_covariance,
    decode_scan,
    decode_tf,
    encode_odometry,
    encode_scan,
    encode_tf,
    encode_twist,
    encode_twist_stamped,
)

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types


def header(sec: int, nanosec: int, frame: str):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec,
                                                                          nanosec=nanosec),
                                    frame_id=frame)


def quaternion(yaw: float):
    return T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                             w=math.cos(yaw / 2))


def ros_odometry(x=1.5, y=-2.0, yaw=0.7, v=0.25, w=-0.4, frame="odom", child="base_link",
                 q=None) -> bytes:
    pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                       orientation=q or quaternion(yaw))
    twist = T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=v, y=0.0, z=0.0),
                                         angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=w))
    msg = T[ODOMETRY](header=header(1_700_000_000, 250_000_000, frame), child_frame_id=child,
                      pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose,
                                                                     covariance=np.zeros(36)),
                      twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist,
                                                                       covariance=np.zeros(36)))
    return bytes(TS.serialize_cdr(msg, ODOMETRY))


def ros_scan(ranges, angle_min=-math.pi, angle_max=None, inc=None, range_min=0.12,
             range_max=3.5) -> bytes:
    n = len(ranges)
    inc = (2 * math.pi / n) if inc is None else inc
    angle_max = angle_min + (n - 1) * inc if angle_max is None else angle_max
    msg = T[LASER_SCAN](header=header(1_700_000_001, 5, "base_scan"), angle_min=angle_min,
                        angle_max=angle_max, angle_increment=inc, time_increment=0.0,
                        scan_time=0.2, range_min=range_min, range_max=range_max,
                        ranges=np.asarray(ranges, dtype=np.float32),
                        intensities=np.zeros(0, dtype=np.float32))
    return bytes(TS.serialize_cdr(msg, LASER_SCAN))


def ros_tf(*edges: tuple[str, str, float, float, float]) -> bytes:
    items = [T["geometry_msgs/msg/TransformStamped"](
        header=header(1_700_000_002, 0, parent), child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.3), rotation=quaternion(yaw)))
        for parent, child, x, y, yaw in edges]
    return bytes(TS.serialize_cdr(T[TF_MESSAGE](transforms=items), TF_MESSAGE))


def test_odometry_from_rosbags() -> None:
    payload = ros_odometry()
    assert len(payload) == 724
    odom = decode_odometry(payload)
    assert (odom.frame_id, odom.child_frame_id) == ("odom", "base_link")
    assert odom.stamp == pytest.approx(1_700_000_000.25)
    assert (odom.pose.x, odom.pose.y) == (1.5, -2.0)
    assert odom.pose.yaw == pytest.approx(0.7)
    assert (odom.v, odom.omega) == (0.25, -0.4)


def test_yaw_of_a_tilted_quaternion_is_its_heading() -> None:
    # roll 0.1 then yaw 2.0 (z-y-x): the planar heading is 2.0
    cr, sr, cy, sy = math.cos(0.05), math.sin(0.05), math.cos(1.0), math.sin(1.0)
    q = T["geometry_msgs/msg/Quaternion"](x=sr * cy, y=sr * sy, z=cr * sy, w=cr * cy)
    assert decode_odometry(ros_odometry(q=q)).pose.yaw == pytest.approx(2.0)


def test_scan_from_rosbags() -> None:
    ranges = np.linspace(0.5, 2.0, 360)
    payload = ros_scan(ranges)
    scan = decode_scan(payload)
    assert scan.frame_id == "base_scan" and scan.stamp == pytest.approx(1_700_000_001)
    assert scan.ranges.shape == (360,)
    np.testing.assert_allclose(scan.ranges, ranges, rtol=1e-6)
    assert scan.angle_increment == pytest.approx(2 * math.pi / 360)
    assert (scan.range_min, scan.range_max) == pytest.approx((0.12, 3.5))


def test_tf_from_rosbags_drops_z_and_leading_slash() -> None:
    [a, b] = decode_tf(ros_tf(("map", "odom", 0.3, -0.2, 0.1), ("/odom", "base_link", 1, 2, -3)))
    assert (a.parent, a.child) == ("map", "odom")
    assert (a.transform.x, a.transform.y) == (0.3, -0.2)
    assert a.transform.yaw == pytest.approx(0.1)
    assert (b.parent, b.child, b.transform.yaw) == ("odom", "base_link", pytest.approx(-3))


def test_pose_with_covariance_from_rosbags() -> None:
    name = "geometry_msgs/msg/PoseWithCovarianceStamped"
    msg = T[name](header=header(5, 0, "map"), pose=T["geometry_msgs/msg/PoseWithCovariance"](
        pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=4, y=5, z=0),
                                         orientation=quaternion(-1.0)),
        covariance=np.eye(6).ravel()))
    pose = decode_pose_with_covariance(bytes(TS.serialize_cdr(msg, name)))
    assert (pose.frame_id, pose.stamp, pose.pose.x, pose.pose.y) == ("map", 5.0, 4.0, 5.0)
    assert pose.pose.yaw == pytest.approx(-1.0)


def test_twist_is_the_hand_packed_cdr() -> None:
    expected = b"\x00\x01\x00\x00" + struct.pack("<6d", 0.4, 0, 0, 0, 0, -0.3)
    assert encode_twist(0.4, -0.3) == expected == twist_to_cdr((0.4, 0, 0), (0, 0, -0.3))


def test_twist_stamped_reads_back_in_rosbags() -> None:
    msg = TS.deserialize_cdr(encode_twist_stamped(0.2, 0.1, 12.5, "base_link"),
                             "geometry_msgs/msg/TwistStamped")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 500_000_000)
    assert msg.header.frame_id == "base_link"
    assert (msg.twist.linear.x, msg.twist.angular.z) == (0.2, 0.1)


def test_encoders_round_trip() -> None:
    odom = decode_odometry(encode_odometry(3.0, "odom", "base", Pose2(1, 2, 3), 0.1, 0.2))
    assert (odom.pose.x, odom.pose.y, odom.v, odom.omega) == (1, 2, 0.1, 0.2)
    assert odom.pose.yaw == pytest.approx(3)
    scan = decode_scan(encode_scan(4.0, "laser", -1.0, 0.01, 0.1, 5.0, np.ones(201)))
    assert len(scan.ranges) == 201
    [t] = decode_tf(encode_tf([TransformIn(0.0, "base", "laser", Pose2(0.1, 0, 0))]))
    assert (t.parent, t.child, t.transform) == ("base", "laser", Pose2(0.1, 0, 0))


BAD = {
    "empty": b"",
    "header only": b"\x00\x01\x00\x00",
    "big endian": b"\x00\x00\x00\x00" + ros_odometry()[4:],
    "truncated": ros_odometry()[:400],
    "trailing bytes": ros_odometry() + b"\x00" * 16,
    "a scan": ros_scan(np.ones(360)),
    "a TFMessage": ros_tf(("map", "odom", 0, 0, 0)),
    "a Twist": encode_twist(0.1, 0.2),
    "JSON": b'{"stamp": 1, "pose": {"x": 0, "y": 0}}',
    "NaN pose": ros_odometry(x=math.nan),
    "infinite speed": ros_odometry(v=math.inf),
    "not a rotation": ros_odometry(q=T["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=2)),
    "empty frame": ros_odometry(frame=""),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_odometry_is_a_codec_error(name: str) -> None:
    with pytest.raises(CodecError):
        decode_odometry(BAD[name])


BAD_SCANS = {
    "an Odometry": ros_odometry(),
    "truncated": ros_scan(np.ones(360))[:900],
    "no beams": ros_scan([], inc=0.01, angle_max=0.0),
    "angles disagree with the beams": ros_scan(np.ones(360), angle_max=1.0),
    "zero increment": ros_scan(np.ones(10), inc=0.0, angle_max=-math.pi),
    "range_min above range_max": ros_scan(np.ones(10), range_min=4.0),
    "NaN limits": ros_scan(np.ones(10), range_max=math.nan),
}


@pytest.mark.parametrize("name", sorted(BAD_SCANS))
def test_bad_scan_is_a_codec_error(name: str) -> None:
    with pytest.raises(CodecError):
        decode_scan(BAD_SCANS[name])


def test_bad_tf_is_a_codec_error() -> None:
    for payload in (ros_odometry(), ros_tf(("odom", "odom", 0, 0, 0)), ros_tf()[:6],
                    ros_tf(("map", "", 0, 0, 0))):
        with pytest.raises(CodecError):
            decode_tf(payload)
    with pytest.raises(CodecError):
        decode_pose_with_covariance(ros_scan(np.ones(5)))
