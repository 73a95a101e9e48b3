"""The owner of a new navigation: least-loaded replicas, and the control workers' partition by
map with an even spread (service/control/placement.py), and the workers' settings."""

from __future__ import annotations

from collections import Counter

import pytest

from service.control.placement import LeastLoaded, MapAffinity, home
from service.settings import Settings
from service.workers import ChildRouter, front_zenoh, routed, worker_settings

WORKERS = ("f-w0", "f-w1")


def place(placement: MapAffinity, navigations: list[tuple[str, str]]) -> dict[str, str]:
    """Place ``(robot, map)`` navigations one after the other; robot -> owner."""
    loads = dict.fromkeys(placement.workers, 0)
    owners = {}
    for robot, map_id in navigations:
        owners[robot] = owner = placement.owner(robot, map_id, loads, "front")
        loads[owner] += 1
    return owners


def test_least_loaded_prefers_the_receiver_on_a_tie() -> None:
    assert LeastLoaded().owner("r", "m", {"a": 1, "b": 1, "c": 2}, "b") == "b"
    assert LeastLoaded().owner("r", "m", {"a": 0, "b": 1}, "b") == "a"
    assert LeastLoaded().owner("r", "m", {}, "b") == "b"


def test_robots_of_two_maps_stay_with_their_home_workers() -> None:
    maps = ["m0", "m1", "m2", "m3", "m4", "m5"]
    a, b = next((x, y) for x in maps for y in maps if home(x, WORKERS) != home(y, WORKERS))
    owners = place(MapAffinity(WORKERS), [(f"r{i}", a if i % 2 else b) for i in range(10)])
    for i in range(10):
        assert owners[f"r{i}"] == home(a if i % 2 else b, WORKERS)


def test_one_large_map_is_spread_evenly() -> None:
    owners = place(MapAffinity(WORKERS), [(f"r{i}", "warehouse") for i in range(100)])
    assert Counter(owners.values()) == {"f-w0": 50, "f-w1": 50}


def test_only_live_workers_get_navigations_and_all_when_none_is() -> None:
    placement = MapAffinity(WORKERS)
    assert {placement.owner(f"r{i}", f"m{i}", {"f-w1": 3, "other": 0}, "front")
            for i in range(20)} == {"f-w1"}
    assert {placement.owner(f"r{i}", f"m{i}", {}, "front") for i in range(20)} == set(WORKERS)


def test_workers_are_zenoh_clients_of_the_front_or_of_its_router() -> None:
    settings = Settings(control_workers=2, replica_id="f", zenoh_listen="tcp/0.0.0.0:7000")
    assert routed(settings)  # peer mode: a router of its own on the front's endpoints
    assert ChildRouter(settings).args[-2:] == ["--listen", "tcp/0.0.0.0:7000"]
    front = front_zenoh(settings)
    assert (front.mode, front.connect, front.listen) == ("client", ("tcp/127.0.0.1:7000",), ())
    ws = worker_settings(settings, "f", 1)
    assert (ws.replica_id, ws.control_workers, ws.zenoh_mode) == ("f-w1", 0, "client")
    assert (ws.zenoh_connect, ws.zenoh_listen) == ("tcp/127.0.0.1:7000", "")
    behind = Settings(control_workers=2, zenoh_mode="client", zenoh_connect="tcp/10.0.0.1:7447")
    assert not routed(behind) and front_zenoh(behind).mode == "client"
    assert worker_settings(behind, "f", 0).zenoh_connect == "tcp/10.0.0.1:7447"
    assert not routed(Settings()) and front_zenoh(Settings()).mode == "peer"


def test_workers_need_a_shared_store() -> None:
    with pytest.raises(ValueError, match="memory"):
        Settings(control_workers=2, store="memory")
