"""ROS 2 inputs into the map frame without Zenoh: planar transforms, the frame tree (TF loops),
the odometry history, scan -> obstacles, and one robot's state rejecting what it cannot place."""

from __future__ import annotations

import math

import numpy as np
import pytest

from link.ros2 import (
    Pose2,
    TransformIn,
    decode_scan,
    encode_odometry,
    encode_pose_with_covariance,
    encode_scan,
    encode_tf,
)
from service.ros2.frames import FrameTree, NoPath, TfLoop, compose, inverse
from service.ros2.history import OutOfHistory, PoseHistory
from service.ros2.options import Ros2Robot, Ros2Robots, load_robots
from service.ros2.robot import Rejected, Rejection, Ros2RobotState
from service.ros2.scan import AllNaN, ScanConverter

NOW = 1_800_000_000.0


def close(a: Pose2, b: Pose2, tol: float = 1e-9) -> bool:
    return (abs(a.x - b.x) < tol and abs(a.y - b.y) < tol
            and abs(math.remainder(a.yaw - b.yaw, math.tau)) < tol)


def test_compose_and_inverse() -> None:
    a, b = Pose2(1.0, 2.0, math.pi / 2), Pose2(0.5, 0.0, 0.3)
    assert close(compose(a, b), Pose2(1.0, 2.5, math.pi / 2 + 0.3))
    assert close(compose(a, inverse(a)), Pose2(0, 0, 0))
    assert close(compose(inverse(a), compose(a, b)), b)


def test_tree_chains_like_a_turtlebot3() -> None:
    tree = FrameTree()
    tree.set("base_footprint", "base_link", Pose2(0.0, 0.0, 0.0))
    tree.set("base_link", "base_scan", Pose2(-0.064, 0.0, 0.0))
    tree.set("odom", "base_footprint", Pose2(2.0, 1.0, math.pi))
    assert close(tree.lookup("base_footprint", "base_scan"), Pose2(-0.064, 0, 0))
    assert close(tree.lookup("base_scan", "base_footprint"), Pose2(0.064, 0, 0))
    assert close(tree.lookup("odom", "base_scan"), Pose2(2.064, 1.0, math.pi))
    with pytest.raises(NoPath):
        tree.lookup("map", "odom")


def test_tree_refuses_loops_and_keeps_working() -> None:
    tree = FrameTree()
    tree.set("map", "odom", Pose2(1, 0, 0))
    tree.set("odom", "base", Pose2(1, 0, 0))
    for parent, child in (("base", "map"), ("base", "odom"), ("odom", "map")):
        with pytest.raises(TfLoop):
            tree.set(parent, child, Pose2(0, 0, 0))
    assert close(tree.lookup("map", "base"), Pose2(2, 0, 0))
    tree.set("map", "base", Pose2(5, 0, 0))  # re-parenting without a loop is fine (tf2's rule)
    assert close(tree.lookup("map", "base"), Pose2(5, 0, 0))


def test_history_interpolates_extrapolates_and_refuses() -> None:
    h = PoseHistory(capacity=4, max_extrapolation=0.2)
    with pytest.raises(OutOfHistory):
        h.at(0.0)
    h.add(1.0, Pose2(0, 0, 3.0), 1.0, 0.0)
    h.add(2.0, Pose2(1, 0, -3.0), 1.0, 0.0)  # across +-pi: the shorter arc
    p = h.at(1.5)
    assert (p.x, p.y) == (0.5, 0.0) and abs(abs(p.yaw) - math.pi) < 1e-9
    with pytest.raises(ValueError):
        h.add(2.0, Pose2(1, 0, 0), 0, 0)
    q = h.at(2.1)  # 0.1 s ahead at 1 m/s along the heading -3.0
    assert q.x == pytest.approx(1 + 0.1 * math.cos(-3.0))
    with pytest.raises(OutOfHistory):
        h.at(2.3)
    for k in range(3, 12):
        h.add(float(k), Pose2(k, 0, 0), 1.0, 0.0)
    assert len(h) == 4
    assert h.at(9.25).x == pytest.approx(9.25)
    with pytest.raises(OutOfHistory):
        h.at(7.5)  # older than the 4 samples kept


def reference(ranges, angles, laser: Pose2, voxel: float, cap: int) -> np.ndarray:
    """The circles of the module docstring, return by return in plain Python."""
    cells: dict[tuple[int, int], list[tuple[float, float, float]]] = {}
    for r, a in zip(ranges, angles, strict=True):
        if not (0.05 <= r <= 3.5):
            continue
        x, y = laser.x + r * math.cos(laser.yaw + a), laser.y + r * math.sin(laser.yaw + a)
        cells.setdefault((math.floor(x / voxel), math.floor(y / voxel)), []).append((x, y, r))
    out = []
    for returns in sorted(cells.values(), key=lambda rs: min(r for _, _, r in rs))[:cap]:
        cx = sum(x for x, _, _ in returns) / len(returns)
        cy = sum(y for _, y, _ in returns) / len(returns)
        spread = max(math.hypot(x - cx, y - cy) for x, y, _ in returns)
        gap = min(r for _, _, r in returns) * math.sin(abs(angles[1] - angles[0]) / 2)
        out.append((cx, cy, max(spread, gap)))
    return np.array(out)


def test_scan_drops_bad_ranges_and_bins_on_a_voxel_grid() -> None:
    conv = ScanConverter(voxel_size=0.1, max_obstacles=100)
    ranges = np.array([1.0, np.nan, np.inf, -np.inf, 0.01, 9.0, 1.02, 2.01], dtype=np.float32)
    scan = decode_scan(encode_scan(NOW, "laser", 0.0, 0.001, 0.05, 3.5, ranges))
    out = conv.convert(scan, Pose2(0.0, 0.0, 0.0))
    assert out.returns == 3 and out.beams == 8
    # 1.0 and 1.02 (0.006 rad apart) share the cell [1.0, 1.1) x [0, 0.1): one circle on
    # their mean covering both; 2.01 gets its own, of half the gap between two beams there
    angles = 0.001 * np.arange(8)
    np.testing.assert_allclose(out.circles, reference(ranges.astype(float), angles,
                                                      Pose2(0, 0, 0), 0.1, 100), rtol=1e-6)
    assert out.circles[0, 2] == pytest.approx(math.hypot(1.02 * math.cos(0.006) - 1.0,
                                                         1.02 * math.sin(0.006)) / 2, rel=1e-5)
    assert out.circles[1, 2] == pytest.approx(2.01 * math.sin(0.0005), rel=1e-5)
    for r, a in ((1.0, 0.0), (1.02, 0.006), (2.01, 0.007)):  # each return inside a circle
        p = np.array([r * math.cos(a), r * math.sin(a)])
        assert np.min(np.hypot(*(out.circles[:, :2] - p).T) - out.circles[:, 2]) <= 1e-6


def test_scan_keeps_the_nearest_cells_and_moves_with_the_laser() -> None:
    conv = ScanConverter(voxel_size=0.05, max_obstacles=10)
    n = 360
    ranges = np.linspace(0.5, 3.0, n).astype(np.float32)
    scan = decode_scan(encode_scan(NOW, "laser", -math.pi, 2 * math.pi / n, 0.1, 3.5, ranges))
    laser = Pose2(2.01, 3.01, math.pi / 2)
    out = conv.convert(scan, laser)
    assert len(out.circles) == 10
    angles = -math.pi + 2 * math.pi / n * np.arange(n)
    np.testing.assert_allclose(out.circles, reference(ranges.astype(float), angles, laser,
                                                      0.05, 10), rtol=1e-6, atol=1e-9)
    # beam 0 points backwards from a laser facing +y: the nearest return is below the laser
    assert out.circles[0, 1] < 3.01 - 0.4 and abs(out.circles[0, 0] - 2.01) < 0.05


def test_all_nan_scan_and_nothing_in_range() -> None:
    conv = ScanConverter()
    nan = decode_scan(encode_scan(NOW, "laser", 0.0, 0.01, 0.1, 3.5, np.full(50, np.nan)))
    with pytest.raises(AllNaN):
        conv.convert(nan, Pose2(0, 0, 0))
    clear = decode_scan(encode_scan(NOW, "laser", 0.0, 0.01, 0.1, 3.5, np.full(50, np.inf)))
    assert len(conv.convert(clear, Pose2(0, 0, 0)).circles) == 0


# ------------------------------------------------------------------ one robot's state
def state(**config) -> Ros2RobotState:
    return Ros2RobotState(Ros2Robot(robot_id="r1", **config), wall_clock=lambda: NOW)


def odom(t: float, pose: Pose2, v: float = 0.0, frame: str = "odom",
         child: str = "base_link") -> bytes:
    return encode_odometry(t, frame, child, pose, v, 0.0)


def tf(*edges: tuple[str, str, Pose2], t: float = NOW) -> bytes:
    return encode_tf([TransformIn(t, p, c, x) for p, c, x in edges])


def rejected(call, reason: Rejection) -> str:
    with pytest.raises(Rejected) as exc:
        call()
    assert exc.value.reason is reason, exc.value
    return str(exc.value)


def test_odometry_goes_to_the_map_through_tf() -> None:
    s = state()
    why = rejected(lambda: s.on_odometry(odom(NOW, Pose2(1, 0, 0))), Rejection.NO_LOCALISATION)
    assert "r1/tf" in why
    s.on_tf(tf(("map", "odom", Pose2(0.3, -0.2, math.pi / 2))), static=False)
    o = s.on_odometry(odom(NOW + 0.05, Pose2(1, 0, 0), v=0.4))
    assert o.frame_id == "map" and (o.v, o.omega) == (0.4, 0.0)
    assert (o.pose.x, o.pose.y, o.pose.theta) == pytest.approx((0.3, 0.8, math.pi / 2))


def test_frames_that_do_not_fit_are_rejected() -> None:
    s = state(localisation="fixed", map_to_odom={"x": 1.0})
    why = rejected(lambda: s.on_odometry(odom(NOW, Pose2(0, 0, 0), frame="map")),
                   Rejection.FRAME)
    assert "'odom'" in why and "'map'" in why
    rejected(lambda: s.on_odometry(odom(NOW, Pose2(0, 0, 0), child="base_footprint")),
             Rejection.FRAME)
    s.on_odometry(odom(NOW, Pose2(0, 0, 0)))
    scan = encode_scan(NOW, "base_scan", 0.0, 0.1, 0.1, 3.5, np.ones(10))
    why = rejected(lambda: s.on_scan(scan), Rejection.FRAME)
    assert "base_scan" in why and "laser_mount" in why
    pinned = state(frames={"laser": "laser"}, localisation="fixed",
                   laser_mount={"x": 0.1})
    pinned.on_odometry(odom(NOW, Pose2(0, 0, 0)))
    rejected(lambda: pinned.on_scan(scan), Rejection.FRAME)


def test_stamps_far_off_are_rejected() -> None:
    s = state(localisation="fixed")
    why = rejected(lambda: s.on_odometry(odom(NOW - 3600, Pose2(0, 0, 0))), Rejection.STAMP_OLD)
    assert "3600" in why
    rejected(lambda: s.on_odometry(odom(NOW + 60, Pose2(0, 0, 0))), Rejection.STAMP_AHEAD)
    s.on_odometry(odom(NOW, Pose2(0, 0, 0)))
    rejected(lambda: s.on_odometry(odom(NOW - 0.1, Pose2(0, 0, 0))), Rejection.OUT_OF_ORDER)
    rejected(lambda: s.on_tf(tf(("map", "odom", Pose2(0, 0, 0)), t=NOW - 3600), static=False),
             Rejection.STAMP_OLD)
    s.on_tf(tf(("base_link", "laser", Pose2(0, 0, 0)), t=0.0), static=True)  # static: any stamp


def test_tf_loop_is_rejected_and_the_rest_is_kept() -> None:
    s = state()
    s.on_tf(tf(("base_link", "laser", Pose2(0.1, 0, 0))), static=True)
    why = rejected(lambda: s.on_tf(tf(("map", "odom", Pose2(1, 0, 0)),
                                      ("laser", "base_link", Pose2(0, 0, 0))), static=False),
                   Rejection.TF_LOOP)
    assert "1 of 2" in why
    assert s.on_odometry(odom(NOW, Pose2(0, 0, 0))).pose.x == pytest.approx(1.0)


def test_scan_uses_the_pose_at_its_stamp_and_the_mount() -> None:
    s = state(localisation="fixed", map_to_odom={"x": 0.3, "y": 0.0, "yaw": 0.0})
    s.on_tf(tf(("base_link", "laser", Pose2(0.1, 0.0, 0.0))), static=True)
    for k in range(11):  # 1 m/s along x over one second
        s.on_odometry(odom(NOW - 1 + 0.1 * k, Pose2(0.1 * k, 0, 0), v=1.0))
    ranges = np.full(4, np.inf, dtype=np.float32)
    ranges[0] = 1.0  # straight ahead
    payload = encode_scan(NOW - 0.55, "laser", 0.0, math.pi / 2, 0.1, 3.5, ranges)
    [o] = s.on_scan(payload).obstacles
    # base at x = 0.45 in odom, 0.75 in the map; laser 0.1 ahead; the return 1 m further
    hit = 0.3 + 0.45 + 0.1 + 1.0
    assert abs(o.x - hit) <= 0.05 and abs(o.y) <= 0.05
    rejected(lambda: s.on_scan(encode_scan(NOW - 1.5, "laser", 0.0, 0.1, 0.1, 3.5, ranges)),
             Rejection.NO_POSE_AT_STAMP)
    nan = encode_scan(NOW, "laser", 0.0, 0.1, 0.1, 3.5, np.full(4, np.nan))
    rejected(lambda: s.on_scan(nan), Rejection.ALL_NAN)
    rejected(lambda: s.on_scan(b"\x00\x01\x00\x00garbage"), Rejection.DECODE)


def test_amcl_pose_sets_map_to_odom_at_its_stamp() -> None:
    s = state(localisation="amcl_pose")
    rejected(lambda: s.on_odometry(odom(NOW - 1.0, Pose2(0, 0, 0))), Rejection.NO_LOCALISATION)
    rejected(lambda: s.on_odometry(odom(NOW - 0.5, Pose2(1.0, 0, 0))),  # kept in the history
             Rejection.NO_LOCALISATION)
    # the base was at (1, 0) in odom at NOW - 0.5 and AMCL says it was at (5, 5) facing +y
    s.on_amcl_pose(encode_pose_with_covariance(NOW - 0.5, "map", Pose2(5, 5, math.pi / 2)))
    o = s.on_odometry(odom(NOW, Pose2(2.0, 0, 0)))
    assert (o.pose.x, o.pose.y, o.pose.theta) == pytest.approx((5.0, 6.0, math.pi / 2))
    rejected(lambda: s.on_amcl_pose(encode_pose_with_covariance(NOW, "odom", Pose2(0, 0, 0))),
             Rejection.FRAME)


def test_settings_defaults_keys_and_uniqueness(tmp_path) -> None:
    r = Ros2Robot(robot_id="tb3")
    assert (r.key("odom"), r.key("cmd_vel")) == ("tb3/odom", "tb3/cmd_vel")
    solo = Ros2Robot(robot_id="solo", namespace="")
    assert solo.key("scan") == "scan"
    assert Ros2Robot(robot_id="a", namespace="/fleet/a/").key("tf") == "fleet/a/tf"
    with pytest.raises(ValueError, match="unique"):
        Ros2Robots(robots=(r, r))
    with pytest.raises(ValueError, match="share the key"):
        Ros2Robots(robots=(Ros2Robot(robot_id="a", namespace="x"),
                           Ros2Robot(robot_id="b", namespace="x")))
    with pytest.raises(ValueError):
        Ros2Robot(robot_id="a", namespace="bad ns")
    with pytest.raises(ValueError):
        Ros2Robot(robot_id="a", localisation="gps")
    path = tmp_path / "robots.yaml"
    path.write_text("robots:\n  - robot_id: tb3\n    frames: {base: base_footprint}\n")
    loaded = load_robots('[{"robot_id": "r2", "command": "twist_stamped"}]', path)
    assert [x.robot_id for x in loaded.robots] == ["r2", "tb3"]
    assert loaded.robots[1].frames.base == "base_footprint"


# ------------------------------------------------------------------ the offline ROS 2 path
def test_offline_run_through_the_ros2_path_arrives_clear_of_a_sensed_obstacle() -> None:
    from service.core import GridMap, Obstacle, RobotState
    from service.offline import RunOptions, run_simulation
    from service.sim import RangeSensor
    from service.sim.ros2 import Drift, Ros2Perception

    seen = Ros2Perception(laser_x=0.1, drift=Drift(0.3, -0.2, 0.05, 0.01, 0.0, 0.002))
    truth = RobotState(2.0, 1.0, 0.5, 0.3, 0.1, 0.0)
    state, none = seen.perceive(truth, None, 4.0)
    assert none is None
    assert (state.x, state.y, state.theta) == pytest.approx((2.0, 1.0, 0.5))
    assert seen.sensor_pose(truth)[:2] == pytest.approx((2.0 + 0.1 * math.cos(0.5),
                                                         1.0 + 0.1 * math.sin(0.5)))
    data = np.zeros((12, 24), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    grid = GridMap(data, 0.5)
    scan = RangeSensor().scan(grid, seen.sensor_pose(truth))
    _, report = seen.perceive(truth, scan, 4.05)
    hits = scan.points
    centres = np.array([(o.x, o.y) for o in report])
    radii = np.array([o.radius for o in report])
    assert (np.hypot(*(hits[:, None, :] - centres[None]).transpose(2, 0, 1)) - radii).min(
        axis=1).max() \
        <= 1e-9  # every return inside a circle, at its true place

    options = RunOptions(perception=lambda: Ros2Perception(laser_x=0.1), max_time=120)
    out = run_simulation(grid, (3.0, 3.0, 0.0), (10.5, 3.0), [Obstacle(6.5, 3.0, 0.3)],
                         options=options)
    assert out.success and out.collisions == 0, out.message
    assert out.min_clearance > 0.0
