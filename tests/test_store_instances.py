"""Instances sharing one store keep their parsed-map caches coherent: two services on one SQLite
file, two replicas on one PostgreSQL database. A map deleted through one is 404 through the
other on its very next request (metadata, plan, PNG), though the other had it cached."""

from __future__ import annotations

import threading
from collections.abc import Callable

import pytest

from client.errors import NotFound
from client.http import PlannerClient
from service.store import SqliteMapStore
from service.store.sql import SqlMapStore
from tests.apikit import app_client, walled_grid

ENDS = {"start": {"x": 0.25, "y": 0.25}, "goal": {"x": 2.75, "y": 1.75},
        "options": {"robot_radius": 0.0, "safety_margin": 0.0}}  # a point robot: ends near walls


def _plan_status(client: PlannerClient, map_id: str) -> int:
    return client._http.post("/v1/plan", json={"map_id": map_id, **ENDS}).status_code


def test_a_map_deleted_through_one_instance_is_404_through_the_other(
        durable: Callable[[], SqlMapStore]) -> None:
    with app_client(store=durable()) as a, app_client(store=durable()) as b:
        map_id = a.upload_map(walled_grid()).id
        assert _plan_status(a, map_id) == 200  # parsed and cached in A
        assert a._http.get(f"/v1/maps/{map_id}.png").status_code == 200
        assert _plan_status(b, map_id) == 200  # and in B
        b.delete_map(map_id)
        assert a._http.get(f"/v1/maps/{map_id}").status_code == 404
        plan = a._http.post("/v1/plan", json={"map_id": map_id, **ENDS})
        assert (plan.status_code, plan.json()["code"]) == (404, "MAP_NOT_FOUND")
        assert a._http.get(f"/v1/maps/{map_id}.png").status_code == 404
        with pytest.raises(NotFound):
            a.delete_map(map_id)
        again = b.upload_map(walled_grid()).id  # stored again (same content, same id)
        assert again == map_id and _plan_status(a, map_id) == 200


def test_an_inline_map_in_the_cache_is_no_stored_map(durable: Callable[[], SqlMapStore]) -> None:
    """A plan with an inline map caches it by its content id; that id is still 404 as a stored
    map (the cache is checked against the store, not trusted)."""
    with app_client(store=durable()) as a:
        stored = a.upload_map(walled_grid()).id
        a.delete_map(stored)
        grid = walled_grid()
        inline = {"width": grid.width, "height": grid.height, "resolution": grid.resolution,
                  "data": grid.data.ravel().tolist()}
        ok = a._http.post("/v1/plan", json={"map": inline, **ENDS})
        assert ok.status_code == 200
        assert _plan_status(a, stored) == 404


def test_sqlite_existence_reads_take_no_write_lock(tmp_path) -> None:  # noqa: ANN001
    """Another process holding the write lock does not block the per-request check."""
    a, b = SqliteMapStore(tmp_path / "m.sqlite3"), SqliteMapStore(tmp_path / "m.sqlite3")
    a.open()
    b.open()
    try:
        record, _ = a.put(walled_grid())
        conn = a._db()
        conn.execute("BEGIN IMMEDIATE")  # A holds the write lock
        try:
            assert b.exists(record.id) and not b.exists("0" * 24)
        finally:
            conn.execute("ROLLBACK")
    finally:
        a.close()
        b.close()


def test_sqlite_existence_now_never_waits_for_the_connection(tmp_path) -> None:  # noqa: ANN001
    """The event loop's store check: an answer while the connection is free, ``None`` (not a
    wait) while another thread holds it."""
    store = SqliteMapStore(tmp_path / "m.sqlite3")
    store.open()
    try:
        record, _ = store.put(walled_grid())
        assert store.exists_now(record.id) is True and store.exists_now("0" * 24) is False
        held, release = threading.Event(), threading.Event()

        def hold() -> None:
            with store._lock:
                held.set()
                release.wait()

        holder = threading.Thread(target=hold)
        holder.start()
        held.wait()
        try:
            assert store.exists_now(record.id) is None
        finally:
            release.set()
            holder.join()
        assert store.exists_now(record.id) is True
    finally:
        store.close()
