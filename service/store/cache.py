"""An LRU of parsed maps bounded by their total number of cells.

A cached :class:`~service.core.GridMap` keeps its distance fields and inflated grids, so a plan on
a stored map neither decompresses nor recomputes the EDT.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

from service.core import GridMap


class MapCache:
    """Least-recently-used maps up to ``max_cells`` cells in total (0 disables the cache)."""

    def __init__(self, max_cells: int) -> None:
        self.max_cells = max_cells
        self._maps: OrderedDict[str, GridMap] = OrderedDict()
        self._cells = 0
        self._lock = threading.Lock()

    @property
    def cells(self) -> int:
        """Cells held now."""
        return self._cells

    def __len__(self) -> int:
        return len(self._maps)

    def get(self, map_id: str) -> GridMap | None:
        with self._lock:
            grid = self._maps.get(map_id)
            if grid is not None:
                self._maps.move_to_end(map_id)
            return grid

    def put(self, map_id: str, grid: GridMap) -> None:
        size = grid.width * grid.height
        if size > self.max_cells:
            return
        with self._lock:
            old = self._maps.pop(map_id, None)
            if old is not None:
                self._cells -= old.width * old.height
            self._maps[map_id] = grid
            self._cells += size
            while self._cells > self.max_cells:
                _, evicted = self._maps.popitem(last=False)
                self._cells -= evicted.width * evicted.height

    def discard(self, map_id: str) -> None:
        with self._lock:
            old = self._maps.pop(map_id, None)
            if old is not None:
                self._cells -= old.width * old.height
