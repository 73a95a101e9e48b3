"""An overloaded service in simulated time (issue 19, the safety of overloaded runs): the control
loop steps its robots every third period only, as a late service does, while the robots move,
report the others within 5 m as moving circles (the spread benchmark's robots) and execute
their latest command until the next one comes (at their acceleration limits, the watchdog's
0.5 s at most). It must give slower robots, never touching ones."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from bench.simfleet import SENSE_RANGE, spread_missions, warehouse
from link.config import ZenohSettings, free_tcp_port
from schemas.robot import SensedObstacle
from service.control import ControlOptions, ControlPlane
from service.control.simtime import ManualClock, ManualPool
from service.core import Obstacle, RobotState, Twist
from service.core.dwa import DWAOptions
from service.core.nav.navigator import NavStep
from service.core.tracking import Tracker
from tests.test_control_loop import PERIOD, Bench, open_grid

DWA = DWAOptions()
WATCHDOG = 0.5  # [s] docs/robots.md: a robot stops when no fresh command came this long


class LateBench(Bench):
    """:class:`Bench` whose robots see each other (moving circles within ``SENSE_RANGE``) and
    move at their acceleration limits towards their latest command (zero once it is older than
    the watchdog's), and whose service steps only every ``every``-th period."""

    def __init__(self, plane: ControlPlane, clock: ManualClock, pool: ManualPool,
                 every: int) -> None:
        super().__init__(plane, clock)
        self.pool, self.every, self.ticks = pool, every, 0
        self.received: dict[str, tuple[int, float]] = {}  # robot -> (seq, when it came)

    def odometry(self, robot_id: str) -> None:
        me = self.poses[robot_id]
        self.seen[robot_id] = [
            SensedObstacle(x=p[0], y=p[1], radius=DWA.robot_radius, vx=p[3] * math.cos(p[2]),
                           vy=p[3] * math.sin(p[2]))
            for rid, p in self.poses.items()
            if rid != robot_id and math.dist(p[:2], me[:2]) <= SENSE_RANGE]
        super().odometry(robot_id)

    def move(self, dt: float) -> None:
        steps = 10
        h = dt / steps
        for rid, pose in self.poses.items():
            last = self.plane.channel(rid).last
            if last is not None and self.received.get(rid, (0, 0.0))[0] != last.seq:
                self.received[rid] = (last.seq, self.clock.now)
            fresh = last is not None and self.clock.now - self.received[rid][1] <= WATCHDOG
            v, w = (last.linear.x, last.angular.z) if fresh and last is not None else (0.0, 0.0)
            for _ in range(steps):
                pose[3] += min(max(v - pose[3], -DWA.max_decel * h), DWA.max_accel * h)
                pose[4] += min(max(w - pose[4], -DWA.max_yaw_decel * h), DWA.max_yaw_accel * h)
                pose[0] += pose[3] * math.cos(pose[2]) * h
                pose[1] += pose[3] * math.sin(pose[2]) * h
                pose[2] += pose[4] * h

    def period(self, odometry: bool = True) -> None:
        self.move(PERIOD)
        self.clock.now += PERIOD
        for rid in self.poses:
            self.odometry(rid)
        self.ticks += 1
        if self.ticks % self.every == 0:
            self.plane.loop.step_once()
            self.pool.run_all()

    def gap(self) -> float:
        """The smallest distance [m] between two robots' footprints now."""
        xy = [p[:2] for p in self.poses.values()]
        return min(math.dist(a, b) for i, a in enumerate(xy) for b in xy[i + 1:]) \
            - 2 * DWA.robot_radius


@pytest.fixture
def late() -> Iterator[LateBench]:
    clock, pool = ManualClock(), ManualPool()
    plane = ControlPlane(ZenohSettings(listen=f"tcp/127.0.0.1:{free_tcp_port()}"),
                         options=ControlOptions(control_rate=1 / PERIOD, fleet_awareness=False),
                         clock=clock, drive_loop=False, plans=pool)
    with plane:
        yield LateBench(plane, clock, pool, every=3)


def test_two_robots_meeting_in_an_aisle_do_not_touch_on_a_late_service(late: LateBench) -> None:
    grid = warehouse()
    missions = spread_missions(50)
    for i in (15, 36):  # two of the 50 that touched on a service stepping every 0.3 s
        (x, y, theta), goal = missions[i]
        late.robot(f"b{i}", x, y, theta)
        late.plane.navigate(f"b{i}", grid, goal, map_id="warehouse")
    late.pool.run_all()
    least = math.inf
    for _ in range(100):  # 10 s: they meet around 7 s
        late.period()
        least = min(least, late.gap())
    assert least > 0.0
    assert all(not s.final for s in late.plane.sessions())


def test_a_robot_reported_at_every_sparse_update_is_tracked_as_moving() -> None:
    tracker = Tracker()
    for k in range(8):  # a robot at 0.5 m/s, the tracker updated every 0.3 s
        t = 0.3 * k
        tracks = tracker.update(np.array([[0.15 * k, 0.0, 0.2, 0.5, 0.0]]), t)
    assert len(tracks.id) == 1 and bool(tracks.moving[0])
    assert tracks.velocity[0, 0] == pytest.approx(0.5, abs=0.1)


def test_a_command_held_until_a_late_next_one_must_stop_clear(late: LateBench) -> None:
    late.robot("r0", 1.0, 2.0)
    session = late.plane.navigate("r0", open_grid(), (7.0, 2.0))
    state = RobotState(2.0, 2.0, 0.0, 0.5, 0.0)
    step = NavStep(Twist(0.5, 0.1), session.navigator.step(state, [], late.clock.now).status,
                   None)
    session.navigator.memory.sensed = np.array([[2.65, 2.0, 0.2, 0.0, 0.0]])  # 0.25 m of room
    now = late.clock.now
    guarded = session.navigator.counts.guard_interventions
    assert session._late_guard(state, step, now, []) is step  # commands a period apart: the
    session._gaps.extend([0.3, 0.3])  # navigator's guard has it; 0.3 s apart: the session's
    late_step = session._late_guard(state, step, now, [])
    assert late_step.command == Twist(0.0, 0.1)  # stop, at the command's turn rate
    assert session.navigator.counts.guard_interventions == guarded + 1
    session.navigator.memory.sensed = np.zeros((0, 5))  # the same circle, reported only
    assert session._late_guard(state, step, now, [Obstacle(2.65, 2.0, 0.2)]).command == \
        Twist(0.0, 0.1)
