"""Map stores (SQLite by default, in memory for tests) and the parsed-map cache."""

from .base import MapNotFound, MapRecord, MapStore, StorageFull, content_id
from .cache import MapCache
from .memory import MemoryMapStore
from .sqlite import SqliteMapStore

__all__ = [
    "MapCache",
    "MapNotFound",
    "MapRecord",
    "MapStore",
    "MemoryMapStore",
    "SqliteMapStore",
    "StorageFull",
    "content_id",
]
