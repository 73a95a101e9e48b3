"""MovingAI benchmark problems (tests/data/movingai): classic A* returns the files' optimal
lengths; improved A* returns valid paths never shorter; the facade agrees in world units.

A subset per map (spread over the whole file, so over every length bucket); the benchmark
(``python -m bench planners``) runs all of them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from service.core import plan
from service.core.mapfiles import Scenario, load_map, read_scen
from service.core.search import astar_grid
from tests.test_search import assert_valid_path, path_length

MAPS = ("64room_005.map", "Boston_0_256.map", "den312d.map", "maze512-4-6.map",
        "random512-40-5.map")
PER_MAP = 30


def spread(scenarios: list[Scenario], count: int) -> list[Scenario]:
    """``count`` scenarios evenly spaced through the file, longest last."""
    picks = np.linspace(0, len(scenarios) - 1, count).round().astype(int)
    return [scenarios[i] for i in sorted(set(picks.tolist()))]


@pytest.fixture(scope="module", params=MAPS)
def problem(request: pytest.FixtureRequest, movingai_dir: Path):
    grid = load_map(movingai_dir / request.param)
    scenarios = read_scen(movingai_dir / f"{request.param}.scen")
    return grid, scenarios


def test_classic_astar_is_optimal(problem) -> None:
    grid, scenarios = problem
    blocked = grid.blocked(0.0)
    chosen = spread(scenarios, PER_MAP)
    assert len(chosen) >= min(PER_MAP, len(scenarios)) - 1
    assert len({s.bucket for s in chosen}) >= min(5, len({s.bucket for s in scenarios}))
    for sc in chosen:
        out = astar_grid(blocked, sc.start_cell, sc.goal_cell)
        assert_valid_path(blocked, out.cells, sc.start_cell, sc.goal_cell)
        assert path_length(out.cells) == pytest.approx(sc.optimal_length, abs=1e-6), sc


@pytest.mark.parametrize("directions,k", [(5, 1.0), (3, 1.0), (5, 0.0)])
def test_improved_astar_is_valid_and_not_shorter(problem, directions: int, k: float) -> None:
    grid, scenarios = problem
    blocked = grid.blocked(0.0)
    for sc in spread(scenarios, 8):
        out = astar_grid(blocked, sc.start_cell, sc.goal_cell, directions=directions,
                         heuristic_factor=k)
        assert_valid_path(blocked, out.cells, sc.start_cell, sc.goal_cell)
        assert path_length(out.cells) >= sc.optimal_length - 1e-6


def test_facade_astar_length_in_world_units(movingai_dir: Path) -> None:
    """Through ``plan`` with resolution 0.05 m and a shifted origin: length = optimal x res."""
    res, origin = 0.05, (-4.0, 2.5, 0.0)
    for name in ("den312d.map", "64room_005.map"):
        grid = load_map(movingai_dir / name, resolution=res, origin=origin)
        for sc in spread(read_scen(movingai_dir / f"{name}.scen"), 4):
            start = grid.cell_to_world(*sc.start_cell)
            goal = grid.cell_to_world(*sc.goal_cell)
            result = plan(grid, start, goal, planner="astar", key_points=False, floyd=False)
            assert result.length == pytest.approx(sc.optimal_length * res, abs=1e-6 * res)
            np.testing.assert_allclose(result.path[[0, -1]], [start, goal])
            assert not result.fallback
