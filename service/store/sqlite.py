"""The default store: one SQLite file (WAL), one transaction per operation."""

from __future__ import annotations

import errno
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .base import StorageFull
from .migrations import Transaction, migrate
from .sql import SqlMapStore

MEMORY = ":memory:"


@contextmanager
def _disk_space() -> Iterator[None]:
    """Turn SQLite's "database or disk is full" (``SQLITE_FULL``) and ``ENOSPC`` into
    :class:`StorageFull` (the transaction inside has been rolled back by then)."""
    try:
        yield
    except sqlite3.OperationalError as exc:
        if getattr(exc, "sqlite_errorcode", None) == sqlite3.SQLITE_FULL:
            raise StorageFull("the change was rolled back") from exc
        raise
    except OSError as exc:
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            raise StorageFull("the change was rolled back") from exc
        raise


class SqliteMapStore(SqlMapStore):
    """The store in the SQLite file ``path`` (its directory is created; ``":memory:"``: a
    database in memory, gone at ``close``). One connection shared by the threads under a lock:
    uploads are rare next to plans, which read the in-memory cache."""

    _now = "((julianday('now') - 2440587.5) * 86400.0)"

    def __init__(self, path: str | Path) -> None:
        self.path = path if path == MEMORY else Path(path)
        self._conn: sqlite3.Connection | None = None
        self._lock = threading.RLock()

    @property
    def is_open(self) -> bool:
        return self._conn is not None

    def open(self) -> None:
        if self._conn is not None:
            return
        if isinstance(self.path, Path):
            self.path.parent.mkdir(parents=True, exist_ok=True)
        conn = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=NORMAL")
        legacy = conn.execute("PRAGMA user_version").fetchone()[0]  # version 1 kept it here
        try:
            with self._begin(conn) as tx:
                migrate(tx, "BLOB", legacy_version=legacy)
        except BaseException:
            conn.close()
            raise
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

    def exists(self, map_id: str) -> bool:
        """One autocommit read (no ``BEGIN IMMEDIATE``): asked before every use of a cached
        map, it must not take the write lock other processes on the file wait for."""
        with self._lock:
            return self._db().execute("SELECT 1 FROM maps WHERE id = ?",
                                      (map_id,)).fetchone() is not None

    def exists_now(self, map_id: str) -> bool | None:
        """:meth:`exists` without waiting for the connection, for a caller that must not block
        (the event loop): ``None`` while another thread holds it (a map being written)."""
        if not self._lock.acquire(blocking=False):
            return None
        try:
            return self.exists(map_id)
        finally:
            self._lock.release()

    @contextmanager
    def _transaction(self) -> Iterator[Transaction]:
        with self._lock, _disk_space(), self._begin(self._db()) as tx:
            yield tx

    @staticmethod
    @contextmanager
    def _begin(conn: sqlite3.Connection) -> Iterator[Transaction]:
        """``BEGIN IMMEDIATE`` (the write lock at once, so two processes on one file never
        deadlock upgrading a read), ``COMMIT`` on success, ``ROLLBACK`` on any error."""
        conn.execute("BEGIN IMMEDIATE")
        try:
            yield conn
        except BaseException:
            conn.execute("ROLLBACK")
            raise
        conn.execute("COMMIT")
