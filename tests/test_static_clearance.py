"""The controller's static lookup with remembered circles (StaticClearance.with_circles): the
exact distance to the circles written near them, the map's lookup everywhere else, and a lower
bound of the true distance to the map's squares and the circles up to the reach asked for."""

from __future__ import annotations

import numpy as np
import pytest

from service.core import GridMap
from service.core.dwa.costmap import StaticClearance


def room() -> GridMap:
    data = np.zeros((60, 80), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    data[20:40, 30:34] = 100  # a pillar
    return GridMap(data, 0.05, (1.0, -2.0, 0.0))


def true_distance(grid: GridMap, circles: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Brute force: distance from each point to the nearest occupied square or circle."""
    ys, xs = np.nonzero(grid.occupied)
    res = grid.resolution
    lo = np.column_stack([grid.origin[0] + xs * res, grid.origin[1] + ys * res])
    near = np.clip(points[:, None, :], lo[None], lo[None] + res)
    squares = np.hypot(*(near - points[:, None, :]).transpose(2, 0, 1)).min(axis=1)
    discs = np.hypot(points[:, None, 0] - circles[None, :, 0],
                     points[:, None, 1] - circles[None, :, 1]) - circles[None, :, 2]
    return np.minimum(squares, np.maximum(discs.min(axis=1), 0.0))


@pytest.mark.parametrize("seed", range(3))
def test_circles_lower_the_lookup_near_them_and_nothing_else(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = room()
    base = StaticClearance(grid, 0.025)
    circles = np.column_stack([rng.uniform(1.2, 4.8, 6), rng.uniform(-1.8, 0.8, 6),
                               rng.uniform(0.0, 0.3, 6)])
    reach = 0.6
    lookup = base.with_circles(circles, reach)
    assert lookup.grid is grid and base.with_circles(np.zeros((0, 3)), reach).grid is grid
    points = np.column_stack([rng.uniform(1.0, 5.0, 400), rng.uniform(-2.0, 1.0, 400)])
    got, before = lookup.at(points[:, 0], points[:, 1]), base.at(points[:, 0], points[:, 1])
    truth = true_distance(grid, circles, points)
    assert (np.minimum(got, reach) <= truth + 1e-9).all()  # a lower bound up to reach
    assert (got <= before + 1e-12).all()  # never above the map's own
    d = (np.hypot(points[:, None, 0] - circles[None, :, 0],
                  points[:, None, 1] - circles[None, :, 1]) - circles[None, :, 2]).min(axis=1)
    cell = lookup.resolution
    far = d > reach + 0.05  # farther than reach (and a fine cell) from every circle
    assert ((got[far] == before[far]) | (got[far] >= reach - cell)).all()
    assert (got[far] == before[far]).mean() > 0.5
    near = d < reach - 0.05
    # near a circle: the exact distance at the nearest fine cell centre, less the offset to it
    assert (got[near] >= np.minimum(before[near], np.maximum(d[near], 0.0)) - 1.5 * cell).all()
    assert (base.at(points[:, 0], points[:, 1]) == before).all()  # the shared one is untouched


@pytest.mark.parametrize("seed", range(3))
def test_the_exact_distance_is_the_true_one_and_no_less_than_the_bound(seed: int) -> None:
    # StaticClearance.exact_at, what the controller refines the bound with beside a wall: the
    # true distance to the squares, the circles and the map's edge, capped at the reach.
    rng = np.random.default_rng(seed)
    grid = room()
    circles = np.column_stack([rng.uniform(1.2, 4.8, 4), rng.uniform(-1.8, 0.8, 4),
                               rng.uniform(0.0, 0.3, 4)])
    lookup = StaticClearance(grid, 0.025).with_circles(circles, 0.6)
    points = np.column_stack([rng.uniform(1.0, 5.0, 400), rng.uniform(-2.0, 1.0, 400)])
    reach = 0.25
    exact = lookup.exact_at(points[:, 0], points[:, 1], reach)
    edge = np.minimum.reduce([points[:, 0] - 1.0, 5.0 - points[:, 0], points[:, 1] + 2.0,
                              1.0 - points[:, 1]])
    truth = np.minimum(np.minimum(true_distance(grid, circles, points), edge), reach)
    assert exact == pytest.approx(truth, abs=1e-9)
    bound = lookup.at(points[:, 0], points[:, 1])
    assert np.all(exact >= np.minimum(bound, reach) - 1e-9)
