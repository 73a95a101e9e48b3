"""The traffic rule's clearance lookup (one numba loop) against :meth:`GridMap.clearance_at`."""

from __future__ import annotations

import numpy as np
import pytest

from bench.simfleet import warehouse
from service.core import GridMap
from service.core.dwa.costmap import PointClearance
from service.core.scenes import make_scene


@pytest.mark.parametrize("grid", [warehouse(), make_scene(2).grid,
                                  GridMap(np.zeros((4, 7), dtype=np.int8), 0.5, (-1.0, 2.0, 0.0)),
                                  GridMap(np.zeros((1, 1), dtype=np.int8), 1.0)],
                         ids=["warehouse", "scene2", "free-offset", "one-cell"])
def test_point_clearance_equals_clearance_at(grid: GridMap) -> None:
    rng = np.random.default_rng(4)
    lo = np.array(grid.origin[:2]) - 1.0
    hi = np.array(grid.origin[:2]) + 1.0 + grid.resolution * np.array([grid.width, grid.height])
    points = rng.uniform(lo, hi, size=(5000, 2))
    points[:4] = [[np.inf, 0.0], [-1e300, 1.0], grid.origin[:2], hi - 1.0]  # edges, far away
    assert np.array_equal(PointClearance(grid)(points), grid.clearance_at(points))
    assert PointClearance(grid)(np.zeros((0, 2))).shape == (0,)
