"""The control loop in simulated time (service/control/loop.py): a real control plane on a
loopback Zenoh session, its clock and its robots' odometry driven by the test, one pass at a
time (``drive_loop=False``, :meth:`ControlLoop.step_once`): one command per robot per control
period, early and late odometry, lost robots, re-plans beside the loop, and the fleet view's
neighbours against a brute-force reference."""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Iterator
from dataclasses import replace

import numpy as np
import pytest

from bench.simfleet import spread_missions, warehouse
from link.codec import decode, encode
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from schemas.robot import (
    NavigationStatus,
    Odometry,
    Pose2D,
    SensedObstacle,
    SensedObstacles,
    VelocityCommand,
)
from service.control import ControlOptions, ControlPlane
from service.control.fleet import MapFleet
from service.control.loop import LATE
from service.control.session import NavigationSession
from service.control.simtime import ManualClock, ManualPool
from service.core import GridMap, RobotState
from service.core.dwa import DWAOptions
from service.core.nav.memory import Returns
from service.core.nav.navigator import FusionNavigator
from service.core.traffic import (
    Agent,
    Geometry,
    TrafficOptions,
    candidate_pairs,
    find_conflict,
    route_of,
)
from tests.livekit import wait_for

KEYS = KeySpace()
PERIOD = 0.1


def open_grid(width: int = 80, height: int = 40) -> GridMap:
    data = np.zeros((height, width), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    return GridMap(data, 0.1)


class Bench:
    """A plane in simulated time and robots whose odometry the test stores, integrating their
    latest command exactly (a unicycle)."""

    def __init__(self, plane: ControlPlane, clock: ManualClock) -> None:
        self.plane, self.clock = plane, clock
        self.poses: dict[str, list[float]] = {}
        self.seen: dict[str, list[SensedObstacle]] = {}  # what each robot's sensor reports

    def robot(self, robot_id: str, x: float, y: float, theta: float = 0.0) -> None:
        self.poses[robot_id] = [x, y, theta, 0.0, 0.0]
        self.odometry(robot_id)

    def odometry(self, robot_id: str) -> None:
        x, y, theta, v, w = self.poses[robot_id]
        rec = self.plane.registry.record(robot_id)
        assert rec is not None
        rec.store("odom", encode(Odometry(stamp=self.clock.now, pose=Pose2D(x=x, y=y, theta=theta),
                                          v=v, omega=w, footprint=0.2)), self.clock.now)
        report = SensedObstacles(stamp=self.clock.now, obstacles=self.seen.get(robot_id, []))
        rec.store("obstacles", encode(report), self.clock.now)

    def move(self, dt: float) -> None:
        """Every robot executes its latest command for ``dt`` [s]."""
        for rid, pose in self.poses.items():
            last = self.plane.channel(rid).last
            v, w = (last.linear.x, last.angular.z) if last is not None else (0.0, 0.0)
            pose[0] += v * math.cos(pose[2]) * dt
            pose[1] += v * math.sin(pose[2]) * dt
            pose[2] += w * dt
            pose[3], pose[4] = v, w

    def period(self, odometry: bool = True) -> None:
        """One control period: the robots move, report (unless not ``odometry``), one pass."""
        self.move(PERIOD)
        self.clock.now += PERIOD
        if odometry:
            for rid in self.poses:
                self.odometry(rid)
        self.plane.loop.step_once()

    def seqs(self) -> dict[str, int]:
        return {rid: self.plane.channel(rid).seq for rid in self.poses}


@pytest.fixture
def pool() -> ManualPool:
    return ManualPool()


@pytest.fixture
def bench(pool: ManualPool) -> Iterator[Bench]:
    clock = ManualClock()
    plane = ControlPlane(ZenohSettings(listen=f"tcp/127.0.0.1:{free_tcp_port()}"),
                         options=ControlOptions(control_rate=1 / PERIOD), clock=clock,
                         drive_loop=False, plans=pool)
    with plane:
        yield Bench(plane, clock)


def test_every_robot_gets_one_command_per_period(bench: Bench) -> None:
    grid = open_grid()
    for i in range(3):
        bench.robot(f"r{i}", 1.0, 1.0 + i, 0.0)
        bench.plane.navigate(f"r{i}", grid, (7.0, 1.0 + i))
    start = bench.seqs()
    for k in range(1, 21):
        bench.period()
        assert bench.seqs() == {rid: n + k for rid, n in start.items()}
    assert all(s.missed == 0 for s in bench.plane.sessions())
    assert all(len(s.reaction) == 20 for s in bench.plane.sessions())


def test_a_pass_steps_the_robot_whose_odometry_is_oldest_first(bench: Bench,
                                                               monkeypatch: pytest.MonkeyPatch
                                                               ) -> None:
    grid = open_grid()
    for i in range(4):
        bench.robot(f"r{i}", 1.0, 0.8 + 0.7 * i, 0.0)
        bench.plane.navigate(f"r{i}", grid, (7.0, 0.8 + 0.7 * i))
    bench.period()
    order: list[str] = []
    for session in bench.plane.sessions():
        step = session.step

        def recorded(now: float, arrived: float | None, step: Callable = step,
                     rid: str = session.robot_id) -> None:
            order.append(rid)
            step(now, arrived)

        monkeypatch.setattr(session, "step", recorded)
    bench.move(PERIOD)
    bench.clock.now += PERIOD + 0.005
    for rid in ("r2", "r0", "r3"):  # r1 reports nothing: steps on its latest, due a period on
        bench.odometry(rid)
        bench.clock.now += 0.01
    bench.plane.loop.step_once()
    assert order == ["r1", "r2", "r0", "r3"]


def test_odometry_heard_during_a_pass_is_stepped_in_it_before_the_bookkeeping(
        bench: Bench, monkeypatch: pytest.MonkeyPatch) -> None:
    """A robot whose odometry comes while the pass steps another (the rest of a burst) gets its
    command in that pass, before the statuses and routes of the robots stepped before it."""
    grid = open_grid()
    for i in range(3):
        bench.robot(f"r{i}", 1.0, 0.8 + 0.7 * i, 0.0)
        bench.plane.navigate(f"r{i}", grid, (7.0, 0.8 + 0.7 * i))
    bench.period()
    events: list[tuple[str, str]] = []
    sessions = {s.robot_id: s for s in bench.plane.sessions()}
    for rid, session in sessions.items():
        step, settle = session.step, session.settle

        def stepped(now: float, arrived: float | None, step: Callable = step,
                    rid: str = rid) -> None:
            events.append(("step", rid))
            step(now, arrived)
            if rid == "r0":  # r2's then r1's odometry arrives while r0 is stepped
                bench.odometry("r2")
                bench.clock.now += 0.001
                bench.odometry("r1")

        def settled(session: NavigationSession = session, settle: Callable = settle,
                    rid: str = rid) -> None:
            if session._unsettled is not None:
                events.append(("settle", rid))
            settle()

        monkeypatch.setattr(session, "step", stepped)
        monkeypatch.setattr(session, "settle", settled)
    bench.move(PERIOD)
    bench.clock.now += PERIOD
    bench.odometry("r0")
    seqs = bench.seqs()
    stats = bench.plane.loop.step_once()
    assert stats.stepped == 3 and bench.seqs() == {rid: n + 1 for rid, n in seqs.items()}
    assert [e for e in events if e[0] == "step"] == [("step", "r0"), ("step", "r2"),
                                                     ("step", "r1")]
    assert events.index(("step", "r1")) < min(events.index(("settle", r)) for r in sessions)
    assert all(len(s.reaction) == 2 for s in sessions.values())  # reactions, all three
    assert bench.plane.loop.step_once().stepped == 0  # nothing left for the next pass


def test_a_pass_steps_at_most_as_many_robots_as_it_drives(
        bench: Bench, monkeypatch: pytest.MonkeyPatch) -> None:
    """On a loop so late that each step takes most of a period and brings the other robot's
    odometry, a pass still ends (and settles) after as many steps as robots driven."""
    grid = open_grid()
    for i in range(2):
        bench.robot(f"r{i}", 1.0, 0.8 + 0.7 * i, 0.0)
        bench.plane.navigate(f"r{i}", grid, (7.0, 0.8 + 0.7 * i))
    bench.period()
    for session in bench.plane.sessions():
        other = "r1" if session.robot_id == "r0" else "r0"

        def slow(now: float, arrived: float | None, step: Callable = session.step,
                 other: str = other) -> None:
            step(now, arrived)
            bench.clock.now += 0.9 * PERIOD
            bench.odometry(other)

        monkeypatch.setattr(session, "step", slow)
    bench.move(PERIOD)
    bench.clock.now += PERIOD
    bench.odometry("r0")
    assert bench.plane.loop.step_once().stepped == 2
    assert bench.plane.loop.step_once().stepped == 2  # the odometry heard meanwhile: next pass


def test_early_odometry_waits_late_odometry_does_not_stop_the_commands(bench: Bench) -> None:
    bench.robot("r0", 1.0, 1.0)
    session = bench.plane.navigate("r0", open_grid(), (7.0, 1.0))
    seq = bench.seqs()["r0"]
    bench.clock.now += 0.05  # odometry at half a period: held for its step
    bench.odometry("r0")
    assert bench.plane.loop.step_once().stepped == 0
    bench.clock.now += 0.031  # 0.8 period after the last step: stepped, not a reaction
    assert bench.plane.loop.step_once().stepped == 1 and not session.reaction
    bench.clock.now += 0.1  # no odometry for one period: not yet
    assert bench.plane.loop.step_once().stepped == 0
    bench.clock.now += 0.021  # 1.2 periods: it steps on the latest it has
    assert bench.plane.loop.step_once().stepped == 1
    assert bench.seqs()["r0"] == seq + 2 and not session.final


def test_robots_at_their_own_phases_are_stepped_each_by_a_pass_over_it(
        bench: Bench, monkeypatch: pytest.MonkeyPatch) -> None:
    """Odometry at each robot's own phase: each pass steps the robot whose odometry came, and
    looks at the others only in the full scans; every robot gets one command per period."""
    grid = open_grid()
    robots = [f"r{i}" for i in range(5)]
    for i, rid in enumerate(robots):  # each started at its own phase
        bench.clock.now += PERIOD / len(robots)
        bench.robot(rid, 1.0, 0.8 + 0.7 * i)
        bench.plane.navigate(rid, grid, (7.0, 0.8 + 0.7 * i))

    def phased() -> None:
        start = bench.seqs()
        bench.move(PERIOD)
        for rid in robots:
            bench.clock.now += PERIOD / len(robots)
            bench.odometry(rid)
            stepped = bench.plane.loop.step_once().stepped
            assert stepped == 1 and bench.seqs()[rid] == start[rid] + 1

    phased()
    looked: list[str] = []
    for session in bench.plane.sessions():
        monkeypatch.setattr(session, "lost", lambda now, s=session, lost=session.lost: (
            looked.append(s.robot_id), lost(now))[1])
    periods = 6
    for _ in range(periods):
        phased()
    passes = periods * len(robots)
    # a full scan at most every 0.2 periods (the oldest step's 1.2 periods): a pass over every
    # session each time would look at len(robots) * passes
    assert passes <= len(looked) <= len(robots) * passes / 2
    assert all(s.missed == 0 and len(s.reaction) >= periods for s in bench.plane.sessions())


def held_then_lost(bench: Bench, session: NavigationSession) -> None:
    """With no new odometry, ``session`` is held (``ODOM_STALE``) within a second, then ends
    ``ROBOT_LOST`` after its ``lost_timeout``, in simulated time."""
    for _ in range(10):
        bench.clock.now += PERIOD
        bench.plane.loop.step_once()
    assert not session.final and session.status.reason == "ODOM_STALE"
    for _ in range(math.ceil(session.timing.lost_timeout / PERIOD)):
        bench.clock.now += PERIOD
        bench.plane.loop.step_once()
    assert session.final and session.status.reason == "ROBOT_LOST"


def test_a_robot_never_notified_is_still_stepped_late_and_lost(bench: Bench) -> None:
    """Odometry stored without the registry's notification (a record filled by hand) is found
    by the full scans: stepped on at 1.2 periods, lost after the odometry timeout."""
    bench.robot("r0", 1.0, 1.0)
    session = bench.plane.navigate("r0", open_grid(), (7.0, 1.0))
    rec = bench.plane.registry.get("r0")
    assert rec is not None
    rec.on_odometry = None  # no notification from now on
    seq = bench.seqs()["r0"]
    bench.clock.now += PERIOD
    bench.odometry("r0")
    assert bench.plane.loop.step_once().stepped == 1  # the first pass after add() scans all
    bench.clock.now += PERIOD
    bench.odometry("r0")
    assert bench.plane.loop.step_once().stepped == 0  # not notified, not scanned yet
    bench.clock.now += 0.2 * PERIOD + 1e-6
    assert bench.plane.loop.step_once().stepped == 1  # the scan at 1.2 periods
    assert bench.seqs()["r0"] == seq + 2 and not session.final
    held_then_lost(bench, session)


def test_a_failed_pass_does_not_end_the_full_scans(bench: Bench,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """A pass that raises before its scan is settled leaves the next pass a full scan: a robot
    that goes silent afterwards is still lost."""
    bench.robot("r0", 1.0, 1.0)
    session = bench.plane.navigate("r0", open_grid(), (7.0, 1.0))
    refresh = bench.plane.fleet.refresh

    def failing(*args: object, **kwargs: object) -> object:
        monkeypatch.setattr(bench.plane.fleet, "refresh", refresh)
        raise RuntimeError("a bug in the fleet view")

    monkeypatch.setattr(bench.plane.fleet, "refresh", failing)
    bench.clock.now += PERIOD
    bench.odometry("r0")
    with pytest.raises(RuntimeError):
        bench.plane.loop.step_once()
    held_then_lost(bench, session)


def test_a_command_names_the_odometry_it_answers(bench: Bench) -> None:
    bench.robot("r0", 1.0, 1.0)
    bench.plane.navigate("r0", open_grid(), (7.0, 1.0))
    for _ in range(3):
        bench.period()  # odometry stamped with the clock's time, then one pass
        last = bench.plane.channel("r0").last
        assert last is not None and last.odom_stamp == bench.clock.now
    answered = bench.clock.now
    bench.period(odometry=False)  # no fresh odometry: the step answers the latest again
    last = bench.plane.channel("r0").last
    assert last is not None and last.odom_stamp == answered


def test_statuses_go_out_on_a_change_and_every_interval_routes_every_route_interval(
        bench: Bench, pool: ManualPool, monkeypatch: pytest.MonkeyPatch) -> None:
    bench.robot("r0", 1.0, 1.0)
    started = bench.clock.now
    session = bench.plane.navigate("r0", open_grid(), (7.0, 1.0))
    channel = bench.plane.channel("r0")
    statuses: list[float] = []
    routes: list[float] = []
    monkeypatch.setattr(channel, "publish_status", lambda status, final=False: statuses.append(
        bench.clock.now))
    monkeypatch.setattr(channel, "publish_route", lambda route, *_: routes.append(
        bench.clock.now))
    said: list[tuple] = []  # what each step's status says, but for its progress figures
    evented: list[float] = []  # the steps with new events
    for k in range(40):
        if k == 10:  # on r0's path: a re-plan (a new path, its key points) a few periods on
            bench.seen["r0"] = [SensedObstacle(x=bench.poses["r0"][0] + 2.0, y=1.0, radius=0.3)]
        if k == 14:
            pool.run_all()
        bench.period()
        s = session.status
        said.append((s.state, s.reason, s.message, s.sensing, s.current_key_point, s.waypoints,
                     s.replans, s.recoveries, s.guard_interventions, s.missed_periods))
        if s.events:  # new events: published at once as well
            evented.append(bench.clock.now)
    timing = bench.plane.options.timing
    for sent, interval in ((statuses, timing.status_interval), (routes, timing.route_interval)):
        gaps = np.diff([started, *sent, bench.clock.now])
        assert gaps.max() <= interval + 1e-6 and len(sent) < 40
    changed = [started + PERIOD * (k + 1) for k in range(1, 40) if said[k] != said[k - 1]]
    assert changed and evented
    assert all(any(abs(t - c) < 1e-6 for t in statuses) for c in changed + evented)


def _silent(bench: Bench, periods: int) -> None:
    """``periods`` control periods in which r0 does not report and r1 does."""
    for _ in range(periods):
        bench.move(PERIOD)
        bench.clock.now += PERIOD
        bench.odometry("r1")
        bench.plane.loop.step_once()


def _two_navigations(bench: Bench) -> tuple[NavigationSession, NavigationSession]:
    """r0 and r1 side by side on an open grid, each navigating 6 m along x."""
    bench.robot("r0", 1.0, 1.0)
    bench.robot("r1", 1.0, 2.0)
    grid = open_grid()
    return (bench.plane.navigate("r0", grid, (7.0, 1.0)),
            bench.plane.navigate("r1", grid, (7.0, 2.0)))


def test_a_silent_robot_is_held_at_once_then_resumes(bench: Bench) -> None:
    held, other = _two_navigations(bench)
    for _ in range(5):
        bench.period()
    assert bench.plane.channel("r0").last.linear.x > 0.0  # type: ignore[union-attr]
    timing = bench.plane.options.timing
    silence = 0.0
    for _ in range(20):  # r0 stops reporting; r1 goes on
        _silent(bench, 1)
        silence += PERIOD
        last = bench.plane.channel("r0").last
        assert last is not None
        if silence > timing.odom_timeout + LATE * PERIOD:  # the first step held it
            assert held.held and last.linear.x == 0.0 and last.angular.z == 0.0
            assert (held.status.state, held.status.reason) == ("paused", "ODOM_STALE")
    assert not held.final and [e.kind for e in held.events].count("odom_stale") == 1
    seq = bench.plane.channel("r0").seq
    for _ in range(5):
        bench.period()
    assert not held.held and held.status.state == "following"
    assert "odom_fresh" in {e.kind for e in held.events}
    assert bench.plane.channel("r0").seq == seq + 5 and \
        bench.plane.channel("r0").last.linear.x > 0.0  # type: ignore[union-attr]
    assert not other.final and other.missed == 0


def test_a_robot_silent_for_the_lost_timeout_is_lost_with_a_final_zero_command(
        bench: Bench) -> None:
    lost, other = _two_navigations(bench)
    for _ in range(3):
        bench.period()
    periods = round(bench.plane.options.timing.lost_timeout / PERIOD)
    _silent(bench, periods - 1)
    assert not lost.final and lost.held
    _silent(bench, 2)
    assert lost.final and lost.status.state == "failed" and lost.status.reason == "ROBOT_LOST"
    last = bench.plane.channel("r0").last
    assert last is not None and last.linear.x == 0.0 and last.angular.z == 0.0
    assert not other.final and other.missed == 0


def test_statuses_and_commands_on_the_wire_end_with_the_final_ones(bench: Bench) -> None:
    commands: list[VelocityCommand] = []
    statuses: list[NavigationStatus] = []
    lock = threading.Lock()
    with open_session(ZenohSettings(connect=bench.plane.zenoh_settings.listen)) as watch:
        watch.declare_subscriber(KEYS.cmd_vel("r0"), lambda s: (lock.acquire(), commands.append(
            decode(s.payload.to_bytes(), VelocityCommand)), lock.release()))
        watch.declare_subscriber(KEYS.status("r0"), lambda s: (lock.acquire(), statuses.append(
            decode(s.payload.to_bytes(), NavigationStatus)), lock.release()))
        bench.robot("r0", 1.0, 1.0)
        wait_for(lambda: bench.plane.session is not None and watch.info.peers_zid(), 10)
        session = bench.plane.navigate("r0", open_grid(), (7.0, 1.0))
        for _ in range(5):
            bench.period()
        bench.plane.cancel("r0")
        bench.period()  # the loop runs on: nothing more for r0
        sent = bench.plane.channel("r0").seq
        wait_for(lambda: commands and commands[-1].seq == sent and statuses
                 and statuses[-1].state == "cancelled", 20)
    assert [c.seq for c in commands] == sorted(c.seq for c in commands)
    assert commands[-1].linear.x == 0.0 and commands[-1].angular.z == 0.0
    assert [s.seq for s in statuses] == sorted(s.seq for s in statuses)
    assert statuses[-1].session_id == session.session_id and statuses[-1].state == "cancelled"


def test_a_slow_replan_stalls_neither_its_robot_nor_the_others(bench: Bench,
                                                               pool: ManualPool) -> None:
    grid = open_grid()
    for i in range(3):
        bench.robot(f"r{i}", 1.0, 1.0 + i)
        bench.plane.navigate(f"r{i}", grid, (7.0, 1.0 + i))
    for _ in range(5):
        bench.period()
    r0 = bench.plane.session_of("r0")
    assert r0 is not None and r0.navigator.counts.replans == 0
    x = bench.poses["r0"][0]
    bench.seen["r0"] = [SensedObstacle(x=x + 2.0, y=1.0, radius=0.3)]  # on r0's path
    bench.period()  # the step sees it on the path and asks for a re-plan
    assert r0.navigator.replanning and pool.jobs  # (the traffic rule's updates wait there too)
    before = bench.seqs()
    for k in range(1, 11):  # the re-plan takes 10 periods: commands flow for every robot
        bench.period()
        assert bench.seqs() == {rid: n + k for rid, n in before.items()}
        assert r0.navigator.replanning and r0.navigator.counts.replans == 0
    assert r0.channel.last is not None and r0.channel.last.linear.x > 0.0  # the old plan
    assert pool.run_all() >= 1
    bench.period()  # accepted at the next step
    assert not r0.navigator.replanning and r0.navigator.counts.replans == 1
    assert "replan" in [e.kind for e in r0.events]
    assert all(not s.final and s.missed == 0 for s in bench.plane.sessions())


def test_a_sensed_robot_the_fleet_knows_is_not_remembered(bench: Bench) -> None:
    grid = open_grid()
    bench.robot("r0", 1.0, 2.0)
    bench.robot("r1", 2.5, 2.0)  # standing, in r0's sensor view
    r0 = bench.plane.navigate("r0", grid, (7.0, 1.0))
    bench.seen["r0"] = [SensedObstacle(x=2.3, y=2.0, radius=0.0),  # a return on r1's footprint
                        SensedObstacle(x=5.0, y=3.5, radius=0.1)]  # something the fleet is not
    for _ in range(3):
        bench.period()
    cells = list(r0.navigator.memory.cells.values())
    assert len(cells) == 1 and math.dist(cells[0][:2], (5.0, 3.5)) < 0.01


def test_a_report_reaches_the_navigator_as_one_array_of_its_returns(
        bench: Bench, monkeypatch: pytest.MonkeyPatch) -> None:
    """A range sensor's report (tens of returns, most on the map's walls) is converted once,
    into one array: the navigator reads it as that array, the returns on another robot
    dropped, and the status's clearance counts the others."""
    grid = open_grid()
    bench.robot("r0", 1.0, 2.0)
    bench.robot("r1", 2.5, 2.0)
    r0 = bench.plane.navigate("r0", grid, (7.0, 1.0))
    wall = [SensedObstacle(x=0.5 + 0.1 * i, y=3.95, radius=0.02) for i in range(30)]
    bench.seen["r0"] = [*wall, SensedObstacle(x=2.3, y=2.0, radius=0.0),  # on r1
                        SensedObstacle(x=1.0, y=2.6, radius=0.1)]  # 0.6 m from r0's centre
    got: list[object] = []
    step = r0.navigator.step

    def seen(state: RobotState, obstacles: object, *args: object, **kwargs: object) -> object:
        got.append(obstacles)
        return step(state, obstacles, *args, **kwargs)

    monkeypatch.setattr(r0.navigator, "step", seen)
    bench.period()
    assert isinstance(got[-1], Returns)
    want = [(o.x, o.y, o.radius) for o in [*wall, bench.seen["r0"][-1]]]
    np.testing.assert_allclose(got[-1].array[:, :3], want)
    assert r0.status.min_clearance == pytest.approx(0.6 - 0.1 - 0.2, abs=0.02)


def agents_on(rng: np.random.Generator, n: int) -> dict[str, Agent]:
    out = {}
    for i in range(n):
        out[f"a{i}"] = Agent(f"a{i}", float(rng.uniform(0, 30)), float(rng.uniform(0, 20)),
                             float(rng.uniform(-3, 3)), float(rng.uniform(-0.5, 1.0)),
                             float(rng.uniform(0.15, 0.4)), stale=bool(rng.random() < 0.2))
    return out


@pytest.mark.parametrize("seed", range(5))
def test_fleet_neighbours_match_a_brute_force_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    agents = agents_on(rng, 60)
    fleet = MapFleet.of(agents)
    for rid in ("a0", "a7", "a33"):
        me = agents[rid]
        for reach, horizon in ((1.0, 0.0), (2.5, 3.0), (6.0, 1.0), (math.inf, 0.0)):
            at = (me.x + 0.1, me.y - 0.1)
            got = [fleet.ids[i] for i in fleet.others(rid, at, reach, horizon)]
            want = []
            for other in agents.values():
                if other.robot_id == rid:
                    continue
                d_me = math.hypot(other.x - me.x, other.y - me.y)
                if other.stale and d_me < other.radius + me.radius:
                    continue  # a stale robot overlapping it cannot be there
                speed = 0.0 if other.stale else abs(other.v)
                d = math.hypot(other.x - at[0], other.y - at[1])
                if d - other.radius - speed * horizon <= reach:
                    want.append(other.robot_id)
            assert sorted(got) == sorted(want)


@pytest.mark.parametrize("seed", range(3))
def test_traffic_candidate_pairs_keep_every_conflict_of_all_pairs(seed: int) -> None:
    grid = warehouse()
    rng = np.random.default_rng(seed)
    agents = []
    for i, (start, goal) in enumerate(spread_missions(40, seed)):
        nav = FusionNavigator(grid, goal, dwa_options=DWAOptions(robot_radius=0.2))
        nav.step(RobotState(*start, 0.3, 0.0, 0.0), [], 0.0, None)
        agents.append(Agent(f"a{i}", start[0], start[1], start[2], 0.3,
                            float(rng.choice([0.2, 0.3])), *route_of(nav)))
    geometry = Geometry(grid.clearance_at, TrafficOptions())
    every = [(i, j) for i in range(len(agents)) for j in range(i + 1, len(agents))
             if find_conflict(agents[i], agents[j], grid.clearance_at, TrafficOptions(),
                              geometry) is not None]
    candidates = candidate_pairs(agents, geometry, TrafficOptions())
    assert every and set(every) <= set(candidates) and len(candidates) < len(agents) ** 2 / 2


@pytest.mark.parametrize("stale", [0.0, 0.3])
def test_fleet_known_robots_match_the_neighbours_at_infinite_reach(stale: float) -> None:
    rng = np.random.default_rng(11)
    agents = {rid: replace(a, stale=bool(rng.random() < stale))
              for rid, a in agents_on(rng, 40).items()}
    fleet = MapFleet.of(agents)
    for rid in (*agents, "nobody"):
        idx = fleet.others(rid, None, math.inf, 0.0)
        want = np.column_stack([fleet.xy[idx], fleet.radius[idx]])
        assert np.array_equal(fleet.known(rid), want)
