"""Compile (or load from numba's on-disk cache) every numba kernel the service runs, once.

One warm-up for both users: the HTTP service runs it in its planning pool at start-up
(``/readyz`` waits for it, :mod:`service.api.runtime`), and the Docker build runs
``python -m service.warmup`` so that the image ships the compiled kernels (``NUMBA_CACHE_DIR``)
and a container's first plan or first robot loads them instead of compiling.

What it runs, on a 12 m x 8 m grid with a wall: every planner, with the exact and the grid safe
distance (different kernels check the shortcuts), and the search modules' own warm-ups (their
kernels' int64 variants, for the longest paths); then a navigation as the control plane runs it
(:class:`FusionNavigator` with the default DWA controller and a control grid finer than the map)
for a few control periods while the sensor reports an obstacle the map does not have, so the
rollout, costmap, critic and collision-guard kernels are compiled for the argument types of a
real session; and the clearance lookup of the fleet's traffic rule
(:class:`~service.core.dwa.costmap.PointClearance`) and its kernels
(:mod:`~service.core.traffic_kernels`, :func:`traffic`). Numba compiles per argument type, so
these are the service's own types, not a stand-in. The exact wall distance DWA reads beside a
wall (:meth:`~service.core.dwa.costmap.StaticClearance.exact_at`) and the bound at the robot
while its band is relieved (:meth:`~service.core.dwa.costmap.StaticClearance.at`) are called once
directly: the warm-up's drive never parks beside one; so are the navigator's kernels for movers
and remembered returns near (:mod:`~service.core.nav.movers`: aside, yield speed, what DWA sees;
the blocked path, the seen-through rays), which it never meets. ``tests/test_warmup.py``
checks that a full navigation with re-planning and plans on the shipped map compile nothing
more after this.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from service.core import (
    PLANNERS,
    CancelToken,
    GridMap,
    GridPlanner,
    Obstacle,
    PlannerOptions,
    RobotState,
    jps,
    search,
)
from service.core.dwa import DWAController, DWAOptions
from service.core.dwa.costmap import PointClearance, StaticClearance
from service.core.dwa.kernels import circles_clear
from service.core.nav.follow import _blocked
from service.core.nav.memory import Returns, _passed
from service.core.nav.movers import _aside_frame, _crossers, _first_hit, _view
from service.core.nav.navigator import FusionNavigator
from service.core.traffic import Agent, TrafficScheduler, find_conflict, hold_distance
from service.core.traffic_kernels import neighbours

START = (1.5, 1.5)
GOAL = (10.5, 6.5)
STEPS = 5  # control periods of the warm-up navigation


def warm_grid() -> GridMap:
    """12 x 8 cells of 1 m with a wall across the middle, open at the top."""
    data = np.zeros((8, 12), dtype=np.int8)
    data[0:5, 6] = 100
    return GridMap(data, 1.0)


def warm_up() -> None:
    """Plan with every planner and drive a few periods with a sensed obstacle (see the module)."""
    grid = warm_grid()
    for exact in (True, False):
        options = PlannerOptions(robot_radius=0.2, safety_margin=0.05, exact_safe_distance=exact)
        for name in PLANNERS:  # with a deadline, as the HTTP service plans
            GridPlanner(name, options).plan(grid, START, GOAL, CancelToken(math.inf))
    search.warmup()  # the exact kernels on int64 costs too (paths beyond ~11,000 cells)
    jps.warmup()
    navigate(grid, reports=False)
    navigate(grid, reports=True)
    grid.with_discs(np.array([[3.0, 3.0, 0.5]])).blocked(0.25)  # a re-plan's grid
    PointClearance(grid)(np.array([START, GOAL]))
    static, x, y = StaticClearance(grid), np.array([START[0]]), np.array([START[1]])
    static.exact_at(x, y, 0.5)  # beside a wall
    beside_wall(grid)
    static.at(x, y)  # the robot's own bound, while DWA's band is relieved (after an escape)
    circles_clear(np.zeros((1, 5)), *START, *GOAL, 0.25)  # key-point sight past a sensed circle
    circles = np.zeros((1, 5))  # the navigator's movers near (its read-only circles): the
    circles.flags.writeable = False  # aside's mover in the way, the crossers, what DWA sees,
    _aside_frame(*START, *START, *GOAL, circles, 0.5, 0.2, 0.1, np.ones(1, dtype=bool), 1.0)
    _crossers(*START, *START, *GOAL, circles, 0.5, 0.3)  # the check of the stop (below)
    _view(np.zeros((1, 5)), np.zeros((1, 2)), np.zeros(1), np.ones(1, dtype=bool), 0.3, circles)
    remembered = np.zeros((1, 3))  # the memory's read-only circles: the blocked path, the rays
    remembered.flags.writeable = False
    _blocked(*START, np.array([GOAL]), remembered, 0.3)
    _passed(remembered, np.zeros((1, 2)), *START, 0.025, 0.05)
    _first_hit(*START, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, circles, 0.3, 0.5, 3.0, 0.5, 1.0, 1.0, 1.5)
    traffic(grid)


def navigate(grid: GridMap, reports: bool) -> None:
    """A few control periods of a navigation from ``START`` towards ``GOAL``, the robot moved by
    each command (unicycle), an unmapped obstacle 1 m ahead of it in the sensor's returns (two
    returns close together, so that the tracker clusters them), reported first as a plain scan
    gives it and then with a velocity (the tracker's two Kalman updates: positions only, and
    positions with reported velocities). ``reports``: the returns as the control plane passes
    them, one read-only array (``link.reports``), which numba types apart from the writable one
    made of a list of obstacles (the offline simulation's)."""
    dwa = DWAOptions(dt=0.1)
    navigator = FusionNavigator(grid, GOAL, dwa_options=dwa)
    state = RobotState(*START, theta=math.atan2(GOAL[1] - START[1], GOAL[0] - START[0]))
    still = [Obstacle(START[0] + 1.0, START[1] + 0.6, radius=0.15),  # two returns: one cluster
             Obstacle(START[0] + 1.0, START[1] + 0.75, radius=0.05)]
    ahead = [Obstacle(o.x, o.y, o.radius, vx=0.05) for o in still]
    sensed: Sequence[Obstacle] = _as_report(still) if reports else still
    moving: Sequence[Obstacle] = _as_report(ahead) if reports else ahead
    for k in range(STEPS):
        t = k * dwa.dt
        command = navigator.step(state, sensed if k < STEPS // 2 else moving, t).command
        v, w = command.linear_x, command.angular_z
        theta = state.theta + w * dwa.dt
        state = RobotState(state.x + v * math.cos(theta) * dwa.dt,
                           state.y + v * math.sin(theta) * dwa.dt, theta, v, w, t + dwa.dt)


def beside_wall(grid: GridMap) -> None:
    """One DWA step 0.22 m from the wall, seeing nothing and seeing a report: the near-wall
    refinement, with the second half of the step's kernel called on its own
    (:func:`~service.core.dwa.step.admissible_pick`)."""
    controller = DWAController(grid, DWAOptions(dt=0.1))
    reports: tuple[Sequence[Obstacle], ...] = ([], _as_report([Obstacle(5.0, 1.0, 0.1)]))
    for sensed in reports:
        controller.new_path(np.array([[5.78, 2.0], [5.78, 6.5]]))
        controller.compute_command(RobotState(5.78, 2.0, math.pi / 2), sensed)


def _as_report(obstacles: list[Obstacle]) -> Returns:
    """``obstacles`` as the control plane passes a report's returns (read-only)."""
    circles = np.array([(o.x, o.y, o.radius, o.vx, o.vy) for o in obstacles], dtype=float)
    circles.flags.writeable = False
    return Returns(circles)


def traffic(grid: GridMap) -> None:
    """One update of the fleet's traffic rule (every kernel of :mod:`~service.core.traffic`):
    two robots head-on beside the wall (a narrow passage, through to its end), a third crossing
    their way, one of them standing; then one conflict and one hold distance of a pair, and the
    fleet view's neighbours of the three (:class:`~service.control.fleet.MapFleet`)."""
    up, down = np.array([[7.2, 7.5]]), np.array([[7.2, 0.5]])
    a = Agent("a", 7.2, 0.5, math.pi / 2, 0.4, 0.2, up, 0.5, 7.0)
    b = Agent("b", 7.2, 7.5, -math.pi / 2, 0.0, 0.2, down, 0.5, 7.0)
    c = Agent("c", 10.0, 3.0, math.pi, 0.4, 0.2, np.array([[6.5, 6.0]]), 0.5, 4.0)
    clearance = PointClearance(grid)
    TrafficScheduler(clearance).update([a, b, c], 0.0)
    find_conflict(a, c, clearance)
    hold_distance(a, c, clearance)
    xy = np.array([(r.x, r.y) for r in (a, b, c)])  # the fleet view's neighbours of each
    neighbours(xy, np.full(3, 0.2), np.full(3, 0.4), np.zeros(3, dtype=bool),
               cKDTree(xy).query_pairs(10.0, output_type="ndarray"), 2.0, 1.0)


if __name__ == "__main__":
    warm_up()
