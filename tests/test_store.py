"""Map stores (SQLite, PostgreSQL and in memory), their migrations, content-hash ids and the
parsed-map cache. Every store test runs on each backend."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from link.config import free_tcp_port
from service.core import GridMap
from service.store import (
    MapCache,
    MapNotFound,
    SchemaTooNew,
    SqliteMapStore,
    StoreUnavailable,
    content_id,
)
from service.store.migrations import LATEST
from service.store.postgres import PostgresMapStore
from service.store.sql import SqlMapStore


def _grid(seed: int = 0, shape: tuple[int, int] = (30, 40), **kw: object) -> GridMap:
    rng = np.random.default_rng(seed)
    data = np.where(rng.random(shape) < 0.3, 100, 0).astype(np.int8)
    data[0, 0] = -1
    return GridMap(data, kw.pop("resolution", 0.05), kw.pop("origin", (1.0, -2.0, 0.0)), **kw)


def test_put_get_load_list_delete(store: SqlMapStore) -> None:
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


def test_existence_now_is_answered_by_local_stores_only(store: SqlMapStore) -> None:
    """The event loop's store check: SQLite (a file or in memory) answers at once, PostgreSQL
    (a round trip) says it does not know."""
    record, _ = store.put(_grid())
    local = isinstance(store, SqliteMapStore)
    assert store.exists_now(record.id) is (True if local else None)
    assert store.exists_now("0" * 24) is (False if local else None)


def test_same_map_twice_keeps_one_record(store: SqlMapStore) -> None:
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


def test_store_survives_a_restart_and_compresses(durable: Callable[[], SqlMapStore]) -> None:
    grid = GridMap(np.zeros((500, 400), dtype=np.int8), 0.05)
    store = durable()
    record, _ = store.put(grid, "empty hall")
    store.close()
    assert not store.is_open
    reopened = durable()
    assert reopened.get(record.id) == record
    assert record.stored_bytes < grid.data.nbytes / 50
    np.testing.assert_array_equal(reopened.load(record.id).data, grid.data)


def test_sqlite_store_uses_wal(tmp_path: Path) -> None:
    path = tmp_path / "nested" / "maps.sqlite3"
    SqliteMapStore(path).open()
    assert sqlite3.connect(path).execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_a_crash_before_the_commit_leaves_no_half_map(durable: Callable[[], SqlMapStore]) -> None:
    """A process that dies inside the upload transaction (after the INSERT, before the commit)
    leaves the store without the map and intact."""
    kept = durable()
    kept_record, _ = kept.put(_grid(7))
    target = (repr(str(kept.path)) if isinstance(kept, SqliteMapStore) else repr(kept.url))
    kind = type(kept).__name__
    kept.close()
    script = textwrap.dedent(f"""
        import contextlib, os
        import numpy as np
        from service.core import GridMap
        from service.store import SqliteMapStore
        from service.store.postgres import PostgresMapStore

        store = {kind}({target})
        store.open()
        real = store._transaction

        @contextlib.contextmanager
        def dying():
            with real() as tx:
                yield tx
                os._exit(3)  # the INSERT ran, the COMMIT never comes

        store._transaction = dying
        store.put(GridMap(np.zeros((300, 300), dtype=np.int8), 0.1))
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert proc.returncode == 3, proc.stderr.decode()[-2000:]
    store = durable()
    assert [r.id for r in store.list()] == [kept_record.id]
    if isinstance(store, SqliteMapStore):
        assert sqlite3.connect(store.path).execute("PRAGMA integrity_check").fetchone()[0] == "ok"


def test_migrations_record_the_version_and_refuse_a_newer_schema(
        durable: Callable[[], SqlMapStore]) -> None:
    store = durable()
    with store._transaction() as tx:
        assert tx.execute("SELECT max(version) FROM schema_version").fetchone()[0] == LATEST
        tx.execute("INSERT INTO schema_version (version, applied_at) VALUES (?, 0)",
                   (LATEST + 1,))
    store.close()
    with pytest.raises(SchemaTooNew, match=f"version {LATEST + 1}, newer than the {LATEST}"):
        durable()


def test_a_version_1_sqlite_file_is_upgraded(tmp_path: Path) -> None:
    """Files of the first release have no schema_version table, only ``user_version`` 1."""
    path = tmp_path / "maps.sqlite3"
    store = SqliteMapStore(path)
    store.open()
    record, _ = store.put(_grid(3))
    store.close()
    old = sqlite3.connect(path)
    for table in ("schema_version", "navigations", "leases", "replicas"):
        old.execute(f"DROP TABLE {table}")
    old.execute("PRAGMA user_version=1")
    old.commit()
    old.close()
    store.open()
    assert store.get(record.id) == record
    with store._transaction() as tx:
        assert tx.execute("SELECT count(*) FROM navigations").fetchone()[0] == 0
    store.close()


def test_unreachable_database_is_one_clear_error() -> None:
    url = f"postgresql://fusionnav:secret@127.0.0.1:{free_tcp_port()}/postgres"
    with pytest.raises(StoreUnavailable, match=r"cannot use the database "
                                               r"postgresql://fusionnav:\*\*\*@127") as info:
        PostgresMapStore(url, timeout=1).open()
    assert "secret" not in str(info.value)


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


def test_cache_counts_the_fields_a_plan_builds_after_the_get() -> None:
    """The byte bound sees what a map grew after it was taken (its EDT and inflated grid, built
    lazily by the plan that took it) and drops the least recently used map to hold."""
    a, b = _grid(0, shape=(100, 100)), _grid(1, shape=(100, 100))
    data_bytes = a.held_bytes
    assert data_bytes == 100 * 100  # int8 data only
    cache = MapCache(max_cells=10**6, max_bytes=3 * 100 * 100 * 8)
    cache.put("a", a)
    cache.put("b", b)
    assert len(cache) == 2
    taken = cache.get("a")
    assert taken is a
    taken.blocked(3.0)  # the plan builds the exact clearance (8 B/cell) and the inflated grid
    assert a.held_bytes > 8 * 100 * 100
    assert cache.get("a") is a and len(cache) == 2  # 2 maps, about 10 B/cell + 1 B/cell: fits
    b.blocked(3.0)
    b.centre_distance  # noqa: B018 (a lazily built field)
    b.clearance  # noqa: B018
    assert cache.get("b") is b
    assert cache.get("a") is None and len(cache) == 1  # over the bound: the older map dropped
    assert cache.held_bytes == b.held_bytes
