"""ROS 2 input benchmarks: ``python -m bench ros2``.

A 360-beam ``sensor_msgs/LaserScan`` (CDR, as zenoh-bridge-ros2dds forwards it) cast by the
simulated sensor in a 12 m x 8 m room from a laser 0.1 m ahead of the base (about a third of the
beams see nothing: ``inf``), turned into obstacle circles in the map frame:

* ``decode``: CDR -> the scan's values (``link.ros2.decode_scan``, rosbags);
* ``convert``: ranges -> circles (``ScanConverter.convert``: filter, transform, voxel grid, one
  circle per cell, cap);
* ``scan -> obstacles``: the whole path the service runs per scan (``Ros2RobotState.on_scan``:
  decode, frame checks, the mount from ``tf_static``, the pose at the scan's stamp from the
  odometry history, convert) and the first read of the report's obstacle list (what the
  navigation session reads). Target: median <= 0.5 ms;
* peer: the same conversion written beam by beam in Python, as a hand-written bridge would
  (``math.cos``/``math.sin`` per beam, a dict as the voxel grid), on the decoded scan.

Also ``odometry -> map frame`` (``Ros2RobotState.on_odometry``), what each odometry message
costs before the session steps on it (no target). Times are wall clock, median and p95 over
``REPEATS`` calls after a warm-up.

Then the paper scenes (1-3 with 3 unknown obstacles, :func:`service.offline.paper_run`, simulated
time) driven twice: on the native link (the true state, the sensor's returns at the robot's
centre) and through the ROS 2 path (:class:`service.sim.ros2.Ros2Perception`: odometry in an
``odom`` frame 0.3 m off the map, tf, the laser 0.1 m ahead of the base, every message CDR read
back by the service's code), with the laser at the base's centre (the same sensor input as
native: the path must change nothing) and 0.1 m ahead (another viewpoint: another run). Targets:
the ROS 2 runs arrive wherever the native ones do; with the laser at the centre they match the
native ones (clearance within 1 mm, travel time within 10 ms); no run touches anything
(``--no-paper`` skips them, a few minutes).
"""

from __future__ import annotations

import argparse
import functools
import math
import statistics
import time
from collections.abc import Callable, Sequence

import numpy as np

from bench.targets import Targets
from link.ros2 import Pose2, TransformIn, decode_scan, encode_odometry, encode_scan, encode_tf
from service.core import GridMap
from service.offline import RunOptions, paper_run
from service.ros2.options import Ros2Robot
from service.ros2.robot import Ros2RobotState
from service.ros2.scan import ScanConverter
from service.sim import RangeSensor, SensorOptions
from service.sim.ros2 import Drift, Ros2Perception

REPEATS = 2000
BEAMS = 360
TARGET_MS = 0.5
NOW = 1_800_000_000.0
PAPER_RUNS = ((1, 3), (2, 3), (3, 3))  # (scene, unknown obstacles)
OFFSET = Drift(0.3, 0.0, 0.0, 0.0, 0.0, 0.0)  # map -> odom 0.3 m along x


def room() -> GridMap:
    data = np.zeros((80, 120), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    data[:50, 59:61] = 100
    data[30:34, 20:24] = 100
    return GridMap(data, 0.1)


def timed(fn: Callable[[], object], repeats: int = REPEATS) -> list[float]:
    """Per-call wall times [ms] after ``repeats // 10`` warm-up calls."""
    for _ in range(repeats // 10):
        fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def per_beam(scan, laser: Pose2, voxel: float, cap: int) -> list[tuple[float, float, float]]:
    """The peer: the conversion one beam at a time in plain Python (a dict as the voxel
    grid)."""
    cells: dict[tuple[int, int], list[tuple[float, float, float]]] = {}
    for i, r in enumerate(scan.ranges.tolist()):
        if not scan.range_min <= r <= scan.range_max:
            continue
        a = laser.yaw + scan.angle_min + i * scan.angle_increment
        x, y = laser.x + r * math.cos(a), laser.y + r * math.sin(a)
        cells.setdefault((math.floor(x / voxel), math.floor(y / voxel)), []).append((x, y, r))
    half = math.sin(0.5 * abs(scan.angle_increment))
    out = []
    for returns in sorted(cells.values(), key=lambda rs: min(r for _, _, r in rs))[:cap]:
        cx = sum(x for x, _, _ in returns) / len(returns)
        cy = sum(y for _, y, _ in returns) / len(returns)
        spread = max(math.hypot(x - cx, y - cy) for x, y, _ in returns)
        out.append((cx, cy, max(spread, min(r for _, _, r in returns) * half)))
    return out


def paper_rows(targets: Targets) -> None:
    """The paper scenes on the native link and through the ROS 2 path, the laser at the base's
    centre (the same sensor input: the path itself must change nothing) and 0.1 m ahead."""
    modes = {"native": RunOptions()}
    for laser_x in (0.0, 0.1):
        modes[f"ROS 2, laser +{laser_x} m"] = RunOptions(perception=functools.partial(
            Ros2Perception, laser_x=laser_x, drift=OFFSET))
    print(f"\npaper scenes, map -> odom {OFFSET.x0} m: arrived, travel time [s], min clearance [m]")
    print(f"{'scene':<12}" + "".join(f"{name:>26}" for name in modes))
    same = {name: True for name in modes}
    centred_delta, contact = 0.0, math.inf
    for scene, k in PAPER_RUNS:
        runs = {name: paper_run(scene, k, 0, options=o).outcome for name, o in modes.items()}
        print(f"{scene} ({k} obst.)  " + "".join(
            f"{str(o.success):>9} {o.travel_time:>7.1f} {o.min_clearance:>8.3f}"
            for o in runs.values()))
        native = runs["native"]
        for name, o in runs.items():
            same[name] &= o.success or not native.success
            contact = min(contact, o.min_clearance)
        centred = runs["ROS 2, laser +0.0 m"]
        centred_delta = max(centred_delta, abs(centred.min_clearance - native.min_clearance),
                            abs(centred.travel_time - native.travel_time) / 10)
    for name in list(modes)[1:]:
        targets.check(f"paper scenes, {name}: arrives wherever native does",
                      float(same[name]), ">=", 1)
    targets.check("paper scenes, ROS 2 laser at the centre vs native: largest difference "
                  "(clearance [m], travel time / 10 [s])", centred_delta, "<=", 0.001)
    targets.check("paper scenes, every run: min clearance", contact, ">", 0, "m")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench ros2")
    parser.add_argument("--no-paper", action="store_true",
                        help="skip the paper scenes (a few minutes)")
    args = parser.parse_args(argv)
    base = Pose2(3.0, 3.0, 0.4)
    laser = Pose2(base.x + 0.1 * math.cos(base.yaw), base.y + 0.1 * math.sin(base.yaw), base.yaw)
    sensor = RangeSensor(SensorOptions(max_range=3.5, n_beams=BEAMS))
    cast = sensor.scan(room(), (laser.x, laser.y, laser.yaw))
    payload = encode_scan(NOW, "laser", -math.pi, 2 * math.pi / BEAMS, 0.12, 3.5, cast.ranges)
    scan = decode_scan(payload)

    config = Ros2Robot(robot_id="bench", localisation="fixed",
                       map_to_odom={"x": 0.3, "y": -0.2, "yaw": 0.05})
    state = Ros2RobotState(config, wall_clock=lambda: NOW)
    state.on_tf(encode_tf([TransformIn(NOW, "base_link", "laser", Pose2(0.1, 0.0, 0.0))]),
                static=True)
    for k in range(30):  # 1.5 s of odometry at 20 Hz up to the scan's stamp
        state.on_odometry(encode_odometry(NOW - 1.5 + 0.05 * (k + 1), "odom", "base_link",
                                          Pose2(0.05 * k, 0.0, 0.0), 1.0, 0.0))
    converter = ScanConverter(config.scan.voxel_size, config.scan.max_obstacles)
    report = state.on_scan(payload)
    ours = converter.convert(scan, laser).circles
    theirs = per_beam(scan, laser, config.scan.voxel_size, config.scan.max_obstacles)
    assert len(ours) == len(theirs) and np.allclose(ours, theirs), "the peer disagrees"

    odometry = [encode_odometry(NOW + 1e-4 * (k + 1), "odom", "base_link",
                                Pose2(2.5, 0.0, 0.0), 1.0, 0.0) for k in range(REPEATS * 2)]
    feed = iter(odometry)
    rows = [
        ("decode (CDR -> values, rosbags)", timed(lambda: decode_scan(payload))),
        ("convert (numpy)", timed(lambda: converter.convert(scan, laser))),
        ("scan -> obstacles (service path)", timed(lambda: state.on_scan(payload).obstacles)),
        ("peer: per-beam Python conversion", timed(
            lambda: per_beam(scan, laser, config.scan.voxel_size, config.scan.max_obstacles))),
        ("odometry -> map frame", timed(lambda: state.on_odometry(next(feed)))),
    ]
    returns = int(np.count_nonzero(np.isfinite(cast.ranges)))
    print(f"{BEAMS}-beam LaserScan ({len(payload)} bytes CDR, {returns} returns) -> "
          f"{len(report.obstacles)} obstacle circles ({config.scan.voxel_size} m voxels); "
          f"{REPEATS} calls each")
    print(f"{'step':<36} {'median ms':>10} {'p95 ms':>8}")
    medians = {}
    for name, times in rows:
        medians[name] = statistics.median(times)
        p95 = float(np.percentile(times, 95))
        print(f"{name:<36} {medians[name]:>10.3f} {p95:>8.3f}")
    path, peer = medians["scan -> obstacles (service path)"], medians[
        "peer: per-beam Python conversion"]
    conversion = medians["convert (numpy)"]
    print(f"numpy conversion vs the per-beam peer: {peer / conversion:.1f}x faster")
    targets = Targets()
    targets.check(f"{BEAMS}-beam scan -> obstacles, median", path, "<=", TARGET_MS, "ms")
    if not args.no_paper:
        paper_rows(targets)
    return targets.report()


if __name__ == "__main__":
    raise SystemExit(main())
