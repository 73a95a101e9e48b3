"""The default map store: one SQLite file (WAL), cells zlib-compressed, one transaction per map."""

from __future__ import annotations

import errno
import sqlite3
import threading
import time
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from service.core import GridMap

from .base import MapNotFound, MapRecord, StorageFull, content_id

SCHEMA_VERSION = 1
ZLIB_LEVEL = 1
"""Fast compression: occupancy grids are long runs, so level 1 is already small."""

_COLUMNS = ("id, name, width, height, resolution, origin_x, origin_y, origin_yaw, "
            "occupied_thresh, unknown_is_occupied, created_at, stored_bytes")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS maps (
    id TEXT PRIMARY KEY,
    name TEXT,
    width INTEGER NOT NULL,
    height INTEGER NOT NULL,
    resolution REAL NOT NULL,
    origin_x REAL NOT NULL,
    origin_y REAL NOT NULL,
    origin_yaw REAL NOT NULL,
    occupied_thresh INTEGER NOT NULL,
    unknown_is_occupied INTEGER NOT NULL,
    created_at REAL NOT NULL,
    stored_bytes INTEGER NOT NULL,
    cells BLOB NOT NULL
)
"""


@contextmanager
def _disk_space(what: str) -> Iterator[None]:
    """Turn SQLite's "database or disk is full" (``SQLITE_FULL``) and ``ENOSPC`` into
    :class:`StorageFull` (the transaction inside has been rolled back by then)."""
    try:
        yield
    except sqlite3.OperationalError as exc:
        if getattr(exc, "sqlite_errorcode", None) == sqlite3.SQLITE_FULL:
            raise StorageFull(what) from exc
        raise
    except OSError as exc:
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            raise StorageFull(what) from exc
        raise


def _record(row: tuple) -> MapRecord:
    (map_id, name, width, height, res, ox, oy, oyaw, thresh, unknown, created, stored) = row
    return MapRecord(map_id, name, width, height, res, (ox, oy, oyaw), thresh, bool(unknown),
                     created, stored)


class SqliteMapStore:
    """Maps in the SQLite file ``path`` (its directory is created). One connection shared by
    the threads under a lock: uploads are rare next to plans, which read the in-memory cache."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._conn: sqlite3.Connection | None = None
        self._lock = threading.Lock()

    @property
    def is_open(self) -> bool:
        return self._conn is not None

    def open(self) -> None:
        if self._conn is not None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        conn = sqlite3.connect(self.path, check_same_thread=False)
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=NORMAL")
        with conn:
            conn.execute(_SCHEMA)
            conn.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
        self._conn = conn

    def close(self) -> None:
        with self._lock:
            if self._conn is not None:
                self._conn.close()
                self._conn = None

    def _db(self) -> sqlite3.Connection:
        if self._conn is None:
            raise RuntimeError("the map store is closed")
        return self._conn

    def put(self, grid: GridMap, name: str | None = None) -> tuple[MapRecord, bool]:
        map_id = content_id(grid)
        cells = zlib.compress(memoryview(grid.data).cast("B"), ZLIB_LEVEL)
        record = MapRecord.of(grid, map_id, name, time.time(), len(cells))
        ox, oy, oyaw = record.origin
        with self._lock, _disk_space(f"map {map_id} was not stored"), self._db() as db:
            # one transaction: all of the map or nothing
            cur = db.execute(
                f"INSERT INTO maps ({_COLUMNS}, cells) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?) "
                "ON CONFLICT(id) DO NOTHING",
                (map_id, name, record.width, record.height, record.resolution, ox, oy, oyaw,
                 record.occupied_thresh, int(record.unknown_is_occupied), record.created_at,
                 record.stored_bytes, cells))
            created = cur.rowcount == 1
            if not created:
                record = _record(db.execute(f"SELECT {_COLUMNS} FROM maps WHERE id = ?",
                                            (map_id,)).fetchone())
        return record, created

    def get(self, map_id: str) -> MapRecord:
        with self._lock:
            row = self._db().execute(f"SELECT {_COLUMNS} FROM maps WHERE id = ?",
                                     (map_id,)).fetchone()
        if row is None:
            raise MapNotFound(map_id)
        return _record(row)

    def load(self, map_id: str) -> GridMap:
        with self._lock:
            row = self._db().execute(f"SELECT {_COLUMNS}, cells FROM maps WHERE id = ?",
                                     (map_id,)).fetchone()
        if row is None:
            raise MapNotFound(map_id)
        rec = _record(row[:-1])
        data = np.frombuffer(zlib.decompress(row[-1]), dtype=np.int8)
        return GridMap(data.reshape(rec.height, rec.width), rec.resolution, rec.origin,
                       occupied_thresh=rec.occupied_thresh,
                       unknown_is_occupied=rec.unknown_is_occupied)

    def list(self) -> list[MapRecord]:
        with self._lock:
            rows = self._db().execute(
                f"SELECT {_COLUMNS} FROM maps ORDER BY created_at, id").fetchall()
        return [_record(row) for row in rows]

    def delete(self, map_id: str) -> None:
        with self._lock, _disk_space(f"map {map_id} was not deleted"), self._db() as db:
            if db.execute("DELETE FROM maps WHERE id = ?", (map_id,)).rowcount == 0:
                raise MapNotFound(map_id)
