"""The mover oracle of ``bench.mover_oracle`` on scenes with a known answer."""

from __future__ import annotations

import math

import numpy as np

from bench.mover_oracle import OracleOptions, OracleRobot, oracle_time, reach_radius
from service.core import GridMap
from service.sim import Mover

ROBOT = OracleRobot(radius=0.2, max_speed=0.5, max_accel=0.5, max_decel=1.0,
                    goal_tolerance=0.1, stop_speed=0.1)
COARSE = OracleOptions(cell=0.025, step=0.2, max_time=40.0)


def _room(width: float, height: float, rows: tuple[float, float] | None = None) -> GridMap:
    """A walled room of 5 cm cells; ``rows``: only the band of y [m] between them is free."""
    data = np.zeros((round(height / 0.05), round(width / 0.05)), np.int8)
    data[:1], data[-1:], data[:, :1], data[:, -1:] = 100, 100, 100, 100
    if rows is not None:
        data[:round(rows[0] / 0.05)] = 100
        data[round(rows[1] / 0.05):] = 100
    return GridMap(data, 0.05)


def _straight_time(distance: float, robot: OracleRobot) -> float:
    """The exact time [s] from rest to ``stop_speed`` after ``distance`` [m] (a long one)."""
    v, a, b, s = robot.max_speed, robot.max_accel, robot.max_decel, robot.stop_speed
    cruise = distance - v * v / (2 * a) - (v * v - s * s) / (2 * b)
    return v / a + cruise / v + (v - s) / b


def test_a_step_hull_contains_its_true_disc():
    for cells in (0.5, 1.0, 2.7, 4.0, 8.0):
        radius = reach_radius(cells)
        assert cells <= radius <= cells * 1.8 + 0.5


def test_in_open_space_the_oracle_is_a_lower_bound_close_to_the_exact_time():
    """Goal off the axes in the direction where a step's hull is tightest (2:1)."""
    grid = _room(12.0, 8.0)
    start, goal = (1.0, 1.5), (1.0 + 8.0 * 2 / math.sqrt(5), 1.5 + 8.0 / math.sqrt(5))
    exact = _straight_time(8.0 - ROBOT.goal_tolerance, ROBOT)
    oracle = oracle_time(grid, start, goal, [], ROBOT, COARSE)
    assert exact * 0.9 <= oracle <= exact


def test_a_mover_standing_in_the_only_corridor_for_t_seconds_delays_the_goal_by_about_t():
    """A corridor 0.6 m wide; a mover of radius 0.25 m stands in it at x = 3 m until ``T``, then
    leaves through the wall at 2 m/s. Passing x = 3 m is possible only after ``T`` (plus its
    0.3 s to clear), then 1.9 m remain at most 0.5 m/s."""
    grid = _room(6.0, 2.0, rows=(0.7, 1.3))
    start, goal = (1.0, 1.0), (5.0, 1.0)
    solo = oracle_time(grid, start, goal, [], ROBOT, COARSE)
    assert solo <= _straight_time(4.0 - ROBOT.goal_tolerance, ROBOT)
    T = 10.0  # [s]
    mover = Mover(0.25, np.array([0.0, T, T + 2.0]), np.array([[3.0, 1.0], [3.0, 1.0],
                                                                [3.0, 5.0]]))
    oracle = oracle_time(grid, start, goal, [mover], ROBOT, COARSE)
    rest = (goal[0] - ROBOT.goal_tolerance - 3.0) / ROBOT.max_speed  # after passing x = 3 m
    assert T + rest - COARSE.step <= oracle <= T + 0.3 + rest + 0.4 + COARSE.step
    assert oracle > solo + T - 5.0


def test_a_mover_that_never_leaves_the_corridor_makes_the_goal_unreachable():
    grid = _room(6.0, 2.0, rows=(0.7, 1.3))
    mover = Mover(0.25, np.array([0.0]), np.array([[3.0, 1.0]]))
    assert oracle_time(grid, (1.0, 1.0), (5.0, 1.0), [mover], ROBOT, COARSE) == math.inf
