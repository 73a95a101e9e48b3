"""Jump point search (service.core.jps): exact against an independent Dijkstra on random maps of
every density and on MovingAI maps, valid cell paths (no corner cutting), the weight's bound,
errors and cancellation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench.planners import corner_endpoints, rooms_map
from service.core.cancel import CancelToken
from service.core.errors import NoPathFound, PlanningCancelled
from service.core.jps import jps_grid, scattered, warmup
from service.core.mapfiles import load_map, read_scen
from service.core.search import SearchOutcome, astar_grid
from tests.test_movingai import MAPS, spread
from tests.test_search import (
    _hard_problem,
    assert_exact_on_a_random_map,
    assert_valid_path,
    dijkstra_lengths,
    path_length,
    random_map,
)


def jumping(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
            **options: object) -> SearchOutcome:
    """Exact jps that jumps on every map (classic A* never runs instead)."""
    return jps_grid(blocked, start, goal, astar_where_faster=False, **options)  # type: ignore[arg-type]


@pytest.mark.parametrize("density", [0.05, 0.2, 0.3])
def test_exact_jps_runs_classic_a_star_on_scattered_maps(density: float) -> None:
    blocked = random_map(11, (200, 200), density)
    start, goal = corner_endpoints(blocked)
    assert scattered(blocked)
    out, ref = jps_grid(blocked, start, goal), astar_grid(blocked, start, goal)
    assert out.cells.tolist() == ref.cells.tolist() and out.expanded == ref.expanded
    jumps = jumping(blocked, start, goal)
    assert jumps.expanded < ref.expanded
    assert path_length(jumps.cells) == pytest.approx(path_length(ref.cells), abs=1e-9)
    weighted = jps_grid(blocked, start, goal, weight=1.5)  # weighted A*: the weight prunes
    assert weighted.expanded < ref.expanded


def test_structured_maps_are_not_scattered(movingai_dir: Path) -> None:
    """Rooms, the MovingAI maps (random512-40-5: 60 % blocked, where jumps pay) and a nearly
    open map keep jumping."""
    grids = [rooms_map(300, 5), random_map(3, (200, 200), 0.01), random_map(3, (200, 200), 0.45)]
    grids += [load_map(movingai_dir / name).blocked(0.0) for name in MAPS]
    for blocked in grids:
        assert not scattered(blocked)


@pytest.mark.parametrize("seed", range(40))
def test_jps_matches_dijkstra_on_random_maps(seed: int) -> None:
    assert_exact_on_a_random_map(jumping, 2000 + seed, goals=6, sides=(3, 60))
    assert_exact_on_a_random_map(jps_grid, 2000 + seed, goals=2, sides=(3, 60))


def test_jps_is_exact_on_movingai_maps(movingai_dir: Path) -> None:
    for name in MAPS:
        blocked = load_map(movingai_dir / name).blocked(0.0)
        for sc in spread(read_scen(movingai_dir / f"{name}.scen"), 25):
            out = jps_grid(blocked, sc.start_cell, sc.goal_cell)
            assert_valid_path(blocked, out.cells, sc.start_cell, sc.goal_cell)
            assert path_length(out.cells) == pytest.approx(sc.optimal_length, abs=1e-6), sc


def test_jps_expands_far_fewer_nodes_than_a_star_on_rooms() -> None:
    blocked = rooms_map(300, 5)
    start, goal = corner_endpoints(blocked)
    jps, astar = jps_grid(blocked, start, goal), astar_grid(blocked, start, goal)
    assert path_length(jps.cells) == pytest.approx(path_length(astar.cells), abs=1e-9)
    assert jps.expanded * 20 < astar.expanded


@pytest.mark.parametrize("weight", [1.2, 1.5, 3.0])
def test_weighted_jps_keeps_its_bound(weight: float) -> None:
    for seed in range(6):
        blocked = random_map(seed, (80, 80), 0.3)
        start, goal = corner_endpoints(blocked)
        optimum = path_length(astar_grid(blocked, start, goal).cells)
        out = jps_grid(blocked, start, goal, weight=weight)
        assert_valid_path(blocked, out.cells, start, goal)
        assert optimum - 1e-9 <= path_length(out.cells) <= weight * optimum + 1e-9


def test_weight_expands_fewer_nodes_on_a_random_map() -> None:
    blocked = random_map(3, (300, 300), 0.3)
    start, goal = corner_endpoints(blocked)
    assert (jps_grid(blocked, start, goal, weight=1.5).expanded * 3
            < jumping(blocked, start, goal).expanded)


def test_exact_when_jumps_outrun_the_bucket_ring() -> None:
    """Open rows and columns far longer than the exact queue's ring (21 cells): jumps away from
    the goal raise F by more than the ring covers and wait on its overflow; still optimal."""
    blocked = np.zeros((160, 160), dtype=bool)
    blocked[:150, 60] = True   # a long wall with a gap at the top
    blocked[10:, 110] = True   # and one with a gap at the bottom
    blocked[70:90, 20:40] = True
    start, goal = (5, 5), (150, 5)
    ref = dijkstra_lengths(blocked, start)
    out = jps_grid(blocked, start, goal)
    assert_valid_path(blocked, out.cells, start, goal)
    assert path_length(out.cells) == pytest.approx(ref[goal[1], goal[0]], abs=1e-9)


@pytest.mark.parametrize("density", [0.0, 0.1, 0.3, 0.4])
def test_exact_with_a_tiny_ring(monkeypatch: pytest.MonkeyPatch, density: float) -> None:
    """A ring of two buckets: nearly every push goes through the overflow list."""
    import service.core.jps as jps_module

    monkeypatch.setattr(jps_module, "_RING", 1 << 11)
    for seed in range(5):
        blocked = random_map(seed, (80, 90), density)
        start, goal = corner_endpoints(blocked)
        out = jumping(blocked, start, goal)
        assert_valid_path(blocked, out.cells, start, goal)
        assert path_length(out.cells) == pytest.approx(
            path_length(astar_grid(blocked, start, goal).cells), abs=1e-9)


def test_start_equals_goal_and_straight_lines() -> None:
    open_map = np.zeros((9, 12), dtype=bool)
    assert jps_grid(open_map, (3, 4), (3, 4)).cells.tolist() == [[3, 4]]
    for goal in ((11, 4), (3, 8), (8, 0), (0, 7)):
        out = jps_grid(open_map, (3, 4), goal)
        assert_valid_path(open_map, out.cells, (3, 4), goal)
        dx, dy = abs(goal[0] - 3), abs(goal[1] - 4)
        assert path_length(out.cells) == pytest.approx(max(dx, dy) + (2**0.5 - 1) * min(dx, dy))


def test_no_corner_cutting_between_touching_blocks() -> None:
    blocked = np.zeros((4, 4), dtype=bool)
    blocked[2, 1] = blocked[1, 2] = True
    out = jps_grid(blocked, (1, 1), (2, 2))
    assert_valid_path(blocked, out.cells, (1, 1), (2, 2))
    assert path_length(out.cells) > 2**0.5


def test_unreachable_goal_raises_no_path_found() -> None:
    blocked = np.zeros((6, 6), dtype=bool)
    blocked[:, 3] = True
    with pytest.raises(NoPathFound, match=r"\(0, 0\).*\(5, 5\)"):
        jps_grid(blocked, (0, 0), (5, 5))


def test_pre_cancelled_token_stops_before_searching() -> None:
    blocked, start, goal = _hard_problem()
    token = CancelToken()
    token.cancel()
    with pytest.raises(PlanningCancelled, match="after 0 expansions"):
        jps_grid(blocked, start, goal, cancel=token)


def test_warmup_runs() -> None:
    warmup()
