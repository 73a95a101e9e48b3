"""A store in memory, for tests and throw-away services: SQLite's in-memory database."""

from __future__ import annotations

from .sqlite import MEMORY, SqliteMapStore


class MemoryMapStore(SqliteMapStore):
    """Everything is gone at ``close`` (or when the process ends)."""

    def __init__(self) -> None:
        super().__init__(MEMORY)
