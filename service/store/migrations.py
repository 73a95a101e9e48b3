"""Versioned schema migrations, shared by the SQLite and PostgreSQL stores.

Version ``n`` is ``MIGRATIONS[n - 1]``; the store runs the missing ones in one transaction at
``open()`` and records each in the ``schema_version`` table. A database whose version is newer
than this code knows is refused (:class:`SchemaTooNew`): an old replica must not write to a
schema it does not understand. Statements use ``{blob}`` for the binary column type of the
backend. Never edit a released migration: append a new one.
"""

from __future__ import annotations

import time
from typing import Protocol

MIGRATIONS: tuple[tuple[str, ...], ...] = (
    # 1: the maps (content-hash ids, zlib-compressed cells)
    ("""CREATE TABLE IF NOT EXISTS maps (
        id TEXT PRIMARY KEY,
        name TEXT,
        width INTEGER NOT NULL,
        height INTEGER NOT NULL,
        resolution DOUBLE PRECISION NOT NULL,
        origin_x DOUBLE PRECISION NOT NULL,
        origin_y DOUBLE PRECISION NOT NULL,
        origin_yaw DOUBLE PRECISION NOT NULL,
        occupied_thresh INTEGER NOT NULL,
        unknown_is_occupied INTEGER NOT NULL,
        created_at DOUBLE PRECISION NOT NULL,
        stored_bytes BIGINT NOT NULL,
        cells {blob} NOT NULL
    )""",),
    # 2: navigations, the robots' controller leases and the live replicas
    ("""CREATE TABLE navigations (
        id TEXT PRIMARY KEY,
        robot_id TEXT NOT NULL,
        map_id TEXT NOT NULL,
        goal_x DOUBLE PRECISION NOT NULL,
        goal_y DOUBLE PRECISION NOT NULL,
        goal_yaw DOUBLE PRECISION,
        request TEXT NOT NULL,
        state TEXT NOT NULL,
        reason TEXT,
        owner TEXT,
        epoch BIGINT NOT NULL DEFAULT 0,
        status TEXT,
        created_at DOUBLE PRECISION NOT NULL,
        updated_at DOUBLE PRECISION NOT NULL
    )""",
     "CREATE INDEX navigations_robot ON navigations (robot_id, created_at)",
     "CREATE INDEX navigations_active ON navigations (state)",
     """CREATE TABLE leases (
        robot_id TEXT PRIMARY KEY,
        owner TEXT NOT NULL,
        epoch BIGINT NOT NULL,
        expires_at DOUBLE PRECISION NOT NULL
    )""",
     """CREATE TABLE replicas (
        id TEXT PRIMARY KEY,
        started_at DOUBLE PRECISION NOT NULL,
        expires_at DOUBLE PRECISION NOT NULL
    )"""),
)
LATEST = len(MIGRATIONS)


class SchemaTooNew(RuntimeError):
    """The database was migrated by a newer fusionnav than this one."""

    def __init__(self, found: int) -> None:
        super().__init__(f"the database schema is version {found}, newer than the {LATEST} this "
                         f"fusionnav knows: upgrade fusionnav (or use another database)")
        self.found = found


class Cursor(Protocol):
    @property
    def rowcount(self) -> int: ...

    def fetchone(self) -> tuple | None: ...

    def fetchall(self) -> list[tuple]: ...


class Transaction(Protocol):
    """One open transaction; ``?`` placeholders whatever the backend."""

    def execute(self, sql: str, params: tuple | list = (), /) -> Cursor: ...


def migrate(tx: Transaction, blob: str, legacy_version: int = 0) -> int:
    """Bring the schema to :data:`LATEST` inside ``tx``; returns the version found.
    ``legacy_version``: the version of a database made before the ``schema_version`` table
    (SQLite stores of version 1 kept it in ``PRAGMA user_version``)."""
    tx.execute("CREATE TABLE IF NOT EXISTS schema_version (version INTEGER PRIMARY KEY, "
               "applied_at DOUBLE PRECISION NOT NULL)")
    row = tx.execute("SELECT max(version) FROM schema_version").fetchone()
    found = row[0] if row is not None and row[0] is not None else legacy_version
    if found > LATEST:
        raise SchemaTooNew(found)
    for version in range(found + 1, LATEST + 1):
        for statement in MIGRATIONS[version - 1]:
            tx.execute(statement.format(blob=blob))
    for version in range(1, LATEST + 1):
        tx.execute("INSERT INTO schema_version (version, applied_at) VALUES (?, ?) "
                   "ON CONFLICT (version) DO NOTHING", (version, time.time()))
    return found

