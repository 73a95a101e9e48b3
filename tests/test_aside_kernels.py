"""The step aside's shortcut in open space (:class:`service.core.aside_kernels.RoomySquares`):
it says a square round a place is roomy only where every point of the step-aside grid there
has the clearance asked (the map's, point by point), and it does say so in open space."""

from __future__ import annotations

import numpy as np

from bench.fleet_traffic import open_map, room_map
from service.core import GridMap
from service.core.aside_kernels import RoomySquares


def _grid_clearance(grid: GridMap, x: float, y: float, n: int) -> np.ndarray:
    """The map's clearance at every point of the step-aside grid round ``(x, y)``."""
    axis = np.arange(-n, n + 1) * 0.1
    gx, gy = np.meshgrid(x + axis, y + axis)
    return grid.clearance_at(np.column_stack([gx.ravel(), gy.ravel()]))


def test_roomy_only_where_every_point_is() -> None:
    rng = np.random.default_rng(3)
    said = 0
    for grid in (room_map(), open_map()):  # walls round them (and across the rooms' middle)
        roomy = RoomySquares(grid.clearance_at)
        for x, y in rng.uniform(-2.0, 22.0, size=(300, 2)):  # some squares off the map
            for n, room in ((20, 0.75), (40, 0.75), (20, 2.0)):
                if roomy(float(x), float(y), n * 0.1, room):
                    said += 1
                    assert _grid_clearance(grid, float(x), float(y), n).min() >= room
    assert said > 50  # the open map's middle is roomy


def test_not_roomy_near_a_wall_or_off_the_map() -> None:
    grid = room_map()
    roomy = RoomySquares(grid.clearance_at)
    assert roomy(5.0, 5.0, 2.0, 0.75)
    assert not roomy(5.0, 8.5, 2.0, 0.75)  # the wall across the middle within 1.5 m
    assert not roomy(1.5, 5.0, 2.0, 0.75)  # the outer wall
    free = GridMap(np.zeros((100, 100), dtype=np.int8), 0.1)  # no walls: 10 m, then off it
    assert RoomySquares(free.clearance_at)(5.0, 5.0, 2.0, 0.75)
    assert not RoomySquares(free.clearance_at)(8.5, 5.0, 2.0, 0.75)


def test_never_roomy_for_more_than_the_least_clearance() -> None:
    data = np.zeros((200, 200), dtype=np.int8)
    data[tuple(np.random.default_rng(4).integers(0, 200, size=(2, 60)))] = 100  # pillars
    grid = GridMap(data, 0.1)
    roomy = RoomySquares(grid.clearance_at)
    rng = np.random.default_rng(5)
    for x, y in rng.uniform(3.0, 17.0, size=(200, 2)):
        least = float(_grid_clearance(grid, float(x), float(y), 20).min())
        assert not roomy(float(x), float(y), 2.0, least + 1e-9)
