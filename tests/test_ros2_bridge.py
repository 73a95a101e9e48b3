"""The ROS 2 bridge on real Zenoh sessions: a "robot" session publishes CDR built by ``rosbags``
itself on the keys zenoh-bridge-ros2dds uses; the service's registry record gets odometry and
obstacles in the map frame, bad messages are counted and logged, never used, and the service's
own commands come back out as Twist / TwistStamped CDR on ``{namespace}/cmd_vel``."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterator

import numpy as np
import pytest
import zenoh
import zenoh.ext

from link.codec import CDR
from link.config import ZenohSettings, free_tcp_port, open_session
from service.control import ControlPlane
from service.core import Twist
from service.ros2.bridge import Ros2Bridge
from service.ros2.options import Ros2Robot, Ros2Robots
from tests.livekit import wait_for
from tests.test_ros2_codec import TS, T, header, quaternion

ROBOTS = Ros2Robots(robots=(
    Ros2Robot(robot_id="tb3", frames={"base": "base_footprint"}, footprint=0.11),
    Ros2Robot(robot_id="nav2", namespace="fleet/nav2", localisation="fixed",
              map_to_odom={"x": 1.0, "y": 2.0, "yaw": math.pi / 2}, command="twist_stamped",
              laser_mount={"x": 0.1}),
))


def stamp_now():
    t = time.time()
    return header(int(t), int((t % 1) * 1e9), "")


def odometry(x: float, frame: str = "odom", child: str = "base_footprint") -> bytes:
    h = stamp_now()
    h = T["std_msgs/msg/Header"](stamp=h.stamp, frame_id=frame)
    pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=0.0, z=0.0),
                                       orientation=quaternion(0.0))
    zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    msg = T["nav_msgs/msg/Odometry"](
        header=h, child_frame_id=child,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero),
            covariance=np.zeros(36)))
    return bytes(TS.serialize_cdr(msg, "nav_msgs/msg/Odometry"))


def scan(frame: str, ranges) -> bytes:
    h = stamp_now()
    n = len(ranges)
    msg = T["sensor_msgs/msg/LaserScan"](
        header=T["std_msgs/msg/Header"](stamp=h.stamp, frame_id=frame), angle_min=0.0,
        angle_max=(n - 1) * 2 * math.pi / n, angle_increment=2 * math.pi / n,
        time_increment=0.0, scan_time=0.1, range_min=0.1, range_max=3.5,
        ranges=np.asarray(ranges, dtype=np.float32), intensities=np.zeros(0, dtype=np.float32))
    return bytes(TS.serialize_cdr(msg, "sensor_msgs/msg/LaserScan"))


def tf(parent: str, child: str, x: float, yaw: float = 0.0) -> bytes:
    h = stamp_now()
    item = T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](stamp=h.stamp, frame_id=parent), child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=x, y=0.0, z=0.1),
            rotation=quaternion(yaw)))
    return bytes(TS.serialize_cdr(T["tf2_msgs/msg/TFMessage"](transforms=[item]),
                                  "tf2_msgs/msg/TFMessage"))


@pytest.fixture(scope="module")
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_tcp_port()}"


@pytest.fixture(scope="module")
def robot(endpoint: str) -> Iterator[zenoh.Session]:
    """The robot side, declared first: its latched tf_static waits in an advanced publisher's
    cache (as the bridge keeps transient-local topics) for the service to come."""
    with open_session(ZenohSettings(listen=endpoint, timestamping=True)) as session:
        static = zenoh.ext.declare_advanced_publisher(
            session, "tb3/tf_static", encoding=CDR, cache=zenoh.ext.CacheConfig(1),
            publisher_detection=True)
        static.put(tf("base_footprint", "base_scan", -0.05))
        yield session
        static.undeclare()


@pytest.fixture(scope="module")
def plane(endpoint: str, robot: zenoh.Session) -> Iterator[tuple[ControlPlane, Ros2Bridge]]:
    with ControlPlane(ZenohSettings(connect=endpoint)) as plane:
        assert plane.session is not None
        bridge = Ros2Bridge(ROBOTS, plane.registry, plane.keys, plane.service_id,
                            liveliness_timeout=0.5).open(plane.session)
        yield plane, bridge
        bridge.close()


def feed(robot: zenoh.Session, key: str, payload: bytes) -> None:
    robot.put(key, payload, encoding=CDR)


def test_tb3_through_tf_into_the_map_frame(robot, plane) -> None:
    control, bridge = plane
    wait_for(lambda: feed(robot, "tb3/odom", odometry(1.0)) or
             bridge.last_rejection("tb3") is not None, what="the first odometry refused")
    assert "no map -> odom" in bridge.last_rejection("tb3")
    assert control.registry.get("tb3") is None  # nothing usable yet: no record

    def localised():
        feed(robot, "tb3/tf", tf("map", "odom", 0.5, math.pi))
        feed(robot, "tb3/odom", odometry(1.0))
        return control.registry.get("tb3")
    rec = wait_for(localised, what="tb3's record")
    odom = wait_for(rec.odometry)
    assert odom.frame_id == "map" and odom.footprint == 0.11
    assert (odom.pose.x, odom.pose.y, abs(odom.pose.theta)) == pytest.approx(
        (-0.5, 0.0, math.pi), abs=1e-9)
    assert rec.online

    ranges = np.full(360, np.inf)
    ranges[0] = 1.0  # straight ahead of a laser 5 cm behind the base
    wait_for(lambda: feed(robot, "tb3/scan", scan("base_scan", ranges)) or rec.obstacles(),
             what="tb3's obstacles (tf_static from the publisher's cache)")
    [o] = rec.obstacles().obstacles
    # base at -0.5 facing -x in the map, laser 5 cm behind it (x = -0.45), return 1 m ahead
    assert abs(o.x - (-1.45)) <= 0.05 and abs(o.y) <= 0.05
    assert wait_for(lambda: not rec.online, what="tb3 silent -> offline") is True
    assert not rec.gone


def test_bad_messages_are_counted_logged_and_not_used(robot, plane, caplog) -> None:
    control, bridge = plane
    caplog.set_level(logging.WARNING)
    feed(robot, "fleet/nav2/odom", odometry(0.0, child="base_link"))
    rec = wait_for(lambda: control.registry.get("nav2"), what="nav2's record")
    first = rec.odometry()
    assert (first.pose.x, first.pose.y) == pytest.approx((1.0, 2.0))
    good_at = rec.odom_at
    bad = {
        "odom": [odometry(0.0)[:300], scan("laser", [1.0]), b"not cdr",
                 odometry(0.0, frame="map", child="base_link")],
        "scan": [scan("laser", np.full(10, np.nan)), odometry(0.0)],
        "tf": [tf("odom", "odom_2", 0.0)[:50]],
    }
    for topic, payloads in bad.items():
        for payload in payloads:
            feed(robot, f"fleet/nav2/{topic}", payload)
    expected = {("nav2", "odom", "decode"): 3, ("nav2", "odom", "frame"): 1,
                ("nav2", "scan", "all_nan"): 1, ("nav2", "scan", "decode"): 1,
                ("nav2", "tf", "decode"): 1}
    wait_for(lambda: all(bridge.snapshot().get(k, 0) >= n for k, n in expected.items()),
             what=f"the refusals counted: {expected}")
    assert rec.odom_at == good_at and rec.obstacles() is None  # nothing bad was used
    warnings = {(w.reason.value, w.key.rsplit("/", 1)[-1]): w.message
                for w in rec.warnings(control.keys)}
    assert "fleet/nav2/scan" in warnings[("undecodable", "obstacles")]
    assert "'odom'" in warnings[("unknown_frame", "odom")]  # the odometry in 'map'
    feed(robot, "fleet/nav2/odom", odometry(0.0, child="base_link"))
    wait_for(lambda: ("unknown_frame", "odom") not in {
        (w.reason.value, w.key.rsplit("/", 1)[-1]) for w in rec.warnings(control.keys)},
        what="the odometry warnings cleared by a usable odometry")
    assert rec.odometry().pose.x == pytest.approx(1.0)
    lines = [r.getMessage() for r in caplog.records if "nav2" in r.getMessage()]
    assert 1 <= len(lines) < 9, lines  # rate-limited
    assert "not used" in lines[0]


def test_commands_go_out_as_ros2_cdr(robot, plane) -> None:
    control, _ = plane
    got: dict[str, list[bytes]] = {"tb3": [], "nav2": []}
    subs = [robot.declare_subscriber("tb3/cmd_vel", lambda s: got["tb3"].append(
                s.payload.to_bytes())),
            robot.declare_subscriber("fleet/nav2/cmd_vel", lambda s: got["nav2"].append(
                s.payload.to_bytes()))]
    try:
        def sent() -> bool:
            control.channel("tb3").send(Twist(0.25, -0.5))
            control.channel("nav2").send(Twist(0.1, 0.2))
            return bool(got["tb3"] and got["nav2"])
        wait_for(sent, what="the commands on the bridge keys")
        twist = TS.deserialize_cdr(got["tb3"][-1], "geometry_msgs/msg/Twist")
        assert (twist.linear.x, twist.angular.z) == (0.25, -0.5)
        stamped = TS.deserialize_cdr(got["nav2"][-1], "geometry_msgs/msg/TwistStamped")
        assert (stamped.twist.linear.x, stamped.twist.angular.z) == (0.1, 0.2)
        assert stamped.header.frame_id == "base_link"
        assert abs(stamped.header.stamp.sec - time.time()) < 60
        # another service's command on the robot's key is not this service's to forward
        robot.put(control.keys.cmd_vel("tb3"),
                  b'{"seq": 1, "stamp": 0, "source": "other", "linear": {"x": 0.9}}')
        time.sleep(0.2)  # not a timing assertion: room for a wrong forward to show up
        control.channel("tb3").send(Twist(0.0, 0.0))
        speeds = lambda: [TS.deserialize_cdr(p, "geometry_msgs/msg/Twist").linear.x  # noqa: E731
                          for p in got["tb3"]]
        wait_for(lambda: speeds()[-1] == 0.0, what="the zero command")
        assert set(speeds()) == {0.25, 0.0}
    finally:
        for sub in subs:
            sub.undeclare()
