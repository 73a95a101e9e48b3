"""Shared fixtures."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.pgcluster import PgCluster

DATA = Path(__file__).parent / "data"
MOVINGAI = DATA / "movingai"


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


@pytest.fixture
def pg_url(pg_cluster: PgCluster) -> str:
    """The URL of a fresh, empty database of the session's cluster."""
    name = "t_" + uuid.uuid4().hex[:12]
    return pg_cluster.new_database(name)
