"""Roundabouts in open space (service.core.roundabouts, through the timed scheduler and the
offline fleet): the ways of many robots through one point are bent round it counter-clockwise,
once per navigation, only where the point is open space; in simulated time the robots then
circle the point instead of crossing it."""

from __future__ import annotations

import math

import numpy as np

from bench.fleet_traffic import circle_crossing, intersection
from service.core import GridMap
from service.core.dwa import DWAOptions
from service.core.options import PlannerOptions
from service.core.timed_traffic import ROUNDABOUT, TimedTrafficOptions, TimedTrafficScheduler
from service.core.traffic import Agent
from service.offline import RunOptions
from service.offline_fleet import run_fleet

CENTRE = np.array([10.0, 10.0])


def star(n: int, radius: float = 8.0) -> list[Agent]:
    """``n`` robots on a circle round ``CENTRE``, each with its way straight through it to the
    opposite side."""
    out = []
    for k in range(n):
        a = math.tau * k / n
        x, y = CENTRE + radius * np.array([math.cos(a), math.sin(a)])
        goal = CENTRE - (np.array([x, y]) - CENTRE)
        out.append(Agent(f"r{k}", float(x), float(y), a + math.pi, 0.0, 0.2,
                         np.array([CENTRE, goal]), 0.5, 2.0 * radius))
    return out


def open_map() -> GridMap:
    data = np.zeros((200, 200), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    return GridMap(data, 0.1)


def vias(decisions: dict) -> dict[str, tuple[float, float]]:
    return {rid: d.step_aside for rid, d in decisions.items() if d.kind == ROUNDABOUT}


def test_ways_through_one_point_are_bent_round_it_counter_clockwise() -> None:
    agents = star(16)
    scheduler = TimedTrafficScheduler(open_map().clearance_at)
    found = vias(scheduler.update(agents, 0.0))
    assert set(found) == {a.robot_id for a in agents}
    radii = [float(np.hypot(*(np.array(v) - CENTRE))) for v in found.values()]
    ring = max(16 * TimedTrafficOptions().roundabout_spacing / math.tau,
               TimedTrafficOptions().roundabout_radius)
    assert np.allclose(radii, ring, atol=0.05)
    for a in agents:  # the centre on its left as it passes the via point: counter-clockwise
        u = np.array([math.cos(a.theta), math.sin(a.theta)])
        to_centre = CENTRE - np.array(found[a.robot_id])
        assert u[0] * to_centre[1] - u[1] * to_centre[0] > 0.0
    assert vias(scheduler.update(agents, 0.1)) == {}  # bent once per navigation


def test_without_the_rule_or_the_crowd_every_robot_keeps_its_path() -> None:
    off = TimedTrafficScheduler(open_map().clearance_at, TimedTrafficOptions(roundabouts=False))
    assert vias(off.update(star(16), 0.0)) == {}
    few = TimedTrafficScheduler(open_map().clearance_at)
    assert vias(few.update(star(TimedTrafficOptions().roundabout_crowd - 1), 0.0)) == {}


def test_no_roundabout_where_the_point_is_not_open_space() -> None:
    grid, _ = intersection()  # 2 m corridors crossing: no free disc 4 m across at the centre
    agents = []
    for k in range(16):
        d = 2.0 + 0.5 * (k // 4)
        start, goal = [((d, 10.0), (18.0, 10.0)), ((20.0 - d, 10.0), (2.0, 10.0)),
                       ((10.0, d), (10.0, 18.0)), ((10.0, 20.0 - d), (10.0, 2.0))][k % 4]
        theta = math.atan2(goal[1] - start[1], goal[0] - start[0])
        agents.append(Agent(f"r{k}", *start, theta, 0.0, 0.2, np.array([CENTRE, goal]), 0.5,
                            16.0))
    assert vias(TimedTrafficScheduler(grid.clearance_at).update(agents, 0.0)) == {}


def test_a_crowded_circle_drives_round_its_centre_counter_clockwise() -> None:
    grid, robots = circle_crossing(12)
    options = RunOptions(planner=PlannerOptions(robot_radius=0.2, safety_margin=0.1),
                         dwa=DWAOptions(robot_radius=0.2, max_speed=0.5))
    out = run_fleet(grid, robots, options=options, max_time=200.0,
                    timed=TimedTrafficOptions())
    assert out.arrived == len(robots) and out.contacts == 0
    for track in out.trajectories.values():
        rel = track[:, 1:] - CENTRE
        step = np.diff(track[:, 1:], axis=0)
        assert np.hypot(rel[:, 0], rel[:, 1]).min() > 1.0  # it went round, not through
        turning = rel[:-1, 0] * step[:, 1] - rel[:-1, 1] * step[:, 0]
        assert turning.sum() > 0.0  # counter-clockwise about the centre

