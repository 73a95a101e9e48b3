"""Shared fixtures."""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
import zenoh

from link.config import ZenohSettings, free_tcp_port, open_session
from service.store import MemoryMapStore, SqliteMapStore
from service.store.postgres import PostgresMapStore
from service.store.sql import SqlMapStore
from tests.pgcluster import PgCluster
from tests.tlskit import wait_until

if TYPE_CHECKING:
    from tests.test_e2e_navigation import Fleet, Service

DATA = Path(__file__).parent / "data"
MOVINGAI = DATA / "movingai"


@pytest.fixture
def sessions() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    """Two Zenoh peer sessions connected over loopback (a free port, no scouting): the first
    listens, the second connects."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with open_session(ZenohSettings(listen=endpoint)) as first, \
            open_session(ZenohSettings(connect=endpoint)) as second:
        assert wait_until(lambda: len(first.info.peers_zid()) == 1)
        yield first, second


@pytest.fixture(scope="module")
def endpoint() -> str:
    """A free loopback Zenoh endpoint for the module's service (modules may define their own)."""
    return f"tcp/127.0.0.1:{free_tcp_port()}"


@pytest.fixture(scope="session")
def movingai_dir() -> Path:
    """The MovingAI benchmark maps and scenarios shipped with the tests."""
    return MOVINGAI


@pytest.fixture(scope="session")
def pg_cluster() -> Iterator[PgCluster]:
    """One throwaway PostgreSQL cluster for the whole test session (stopped at its end, also on
    failure); skipped only when the server binaries are not installed (CI installs them)."""
    try:
        cluster = PgCluster()
    except FileNotFoundError as exc:
        pytest.skip(str(exc))
    try:
        cluster.start()
        yield cluster
    finally:
        cluster.stop()


@pytest.fixture(scope="module")
def service() -> Iterator[Service]:
    """``fusionnav serve`` with a memory store on free loopback ports, one per test module (the
    end-to-end tests of robots, with the room below; modules that need another service or map
    define their own)."""
    from tests.test_e2e_navigation import Service

    svc = Service()
    try:
        yield svc
    finally:
        svc.close()


@pytest.fixture(scope="module")
def map_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The end-to-end tests' room (:func:`tests.test_e2e_navigation.room`) as a map file."""
    from service.core.mapfiles import save_map
    from tests.test_e2e_navigation import room

    path = tmp_path_factory.mktemp("maps") / "room.yaml"
    save_map(room(), path)
    return path


@pytest.fixture(scope="module")
def map_id(service: Service) -> str:
    """The room uploaded to the module's service."""
    from tests.test_e2e_navigation import room

    return service.client.upload_map(room(), name="room").id


@pytest.fixture
def fleet(map_file: Path, tmp_path: Path) -> Iterator[Fleet]:
    """``fusionnav sim`` robots on the room, stopped after the test."""
    from tests.test_e2e_navigation import Fleet

    robots = Fleet(map_file, tmp_path)
    try:
        yield robots
    finally:
        robots.close()


@pytest.fixture
def pg_url(pg_cluster: PgCluster) -> str:
    """The URL of a fresh, empty database of the session's cluster."""
    name = "t_" + uuid.uuid4().hex[:12]
    return pg_cluster.new_database(name)


def _opened(backend: str, request: pytest.FixtureRequest, tmp_path: Path) -> SqlMapStore:
    """A new store of ``backend`` (the same database for every call in one test)."""
    if backend == "sqlite":
        s: SqlMapStore = SqliteMapStore(tmp_path / "maps.sqlite3")
    elif backend == "postgres":
        s = PostgresMapStore(request.getfixturevalue("pg_url"))
    else:
        s = MemoryMapStore()
    s.open()
    return s


@pytest.fixture(params=["sqlite", "postgres", "memory"])
def store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[SqlMapStore]:
    s = _opened(request.param, request, tmp_path)
    yield s
    s.close()


@pytest.fixture(params=["sqlite", "postgres"])
def durable(request: pytest.FixtureRequest, tmp_path: Path) -> Callable[[], SqlMapStore]:
    """Opens stores on one persistent database (SQLite file or PostgreSQL database)."""
    opened: list[SqlMapStore] = []

    def open_one() -> SqlMapStore:
        opened.append(_opened(request.param, request, tmp_path))
        return opened[-1]

    yield open_one  # type: ignore[misc]
    for s in opened:
        s.close()
