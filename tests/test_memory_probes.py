"""The sensed-return filter's kernel against the numpy version it replaced: the same probe
points and the same returns unknown to the map."""

from __future__ import annotations

import math

import numpy as np

from service.core import GridMap
from service.core.nav.memory import _NEAR, _NUDGE, ObstacleMemory, Returns
from service.core.types import Obstacle, RobotState


def reference(grid: GridMap, state: RobotState, arr: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """The probes and the unknown returns' indices as numpy arrays (the earlier version)."""
    finite = np.isfinite(arr).all(axis=1)
    rel = arr[:, :2] - (state.x, state.y)
    dist = np.hypot(rel[:, 0], rel[:, 1])
    nudge = _NUDGE * grid.resolution
    with np.errstate(invalid="ignore", divide="ignore"):
        step = np.where((dist > 0)[:, None], rel / dist[:, None] * nudge, 0.0)
    probe = np.where(finite[:, None], arr[:, :2] + step, 0.0)
    near = _NEAR * grid.resolution * np.array([(0, 0), (-1, -1), (-1, 1), (1, -1), (1, 1)])
    points = (probe[None, :, :] + near[:, None, :]).reshape(-1, 2)
    c = np.floor((points - grid.origin[:2]) / grid.resolution).astype(np.int64)
    cx, cy = c[:, 0], c[:, 1]
    inside = (cx >= 0) & (cx < grid.width) & (cy >= 0) & (cy < grid.height)
    occ = np.ones(len(points), dtype=bool)
    occ[inside] = grid.occupied[cy[inside], cx[inside]]
    known = occ.reshape(len(near), -1).any(axis=0)
    return probe, np.nonzero(finite & ~known)[0]


def test_the_kernel_finds_what_the_numpy_version_found() -> None:
    rng = np.random.default_rng(5)
    data = (rng.random((40, 60)) < 0.15).astype(np.int8) * 100
    grid = GridMap(data, resolution=0.1, origin=(-1.0, -0.5, 0.0))
    memory = ObstacleMemory(grid, grid, None, 0.2)
    for trial in range(300):
        state = RobotState(*rng.uniform(-1.5, 5.5, 2), 0.0, 0.0, 0.0)
        arr = np.column_stack([rng.uniform(-1.5, 5.5, (30, 2)), rng.uniform(0, 0.2, 30),
                               np.zeros((30, 2))])
        arr[:3, :2] = np.floor(arr[:3, :2] / 0.1) * 0.1  # on cell edges
        arr[3, :2] = (state.x, state.y)  # at the robot: no ray
        if trial % 3 == 0:
            arr[4, 0] = math.nan
        obstacles = [Obstacle(*map(float, row)) for row in arr]
        _, probe, unknown = memory.unknown(state, obstacles, 0.0)
        want_probe, want_unknown = reference(grid, state, arr)
        np.testing.assert_array_equal(probe, want_probe)
        np.testing.assert_array_equal(unknown, want_unknown)


def test_a_report_as_one_array_reads_and_filters_as_its_circles() -> None:
    """A report held as one array (:class:`Returns`, as the control plane keeps it) reads as
    its circles, and the memory finds, keeps and remembers the same of it as of the objects."""
    rng = np.random.default_rng(7)
    data = (rng.random((40, 60)) < 0.15).astype(np.int8) * 100
    grid = GridMap(data, resolution=0.1, origin=(-1.0, -0.5, 0.0))
    arr = np.column_stack([rng.uniform(-1.5, 5.5, (40, 2)), rng.uniform(0, 0.2, 40),
                           rng.uniform(-1, 1, (40, 2))])
    objects = [Obstacle(*map(float, row)) for row in arr]
    returns = Returns(arr)
    assert list(returns) == objects and len(returns) == 40
    assert returns[3] == objects[3] and list(returns[5:9]) == objects[5:9]
    keep = rng.random(40) < 0.5
    assert list(returns.where(keep)) == [o for o, k in zip(objects, keep, strict=True) if k]
    state = RobotState(2.0, 1.5, 0.0, 0.0, 0.0, 0.0)
    by_objects = ObstacleMemory(grid, grid, None, 0.2)
    by_array = ObstacleMemory(grid, grid, None, 0.2)
    for got, want in zip(by_array.unknown(state, returns, 0.0),
                         by_objects.unknown(state, objects, 0.0), strict=True):
        np.testing.assert_array_equal(got, want)
    assert by_array.sense(state, returns, 1.0) == by_objects.sense(state, objects, 1.0)
    assert by_array.cells == by_objects.cells and len(by_array) > 0
