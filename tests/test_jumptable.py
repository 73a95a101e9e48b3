"""JPS+ (service.core.jumptable): every table entry is the scanning jump's answer (saturated runs
included), and jump point search on the table finds the same paths with the same expansions as
the scanning search, exact against Dijkstra and on MovingAI maps; GridMap keeps one per
inflation for stored grids only."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench.planners import corner_endpoints
from service.core.cells import _BLOCKED, _DX, _DY, padded_state
from service.core.grid import GridMap
from service.core.jps import jps_grid, warmup
from service.core.jumps import _jump_diagonal, _jump_straight
from service.core.jumptable import SAT, SPAN, jump_table, paying_table, pays
from service.core.mapfiles import load_map, read_scen
from service.core.search import astar_grid, exact_chunk
from tests.test_movingai import MAPS, spread
from tests.test_search import (
    assert_exact_on_a_random_map,
    assert_valid_path,
    dijkstra_lengths,
    path_length,
    random_map,
    snake_then_room,
)


def jps_plus(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
             **options: object) -> object:
    return jps_grid(blocked, start, goal, table=jump_table(blocked), **options)  # type: ignore[arg-type]


def decoded(table: np.ndarray, c: int, k: int, step: int) -> tuple[int, int]:
    """The stop (or -1) and steps of a jump from ``c`` along ``k``, following saturated runs."""
    n = 0
    while True:
        v = int(table[c + n * step, k])
        if v == SAT:
            n += SPAN
        elif v > 0:
            return c + (n + v) * step, n + v
        else:
            return -1, 0


def scanned(state: np.ndarray, wp: int, c: int, k: int) -> tuple[int, int]:
    """The scanning jump from ``c`` along ``k`` with no goal on the map."""
    h, v = int(_DX[k]), int(_DY[k]) * wp
    if k & 1:
        j, n = _jump_diagonal(state, c, h, v, wp, -1)
    elif k & 2:
        j, n = _jump_straight(state, c, v, 1, -1)
    else:
        j, n = _jump_straight(state, c, h, wp, -1)
    return int(j), int(n) if j >= 0 else 0


@pytest.mark.parametrize("blocked", [
    random_map(1, (40, 50), 0.3),
    random_map(2, (30, 30), 0.1),
    random_map(3, (9, 400), 0.002),  # jump points and walls beyond SPAN steps
    np.zeros((5, 300), dtype=bool),
], ids=["dense", "sparse", "long runs", "open"])
def test_every_entry_is_the_scanning_jump(blocked: np.ndarray) -> None:
    """Every free cell and direction (saturated entries on the open rows)."""
    table = jump_table(blocked)
    state, wp = padded_state(blocked)
    assert table.shape == (state.size, 8) and table.dtype == np.int8
    assert not table.flags.writeable
    for c in np.flatnonzero(state != _BLOCKED):
        for k in range(8):
            step = int(_DY[k]) * wp + int(_DX[k])
            assert decoded(table, int(c), k, step) == scanned(state, wp, int(c), k), (c, k)
    if blocked.shape[1] >= 300:
        assert (table == SAT).any() and (table > 100).any() and (table < -100).any()


@pytest.mark.parametrize("seed", range(40))
def test_jps_plus_matches_dijkstra_on_random_maps(seed: int) -> None:
    assert_exact_on_a_random_map(jps_plus, 2000 + seed, goals=6, sides=(3, 60))


@pytest.mark.parametrize("weight", [1.0, 1.5])
def test_same_paths_and_expansions_as_the_scanning_search(weight: float) -> None:
    for seed, density in ((4, 0.3), (5, 0.1), (6, 0.0), (7, 0.4)):
        blocked = random_map(seed, (120, 150), density)
        start, goal = corner_endpoints(blocked)
        a = jps_grid(blocked, start, goal, weight=weight, astar_where_faster=False)
        b = jps_plus(blocked, start, goal, weight=weight)
        assert b.cells.tolist() == a.cells.tolist()
        assert b.expanded == a.expanded


def test_goal_inside_a_saturated_run() -> None:
    """Goals far along open rows, columns and diagonals (beyond SPAN steps) and beside them."""
    blocked = np.zeros((320, 330), dtype=bool)
    blocked[150, 40:300] = True
    table = jump_table(blocked)
    for start, goal in (((0, 0), (329, 0)), ((0, 0), (0, 319)), ((0, 0), (300, 300)),
                        ((5, 2), (320, 140)), ((2, 5), (140, 310)), ((329, 319), (1, 160))):
        out = jps_grid(blocked, start, goal, table=table)
        assert_valid_path(blocked, out.cells, start, goal)
        assert path_length(out.cells) == pytest.approx(
            path_length(astar_grid(blocked, start, goal).cells), abs=1e-9)


def test_jps_plus_is_exact_on_movingai_maps(movingai_dir: Path) -> None:
    for name in MAPS:
        blocked = load_map(movingai_dir / name).blocked(0.0)
        table = jump_table(blocked)
        for sc in spread(read_scen(movingai_dir / f"{name}.scen"), 25):
            out = jps_grid(blocked, sc.start_cell, sc.goal_cell, table=table)
            assert_valid_path(blocked, out.cells, sc.start_cell, sc.goal_cell)
            assert path_length(out.cells) == pytest.approx(sc.optimal_length, abs=1e-6), sc


def test_exact_beyond_the_int32_costs_after_the_warm_up() -> None:
    """Paths past 11,000 cells widen the costs to int64: optimal, and compiled by warmup()."""
    warmup()
    compiled = set(exact_chunk.signatures)
    blocked, start, goal = snake_then_room()
    out = jps_grid(blocked, start, goal, table=jump_table(blocked))
    assert_valid_path(blocked, out.cells, start, goal)
    assert path_length(out.cells) == pytest.approx(
        dijkstra_lengths(blocked, start)[goal[1], goal[0]], abs=1e-6)
    assert set(exact_chunk.signatures) == compiled


def test_a_table_of_another_grid_is_refused() -> None:
    with pytest.raises(ValueError, match="jump table"):
        jps_grid(np.zeros((5, 5), dtype=bool), (0, 0), (4, 4),
                 table=jump_table(np.zeros((5, 6), dtype=bool)))


def test_grid_keeps_a_table_per_inflation_for_stored_grids_only() -> None:
    data = np.zeros((20, 30), dtype=np.int8)
    data[5:15, 12] = 100
    grid = GridMap(data, 0.5)
    table = grid.jump_table(0.5)
    assert table is not None and grid.jump_table(0.5) is table
    assert np.array_equal(table, jump_table(grid.blocked(0.5)))
    assert not np.array_equal(grid.jump_table(0.0), table)
    assert grid.with_discs(np.array([[3.0, 3.0, 0.5]])).jump_table(0.5) is None


def test_no_table_where_jumps_are_short() -> None:
    """Random 30 % maps: jumps of under MIN_RUN cells on average, the searches scan."""
    dense = random_map(8, (60, 60), 0.3)
    assert not pays(jump_table(dense), dense)
    assert GridMap(np.where(dense, 100, 0).astype(np.int8)).jump_table(0.0) is None
    open_map = np.zeros((60, 60), dtype=bool)
    assert pays(jump_table(open_map), open_map)
    assert not pays(jump_table(~open_map), ~open_map)  # no free cell
    big = np.zeros((300, 700), dtype=bool)  # decided on its central window first
    assert paying_table(big) is not None
    big[:, 200:500] = random_map(9, (300, 300), 0.3)
    assert paying_table(big) is None
