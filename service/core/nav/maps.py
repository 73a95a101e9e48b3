"""The controller's view of a planning grid: the refined control grid and its distance lookup,
shared between navigators on one map."""

from __future__ import annotations

import math
import threading
from collections import OrderedDict

import numpy as np

from ..dwa.costmap import StaticClearance
from ..grid import GridMap

CONTROL_GRID_CELLS = 4_000_000


def refined(grid: GridMap, cell: float | None) -> GridMap:
    """``grid`` with every cell split into ``k x k`` equal cells of at most ``cell`` [m] (the
    largest such ``k`` keeping at most ``CONTROL_GRID_CELLS`` cells); ``grid`` when ``k == 1``."""
    if cell is None:
        return grid
    k = max(1, math.ceil(grid.resolution / cell - 1e-9))
    k = min(k, max(1, math.isqrt(CONTROL_GRID_CELLS // (grid.width * grid.height))))
    if k == 1:
        return grid
    data = np.repeat(np.repeat(grid.data, k, axis=0), k, axis=1)
    return GridMap(data, grid.resolution / k, grid.origin, occupied_thresh=grid.occupied_thresh,
                   unknown_is_occupied=grid.unknown_is_occupied)


def replan_grid(grid: GridMap, cell: float | None) -> GridMap:
    """``grid`` refined (:func:`refined`) for re-plans into cells of at most ``cell`` [m], by an
    odd factor: a cell centre stays on the centre line of every coarse cell, so a way one coarse
    cell wide (a corridor the first plan took down its middle) is still planned down its
    middle, not a quarter-cell off towards a wall (where DWA then stalls at the corner: seen
    with the factor 4)."""
    if cell is None:
        return grid
    k = max(1, math.ceil(grid.resolution / cell - 1e-9)) | 1
    return refined(grid, grid.resolution / k)


class ControlMaps:
    """What the controller derives from a planning grid, built once and shared: the control
    grid (:func:`refined`) and its :class:`StaticClearance`, for the last ``capacity`` distinct
    ``(grid, control_cell, lookup_resolution)`` (grids compared by identity; thread-safe). Many
    robots navigating on one map then share one lookup (about 13 MB and 0.1 s of distance
    transform each for a 640 x 640 control grid) instead of building their own."""

    def __init__(self, capacity: int = 8) -> None:
        self.capacity = capacity
        self._entries: OrderedDict[tuple[int, float | None, float],
                                   tuple[GridMap, GridMap, StaticClearance]] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, grid: GridMap, control_cell: float | None,
            lookup_resolution: float) -> tuple[GridMap, StaticClearance]:
        """The control grid of ``grid`` and its lookup at ``lookup_resolution`` [m]."""
        key = (id(grid), control_cell, lookup_resolution)
        with self._lock:
            entry = self._entries.get(key)
            if entry is None or entry[0] is not grid:
                control = refined(grid, control_cell)
                entry = (grid, control, StaticClearance(control, lookup_resolution))
                self._entries[key] = entry
                while len(self._entries) > self.capacity:
                    self._entries.popitem(last=False)
            self._entries.move_to_end(key)
            return entry[1], entry[2]
