"""The store in PostgreSQL (``FUSIONNAV_STORE=postgres``), shared by every service replica.

psycopg 3 with a psycopg-pool connection pool. ``open()`` connects once first, so an unreachable
database is one clear :class:`StoreUnavailable` at start-up, then runs the migrations under an
advisory lock (replicas starting together migrate once). While open, a watcher thread pings the
database every ``ping_interval`` [s]: ``is_open`` (and so ``/readyz``) turns false while it is
unreachable, every operation then raises :class:`StoreUnavailable`, and both recover by themselves
when it returns (the pool reconnects).
"""

from __future__ import annotations

import logging
import re
import threading
from collections.abc import Iterator
from contextlib import contextmanager

import psycopg
import psycopg_pool

from .base import StoreUnavailable
from .migrations import Cursor, Transaction, migrate
from .sql import SqlMapStore

log = logging.getLogger(__name__)

MIGRATION_LOCK = 0x66757369  # pg_advisory_xact_lock key of the migrations ("fusi")


def redact(url: str) -> str:
    """``url`` without its password (for messages and logs)."""
    return re.sub(r"(://[^:/@]+):[^@]*@", r"\1:***@", url)


class _Tx:
    """A psycopg connection inside a transaction, taking ``?`` placeholders."""

    def __init__(self, conn: psycopg.Connection) -> None:
        self.conn = conn

    def execute(self, sql: str, params: tuple | list = ()) -> Cursor:
        return self.conn.execute(sql.replace("?", "%s"), params)


class PostgresMapStore(SqlMapStore):
    """The store in the database at ``url`` (``postgresql://user[:password]@host:port/db``);
    ``pool_size`` connections at most; an operation waits at most ``timeout`` [s] for one."""

    _now = "extract(epoch from clock_timestamp())::double precision"

    def __init__(self, url: str, *, pool_size: int = 4, timeout: float = 2.0,
                 ping_interval: float = 0.5) -> None:
        self.url = url
        self.pool_size = pool_size
        self.timeout = timeout
        self.ping_interval = ping_interval
        self._pool: psycopg_pool.ConnectionPool | None = None
        self._reachable = False
        self._stop = threading.Event()
        self._watcher: threading.Thread | None = None

    @property
    def is_open(self) -> bool:
        """Open and the database answered the latest ping or operation."""
        return self._pool is not None and self._reachable

    def open(self) -> None:
        if self._pool is not None:
            return
        try:
            with psycopg.connect(self.url, connect_timeout=max(1, round(self.timeout)),
                                 autocommit=True) as conn, conn.transaction():
                conn.execute("SELECT pg_advisory_xact_lock(%s)", (MIGRATION_LOCK,))
                migrate(_Tx(conn), "BYTEA")
        except psycopg.Error as exc:
            message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise StoreUnavailable(f"cannot use the database {redact(self.url)}: {message}") \
                from exc
        self._pool = psycopg_pool.ConnectionPool(
            self.url, min_size=1, max_size=self.pool_size, timeout=self.timeout, open=True,
            kwargs={"connect_timeout": max(1, round(self.timeout))},
            check=psycopg_pool.ConnectionPool.check_connection, name="fusionnav")
        self._reachable = True
        self._stop.clear()
        self._watcher = threading.Thread(target=self._watch, name="pg-watch", daemon=True)
        self._watcher.start()

    def close(self) -> None:
        self._stop.set()
        if self._watcher is not None:
            self._watcher.join()
            self._watcher = None
        if self._pool is not None:
            pool, self._pool = self._pool, None
            pool.close()
        self._reachable = False

    def exists_now(self, map_id: str) -> bool | None:
        """Always ``None``: every query is a round trip to the database, never made on the
        event loop."""
        return None

    def _watch(self) -> None:
        while not self._stop.wait(self.ping_interval):
            try:
                with self._transaction() as tx:
                    tx.execute("SELECT 1")
            except StoreUnavailable:
                pass  # _transaction noted it

    @contextmanager
    def _transaction(self) -> Iterator[Transaction]:
        pool = self._pool
        if pool is None:
            raise RuntimeError("the map store is closed")
        try:
            with pool.connection() as conn, conn.transaction():
                yield _Tx(conn)
        except (psycopg.OperationalError, psycopg_pool.PoolTimeout) as exc:
            if self._reachable:
                log.error("the database %s is unreachable: %s", redact(self.url), exc)
            self._reachable = False
            raise StoreUnavailable(f"the database is unreachable: {exc}") from exc
        if not self._reachable:
            log.info("the database %s is reachable again", redact(self.url))
        self._reachable = True
