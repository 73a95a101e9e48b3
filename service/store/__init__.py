"""Map stores (SQLite by default, PostgreSQL for replicas, in memory for tests) and the
parsed-map cache."""

from .base import MapNotFound, MapRecord, MapStore, StorageFull, StoreUnavailable, content_id
from .cache import MapCache
from .memory import MemoryMapStore
from .migrations import SchemaTooNew
from .sqlite import SqliteMapStore

__all__ = [
    "MapCache",
    "MapNotFound",
    "MapRecord",
    "MapStore",
    "MemoryMapStore",
    "SchemaTooNew",
    "SqliteMapStore",
    "StorageFull",
    "StoreUnavailable",
    "content_id",
]
