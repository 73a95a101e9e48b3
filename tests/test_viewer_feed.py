"""The live feed over a real control plane (its own Zenoh session on a loopback port) and a
robot link on a second session: drop-oldest queues, idle without consumers, failing sinks
dropped, and what a frame holds before and during a navigation session."""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

from client.robot_link import RobotLink
from link.config import ZenohSettings, free_tcp_port, open_session
from schemas.live import LiveFrame, LiveRobot
from schemas.robot import SensedObstacle
from service.control import ControlPlane
from service.control.feed import Frame, LiveFeed, Subscription, bounded_json
from service.core import GridMap
from tests.livekit import wait_for


@pytest.fixture(scope="module")
def plane() -> Iterator[tuple[ControlPlane, RobotLink]]:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with ControlPlane(ZenohSettings(listen=endpoint)) as control, \
            open_session(ZenohSettings(connect=endpoint)) as session, \
            RobotLink(session, "f1") as link:
        stop = threading.Event()

        def publish() -> None:  # odometry at 20 Hz, standing still
            while not stop.wait(0.05):
                link.publish_odometry(0.5, 0.5, 0.1, 0.2, 0.3)

        thread = threading.Thread(target=publish, daemon=True)
        thread.start()
        try:
            wait_for(lambda: (r := control.registry.get("f1")) is not None and r.odometry(), 10,
                 "the robot's odometry")
            yield control, link
        finally:
            stop.set()
            thread.join()


def test_subscription_keeps_the_newest_frames() -> None:
    async def run() -> tuple[list[bytes | None], int]:
        sub = Subscription(4, asyncio.get_running_loop())
        for i in range(10):
            sub.push(b"%d" % i)  # never blocks, however many
        got = [await sub.get(0.1) for _ in range(5)]
        return got, sub.dropped

    got, dropped = asyncio.run(run())
    assert got == [b"6", b"7", b"8", b"9", None] and dropped == 6


def test_subscription_wakes_its_reader_from_another_thread() -> None:
    async def run() -> bytes | None:
        loop = asyncio.get_running_loop()
        sub = Subscription(2, loop)
        loop.call_later(0.05, lambda: loop.run_in_executor(None, sub.push, b"x"))
        return await sub.get(5.0)

    assert asyncio.run(run()) == b"x"


def test_feed_idles_without_consumers_and_drops_failing_sinks(plane) -> None:
    control, _ = plane
    feed = LiveFeed(control, rate=20.0).start()
    try:
        time.sleep(0.3)
        assert feed.seq == 0  # nobody listens: no snapshot taken
        seen: list[Frame] = []

        def broken(frame: Frame) -> None:
            raise RuntimeError("a bug in a sink")

        feed.add_sink(broken)
        feed.add_sink(seen.append)
        wait_for(lambda: len(seen) >= 3, 10, "three frames")
        assert broken not in feed._sinks
        assert [f.wire.seq for f in seen[:3]] == sorted(f.wire.seq for f in seen[:3])
    finally:
        feed.stop()


def test_frame_before_and_during_a_session(plane) -> None:
    control, link = plane
    feed = LiveFeed(control)
    link.publish_obstacles([SensedObstacle(x=2.0, y=0.5, radius=0.1)])
    wait_for(lambda: control.registry.get("f1").obstacles() is not None, 10, "obstacles")
    robot = next(r for r in feed.snapshot().wire.robots if r.robot_id == "f1")
    assert robot.online and robot.session_id is None and robot.path == []
    assert (robot.pose.x, robot.pose.theta, robot.pose.v, robot.pose.omega) == (
        0.5, 0.1, 0.2, 0.3)
    assert robot.obstacles == [(2.0, 0.5, 0.1)]
    grid = GridMap(np.zeros((20, 40), dtype=np.int8), 0.1)
    session = control.navigate("f1", grid, (3.5, 1.5), map_id="m1")
    try:
        frame = feed.snapshot()
        robot = next(r for r in frame.wire.robots if r.robot_id == "f1")
        assert robot.session_id == session.session_id and robot.map_id == "m1"
        assert robot.goal == (3.5, 1.5) and robot.path[-1] == pytest.approx((3.5, 1.5))
        assert robot.state in {"planning", "following", "recovering"}
        assert robot.command is not None and robot.radius == session.radius
        assert robot.limits.max_speed == session.navigator.dwa_options.max_speed
        assert frame.grid_of("f1") is grid
        assert LiveFrame.model_validate_json(frame.to_json()) == frame.wire
    finally:
        control.cancel("f1")
    robot = next(r for r in feed.snapshot().wire.robots if r.robot_id == "f1")
    assert robot.state == "cancelled"


def test_feed_rate_is_checked(plane) -> None:
    control, _ = plane
    with pytest.raises(ValueError, match="feed rate"):
        LiveFeed(control, rate=0.0)


def test_close_streams_ends_every_stream(plane) -> None:
    control, _ = plane
    feed = LiveFeed(control)

    async def run() -> tuple[bool, bytes | None, bool]:
        sub = feed.subscribe()
        waiting = asyncio.ensure_future(sub.get(30.0))
        await asyncio.sleep(0.05)
        feed.close_streams()  # e.g. from the SIGTERM handler
        got = await asyncio.wait_for(waiting, 5.0)  # woken at once, not after 30 s
        return sub.closed, got, feed.subscribe().closed

    assert asyncio.run(run()) == (True, None, True)


def _robot(n: int, path: int = 0, session: bool = False) -> LiveRobot:
    return LiveRobot(robot_id=f"r{n:04d}", online=True, pose=None, odom_age=None,
                     obstacles=[(1.0, 2.0, 0.3)] * 50,
                     path=[(12.3456789 + 0.0137 * i, 4.56789 + 0.0071 * i) for i in range(path)],
                     session_id="s" if session else None, key_point=path // 2 if path else None)


def test_frames_are_bounded_by_thinning_then_omitting() -> None:
    """Two navigating robots' 2,000-point paths are thinned (ends kept) to fit 64 KiB; 1,000
    robots are cut to what fits, driven robots kept first, the rest counted in ``omitted``."""
    bound = 64 * 1024
    long_path = LiveFrame(seq=1, stamp=0.0, robots=[_robot(n, path=2000, session=True)
                                                    for n in range(2)])
    assert len(long_path.model_dump_json()) > bound
    thinned = LiveFrame.from_json(bounded_json(long_path, bound))
    assert len(thinned.robots) == 2 and thinned.omitted == 0
    for robot, full in zip(thinned.robots, long_path.robots, strict=True):
        assert 2 < len(robot.path) < 2000
        assert (robot.path[0], robot.path[-1]) == (full.path[0], full.path[-1])
    crowd = LiveFrame(seq=2, stamp=0.0, robots=[_robot(n, session=n == 999)
                                                for n in range(1000)])
    data = bounded_json(crowd, bound)
    cut = LiveFrame.from_json(data)
    assert len(data) <= bound and cut.omitted == 1000 - len(cut.robots) > 0
    assert "r0999" in {r.robot_id for r in cut.robots}  # the driven one first
    small = LiveFrame(seq=3, stamp=0.0, robots=[_robot(1, path=10)])
    assert bounded_json(small, bound) == small.model_dump_json().encode()


def test_frames_list_only_online_or_driven_robots(plane) -> None:
    control, _ = plane
    control.registry.record("silent")  # odometry alone, no token, no session
    assert control.registry.get("silent") is not None
    assert "silent" not in {r.robot_id for r in LiveFeed(control).snapshot().wire.robots}
