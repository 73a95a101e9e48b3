"""``fusionnav replay BAG``: rosbag2 recordings written by ``rosbags`` (SQLite and MCAP), recorded
years ago, replayed as a process into a control plane with the ROS 2 bridge: the robot's
record gets its odometry in the map frame and its scan's obstacles, nothing is rejected (the
stamps moved to today), the command topic is skipped."""

from __future__ import annotations

import math
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from link.config import ZenohSettings, free_tcp_port
from link.ros2 import (
    LASER_SCAN,
    ODOMETRY,
    TF_MESSAGE,
    TWIST,
    TYPESTORE,
    Pose2,
    TransformIn,
    decode_odometry,
    encode_odometry,
    encode_scan,
    encode_tf,
    encode_twist,
    restamp,
)
from service.control import ControlPlane
from service.ros2.bridge import Ros2Bridge
from service.ros2.options import Ros2Robot, Ros2Robots
from service.ros2.replay import topic_key
from tests.livekit import wait_for

RECORDED = 1_600_000_000  # [s] September 2020
MAP_ODOM = Pose2(1.0, -0.5, 0.0)


def write_bag(path: Path, storage: StoragePlugin) -> Path:
    """1.5 s of a robot driving at 0.2 m/s along x, 20 Hz odometry and tf, 10 Hz scans seeing a
    wall 1 m ahead of the laser, a latched laser mount, and commands (not replayed)."""
    with Writer(path, version=9, storage_plugin=storage) as bag:
        c = {name: bag.add_connection(f"/bot/{name}", kind, typestore=TYPESTORE)
             for name, kind in (("odom", ODOMETRY), ("tf", TF_MESSAGE),
                                ("tf_static", TF_MESSAGE), ("scan", LASER_SCAN),
                                ("cmd_vel", TWIST))}
        t0 = RECORDED * 1_000_000_000
        bag.write(c["tf_static"], t0, encode_tf([TransformIn(RECORDED, "base_link", "laser",
                                                             Pose2(0.1, 0.0, 0.0))]))
        ranges = np.full(36, np.inf)
        ranges[18] = 1.0  # beam 18 of 36 from -pi: straight ahead
        for k in range(30):
            t = RECORDED + 0.05 * (k + 1)
            ns = int(round(t * 1e9))
            base = Pose2(0.01 * (k + 1), 0.0, 0.0)
            bag.write(c["tf"], ns, encode_tf([TransformIn(t, "map", "odom", MAP_ODOM)]))
            bag.write(c["odom"], ns, encode_odometry(t, "odom", "base_link", base, 0.2, 0.0))
            if k % 2:
                bag.write(c["scan"], ns + 1000, encode_scan(t, "laser", -math.pi,
                                                            2 * math.pi / 36, 0.1, 3.5, ranges))
            bag.write(c["cmd_vel"], ns + 2000, encode_twist(0.2, 0.0))
    return path


def test_restamp_moves_every_header() -> None:
    tf = encode_tf([TransformIn(10.0, "a", "b", Pose2(0, 0, 0)),
                    TransformIn(11.5, "b", "c", Pose2(0, 0, 0))])
    out = TYPESTORE.deserialize_cdr(restamp(tf, TF_MESSAGE, lambda ns: ns + 2_500_000_000),
                                    TF_MESSAGE)
    assert [(t.header.stamp.sec, t.header.stamp.nanosec) for t in out.transforms] == [
        (12, 500_000_000), (14, 0)]
    odom = encode_odometry(5.0, "odom", "base", Pose2(1, 2, 0), 0.0, 0.0)
    assert decode_odometry(restamp(odom, ODOMETRY, lambda ns: ns * 2)).stamp == 10.0
    assert topic_key("/tb3/scan") == "tb3/scan" and topic_key("scan", "/bot1/") == "bot1/scan"


@pytest.fixture
def plane() -> Iterator[tuple[str, ControlPlane, Ros2Bridge]]:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    robots = Ros2Robots(robots=(Ros2Robot(robot_id="bot", frames={"laser": "laser"}),))
    with ControlPlane(ZenohSettings(listen=endpoint)) as control:
        assert control.session is not None
        bridge = Ros2Bridge(robots, control.registry, control.keys,
                            control.service_id).open(control.session)
        yield endpoint, control, bridge
        bridge.close()


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP])
def test_replay_feeds_the_service(plane, tmp_path: Path, storage: StoragePlugin) -> None:
    endpoint, control, bridge = plane
    bag = write_bag(tmp_path / "run", storage)
    seen: dict[str, object] = {}

    def watch() -> None:  # what the record held while the replay ran
        rec = control.registry.get("bot")
        if rec is not None and rec.obstacles() is not None:
            seen.setdefault("obstacles", rec.obstacles().obstacles)
            seen.setdefault("odometry", rec.odometry())

    proc = subprocess.Popen([sys.executable, "-m", "service.cli", "replay", str(bag),
                             "--connect", endpoint], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        wait_for(lambda: watch() or proc.poll() is not None, 60, "the replay to end")
        out = proc.communicate(timeout=30)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    assert "replayed 76 messages" in out and "skipped topics: /bot/cmd_vel" in out, out
    assert bridge.snapshot() == {}, bridge.snapshot()  # nothing rejected: stamps of today
    rec = control.registry.get("bot")
    odom = rec.odometry()
    assert (odom.pose.x, odom.pose.y) == pytest.approx((1.0 + 0.30, -0.5))
    assert "obstacles" in seen, out
    [o] = seen["obstacles"]
    # laser 0.1 m ahead of a base at x = 1.0 + (0.02 ... 0.3) in the map, the wall 1 m further
    assert 2.1 < o.x < 2.45 and abs(o.y + 0.5) <= 0.05
