"""Any-angle shortening and the any-angle reference (service.core.anyangle): tautening keeps the
endpoints and the exact safe distance and never lengthens; the reference equals a brute-force
visibility graph and lower-bounds every planner's smoothed path."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from service.core import GridMap, NoPathFound, plan
from service.core.anyangle import _CORNER_EPS, any_angle_length, convex_corners, tauten
from service.core.floyd import floyd_shorten
from service.core.keypoints import select_key_points
from service.core.lineofsight import segment_is_free
from service.core.metrics import SafeDistance, path_stats
from service.core.search import astar_grid


def brute_force_reference(blocked: np.ndarray, start: tuple[int, int],
                          goal: tuple[int, int]) -> float:
    """Every pair of (shifted) corners, start and goal joined when free: Dijkstra."""
    c = convex_corners(blocked)
    pts = np.vstack([c[:, :2] - _CORNER_EPS * c[:, 2:], [start, goal]])
    k = len(pts)
    w = np.zeros((k, k))
    for i in range(k):
        for j in range(i + 1, k):
            if segment_is_free(blocked, pts[i], pts[j]):
                w[i, j] = w[j, i] = math.hypot(*(pts[j] - pts[i]))
    return float(dijkstra(csr_matrix(w), indices=k - 2)[k - 1])


@pytest.mark.parametrize("seed", range(10))
def test_reference_equals_the_brute_force_visibility_graph(seed: int) -> None:
    rng = np.random.default_rng(seed)
    blocked = rng.random((12, 14)) < 0.25
    blocked[0, 0] = blocked[-1, -1] = False
    try:
        upper = float(np.hypot(*np.diff(astar_grid(blocked, (0, 0), (13, 11)).cells, axis=0).T)
                      .sum())
    except NoPathFound:
        return
    ref = any_angle_length(blocked, (0, 0), (13, 11), upper=upper)
    assert ref == pytest.approx(brute_force_reference(blocked, (0, 0), (13, 11)), abs=1e-9)


def test_reference_around_one_wall_bends_at_its_corner() -> None:
    blocked = np.zeros((10, 10), dtype=bool)
    blocked[2:10, 5] = True  # a wall from the top down to row 2; its free end is below
    ref = any_angle_length(blocked, (2, 8), (8, 8), upper=100.0)
    corner = np.array([5.0, 1.5])  # the convex corners (4.5, 1.5) and (5.5, 1.5)
    want = math.hypot(*(corner - [0.5, 0] - [2, 8])) + 1 + math.hypot(*([8, 8] - corner - [0.5, 0]))
    assert ref == pytest.approx(want, abs=1e-2)
    assert any_angle_length(np.zeros((5, 5), dtype=bool), (0, 0), (4, 3)) == pytest.approx(5.0)


@pytest.mark.parametrize("seed", range(12))
def test_tauten_keeps_the_safe_distance_and_never_lengthens(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    data = np.where(rng.random((30, 30)) < 0.2, 100, 0).astype(np.int8)
    data[:2, :2] = data[-2:, -2:] = 0
    grid = GridMap(data, resolution=0.5)
    radius = float(rng.uniform(0.0, 0.6))
    blocked = grid.blocked(radius)
    if blocked[0, 0] or blocked[-1, -1]:
        return
    try:
        raw = astar_grid(blocked, (0, 0), (29, 29)).cells.astype(float)
    except NoPathFound:
        return
    safety = SafeDistance(grid, radius)
    smooth = floyd_shorten(blocked, select_key_points(blocked, raw, safety), safety)
    taut = tauten(blocked, smooth, safety)
    assert taut[0].tolist() == smooth[0].tolist() and taut[-1].tolist() == smooth[-1].tolist()
    length = path_stats(grid, grid.cells_to_world(taut))
    assert length.length <= path_stats(grid, grid.cells_to_world(smooth)).length + 1e-9
    assert length.min_clearance >= radius - 1e-9
    assert all(segment_is_free(blocked, a, b) for a, b in zip(taut[:-1], taut[1:], strict=True))
    assert length.length >= any_angle_length(blocked, (0, 0), (29, 29), upper=1e9) * 0.5 - 1e-9


def test_tauten_pulls_a_bend_towards_the_corner() -> None:
    blocked = np.zeros((10, 10), dtype=bool)
    blocked[4:, :5] = True  # a block at the upper left; its convex corner is (4.5, 3.5)
    pts = np.array([[7.0, 8.0], [5.0, 3.0], [2.0, 1.0]])  # bends at the cell centre beside it
    out = tauten(blocked, pts)
    corner = np.array([4.5, 3.5])
    assert len(out) == 3 and out[0].tolist() == [7.0, 8.0] and out[2].tolist() == [2.0, 1.0]
    assert np.hypot(*(out[1] - corner)) < 0.2 < 0.7 < np.hypot(*(pts[1] - corner))
    assert segment_is_free(blocked, out[0], out[1]) and segment_is_free(blocked, out[1], out[2])
    before = np.hypot(*np.diff(pts, axis=0).T).sum()
    after = np.hypot(*np.diff(out, axis=0).T).sum()
    assert after < before - 0.1


def test_default_planner_is_within_the_reference_and_shorter_than_floyd() -> None:
    rng = np.random.default_rng(5)
    data = np.where(rng.random((40, 40)) < 0.25, 100, 0).astype(np.int8)
    data[:2, :2] = data[-2:, -2:] = 0
    grid = GridMap(data)
    jps = plan(grid, (0.5, 0.5), (39.5, 39.5))
    classic = plan(grid, (0.5, 0.5), (39.5, 39.5), planner="astar")
    assert jps.planner == "jps"
    ref = any_angle_length(grid.blocked(0.0), (0, 0), (39, 39), upper=jps.smoothed_stats.length)
    assert ref - 1e-6 <= jps.smoothed_stats.length < classic.smoothed_stats.length
