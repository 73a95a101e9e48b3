"""Navigations, controller leases and replica heartbeats in the store, on every backend."""

from __future__ import annotations

import time
import uuid

from service.store.navigations import NavigationRecord
from service.store.sql import SqlMapStore


def _nav(robot_id: str = "r1", owner: str | None = "a", **kw: object) -> NavigationRecord:
    fields: dict[str, object] = dict(id=uuid.uuid4().hex[:12], robot_id=robot_id, map_id="m" * 24,
                                     goal_x=1.5, goal_y=2.5, goal_yaw=None,
                                     request='{"goal": {"x": 1.5, "y": 2.5}}',
                                     state="planning", owner=owner)
    fields.update(kw)
    return NavigationRecord(**fields)  # type: ignore[arg-type]


def test_a_new_navigation_replaces_the_robots_active_one(store: SqlMapStore) -> None:
    first = store.add_navigation(_nav(goal_yaw=0.5))
    assert first.active and first.goal_yaw == 0.5 and first.created_at > 1e9
    other = store.add_navigation(_nav("r2"))
    second = store.add_navigation(_nav())
    old = store.navigation(first.id)
    assert old is not None and (old.state, old.reason) == ("cancelled", "REPLACED")
    assert store.latest_navigation("r1") == second
    assert {n.id for n in store.active_navigations()} == {other.id, second.id}
    assert store.latest_navigation("nobody") is None and store.navigation("nope") is None


def test_updates_only_touch_active_navigations(store: SqlMapStore) -> None:
    nav = store.add_navigation(_nav())
    assert store.update_navigation(nav.id, state="following", owner="b", epoch=3,
                                   status='{"state": "following"}')
    row = store.navigation(nav.id)
    assert row is not None
    assert (row.state, row.owner, row.epoch, row.status) == ("following", "b", 3,
                                                             '{"state": "following"}')
    cancelled = store.cancel_navigation("r1")
    assert cancelled is not None and cancelled.id == nav.id
    assert not store.update_navigation(nav.id, state="succeeded")  # cancelled meanwhile
    row = store.navigation(nav.id)
    assert row is not None and (row.state, row.reason) == ("cancelled", "CANCELLED")
    assert store.cancel_navigation("r1") is None


def test_a_lease_has_one_owner_and_a_new_epoch_per_owner(store: SqlMapStore) -> None:
    assert store.acquire_lease("r1", "a", ttl=0.3) == 1
    assert store.acquire_lease("r1", "b", ttl=0.3) is None  # a holds it
    assert store.acquire_lease("r1", "a", ttl=0.3) == 1  # renewing keeps the epoch
    assert store.renew_leases("a", ["r1", "r2"], ttl=0.3) == {"r1"}
    time.sleep(0.4)
    assert store.renew_leases("a", ["r1"], ttl=0.3) == set()  # expired: lost
    assert store.acquire_lease("r1", "b", ttl=5) == 2
    assert store.acquire_lease("r1", "a", ttl=5) is None
    lease = store.lease("r1")
    assert lease is not None and (lease.owner, lease.epoch) == ("b", 2)
    store.release_lease("r1", "a")  # not a's: nothing happens
    assert store.acquire_lease("r1", "c", ttl=5) is None
    store.release_lease("r1", "b")
    assert store.acquire_lease("r1", "c", ttl=5) == 3  # at once, with the next epoch
    assert store.lease("r2") is None


def test_replica_loads_count_the_live_replicas_active_navigations(store: SqlMapStore) -> None:
    store.heartbeat("a", ttl=5)
    store.heartbeat("b", ttl=5)
    store.heartbeat("gone", ttl=0.01)
    store.add_navigation(_nav("r1", owner="a"))
    store.add_navigation(_nav("r2", owner="a"))
    done = store.add_navigation(_nav("r3", owner="b"))
    store.update_navigation(done.id, state="succeeded")
    time.sleep(0.05)
    assert store.replica_loads() == {"a": 2, "b": 0}
    store.remove_replica("a")
    assert store.replica_loads() == {"b": 0}
