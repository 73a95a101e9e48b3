"""Grids derived with ``with_discs`` (their fields from the parent's in a window around the new
discs) equal grids built from scratch from the same data, to the bit."""

from __future__ import annotations

import numpy as np
import pytest

from service.core.grid import GridMap


def _painted(grid: GridMap, discs: np.ndarray) -> np.ndarray:
    """The reference: every cell whose square meets a disc, one cell at a time."""
    data = np.array(grid.data)
    for x, y, r in discs:
        for cy in range(grid.height):
            for cx in range(grid.width):
                lo_x = grid.origin[0] + cx * grid.resolution
                lo_y = grid.origin[1] + cy * grid.resolution
                nx = min(max(x, lo_x), lo_x + grid.resolution)
                ny = min(max(y, lo_y), lo_y + grid.resolution)
                if (nx - x) ** 2 + (ny - y) ** 2 <= r * r:
                    data[cy, cx] = 100
    return data


def _scratch(grid: GridMap) -> GridMap:
    return GridMap(np.array(grid.data), grid.resolution, grid.origin,
                   occupied_thresh=grid.occupied_thresh,
                   unknown_is_occupied=grid.unknown_is_occupied)


def _base(rng: np.random.Generator, h: int, w: int) -> GridMap:
    data = np.zeros((h, w), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    for _ in range(6):  # shelf-like blocks
        y, x = rng.integers(2, h - 4), rng.integers(2, w - 6)
        data[y:y + rng.integers(1, 3), x:x + rng.integers(2, 6)] = 100
    data[rng.integers(1, h - 1), rng.integers(1, w - 1)] = -1  # unknown: an obstacle
    data[rng.integers(1, h - 1), rng.integers(1, w - 1)] = 70  # above the threshold
    return GridMap(data, 0.1, (1.0, -2.0, 0.0))


def _discs(rng: np.random.Generator, grid: GridMap, n: int) -> np.ndarray:
    w, h = grid.size_m
    x = grid.origin[0] + rng.uniform(0, w, n)
    y = grid.origin[1] + rng.uniform(0, h, n)
    return np.column_stack([x, y, rng.uniform(0.02, 0.3, n)])


@pytest.mark.parametrize("seed", range(12))
def test_derived_fields_equal_full_ones_on_random_discs(seed: int) -> None:
    rng = np.random.default_rng(seed)
    base = _base(rng, int(rng.integers(30, 60)), int(rng.integers(40, 90)))
    grid = base.with_discs(_discs(rng, base, int(rng.integers(1, 4))))
    full = _scratch(grid)
    for radius in (0.0, 0.04, 0.05, 0.12, 0.25, 0.33):
        np.testing.assert_array_equal(grid.blocked(radius), full.blocked(radius))
    np.testing.assert_array_equal(grid.exact_clearance, full.exact_clearance)
    np.testing.assert_array_equal(grid.centre_distance, full.centre_distance)
    np.testing.assert_array_equal(grid.clearance, full.clearance)


@pytest.mark.parametrize("seed", range(6))
def test_discs_paint_every_cell_whose_square_they_meet(seed: int) -> None:
    rng = np.random.default_rng(50 + seed)
    base = _base(rng, 20, 30)
    discs = np.vstack([_discs(rng, base, 5),
                       [[0.9, -2.1, 0.3], [5.0, 1.0, 0.0], [1.25, -1.75, 0.05],
                        [-9.0, 0.0, 0.5], [np.nan, 0.0, 1.0], [2.0, 0.0, np.inf]]])
    np.testing.assert_array_equal(base.with_discs(discs).data, _painted(base, discs))


@pytest.mark.parametrize("seed", range(4))
def test_grandchild_and_blocked_after_fields_equal_full_ones(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    base = _base(rng, 40, 70)
    child = base.with_discs(_discs(rng, base, 2))
    grandchild = child.with_discs(_discs(rng, base, 2))
    full = _scratch(grandchild)
    np.testing.assert_array_equal(grandchild.exact_clearance, full.exact_clearance)
    np.testing.assert_array_equal(grandchild.blocked(0.2), full.blocked(0.2))  # from the field
    np.testing.assert_array_equal(child.blocked(0.2), _scratch(child).blocked(0.2))


def test_discs_on_a_map_without_obstacles_and_outside_the_map() -> None:
    base = GridMap(np.zeros((20, 30), dtype=np.int8), 0.1)
    grid = base.with_discs(np.array([[1.0, 1.0, 0.2]]))
    full = _scratch(grid)
    np.testing.assert_array_equal(grid.blocked(0.25), full.blocked(0.25))
    np.testing.assert_array_equal(grid.centre_distance, full.centre_distance)
    outside = base.with_discs(np.array([[-5.0, -5.0, 0.2]]))
    assert not outside.blocked(0.25).any()
    assert np.isinf(outside.exact_clearance).all()


def test_a_disc_covering_most_of_the_map_falls_back_to_the_whole_map() -> None:
    rng = np.random.default_rng(7)
    base = _base(rng, 30, 40)
    grid = base.with_discs(np.array([[3.0, -0.5, 1.5]]))
    full = _scratch(grid)
    np.testing.assert_array_equal(grid.blocked(0.15), full.blocked(0.15))
    np.testing.assert_array_equal(grid.exact_clearance, full.exact_clearance)
