"""Key-point selection (paper 2.3) and Floyd shortening (paper 2.5) on grid paths."""

from __future__ import annotations

import itertools
import math
from collections import deque

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.core.floyd import FloydSmoother, floyd_shorten
from service.core.interfaces import Smoother
from service.core.keypoints import select_key_points
from service.core.lineofsight import polyline_is_free, segment_is_free

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
MOVES = [(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if (dx, dy) != (0, 0)]


def bfs_path(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
             rng: np.random.Generator) -> np.ndarray | None:
    """An 8-connected, no-corner-cutting cell path (fewest steps, random tie-breaking), as the
    search produces; ``None`` when the goal is unreachable."""
    h, w = blocked.shape
    parent = {start: start}
    queue = deque([start])
    while queue:
        x, y = queue.popleft()
        if (x, y) == goal:
            break
        for k in rng.permutation(len(MOVES)):
            dx, dy = MOVES[k]
            nx, ny = x + dx, y + dy
            if not (0 <= nx < w and 0 <= ny < h) or (nx, ny) in parent or blocked[ny, nx]:
                continue
            if dx and dy and (blocked[y, nx] or blocked[ny, x]):
                continue
            parent[(nx, ny)] = (x, y)
            queue.append((nx, ny))
    if goal not in parent:
        return None
    cells = [goal]
    while cells[-1] != start:
        cells.append(parent[cells[-1]])
    return np.array(cells[::-1], dtype=float)


@st.composite
def grid_paths(draw: st.DrawFn, max_side: int = 16) -> tuple[np.ndarray, np.ndarray]:
    h = draw(st.integers(2, max_side))
    w = draw(st.integers(2, max_side))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    blocked = rng.random((h, w)) < draw(st.sampled_from([0.0, 0.15, 0.3, 0.4]))
    free = np.argwhere(~blocked)
    if len(free) < 2:
        blocked[0, 0] = blocked[h - 1, w - 1] = False
        free = np.argwhere(~blocked)
    i, j = rng.choice(len(free), size=2, replace=False)
    start = (int(free[i][1]), int(free[i][0]))
    goal = (int(free[j][1]), int(free[j][0]))
    path = bfs_path(blocked, start, goal, rng)
    if path is None:  # carve the straight cells between them, then it is reachable
        for t in np.linspace(0, 1, 4 * (h + w)):
            x, y = np.rint(np.add(start, t * np.subtract(goal, start))).astype(int)
            blocked[max(y - 1, 0):y + 2, max(x - 1, 0):x + 2] = False
        path = bfs_path(blocked, start, goal, rng)
    assert path is not None
    return blocked, path


def is_subsequence(sub: np.ndarray, seq: np.ndarray) -> bool:
    rows = iter(map(tuple, seq))
    return all(any(r == s for r in rows) for s in map(tuple, sub))


def length(points: np.ndarray) -> float:
    return float(np.hypot(*np.diff(points, axis=0).T).sum())


def floyd_warshall_length(blocked: np.ndarray, pts: np.ndarray) -> float:
    """Textbook Floyd-Warshall (paper 2.5) over the visibility graph of ``pts``."""
    k = len(pts)
    dist = np.full((k, k), math.inf)
    for i, j in itertools.product(range(k), repeat=2):
        if i == j:
            dist[i, j] = 0.0
        elif segment_is_free(blocked, pts[i], pts[j]):
            dist[i, j] = math.dist(pts[i], pts[j])
    for m in range(k):
        dist = np.minimum(dist, dist[:, m:m + 1] + dist[m:m + 1, :])
    return float(dist[0, k - 1])


# ----------------------------------------------------------------- key points
@SETTINGS
@given(grid_paths())
def test_key_points_are_a_free_subsequence(case: tuple) -> None:
    blocked, path = case
    assert polyline_is_free(blocked, path)  # the generator's premise
    key = select_key_points(blocked, path)
    assert polyline_is_free(blocked, key)
    assert is_subsequence(key, path)
    assert (key[0] == path[0]).all() and (key[-1] == path[-1]).all()
    assert len(key) <= len(path)
    assert length(key) <= length(path) + 1e-9
    if len(key) > 2:  # no two consecutive key segments run straight on
        for a, b, c in zip(key[:-2], key[1:-1], key[2:], strict=True):
            u, v = b - a, c - b
            assert u[0] * v[1] - u[1] * v[0] != 0 or u @ v < 0


@given(st.integers(-1, 1), st.integers(-1, 1), st.integers(1, 30), st.integers(0, 3))
def test_collinear_path_reduces_to_its_endpoints(dx: int, dy: int, n: int, repeats: int) -> None:
    if (dx, dy) == (0, 0):
        dx = 1
    steps = np.arange(n + 1)[:, None] * np.array([dx, dy]) + np.array([31, 31])
    path = np.repeat(steps, 1 + (np.arange(n + 1) % (repeats + 1) == 0), axis=0).astype(float)
    key = select_key_points(np.zeros((64, 64), dtype=bool), path)
    assert key.tolist() == [path[0].tolist(), path[-1].tolist()]


def test_path_around_a_wall_keeps_the_corner() -> None:
    blocked = np.zeros((10, 10), dtype=bool)
    blocked[0:7, 5] = True  # wall x = 5, y = 0..6; the path must pass above (y >= 7)
    path = bfs_path(blocked, (1, 1), (9, 1), np.random.default_rng(0))
    assert path is not None
    key = select_key_points(blocked, path)
    assert polyline_is_free(blocked, key)
    assert 3 <= len(key) < len(path)
    assert any(p[1] >= 7 for p in key[1:-1])  # a turning point beyond the wall's end is kept
    assert not segment_is_free(blocked, key[0], key[-1])


def test_short_paths_are_returned_as_is() -> None:
    blocked = np.zeros((3, 3), dtype=bool)
    for pts in (np.array([[1.0, 1.0]]), np.array([[0.0, 0.0], [1.0, 1.0]])):
        assert select_key_points(blocked, pts).tolist() == pts.tolist()
        assert floyd_shorten(blocked, pts).tolist() == pts.tolist()


# ----------------------------------------------------------------- Floyd
@SETTINGS
@given(grid_paths(max_side=14))
def test_floyd_is_the_shortest_free_chain_of_key_points(case: tuple) -> None:
    blocked, path = case
    key = select_key_points(blocked, path)
    short = floyd_shorten(blocked, key)
    assert polyline_is_free(blocked, short)
    assert (short[0] == key[0]).all() and (short[-1] == key[-1]).all()
    assert is_subsequence(np.unique(short, axis=0), np.unique(key, axis=0))
    assert length(short) <= length(key) + 1e-9
    assert math.isclose(length(short), floyd_warshall_length(blocked, key), rel_tol=1e-12)


@SETTINGS
@given(grid_paths(max_side=10))
def test_floyd_on_raw_paths_equals_floyd_warshall(case: tuple) -> None:
    blocked, path = case
    short = floyd_shorten(blocked, path)
    assert polyline_is_free(blocked, short)
    assert math.isclose(length(short), floyd_warshall_length(blocked, path), rel_tol=1e-12)


def test_floyd_finds_a_shortcut_the_greedy_misses() -> None:
    blocked = np.zeros((7, 7), dtype=bool)
    for x, y in ((1, 0), (5, 0), (2, 4), (5, 4)):
        blocked[y, x] = True
    key = np.array([[0.0, 0.0], [0.0, 1.0], [3.0, 3.0], [5.0, 6.0], [6.0, 6.0]])
    assert select_key_points(blocked, key).tolist() == key.tolist()  # greedy keeps them all:
    assert not segment_is_free(blocked, key[1], key[3])  # (0, 1) cannot see (5, 6) ...
    assert segment_is_free(blocked, key[1], key[4])  # ... but sees the goal
    short = floyd_shorten(blocked, key)
    assert short.tolist() == [[0.0, 0.0], [0.0, 1.0], [6.0, 6.0]]
    assert math.isclose(length(short), floyd_warshall_length(blocked, key), rel_tol=1e-12)


def test_floyd_sees_a_point_in_front_of_a_known_blocker() -> None:
    # from the start, the walk to (8, 1) meets the wall x = 5; (2, 0) and the goal (4, 0) lie in
    # the same direction but in front of the wall, so they are visible
    blocked = np.zeros((12, 12), dtype=bool)
    blocked[0:3, 5] = True
    pts = np.array([[0.0, 0.0], [3.0, 5.0], [8.0, 1.0], [2.0, 0.0], [4.0, 0.0]])
    assert not segment_is_free(blocked, pts[0], pts[2])
    assert segment_is_free(blocked, pts[0], pts[4])
    assert floyd_shorten(blocked, pts).tolist() == [[0.0, 0.0], [4.0, 0.0]]


def test_floyd_leaves_a_blocked_input_unchanged() -> None:
    blocked = np.zeros((5, 5), dtype=bool)
    blocked[:, 2] = True
    pts = np.array([[0.0, 0.0], [0.0, 4.0], [4.0, 4.0]])
    assert floyd_shorten(blocked, pts).tolist() == pts.tolist()


def test_floyd_smoother_is_a_smoother() -> None:
    smoother: Smoother = FloydSmoother()
    blocked = np.zeros((12, 12), dtype=bool)
    blocked[2:10, 6] = True
    path = bfs_path(blocked, (1, 6), (11, 6), np.random.default_rng(1))
    assert path is not None
    out = smoother.smooth(blocked, path)
    assert out.tolist() == floyd_shorten(blocked, select_key_points(blocked, path)).tolist()
    assert polyline_is_free(blocked, out)
    assert len(out) >= 3 and length(out) < length(path)
    raw = FloydSmoother(select_key_points_first=False).smooth(blocked, path)
    assert math.isclose(length(raw), floyd_warshall_length(blocked, path), rel_tol=1e-12)


def test_floyd_on_larger_random_maps_equals_floyd_warshall() -> None:
    # many long blocked candidate edges: exercises the shadow cache of the A* (see floyd.py)
    solved = 0
    for seed in range(6):
        rng = np.random.default_rng(seed)
        blocked = rng.random((48, 48)) < (0.3 if seed % 2 else 0.15)
        blocked[:2, :2] = blocked[-2:, -2:] = False
        path = bfs_path(blocked, (0, 0), (47, 47), rng)
        if path is None:
            continue
        solved += 1
        for pts in (select_key_points(blocked, path), path):
            short = floyd_shorten(blocked, pts)
            assert polyline_is_free(blocked, short)
            assert math.isclose(length(short), floyd_warshall_length(blocked, pts), rel_tol=1e-12)
    assert solved >= 3


@SETTINGS
@given(grid_paths(max_side=12), st.integers(0, 2**32 - 1))
def test_floyd_on_off_centre_points_equals_floyd_warshall(case: tuple, seed: int) -> None:
    # points off the cell centres take the exact float sweep and no shadow cache
    blocked, path = case
    pts = path.copy()
    pts[1:-1] += np.random.default_rng(seed).uniform(-0.3, 0.3, size=pts[1:-1].shape)
    short = floyd_shorten(blocked, pts)
    if not polyline_is_free(blocked, pts):
        return
    assert polyline_is_free(blocked, short)
    assert math.isclose(length(short), floyd_warshall_length(blocked, pts), rel_tol=1e-12)
