"""The escape's choice (:func:`service.core.nav.movers.escape`) is the same as checking every
escape against the map, the static circles and the movers, though the map and static checks
run only on the escapes clear of the movers: random scenes, the eager reference below."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from service.core import GridMap, RobotState, Twist
from service.core.dwa import DWAOptions
from service.core.nav import movers
from service.core.nav.movers import ESCAPE_REACH, ESCAPE_ROOM, escape

DWA = DWAOptions(robot_radius=0.2)
MARGIN, HORIZON, REVERSE = 0.1, 3.0, 0.3


def eager(state: RobotState, found: np.ndarray, grid: GridMap, static: np.ndarray,
          heading: float) -> tuple[Twist | None, float]:
    """Every check on every escape, the clearest picked by a key per escape."""
    need = DWA.robot_radius + MARGIN
    v, w, hold = movers._candidates(DWA, REVERSE, HORIZON)
    t, x, y = movers._trajectories(state, v, w, hold, DWA, ESCAPE_REACH * HORIZON)
    points = np.column_stack([x.ravel(), y.ravel()])
    ok = grid.clearance_at(points).reshape(x.shape).min(axis=1) >= need
    if len(static):
        d, i = cKDTree(static[:, :2]).query(points, k=min(len(static), 4),
                                            distance_upper_bound=need + static[:, 2].max())
        r = np.append(static[:, 2], 0.0)[i]
        ok &= (d - r).reshape(len(v), -1).min(axis=1) >= need
    gap = movers._mover_gap(t, x, y, found).min(axis=(1, 2))
    ok &= gap >= need
    if not ok.any():
        t, x, y = movers._trajectories(state, np.zeros(1), np.zeros(1), np.full(1, math.inf),
                                       DWA, HORIZON)
        return None, float(movers._mover_gap(t, x, y, found).min())
    score = np.minimum(gap, need + ESCAPE_ROOM)
    towards = np.cos(np.remainder(state.theta + w * np.minimum(hold, HORIZON) - heading
                                  + math.pi, math.tau) - math.pi)
    best = max(np.flatnonzero(ok), key=lambda c: (score[c], -hold[c], towards[c]))
    return Twist(float(v[best]), float(w[best])), float(gap[best])


def scene(rng: np.random.Generator) -> tuple[RobotState, np.ndarray, GridMap, np.ndarray]:
    """A 6 m room with a shelf, a robot under way, one to four movers coming its way and up to
    eight static circles."""
    cells = np.zeros((120, 120), np.int8)
    cells[:, [0, -1]] = cells[[0, -1], :] = 100
    cells[70:80, 20:100] = 100
    grid = GridMap(cells, 0.05)
    state = RobotState(float(rng.uniform(1.5, 4.5)), float(rng.uniform(1.0, 3.0)),
                       float(rng.uniform(-math.pi, math.pi)), float(rng.uniform(0.0, 0.5)),
                       float(rng.uniform(-0.5, 0.5)))
    k = int(rng.integers(1, 5))
    at = np.array([state.x, state.y]) + rng.uniform(-2.0, 2.0, (k, 2))
    velocity = (np.array([state.x, state.y]) - at) * rng.uniform(0.05, 0.3, (k, 1))
    found = np.column_stack([at, rng.uniform(0.2, 0.4, k), velocity])
    n = int(rng.integers(0, 9))
    static = np.column_stack([rng.uniform(0.5, 5.5, (n, 2)), rng.uniform(0.05, 0.2, n)])
    return state, found, grid, static


@pytest.mark.parametrize("seed", range(40))
def test_the_escape_is_the_one_every_check_on_every_escape_picks(seed: int) -> None:
    state, found, grid, static = scene(np.random.default_rng(seed))
    heading = state.theta + 0.3
    got = escape(state, found, np.arange(len(found)), grid, static, heading, DWA, MARGIN,
                 HORIZON, REVERSE)
    assert got == eager(state, found, grid, static, heading)
