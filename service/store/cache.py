"""An LRU of parsed maps bounded by their total number of cells and by the bytes they hold.

A cached :class:`~service.core.GridMap` keeps its distance fields, inflated grids and jump
tables, so a plan on a stored map neither decompresses nor recomputes the EDT. Those are built
lazily by the plans that use the map, after it was taken from the cache, so the bytes of the
:data:`MEASURED` most recently used maps (:attr:`~service.core.GridMap.held_bytes`: up to about
50 per cell with two jump tables, against the one byte per cell its data takes) are measured
again at every access, and the least recently used maps are dropped until the byte bound holds.
A map grows only while a plan uses it, and at most ``workers`` plans run at once, so the bound
misses only a map that more than :data:`MEASURED` others were taken after while it was in use.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from itertools import islice

from service.core import GridMap

MEASURED = 16
"""The most recently used maps whose bytes are measured again at every access."""


class MapCache:
    """Least-recently-used maps up to ``max_cells`` cells and ``max_bytes`` bytes held in total
    (either 0 disables the cache)."""

    def __init__(self, max_cells: int, max_bytes: int | None = None) -> None:
        self.max_cells = max_cells
        self.max_bytes = max_bytes
        self._maps: OrderedDict[str, GridMap] = OrderedDict()
        self._cells = 0
        self._bytes = 0
        self._held: dict[str, int] = {}
        self._lock = threading.Lock()

    @property
    def cells(self) -> int:
        """Cells held now."""
        return self._cells

    @property
    def held_bytes(self) -> int:
        """Bytes the cached maps held at the last access."""
        return self._bytes

    def __len__(self) -> int:
        return len(self._maps)

    def get(self, map_id: str) -> GridMap | None:
        with self._lock:
            grid = self._maps.get(map_id)
            if grid is not None:
                self._maps.move_to_end(map_id)
            self._bound()
            return grid

    def put(self, map_id: str, grid: GridMap) -> None:
        size = grid.width * grid.height
        if size > self.max_cells or (self.max_bytes is not None
                                     and grid.held_bytes > self.max_bytes):
            return
        with self._lock:
            self._drop(map_id)
            self._maps[map_id] = grid
            self._held[map_id] = 0
            self._cells += size
            self._bound()

    def discard(self, map_id: str) -> None:
        with self._lock:
            self._drop(map_id)

    def _drop(self, map_id: str) -> None:
        old = self._maps.pop(map_id, None)
        if old is not None:
            self._cells -= old.width * old.height
            self._bytes -= self._held.pop(map_id)

    def _bound(self) -> None:
        """Measure the :data:`MEASURED` most recent maps and drop the least recently used ones
        while a bound is exceeded (the most recent map is kept even when it alone exceeds the
        byte bound: it fitted when it was put, and the plan using it holds it anyway)."""
        for map_id in list(islice(reversed(self._maps), MEASURED)):
            held = self._maps[map_id].held_bytes
            self._bytes += held - self._held[map_id]
            self._held[map_id] = held
        while len(self._maps) > 1 and (self._cells > self.max_cells or (
                self.max_bytes is not None and self._bytes > self.max_bytes)):
            self._drop(next(iter(self._maps)))
