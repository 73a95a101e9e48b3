"""Helpers of the HTTP service tests: in-process clients (the planner app, the robot app) and
small maps."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator

import httpx
import numpy as np

from client.http import PlannerClient
from client.inprocess import InProcessTransport
from service.api import create_app
from service.api.control import create_robot_app
from service.core import GridMap
from service.settings import Settings
from service.store import MapStore
from tests.livekit import wait_for

TEST_LIMITS = {"max_map_cells": 5000, "max_body_bytes": 64 * 1024, "max_time_budget_ms": 20_000,
               "max_inflation_radius": 0.5, "workers": 2}
"""Small limits, so the limit errors are cheap to provoke."""


def wait_ready(client: PlannerClient, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not client.ready().ready:
        if time.monotonic() > deadline:
            raise TimeoutError("the service did not become ready")
        time.sleep(0.05)


@contextlib.contextmanager
def app_client(store: MapStore | None = None, **settings: object) -> Iterator[PlannerClient]:
    """A :class:`PlannerClient` talking to ``create_app`` in-process (memory store by default),
    ready (planner warm)."""
    config = Settings(**{"store": "memory", **TEST_LIMITS, **settings})
    transport = InProcessTransport(create_app(config, store=store))
    client = PlannerClient("http://fusionnav.test", transport=transport)
    try:
        wait_ready(client)
        yield client
    finally:
        client.close()
        transport.close()


@contextlib.contextmanager
def app_http(settings: Settings) -> Iterator[httpx.Client]:
    """An httpx client on the robot app in-process (its lifespan runs)."""
    transport = InProcessTransport(create_robot_app(settings))
    try:
        with httpx.Client(transport=transport, base_url="http://fusionnav.test") as client:
            yield client
    finally:
        transport.close()


@contextlib.contextmanager
def robot_http(endpoint: str) -> Iterator[httpx.Client]:
    """:func:`app_http` on a memory store whose Zenoh listens on ``endpoint``, ready."""
    with app_http(Settings(store="memory", zenoh_listen=endpoint)) as client:
        wait_for(lambda: client.get("/readyz").status_code == 200, 120, "the service")
        yield client


def walled_grid() -> GridMap:
    """30 x 20 cells of 0.1 m; a wall at x = 1.0-1.1 m from y = 0.5 to 1.5 m, one unknown cell."""
    data = np.zeros((20, 30), dtype=np.int8)
    data[5:15, 10] = 100
    data[19, 29] = -1
    return GridMap(data, 0.1)


def boxed_grid() -> GridMap:
    """The goal cell (15, 10) is enclosed by a ring of obstacles: no path leads there."""
    data = np.zeros((20, 30), dtype=np.int8)
    data[8:13, 13:18] = 100
    data[9:12, 14:17] = 0
    return GridMap(data, 0.1)


def binary_grid(seed: int = 3, shape: tuple[int, int] = (24, 32)) -> GridMap:
    """Random obstacles (0/100 only, so every file format can hold it), 0.25 m cells, origin
    (-2, 1.5)."""
    rng = np.random.default_rng(seed)
    data = np.where(rng.random(shape) < 0.25, 100, 0).astype(np.int8)
    return GridMap(data, 0.25, (-2.0, 1.5, 0.0))
