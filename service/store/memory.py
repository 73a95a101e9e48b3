"""A map store in memory, for tests and throw-away services."""

from __future__ import annotations

import threading
import time

from service.core import GridMap

from .base import MapNotFound, MapRecord, content_id


class MemoryMapStore:
    """Keeps the maps themselves in a dict (``stored_bytes`` is the raw cell size)."""

    def __init__(self) -> None:
        self._maps: dict[str, tuple[MapRecord, GridMap]] = {}
        self._lock = threading.Lock()
        self._open = False

    @property
    def is_open(self) -> bool:
        return self._open

    def open(self) -> None:
        self._open = True

    def close(self) -> None:
        self._open = False

    def put(self, grid: GridMap, name: str | None = None) -> tuple[MapRecord, bool]:
        map_id = content_id(grid)
        with self._lock:
            if map_id in self._maps:
                return self._maps[map_id][0], False
            record = MapRecord.of(grid, map_id, name, time.time(), grid.data.nbytes)
            self._maps[map_id] = (record, grid)
            return record, True

    def _entry(self, map_id: str) -> tuple[MapRecord, GridMap]:
        try:
            return self._maps[map_id]
        except KeyError:
            raise MapNotFound(map_id) from None

    def get(self, map_id: str) -> MapRecord:
        return self._entry(map_id)[0]

    def load(self, map_id: str) -> GridMap:
        return self._entry(map_id)[1]

    def list(self) -> list[MapRecord]:
        with self._lock:
            return sorted((rec for rec, _ in self._maps.values()), key=lambda r: r.created_at)

    def delete(self, map_id: str) -> None:
        with self._lock:
            if self._maps.pop(map_id, None) is None:
                raise MapNotFound(map_id)
