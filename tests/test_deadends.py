"""Dead ends (service.core.deadends) and the searches that skip them (search.weighted_astar,
search.exact_astar): the same optimal lengths as Dijkstra with either endpoint anywhere (inside
a dead end, in a component that is a tree), the weight's bound, fewer expansions, the chains to
the rest of the map, and GridMap's kept array."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench.planners import corner_endpoints, rooms_map
from service.core import GridMap, plan
from service.core.deadends import BLOCKED, KEPT, ROOT, dead_ends
from service.core.errors import NoPathFound
from service.core.jps import jps_grid, scattered
from service.core.mapfiles import load_map
from service.core.search import astar_grid, corridor, exact_astar, weighted_astar
from tests.test_search import assert_valid_path, dijkstra_lengths, path_length, random_map


@pytest.mark.parametrize("seed", range(30))
def test_weighted_astar_on_dead_ends_matches_dijkstra(seed: int) -> None:
    """Exact A* and weighted A* at weight 1 are exact (consistent octile heuristic, the dead
    ends left out keep every path); weight 1.5 within its bound; every other start inside a
    dead end."""
    rng = np.random.default_rng(seed)
    size = (int(rng.integers(3, 50)), int(rng.integers(3, 50)))
    blocked = random_map(seed, size, float(rng.uniform(0.1, 0.6)))
    dead = dead_ends(blocked)
    ys, xs = np.nonzero(~blocked)
    inner = dead.reshape(size[0] + 2, size[1] + 2)[1:-1, 1:-1]
    dys, dxs = np.nonzero(inner >= 0)  # the dead ends
    if xs.size < 2:
        return
    for k in range(6):
        i, j = rng.integers(xs.size, size=2)
        start, goal = (int(xs[i]), int(ys[i])), (int(xs[j]), int(ys[j]))
        if k % 2 and dxs.size:  # every other start inside a dead end
            d = int(rng.integers(dxs.size))
            start = (int(dxs[d]), int(dys[d]))
        ref = dijkstra_lengths(blocked, start)[goal[1], goal[0]]
        if np.isinf(ref):
            with pytest.raises(NoPathFound):
                weighted_astar(blocked, start, goal, 1.0, None, dead)
            with pytest.raises(NoPathFound):
                exact_astar(blocked, start, goal, None, dead)
            continue
        for weight in (1.0, 1.5):
            out = weighted_astar(blocked, start, goal, weight, None, dead)
            assert_valid_path(blocked, out.cells, start, goal)
            assert ref - 1e-9 <= path_length(out.cells) <= weight * ref + 1e-9
        out = exact_astar(blocked, start, goal, None, dead)
        assert_valid_path(blocked, out.cells, start, goal)
        assert path_length(out.cells) == pytest.approx(ref, abs=1e-9)


def test_dead_ends_lead_to_the_rest_of_the_map() -> None:
    """A corridor off a room is all dead ends, each pointing one step towards the room; a free
    line on its own is a tree: it ends at a root; the room and the walls are kept / blocked."""
    blocked = np.ones((7, 12), dtype=bool)
    blocked[1:4, 1:4] = False  # a 3x3 room
    blocked[2, 4:9] = False    # a corridor leaving it to the east
    blocked[5, 1:6] = False    # a free line of its own
    dead = dead_ends(blocked).reshape(9, 14)[1:-1, 1:-1]
    assert (dead[blocked] == BLOCKED).all()
    assert (dead[1:4, 1:4] == KEPT).all()
    assert (dead[2, 4:9] == 4).all()  # direction 4: -x, back towards the room
    line = dead[5, 1:6]
    assert (line == ROOT).sum() == 1 and ((line == 0) | (line == 4) | (line == ROOT)).all()
    room_to_end = weighted_astar(blocked, (1, 1), (8, 2), 1.2, None, dead_ends(blocked))
    assert path_length(room_to_end.cells) == pytest.approx(6 + 2 ** 0.5)
    along = weighted_astar(blocked, (1, 5), (5, 5), 1.0, None, dead_ends(blocked))
    assert path_length(along.cells) == 4


def test_skipping_dead_ends_expands_fewer_nodes() -> None:
    blocked = random_map(4, (200, 200), 0.35)
    start, goal = corner_endpoints(blocked)
    dead = dead_ends(blocked)
    plain = weighted_astar(blocked, start, goal, 1.2, None)
    skipping = weighted_astar(blocked, start, goal, 1.2, None, dead)
    assert skipping.expanded < 0.95 * plain.expanded
    assert path_length(skipping.cells) <= 1.2 * path_length(astar_grid(blocked, start, goal).cells)


def test_the_weighted_search_runs_weighted_astar_on_dense_scattered_maps(
        movingai_dir: Path) -> None:
    """random512-40-5 (60 % blocked on the sampled rows) keeps exact jps jumping, but the
    weighted search runs weighted A* on the map's dead ends there, as on a 30 % random map."""
    dense = load_map(movingai_dir / "random512-40-5.map").blocked(0.0)
    assert not scattered(dense) and scattered(dense, dense=True)
    blocked = random_map(6, (120, 120), 0.3)
    start, goal = corner_endpoints(blocked)
    dead = dead_ends(blocked)
    ours = jps_grid(blocked, start, goal, weight=1.2, dead=dead)
    ref = weighted_astar(blocked, start, goal, 1.2, None, dead)
    assert ours.cells.tolist() == ref.cells.tolist() and ours.expanded == ref.expanded


def test_grid_keeps_dead_ends_of_scattered_maps_only() -> None:
    blocked = random_map(2, (150, 150), 0.3)
    grid = GridMap(np.where(blocked, 100, 0).astype(np.int8))
    grid.blocked(0.0)
    before = grid.held_bytes
    dead = grid.dead_ends(0.0)
    assert dead is not None and dead is grid.dead_ends(0.0)
    assert dead.tolist() == dead_ends(blocked).tolist()
    assert grid.held_bytes == before + dead.nbytes
    assert grid.with_discs(np.array([[10.0, 10.0, 1.0]])).dead_ends(0.0) is None  # a re-plan
    rooms = GridMap(np.where(rooms_map(120, 3), 100, 0).astype(np.int8))
    assert rooms.dead_ends(0.0) is None
    start, goal = corner_endpoints(blocked)
    res = plan(grid, grid.cell_to_world(*start), grid.cell_to_world(*goal))
    assert res.expanded == weighted_astar(blocked, start, goal, 1.2, None, dead).expanded


def test_weighted_astar_widens_its_costs_on_long_paths() -> None:
    """Past ~11,000 cells ``G`` leaves the int32 range: the costs are widened, the length exact."""
    line = corridor()
    out = weighted_astar(line, (0, 0), (line.shape[1] - 1, 0), 1.2, None, dead_ends(line))
    assert path_length(out.cells) == line.shape[1] - 1
