"""Map stores (SQLite and in memory), content-hash ids and the parsed-map cache."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from service.core import GridMap
from service.store import (
    MapCache,
    MapNotFound,
    MapStore,
    MemoryMapStore,
    SqliteMapStore,
    content_id,
)


def _grid(seed: int = 0, shape: tuple[int, int] = (30, 40), **kw: object) -> GridMap:
    rng = np.random.default_rng(seed)
    data = np.where(rng.random(shape) < 0.3, 100, 0).astype(np.int8)
    data[0, 0] = -1
    return GridMap(data, kw.pop("resolution", 0.05), kw.pop("origin", (1.0, -2.0, 0.0)), **kw)


@pytest.fixture(params=["sqlite", "memory"])
def store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[MapStore]:
    s: MapStore = (SqliteMapStore(tmp_path / "maps.sqlite3") if request.param == "sqlite"
                   else MemoryMapStore())
    s.open()
    yield s
    s.close()


def test_put_get_load_list_delete(store: MapStore) -> None:
    grid = _grid()
    record, created = store.put(grid, "warehouse")
    assert created and record.id == content_id(grid)
    assert (record.width, record.height, record.resolution, record.origin, record.name) == (
        40, 30, 0.05, (1.0, -2.0, 0.0), "warehouse")
    assert store.get(record.id) == record
    loaded = store.load(record.id)
    np.testing.assert_array_equal(loaded.data, grid.data)
    assert (loaded.resolution, loaded.origin) == (grid.resolution, grid.origin)
    other, _ = store.put(_grid(1))
    assert [r.id for r in store.list()] == [record.id, other.id]
    store.delete(record.id)
    assert [r.id for r in store.list()] == [other.id]
    for call in (store.get, store.load, store.delete):
        with pytest.raises(MapNotFound):
            call(record.id)


def test_same_map_twice_keeps_one_record(store: MapStore) -> None:
    first, created = store.put(_grid(), "first")
    again, created_again = store.put(_grid(), "second")
    assert created and not created_again
    assert again == first and again.name == "first"
    assert len(store.list()) == 1


def test_content_id_depends_on_every_part_of_the_map() -> None:
    base = _grid()
    assert content_id(base) == content_id(_grid())
    assert content_id(_grid(origin=(-0.0, -2.0, 0.0))) == content_id(_grid(origin=(0.0, -2.0, 0.0)))
    flipped = base.data.copy()
    flipped[5, 5] = 100 - flipped[5, 5]
    variants = [
        GridMap(flipped, base.resolution, base.origin),
        _grid(resolution=0.1),
        _grid(origin=(1.5, -2.0, 0.0)),
        _grid(occupied_thresh=50),
        _grid(unknown_is_occupied=False),
        GridMap(base.data.reshape(40, 30), base.resolution, base.origin),  # same bytes, new shape
    ]
    ids = {content_id(g) for g in variants}
    assert content_id(base) not in ids and len(ids) == len(variants)


def test_sqlite_store_survives_a_restart_and_compresses(tmp_path: Path) -> None:
    path = tmp_path / "nested" / "maps.sqlite3"
    grid = GridMap(np.zeros((500, 400), dtype=np.int8), 0.05)
    store = SqliteMapStore(path)
    store.open()
    record, _ = store.put(grid, "empty hall")
    store.close()
    assert not store.is_open
    reopened = SqliteMapStore(path)
    reopened.open()
    assert reopened.get(record.id) == record
    assert record.stored_bytes < grid.data.nbytes / 50
    np.testing.assert_array_equal(reopened.load(record.id).data, grid.data)
    mode = sqlite3.connect(path).execute("PRAGMA journal_mode").fetchone()[0]
    assert mode == "wal"
    reopened.close()


def test_a_crash_before_the_commit_leaves_no_half_map(tmp_path: Path) -> None:
    """A process that dies inside the upload transaction (after the INSERT, before the commit)
    leaves the store without the map and intact."""
    path = tmp_path / "maps.sqlite3"
    kept = SqliteMapStore(path)
    kept.open()
    kept_record, _ = kept.put(_grid(7))
    kept.close()
    script = textwrap.dedent(f"""
        import os
        import numpy as np
        from service.core import GridMap
        from service.store import SqliteMapStore

        class DieOnCommit:
            def __init__(self, conn):
                self.conn = conn
            def __enter__(self):
                return self.conn.__enter__()
            def __exit__(self, *exc):
                os._exit(3)

        store = SqliteMapStore({str(path)!r})
        store.open()
        real = store._db()
        store._db = lambda: DieOnCommit(real)
        store.put(GridMap(np.zeros((300, 300), dtype=np.int8), 0.1))
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert proc.returncode == 3, proc.stderr.decode()[-2000:]
    store = SqliteMapStore(path)
    store.open()
    assert [r.id for r in store.list()] == [kept_record.id]
    assert sqlite3.connect(path).execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    store.close()


def test_closed_sqlite_store_refuses_work(tmp_path: Path) -> None:
    store = SqliteMapStore(tmp_path / "m.sqlite3")
    with pytest.raises(RuntimeError, match="closed"):
        store.list()


def test_cache_evicts_least_recently_used_maps_by_cells() -> None:
    cache = MapCache(max_cells=2500)
    a, b, c = (_grid(i, shape=(30, 30)) for i in range(3))  # 900 cells each
    cache.put("a", a)
    cache.put("b", b)
    assert cache.get("a") is a  # a is now the most recent
    cache.put("c", c)
    assert cache.get("b") is None and cache.get("a") is a and cache.get("c") is c
    assert cache.cells == 1800 and len(cache) == 2
    cache.put("huge", _grid(shape=(60, 60)))  # larger than the cache: not kept
    assert cache.get("huge") is None and len(cache) == 2
    cache.discard("a")
    assert cache.cells == 900 and cache.get("a") is None
