"""Behaviour of the grid A* (service.core.search): exactness against an independent Dijkstra,
the improved modes' validity, pruning directions, fallback completeness, errors, cancellation."""

from __future__ import annotations

import math
import threading
from collections.abc import Callable

import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from bench.planners import corner_endpoints
from service.core.cancel import CancelToken
from service.core.errors import InvalidOptions, NoPathFound, PlanningCancelled, PlanningTimeout
from service.core.search import (
    CHUNK,
    SearchOutcome,
    _nearest_direction,
    _sector_mask,
    astar_grid,
    warmup,
)

SQRT2 = math.sqrt(2.0)
MOVES = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]
IMPROVED = [(5, 1.0), (3, 1.0), (5, 0.0), (3, 0.0), (8, 1.0), (5, 3.0)]


def path_length(cells: np.ndarray) -> float:
    steps = np.abs(np.diff(np.asarray(cells, dtype=np.int64), axis=0)).sum(axis=1)
    return float(np.where(steps == 2, SQRT2, 1.0).sum())


def assert_valid_path(blocked: np.ndarray, cells: np.ndarray, start: tuple[int, int],
                      goal: tuple[int, int]) -> None:
    """Start first, goal last, every cell free, every step one of the 8 moves, no corner cut."""
    cells = np.asarray(cells)
    assert cells.dtype == np.int64 and cells.ndim == 2 and cells.shape[1] == 2
    assert tuple(cells[0]) == tuple(start) and tuple(cells[-1]) == tuple(goal)
    h, w = blocked.shape
    xs, ys = cells[:, 0], cells[:, 1]
    assert ((xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)).all()
    assert not blocked[ys, xs].any(), "path crosses a blocked cell"
    d = np.diff(cells, axis=0)
    assert (np.abs(d).max(axis=1) == 1).all(), "a step is not one of the 8 moves"
    diag = (d[:, 0] != 0) & (d[:, 1] != 0)
    px, py = xs[:-1][diag], ys[:-1][diag]
    dx, dy = d[diag, 0], d[diag, 1]
    assert not (blocked[py, px + dx] | blocked[py + dy, px]).any(), "a diagonal cuts a corner"


def dijkstra_lengths(blocked: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Independent reference: scipy Dijkstra on the same move graph, lengths [cells] per cell."""
    h, w = blocked.shape
    free = ~blocked
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, weights = [], [], []
    for dx, dy in MOVES:
        ok = np.zeros_like(free)
        ys = slice(max(0, -dy), h - max(0, dy))
        xs = slice(max(0, -dx), w - max(0, dx))
        yt = slice(max(0, dy), h - max(0, -dy))
        xt = slice(max(0, dx), w - max(0, -dx))
        ok[ys, xs] = free[ys, xs] & free[yt, xt]
        if dx and dy:  # both orthogonal cells free
            ok[ys, xs] &= free[ys, xt] & free[yt, xs]
        src = idx[ys, xs][ok[ys, xs]]
        rows.append(src)
        cols.append(src + dy * w + dx)
        weights.append(np.full(src.size, SQRT2 if dx and dy else 1.0))
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(h * w, h * w)).tocsr()
    return dijkstra(graph, indices=start[1] * w + start[0]).reshape(h, w)


def random_map(seed: int, size: tuple[int, int], density: float) -> np.ndarray:
    return np.random.default_rng(seed).random(size) < density


def free_cell(rng: np.random.Generator, blocked: np.ndarray) -> tuple[int, int]:
    ys, xs = np.nonzero(~blocked)
    k = rng.integers(len(xs))
    return int(xs[k]), int(ys[k])


def u_trap(n: int = 40) -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    """A cup open away from the goal: the start sits inside, the goal straight behind its bottom,
    so every direction towards the goal is walled off and pruning alone cannot escape."""
    b = np.zeros((n, n), dtype=bool)
    lo, hi = n // 4, 3 * n // 4
    b[lo:hi, hi] = True       # the bottom of the cup, between the start and the goal
    b[lo, lo:hi + 1] = True   # the two sides, open towards -x
    b[hi - 1, lo:hi + 1] = True
    return b, (hi - 3, n // 2), (n - 2, n // 2)


# ------------------------------------------------------------------ classic A*: exactness
@pytest.mark.parametrize("seed", range(24))
def test_classic_matches_dijkstra_on_random_maps(seed: int) -> None:
    assert_exact_on_a_random_map(astar_grid, 1000 + seed, goals=4, sides=(5, 70))


def assert_exact_on_a_random_map(search: Callable[..., SearchOutcome], seed: int, goals: int,
                                 sides: tuple[int, int]) -> None:
    """``search`` against Dijkstra on a random map (seeded size and density), ``goals`` goals
    from one start: optimal lengths, valid paths, ``NoPathFound`` where unreachable."""
    rng = np.random.default_rng(seed)
    size = (int(rng.integers(*sides)), int(rng.integers(*sides)))
    blocked = random_map(seed, size, float(rng.uniform(0.0, 0.45)))
    start = free_cell(rng, blocked)
    ref = dijkstra_lengths(blocked, start)
    for _ in range(goals):
        goal = free_cell(rng, blocked)
        if np.isinf(ref[goal[1], goal[0]]):
            with pytest.raises(NoPathFound):
                search(blocked, start, goal)
            continue
        out = search(blocked, start, goal)
        assert_valid_path(blocked, out.cells, start, goal)
        assert path_length(out.cells) == pytest.approx(ref[goal[1], goal[0]], abs=1e-9)
        assert not out.fallback
        assert 1 <= out.expanded <= int((~blocked).sum())


def test_classic_exact_on_a_large_open_list() -> None:
    """A 300x300 map whose open list outgrows the initial heap and lane capacity."""
    blocked = random_map(7, (300, 300), 0.3)
    start, goal = corner_endpoints(blocked)
    ref = dijkstra_lengths(blocked, start)
    out = astar_grid(blocked, start, goal)
    assert path_length(out.cells) == pytest.approx(ref[goal[1], goal[0]], abs=1e-9)
    assert_valid_path(blocked, out.cells, start, goal)


def test_no_corner_cutting_forces_the_long_way() -> None:
    # two blocks touching at a corner: the diagonal between them is forbidden
    blocked = np.zeros((4, 4), dtype=bool)
    blocked[2, 1] = blocked[1, 2] = True
    out = astar_grid(blocked, (1, 1), (2, 2))
    assert_valid_path(blocked, out.cells, (1, 1), (2, 2))
    assert path_length(out.cells) > SQRT2
    open_map = np.zeros((4, 4), dtype=bool)
    assert path_length(astar_grid(open_map, (1, 1), (2, 2)).cells) == pytest.approx(SQRT2)


def test_straight_and_diagonal_lines_on_an_empty_map() -> None:
    blocked = np.zeros((30, 50), dtype=bool)
    out = astar_grid(blocked, (2, 5), (40, 5))
    assert path_length(out.cells) == pytest.approx(38.0)
    assert out.expanded == 39  # the lane follows the straight line without detours
    out = astar_grid(blocked, (0, 0), (20, 29))
    assert path_length(out.cells) == pytest.approx(9 + 20 * SQRT2)


def test_start_equals_goal_is_a_one_cell_path() -> None:
    blocked = random_map(3, (10, 10), 0.3)
    blocked[4, 6] = False
    for directions, k in [(8, 0.0), *IMPROVED]:
        out = astar_grid(blocked, (6, 4), (6, 4), directions=directions, heuristic_factor=k)
        assert out.cells.tolist() == [[6, 4]] and not out.fallback


def test_deterministic() -> None:
    blocked = random_map(11, (90, 120), 0.3)
    start, goal = corner_endpoints(blocked)
    for directions, k in [(8, 0.0), *IMPROVED]:
        runs = [astar_grid(blocked, start, goal, directions=directions, heuristic_factor=k)
                for _ in range(2)]
        assert np.array_equal(runs[0].cells, runs[1].cells)
        assert runs[0].expanded == runs[1].expanded and runs[0].fallback == runs[1].fallback


# --------------------------------------------------------------------- errors
def test_disconnected_map_raises_no_path_found_naming_the_endpoints() -> None:
    blocked = np.zeros((20, 30), dtype=bool)
    blocked[:, 15] = True
    for directions, k in [(8, 0.0), *IMPROVED]:
        with pytest.raises(NoPathFound) as err:  # numpy integers are fine too
            astar_grid(blocked, (np.int64(2), 3), (27, np.int32(18)), directions=directions,
                       heuristic_factor=k)
        assert "from cell (2, 3) to cell (27, 18)" in str(err.value)
        assert err.value.value == ((2, 3), (27, 18))
        assert err.value.code == "NO_VALID_PATH"


def test_enclosed_goal_is_unreachable() -> None:
    blocked = np.zeros((9, 9), dtype=bool)
    blocked[3:6, 3:6] = True
    blocked[4, 4] = False
    with pytest.raises(NoPathFound):
        astar_grid(blocked, (0, 0), (4, 4))


@pytest.mark.parametrize("bad", [{"directions": 4}, {"directions": 0},
                                 {"heuristic_factor": -1.0}, {"heuristic_factor": math.nan}])
def test_invalid_options(bad: dict) -> None:
    with pytest.raises(InvalidOptions):
        astar_grid(np.zeros((3, 3), dtype=bool), (0, 0), (2, 2), **bad)


# ------------------------------------------------------------ improved A*
def test_nearest_direction_and_sector_masks_follow_the_definition() -> None:
    """The kept directions are the 5 (3) nearest by angle to the bearing, for every offset."""
    rng = np.random.default_rng(5)
    offsets = [(1, 0), (0, 1), (-1, 0), (0, -1), (3, 3), (-2, 2), (5, 2), (2, 5), (-7, 3),
               *[tuple(int(v) for v in rng.integers(-60, 61, 2)) for _ in range(300)]]
    angles = np.arange(8) * np.pi / 4
    for dx, dy in offsets:
        if dx == 0 and dy == 0:
            continue
        bearing = math.atan2(dy, dx)
        diff = np.abs((angles - bearing + np.pi) % (2 * np.pi) - np.pi)
        order = np.argsort(diff, kind="stable")
        assert _nearest_direction(dx, dy) == order[0]
        for count in (5, 3):
            mask = _sector_mask(dx, dy, count)
            kept = {k for k in range(8) if mask >> k & 1}
            assert kept == set(order[:count].tolist()), (dx, dy, count)
            assert all(diff[k] <= np.pi / 2 + np.pi / 8 for k in kept)


def test_pruned_search_expands_only_towards_the_goal() -> None:
    """On an empty map the goal lies due east: 3 directions never step west, and the path is
    the straight line."""
    blocked = np.zeros((21, 41), dtype=bool)
    out = astar_grid(blocked, (5, 10), (35, 10), directions=3, heuristic_factor=0.0)
    assert path_length(out.cells) == pytest.approx(30.0)
    assert (np.diff(out.cells[:, 0]) >= 0).all()
    assert not out.fallback


@pytest.mark.parametrize("seed", range(16))
@pytest.mark.parametrize("directions,k", IMPROVED)
def test_improved_paths_are_valid_and_never_shorter_than_optimal(seed: int, directions: int,
                                                                 k: float) -> None:
    rng = np.random.default_rng(2000 + seed)
    size = (int(rng.integers(5, 60)), int(rng.integers(5, 60)))
    blocked = random_map(50 + seed, size, float(rng.uniform(0.0, 0.4)))
    start = free_cell(rng, blocked)
    ref = dijkstra_lengths(blocked, start)
    for _ in range(3):
        goal = free_cell(rng, blocked)
        if np.isinf(ref[goal[1], goal[0]]):
            with pytest.raises(NoPathFound):
                astar_grid(blocked, start, goal, directions=directions, heuristic_factor=k)
            continue
        out = astar_grid(blocked, start, goal, directions=directions, heuristic_factor=k)
        assert_valid_path(blocked, out.cells, start, goal)
        assert path_length(out.cells) >= ref[goal[1], goal[0]] - 1e-9
        if directions == 8:
            assert not out.fallback


@pytest.mark.parametrize("directions", [5, 3])
def test_fallback_escapes_a_u_trap(directions: int) -> None:
    blocked, start, goal = u_trap()
    classic = astar_grid(blocked, start, goal)
    out = astar_grid(blocked, start, goal, directions=directions, heuristic_factor=1.0)
    assert out.fallback
    assert_valid_path(blocked, out.cells, start, goal)
    assert path_length(out.cells) >= path_length(classic.cells) - 1e-9
    with pytest.raises(NoPathFound, match="fallback is off"):
        astar_grid(blocked, start, goal, directions=directions, heuristic_factor=1.0,
                   fallback=False)


def test_fallback_completes_a_maze() -> None:
    """A serpentine maze: the route runs away from the goal for most of its length."""
    n = 41
    blocked = np.zeros((n, n), dtype=bool)
    for i, row in enumerate(range(2, n - 1, 4)):
        blocked[row, :] = True
        gap = n - 2 if i % 2 == 0 else 1
        blocked[row, gap] = False
    start, goal = (1, 0), (1, n - 1)
    ref = dijkstra_lengths(blocked, start)[goal[1], goal[0]]
    for directions in (5, 3):
        out = astar_grid(blocked, start, goal, directions=directions, heuristic_factor=1.0)
        assert out.fallback
        assert_valid_path(blocked, out.cells, start, goal)
        assert path_length(out.cells) >= ref - 1e-9
        with pytest.raises(NoPathFound):
            astar_grid(blocked, start, goal, directions=directions, fallback=False)


def test_fallback_still_reports_unreachable_goals() -> None:
    blocked, start, goal = u_trap()
    blocked[:, -3] = True  # wall the goal off entirely
    with pytest.raises(NoPathFound):
        astar_grid(blocked, start, goal, directions=5, heuristic_factor=1.0)


def test_adaptive_weight_expands_fewer_nodes_on_an_open_map() -> None:
    blocked = random_map(21, (200, 200), 0.3)
    start, goal = corner_endpoints(blocked)
    classic = astar_grid(blocked, start, goal)
    weighted = astar_grid(blocked, start, goal, directions=8, heuristic_factor=1.0)
    assert weighted.expanded * 3 < classic.expanded
    assert path_length(weighted.cells) >= path_length(classic.cells) - 1e-9


# ----------------------------------------------------------- cancel / timeout
def _hard_problem() -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    """1500x1500, goal walled off: the search must close ~2 million cells before it fails."""
    blocked = np.zeros((1500, 1500), dtype=bool)
    blocked[1400:, 1400] = True
    blocked[1400, 1400:] = True
    return blocked, (0, 0), (1450, 1450)


class CancelAfterChecks(CancelToken):
    """Cancelled once the search has checked it ``n`` times (deterministic)."""

    def __init__(self, n: int) -> None:
        super().__init__()
        self.checks = 0
        self.n = n

    @property
    def cancelled(self) -> bool:
        self.checks += 1
        return self.checks > self.n


def test_cancel_is_checked_between_chunks() -> None:
    blocked, start, goal = _hard_problem()
    token = CancelAfterChecks(3)
    with pytest.raises(PlanningCancelled) as err:
        astar_grid(blocked, start, goal, cancel=token)
    assert token.checks == 4  # one check before every kernel call, none inside
    expanded = int(str(err.value).split("after ")[1].split()[0])
    assert 0 < expanded <= 3 * CHUNK


def test_cancel_from_another_thread() -> None:
    blocked, start, goal = _hard_problem()
    token = CancelToken()
    timer = threading.Timer(0.02, token.cancel)
    timer.start()
    try:
        with pytest.raises(PlanningCancelled):
            astar_grid(blocked, start, goal, cancel=token)
    finally:
        timer.cancel()


def test_expired_budget_raises_timeout_not_cancelled() -> None:
    blocked, start, goal = _hard_problem()
    with pytest.raises(PlanningTimeout) as err:
        astar_grid(blocked, start, goal, directions=5, heuristic_factor=1.0,
                   cancel=CancelToken.with_budget(0.02))
    assert not isinstance(err.value, PlanningCancelled)
    assert err.value.code == "TIMEOUT"


def test_pre_cancelled_token_stops_before_searching() -> None:
    token = CancelToken()
    token.cancel()
    with pytest.raises(PlanningCancelled, match="after 0 expansions"):
        astar_grid(np.zeros((5, 5), dtype=bool), (0, 0), (4, 4), cancel=token)


def test_warmup_runs() -> None:
    warmup()


def test_reachability_agrees_with_4_connectivity() -> None:
    """Without corner cutting, 8-connected reachability is 4-connected reachability."""
    blocked = random_map(99, (60, 60), 0.42)
    labels, _ = ndimage.label(~blocked)
    rng = np.random.default_rng(99)
    start = free_cell(rng, blocked)
    for _ in range(20):
        goal = free_cell(rng, blocked)
        same = labels[start[1], start[0]] == labels[goal[1], goal[0]]
        if same:
            assert_valid_path(blocked, astar_grid(blocked, start, goal).cells, start, goal)
        else:
            with pytest.raises(NoPathFound):
                astar_grid(blocked, start, goal)


def snake_then_room(seed: int = 7) -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    """A one-cell corridor winding over 40 rows of 280 cells (about 11,000 cells), opening into
    a room of random blocks with the goal: the costs pass the int32 range of the exact kernels
    (2**31 units, 11,011 cells) inside the room, where the search has choices."""
    width = 280
    blocked = np.zeros((119, width), dtype=bool)
    for row in range(1, 79, 2):  # walls between the corridor rows, the gap at alternate ends
        blocked[row, :] = True
        blocked[row, width - 1 if row % 4 == 1 else 0] = False
    room = random_map(seed, (40, width), 0.2)
    room[0, :] = False
    blocked[79:, :] = room
    goal = (0, 118) if not blocked[118, 0] else (1, 118)
    return blocked, (0, 0), goal


@pytest.mark.parametrize("search", [astar_grid, "jps"])
def test_exact_beyond_the_int32_costs(search: Callable[..., SearchOutcome] | str) -> None:
    """The exact kernels start with int32 costs and widen them on the way: still optimal."""
    from service.core.jps import jps_grid

    run = jps_grid if search == "jps" else search
    assert callable(run)
    blocked, start, goal = snake_then_room()
    ref = dijkstra_lengths(blocked, start)[goal[1], goal[0]]
    assert ref > 11_200  # 2**31 cost units are 11,011 cells
    out = run(blocked, start, goal)
    assert_valid_path(blocked, out.cells, start, goal)
    assert path_length(out.cells) == pytest.approx(ref, abs=1e-6)


def test_the_warm_ups_compile_the_int64_kernels() -> None:
    """After the module warm-ups a search beyond the int32 costs compiles nothing more."""
    from service.core import jps
    from service.core.cells import _fill_costs
    from service.core.search import astar_chunk, exact_chunk

    kernels = (astar_chunk, exact_chunk, _fill_costs)
    warmup()
    jps.warmup()
    compiled = [set(k.signatures) for k in kernels]
    blocked, start, goal = snake_then_room()
    astar_grid(blocked, start, goal)
    jps.jps_grid(blocked, start, goal)
    assert [set(k.signatures) for k in kernels] == compiled
