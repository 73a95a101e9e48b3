"""A replica and its PostgreSQL database going away: an unreachable database at start-up is one
line and a non-zero exit; a database lost while running turns ``/readyz`` and every write to
``503 NOT_READY`` while plans on cached maps go on, and the replica recovers by itself."""

from __future__ import annotations

import signal
import subprocess
import sys
from collections.abc import Iterator

import pytest

from client.errors import PlanRejected
from client.http import PlannerClient
from link.config import free_tcp_port
from tests.apikit import walled_grid
from tests.pgcluster import PgCluster
from tests.test_e2e_navigation import Proc, wait_for

pytestmark = pytest.mark.timeout(180)


def test_unreachable_database_at_start_up_is_one_line_and_exit_1() -> None:
    url = f"postgresql://fusionnav:hunter2@127.0.0.1:{free_tcp_port()}/fusionnav"
    proc = subprocess.run([sys.executable, "-m", "service.cli", "serve", "--store", "postgres",
                           "--database-url", url, "--port", str(free_tcp_port())],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("fusionnav serve: cannot use the database postgresql://fusionnav:"
                               "***@127.0.0.1:")
    assert "refused" in lines[0] and "hunter2" not in lines[0]


@pytest.fixture
def own_cluster() -> Iterator[PgCluster]:
    """A cluster of this test's own: it is stopped and started under a running replica."""
    try:
        cluster = PgCluster()
    except FileNotFoundError as exc:
        pytest.skip(str(exc))
    try:
        yield cluster.start()
    finally:
        cluster.stop()


def test_lost_database_means_not_ready_and_recovers_by_itself(own_cluster: PgCluster) -> None:
    port = free_tcp_port()
    proc = Proc(["serve", "--port", str(port), "--store", "postgres", "--database-url",
                 own_cluster.url, "--zenoh-listen", f"tcp/127.0.0.1:{free_tcp_port()}",
                 "--no-zenoh-multicast", "--workers", "1", "--log-level", "warning"])
    client = PlannerClient(f"http://127.0.0.1:{port}", timeout=30)
    try:
        def ready() -> bool:
            assert proc.popen.poll() is None, proc.output()
            try:
                return client.ready().ready
            except Exception:  # not listening yet
                return False

        wait_for(ready, 90, "the replica to be ready")
        info = client.upload_map(walled_grid(), name="walled")
        client.plan((0.05, 0.05), (2.55, 1.55), map_id=info.id)

        own_cluster.pause()
        wait_for(lambda: not client.ready().ready, 10, "/readyz to say not ready")
        readiness = client.ready()
        assert readiness.store_open is False
        with pytest.raises(PlanRejected) as exc:
            client.upload_map(walled_grid(), name="again")
        assert (exc.value.status, exc.value.code) == (503, "NOT_READY")
        with pytest.raises(PlanRejected) as exc:
            client.delete_map(info.id)
        assert (exc.value.status, exc.value.code) == (503, "NOT_READY")
        plan = client.plan((0.05, 0.05), (2.55, 1.55), map_id=info.id)  # the cached map
        assert plan.path[-1].x == pytest.approx(2.55)
        assert proc.popen.poll() is None

        own_cluster.resume()
        wait_for(ready, 20, "the replica to recover")
        assert [m.id for m in client.list_maps()] == [info.id]
        client.delete_map(info.id)
        assert client.list_maps() == []
    finally:
        client.close()
        proc.kill(signal.SIGTERM)
    assert "Traceback" not in proc.output(), proc.output()
