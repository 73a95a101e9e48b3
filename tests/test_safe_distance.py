"""Every segment of every returned polyline keeps the safe distance robot_radius + safety_margin
from every obstacle square, measured exactly (``path_stats``), also on coarse grids where a
segment through free cells could graze an obstacle corner."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core import GoalOccupied, GridMap, NoPathFound, StartOccupied, plan
from service.core.floyd import floyd_shorten
from service.core.keypoints import select_key_points
from service.core.metrics import SafeDistance, path_stats


def test_a_shortcut_that_grazes_a_corner_is_refused() -> None:
    # free cells only, but the segment (0,0)-(4,2) passes 0.22 cells from the corner of (2,2)
    data = np.zeros((4, 5), dtype=np.int8)
    data[2, 2] = 100
    grid = GridMap(data, resolution=1.0)
    path = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 1.0], [4.0, 2.0]])
    blocked = grid.blocked(0.3)
    assert not blocked[0].any() and not blocked[1].any()
    loose = select_key_points(blocked, path)
    assert loose.tolist() == [[0.0, 0.0], [4.0, 2.0]]  # line of sight alone takes the shortcut
    safe = SafeDistance(grid, 0.3)
    kept = select_key_points(blocked, path, safe)
    assert len(kept) > 2
    for pts in (kept, floyd_shorten(blocked, kept, safe)):
        assert path_stats(grid, grid.cells_to_world(pts)).min_clearance >= 0.3 - 1e-9


def test_inflation_is_exact_against_corners() -> None:
    data = np.zeros((5, 5), dtype=np.int8)
    data[2, 2] = 100
    grid = GridMap(data, resolution=1.0)
    # diagonal neighbour: its centre is sqrt(0.5) = 0.707 m from the obstacle's corner
    assert grid.exact_clearance[3, 3] == pytest.approx(np.sqrt(0.5))
    assert not grid.blocked(0.70)[3, 3] and grid.blocked(0.71)[3, 3]
    assert grid.blocked(0.5)[2, 2] and not grid.blocked(0.5)[2, 3]  # half a cell blocks nothing


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), radius=st.floats(0.05, 1.6), res=st.sampled_from([1.0, 0.25]),
       planner=st.sampled_from(["astar", "improved_astar", "jps"]))
def test_every_polyline_keeps_the_safe_distance(seed: int, radius: float, res: float,
                                                planner: str) -> None:
    rng = np.random.default_rng(seed)
    data = np.where(rng.random((24, 24)) < 0.25, 100, 0).astype(np.int8)
    data[0:3, 0:3] = 0
    data[-3:, -3:] = 0
    grid = GridMap(data, resolution=res)
    start = grid.cell_to_world(1, 1)
    goal = grid.cell_to_world(22, 22)
    try:
        result = plan(grid, start, goal, planner=planner, robot_radius=radius)
    except (NoPathFound, StartOccupied, GoalOccupied):
        return
    for stats in (result.path_stats, result.key_points_stats, result.smoothed_stats):
        assert stats.min_clearance >= radius - 1e-9
    assert result.smoothed_stats.length <= result.key_points_stats.length + 1e-9
