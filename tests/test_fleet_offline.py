"""Several robots in one simulated world (service.offline_fleet): they see each other, yield by
the traffic rule and arrive without touching; the navigator's hold and deadlock hooks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.fleet_traffic import circle_crossing, intersection, one_lane_aisle, traced
from service.core import GridMap, Obstacle, RobotState
from service.core.dwa import DWAOptions
from service.core.nav.codes import EventKind, NavReason, NavState
from service.core.nav.navigator import FusionNavigator
from service.core.options import PlannerOptions
from service.core.timed_traffic import TimedTrafficOptions
from service.offline import RunOptions
from service.offline_fleet import FleetOutcome, FleetRobot, run_fleet

pytestmark = pytest.mark.timeout(300)

OPTIONS = RunOptions(planner=PlannerOptions(robot_radius=0.2, safety_margin=0.1),
                     dwa=DWAOptions(robot_radius=0.2, max_speed=0.5))


def world(corridor_width: float | None = None, size: float = 20.0, res: float = 0.1) -> GridMap:
    """An open ``size`` square with a wall border; with ``corridor_width``, a wall across the
    middle (x in [6, 14]) pierced by one corridor of that width along y = 10."""
    n = int(round(size / res))
    data = np.zeros((n, n), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    if corridor_width is not None:
        x0, x1 = int(6 / res), int(14 / res)
        y0, y1 = int(round((10 - corridor_width / 2) / res)), int(round((10 + corridor_width / 2)
                                                                        / res))
        data[:y0, x0:x1] = 100
        data[y1:, x0:x1] = 100
    return GridMap(data, res)


def arrived_without_contact(out, n: int) -> None:
    states = {rid: (r.state, r.reason, r.collision) for rid, r in out.robots.items()}
    assert out.arrived == n, states
    assert out.contacts == 0 and out.min_separation > 0.0, states


def test_crossing_robots_arrive_without_touching_and_one_yields() -> None:
    out = run_fleet(world(), [FleetRobot("a", (2.0, 10.0, 0.0), (18.0, 10.0)),
                              FleetRobot("b", (10.0, 2.0, math.pi / 2), (10.0, 18.0))],
                    options=OPTIONS)
    arrived_without_contact(out, 2)
    assert out.robots["a"].yield_time + out.robots["b"].yield_time > 0.0


def test_head_on_in_a_two_metre_corridor_they_pass_each_other() -> None:
    out = run_fleet(world(2.0), [FleetRobot("a", (3.0, 10.0, 0.0), (17.0, 10.0)),
                                 FleetRobot("b", (17.0, 10.0, math.pi), (3.0, 10.0))],
                    options=OPTIONS)
    arrived_without_contact(out, 2)


def test_a_robot_standing_in_the_way_is_driven_around() -> None:
    out = run_fleet(world(), [FleetRobot("a", (2.0, 10.0, 0.0), (18.0, 10.0)),
                              FleetRobot("idle", (10.0, 10.0, 0.0))], options=OPTIONS)
    arrived_without_contact(out, 1)
    assert out.robots["idle"].state == "standing"


def test_blind_robots_on_crossing_paths_collide() -> None:
    """The same crossing without fleet awareness: the baseline the rule is for."""
    out = run_fleet(world(), [FleetRobot("a", (2.0, 10.0, 0.0), (18.0, 10.0)),
                              FleetRobot("b", (10.0, 2.0, math.pi / 2), (10.0, 18.0))],
                    options=OPTIONS, aware=False, max_time=60)
    assert out.min_separation < 0.0


def open_navigator() -> tuple[FusionNavigator, RobotState]:
    nav = FusionNavigator(world(), (18.0, 10.0), planner_options=OPTIONS.planner,
                          dwa_options=OPTIONS.dwa)
    state = RobotState(2.0, 10.0, 0.0, 0.5, 0.0, 0.0)
    nav.step(state, [], 0.0)
    return nav, state


def test_a_hold_brakes_inside_the_window_pauses_and_resumes() -> None:
    nav, state = open_navigator()
    out = nav.step(state, [], 0.1, hold="yielding to r2 (crossing)")
    assert out.status.state is NavState.PAUSED and out.status.reason is NavReason.YIELDING
    assert out.status.message == "yielding to r2 (crossing)"
    assert [e.kind for e in out.status.events] == [EventKind.YIELDING]
    d = OPTIONS.dwa
    assert out.command.linear_x == pytest.approx(max(0.0, 0.5 - d.max_decel * d.dt))
    out = nav.step(RobotState(2.0, 10.0, 0.0, 0.0, 0.0, 0.2), [], 0.2)
    assert out.status.state is NavState.FOLLOWING
    assert EventKind.YIELD_END in [e.kind for e in out.status.events]


def test_agents_are_avoided_but_not_remembered() -> None:
    nav, state = open_navigator()
    robot = Obstacle(3.0, 10.0, 0.25, -0.5, 0.0)
    nav.step(state, [], 0.1, agents=[robot])
    assert len(nav.memory) == 0  # a robot moves: nothing of it is kept for re-planning


def test_replan_around_adds_the_robots_and_reports_the_deadlock() -> None:
    nav, state = open_navigator()
    before = nav.counts.replans
    nav.replan_around(state, 0.1, "deadlock with r2", [Obstacle(6.0, 10.0, 0.25)])
    assert nav.counts.replans == before + 1
    assert EventKind.DEADLOCK in [e.kind for e in nav.status.events]
    assert nav.waypoints is not None
    d = np.hypot(nav.waypoints[:, 0] - 6.0, nav.waypoints[:, 1] - 10.0)
    assert d.min() > 0.25  # the new way does not run through the robot


def test_deadlock_replans_are_counted_apart_and_bounded() -> None:
    nav, state = open_navigator()
    limit = nav.options.max_replans
    for k in range(limit):
        nav.replan_around(state, 0.1 + k, "deadlock with r2", [Obstacle(6.0, 10.0, 0.25)])
    assert nav.status.state is not NavState.FAILED  # the recoveries' re-plans are untouched
    assert nav.counts.deadlocks == limit
    nav.replan_around(state, 99.0, "deadlock with r2", [Obstacle(6.0, 10.0, 0.25)])
    assert nav.status.state is NavState.FAILED and nav.status.reason is NavReason.DEADLOCK


def test_robots_crossing_at_one_point_all_arrive_without_touching() -> None:
    grid, robots = circle_crossing(8)  # all through the centre at once
    out = run_fleet(grid, robots, options=OPTIONS, max_time=150.0)
    arrived_without_contact(out, 8)
    assert out.periods == pytest.approx(out.time / OPTIONS.dwa.dt, abs=1.0)
    assert len(out.breaks) == out.deadlocks  # each deadlock broken, with its robots
    for t, rid, around in out.breaks:
        assert 0.0 <= t <= out.time and around and rid not in around
        assert {rid, *around} <= set(out.robots)
    lines = traced(out)  # bench fleet-traffic --trace: a line per deadlock and per robot in it
    assert len(lines) == sum(2 + len(around) for _, _, around in out.breaks)


# ---------------------------------------------------------------- timed reservations
TIMED = TimedTrafficOptions()


def inside_aisle(out, rid: str, t: int) -> bool:
    x, y = out.trajectories[rid][t, 1:]
    return 5.0 + 0.2 <= x <= 11.0 - 0.2 and 3.0 <= y <= 5.0


def aisle_both_ways(out: FleetOutcome, robots: list[FleetRobot]) -> list[int]:
    """The control periods in which robots of both directions were inside the aisle."""
    eastward = {r.robot_id for r in robots if r.goal is not None and r.goal[0] > r.start[0]}
    periods = min(len(t) for t in out.trajectories.values())
    return [t for t in range(periods)
            if {rid in eastward for rid in out.trajectories if inside_aisle(out, rid, t)}
            == {True, False}]


@pytest.mark.timeout(900)
def test_a_one_lane_aisle_is_used_by_one_direction_at_a_time() -> None:
    grid, robots = one_lane_aisle(per_side=1)  # 1 m x 6 m aisle, x in [5, 11], head-on
    out = run_fleet(grid, robots, options=OPTIONS, timed=TIMED, max_time=240.0)
    arrived_without_contact(out, 2)
    assert aisle_both_ways(out, robots) == []  # never one robot of each direction in it at once
    assert sum(out.robots[r].yield_time for r in out.robots) > 0.0  # someone waited


@pytest.mark.timeout(900)
def test_three_robots_from_each_end_wait_outside_the_aisle_without_deadlock() -> None:
    grid, robots = one_lane_aisle(per_side=3)
    out = run_fleet(grid, robots, options=OPTIONS, timed=TIMED, max_time=300.0)
    arrived_without_contact(out, len(robots))
    assert out.deadlocks == 0
    second = 10  # control periods of 0.1 s simulated time
    for rid, track in out.trajectories.items():
        goal = next(r.goal for r in robots if r.robot_id == rid)
        for t in range(len(track) - second):
            moved = np.hypot(*(track[t + second, 1:] - track[t, 1:]))
            away = math.hypot(track[t, 1] - goal[0], track[t, 2] - goal[1]) > 0.5
            if moved < 0.02 and away:  # standing for a second short of its goal
                assert not inside_aisle(out, rid, t), (rid, track[t])
    assert aisle_both_ways(out, robots) == []


@pytest.mark.timeout(900)
def test_a_robot_standing_in_the_aisle_steps_aside_and_comes_back() -> None:
    grid, _ = one_lane_aisle()
    robots = [FleetRobot("a", (1.5, 4.0, 0.0), (14.5, 4.0)),
              FleetRobot("idle", (7.0, 4.0, 0.0))]  # in the aisle, in a's way
    out = run_fleet(grid, robots, options=OPTIONS, timed=TIMED, max_time=240.0)
    assert out.robots["a"].state == "succeeded" and out.contacts == 0
    assert out.robots["idle"].asides >= 1
    track = out.trajectories["idle"]
    assert np.hypot(track[:, 1] - 7.0, track[:, 2] - 4.0).max() > 2.0  # it left the aisle
    x, y = track[-1, 1:]
    assert math.hypot(x - 7.0, y - 4.0) < 0.5  # and came back


def in_crossing(out: FleetOutcome, rid: str) -> np.ndarray:
    """Per control period, whether robot ``rid``'s centre is inside the intersection's 2 m x
    2 m crossing (x and y in [9, 11])."""
    xy = out.trajectories[rid][:, 1:]
    return np.all((xy >= 9.0) & (xy <= 11.0), axis=1)


@pytest.mark.timeout(900)
def test_timed_reservations_cross_an_intersection_one_direction_pair_at_a_time() -> None:
    """Four streams of three through a crossing of 2 m corridors: the crossing is one place
    for routes that cross in it (a crossing box), so the robots of the east-west corridor
    and those of the north-south one are never inside it at once (head-on pairs share it);
    all arrive, without a deadlock."""
    grid, robots = intersection(per_stream=3)
    out = run_fleet(grid, robots, options=OPTIONS, timed=TIMED, max_time=300.0)
    arrived_without_contact(out, len(robots))
    assert out.deadlocks == 0
    periods = min(len(t) for t in out.trajectories.values())
    across = {r.robot_id: r.goal is not None and abs(r.goal[0] - r.start[0]) > 1.0
              for r in robots}  # east or west
    inside = {rid: in_crossing(out, rid)[:periods] for rid in across}
    east_west = np.any([inside[rid] for rid in across if across[rid]], axis=0)
    north_south = np.any([inside[rid] for rid in across if not across[rid]], axis=0)
    assert not np.any(east_west & north_south)
    assert east_west.any() and north_south.any()
