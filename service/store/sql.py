"""The map store over SQL, shared by the SQLite and PostgreSQL backends.

A backend provides :meth:`SqlMapStore._transaction` (one transaction, ``?`` placeholders,
committed on success, rolled back on any error) and the name of its binary column type; the
SQL itself is common. Cells are zlib-compressed; an upload is one ``INSERT`` in one
transaction, so a process killed mid-upload leaves no partial map.
"""

from __future__ import annotations

import time
import zlib
from contextlib import AbstractContextManager

import numpy as np

from service.core import GridMap

from .base import MapNotFound, MapRecord, content_id
from .migrations import Transaction
from .navigations import NavigationSql

ZLIB_LEVEL = 1
"""Fast compression: occupancy grids are long runs, so level 1 is already small."""

_COLUMNS = ("id, name, width, height, resolution, origin_x, origin_y, origin_yaw, "
            "occupied_thresh, unknown_is_occupied, created_at, stored_bytes")


def _record(row: tuple) -> MapRecord:
    (map_id, name, width, height, res, ox, oy, oyaw, thresh, unknown, created, stored) = row
    return MapRecord(map_id, name, width, height, res, (ox, oy, oyaw), thresh, bool(unknown),
                     created, stored)


class SqlMapStore(NavigationSql):
    """The :class:`~service.store.MapStore` operations and the navigations in SQL; subclasses
    open and close and give ``_now``, the SQL of the database's clock [s since the epoch]."""

    def _transaction(self) -> AbstractContextManager[Transaction]:
        raise NotImplementedError

    def put(self, grid: GridMap, name: str | None = None) -> tuple[MapRecord, bool]:
        map_id = content_id(grid)
        cells = zlib.compress(grid.data.data.cast("B"), ZLIB_LEVEL)
        record = MapRecord.of(grid, map_id, name, time.time(), len(cells))
        ox, oy, oyaw = record.origin
        with self._transaction() as tx:  # one transaction: all of the map or nothing
            cur = tx.execute(
                f"INSERT INTO maps ({_COLUMNS}, cells) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?) "
                "ON CONFLICT (id) DO NOTHING",
                (map_id, name, record.width, record.height, record.resolution, ox, oy, oyaw,
                 record.occupied_thresh, int(record.unknown_is_occupied), record.created_at,
                 record.stored_bytes, cells))
            created = cur.rowcount == 1
            if not created:
                row = tx.execute(f"SELECT {_COLUMNS} FROM maps WHERE id = ?",
                                 (map_id,)).fetchone()
                assert row is not None  # the conflict was with this row
                record = _record(row)
        return record, created

    def get(self, map_id: str) -> MapRecord:
        with self._transaction() as tx:
            row = tx.execute(f"SELECT {_COLUMNS} FROM maps WHERE id = ?", (map_id,)).fetchone()
        if row is None:
            raise MapNotFound(map_id)
        return _record(row)

    def load(self, map_id: str) -> GridMap:
        with self._transaction() as tx:
            row = tx.execute(f"SELECT {_COLUMNS}, cells FROM maps WHERE id = ?",
                             (map_id,)).fetchone()
        if row is None:
            raise MapNotFound(map_id)
        rec = _record(row[:-1])
        data = np.frombuffer(zlib.decompress(row[-1]), dtype=np.int8)
        return GridMap(data.reshape(rec.height, rec.width), rec.resolution, rec.origin,
                       occupied_thresh=rec.occupied_thresh,
                       unknown_is_occupied=rec.unknown_is_occupied)

    def exists(self, map_id: str) -> bool:
        with self._transaction() as tx:
            return tx.execute("SELECT 1 FROM maps WHERE id = ?", (map_id,)).fetchone() is not None

    def list(self) -> list[MapRecord]:
        with self._transaction() as tx:
            rows = tx.execute(f"SELECT {_COLUMNS} FROM maps ORDER BY created_at, id").fetchall()
        return [_record(row) for row in rows]

    def delete(self, map_id: str) -> None:
        with self._transaction() as tx:
            if tx.execute("DELETE FROM maps WHERE id = ?", (map_id,)).rowcount == 0:
                raise MapNotFound(map_id)
