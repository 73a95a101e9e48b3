"""The map store interface, its record type and the content-hash map ids."""

from __future__ import annotations

import hashlib
import struct
from dataclasses import dataclass
from typing import Protocol

from service.core import GridMap

ID_HEX_CHARS = 24
"""Map ids are the first 24 hex digits (96 bits) of a SHA-256."""


class MapNotFound(LookupError):
    """No stored map has this id."""

    def __init__(self, map_id: str) -> None:
        super().__init__(f"no map with id {map_id!r}")
        self.map_id = map_id


class StorageFull(OSError):
    """The store's disk (or its quota) is full: the write was rolled back, nothing half-stored;
    what was stored before stays readable."""

    def __init__(self, what: str) -> None:
        super().__init__(f"the map store is out of disk space: {what}")


def content_id(grid: GridMap) -> str:
    """The id of a map: a SHA-256 over a canonical encoding of its shape, resolution, origin,
    obstacle thresholds and cells, so the same map has the same id whatever file it came from."""
    digest = hashlib.sha256(b"fusionnav-map-v1\0")
    ox, oy, oyaw = (float(v) + 0.0 for v in grid.origin)  # + 0.0 folds -0.0 into 0.0
    digest.update(struct.pack("<QQddddBB", grid.width, grid.height, grid.resolution + 0.0,
                              ox, oy, oyaw, grid.occupied_thresh, grid.unknown_is_occupied))
    digest.update(grid.data.data.cast("B"))  # the array's own memoryview
    return digest.hexdigest()[:ID_HEX_CHARS]


@dataclass(frozen=True)
class MapRecord:
    """Metadata of a stored map; ``created_at`` [s since the Unix epoch, UTC],
    ``stored_bytes`` the size of its cells in the store."""

    id: str
    name: str | None
    width: int
    height: int
    resolution: float
    origin: tuple[float, float, float]
    occupied_thresh: int
    unknown_is_occupied: bool
    created_at: float
    stored_bytes: int

    @classmethod
    def of(cls, grid: GridMap, map_id: str, name: str | None, created_at: float,
           stored_bytes: int) -> MapRecord:
        return cls(map_id, name, grid.width, grid.height, grid.resolution, grid.origin,
                   grid.occupied_thresh, grid.unknown_is_occupied, created_at, stored_bytes)


class StoreUnavailable(RuntimeError):
    """The store's database cannot be reached (the HTTP edge answers ``503 NOT_READY``)."""


class MapStore(Protocol):
    """Where uploaded maps live. Implementations are thread-safe; ``put`` is atomic (a crash
    never leaves half a map) and idempotent (the same map twice keeps the first record)."""

    @property
    def is_open(self) -> bool: ...

    def open(self) -> None: ...

    def close(self) -> None: ...

    def put(self, grid: GridMap, name: str | None = None) -> tuple[MapRecord, bool]:
        """Store ``grid``; returns its record and whether it was new."""
        ...

    def get(self, map_id: str) -> MapRecord:
        """The record of ``map_id``; raises :class:`MapNotFound`."""
        ...

    def load(self, map_id: str) -> GridMap:
        """The map itself; raises :class:`MapNotFound`."""
        ...

    def exists(self, map_id: str) -> bool:
        """Whether ``map_id`` is stored now (one indexed query, no cells read)."""
        ...

    def exists_now(self, map_id: str) -> bool | None:
        """:meth:`exists` for a caller that must not block (the event loop): ``None``, unknown,
        when answering would wait (a remote database's round trip, a connection another thread
        holds)."""
        ...

    def list(self) -> list[MapRecord]:
        """Every record, oldest first."""
        ...

    def delete(self, map_id: str) -> None:
        """Remove ``map_id``; raises :class:`MapNotFound`."""
        ...
