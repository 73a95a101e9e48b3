"""Concurrent navigate, cancel, takeover and lease loss on two replicas' coordinators (one
PostgreSQL database, one Zenoh network, a robot standing still): every session ends final, the
last status each one publishes is its final one, and no command of a session follows its final
zero command. What the planes publish is recorded as it is published (each robot channel's
``send`` and ``publish_status`` calls, in order)."""

from __future__ import annotations

import random
import threading
from dataclasses import dataclass

import pytest

from schemas.robot import NavigationStatus
from service.control.coordination import Coordinator
from service.control.session import CommandChannel, NavigationSession
from tests import test_failover_coordination
from tests.test_e2e_navigation import wait_for
from tests.test_failover_coordination import World

pytestmark = pytest.mark.timeout(300)
world = test_failover_coordination.world  # the fixture: two planes, two stores, a robot

FINAL = ("succeeded", "failed", "cancelled")
GOALS = [(8.0, 8.0), (2.0, 8.0), (8.0, 2.0), (5.0, 5.0)]


@dataclass(frozen=True)
class Call:
    kind: str  # "cmd" or "status"
    moving: bool = False  # a command that is not zero
    session_id: str = ""
    state: str = ""
    seq: int = 0


def record(channel: CommandChannel, log: list[Call], lock: threading.Lock) -> None:
    """Record every command and status ``channel`` is asked to publish, in order."""
    send, publish_status = channel.send, channel.publish_status

    def sending(command, final=False, odom_stamp=None):  # type: ignore[no-untyped-def]
        with lock:
            log.append(Call("cmd", command.linear_x != 0.0 or command.angular_z != 0.0))
        return send(command, final, odom_stamp)

    def publishing(status: NavigationStatus, final: bool = False) -> None:
        with lock:
            log.append(Call("status", session_id=status.session_id, state=status.state.value,
                            seq=status.seq))
        publish_status(status, final)

    channel.send = sending  # type: ignore[method-assign]
    channel.publish_status = publishing  # type: ignore[method-assign]


def test_concurrent_changes_end_every_session_with_its_final_status(world: World) -> None:
    coords = [world.coordinator(0, lease_ttl=1.0), world.coordinator(1, lease_ttl=1.0)]
    logs: list[list[Call]] = [[], []]
    lock = threading.Lock()
    sessions: list[NavigationSession] = []
    for plane, log in zip(world.planes, logs, strict=True):
        record(plane.channel("r1"), log, lock)
        start = plane.start

        def starting(*args, _start=start, **kwargs):  # type: ignore[no-untyped-def]
            session = _start(*args, **kwargs)
            with lock:
                sessions.append(session)
            return session

        plane.start = starting  # type: ignore[method-assign]
    stop = threading.Event()
    errors: list[BaseException] = []

    def storm(seed: int, act) -> None:  # type: ignore[no-untyped-def]
        rng = random.Random(seed)
        while not stop.is_set():
            try:
                act(rng, rng.choice(coords))
            except Exception as exc:  # noqa: BLE001 - collected, reported below
                if "NoOdometry" not in type(exc).__name__:
                    errors.append(exc)
            stop.wait(rng.uniform(0.02, 0.3))

    def navigate(rng: random.Random, coord: Coordinator) -> None:
        world.submit(coord, rng.choice(GOALS))

    def cancel(rng: random.Random, coord: Coordinator) -> None:
        coord.cancel("r1")

    def lose_lease(rng: random.Random, coord: Coordinator) -> None:
        lease = world.stores[0].lease("r1")
        if lease is not None and rng.random() < 0.3:  # expires now: its owner loses it
            world.stores[0].release_lease("r1", lease.owner)

    threads = [threading.Thread(target=storm, args=(i, act)) for i, act in
               enumerate([navigate, navigate, cancel, lose_lease])]
    try:
        for t in threads:
            t.start()
        stop.wait(8.0)
        stop.set()
        for t in threads:
            t.join()
        coords[0].cancel("r1")
        wait_for(lambda: all(s.final for s in sessions), 30, "every session to end")
    finally:
        for coord in coords:
            coord.close(handover=False)
    assert not errors, errors
    assert len(sessions) >= 5 and len({s.session_id for s in sessions}) >= 3
    for session in sessions:
        assert session.final and session.status.state in FINAL, session.status
    for log in logs:
        by_session: dict[tuple[str, int], list[Call]] = {}  # a takeover of a navigation
        runs: dict[str, int] = {}  # back here is a new session of the same id (seq from 1)
        for call in log:
            if call.kind == "status":
                if call.seq == 1:
                    runs[call.session_id] = runs.get(call.session_id, -1) + 1
                key = (call.session_id, runs.get(call.session_id, 0))
                by_session.setdefault(key, []).append(call)
        for sid, calls in by_session.items():
            finals = [i for i, c in enumerate(calls) if c.state in FINAL]
            assert finals and finals[0] == len(calls) - 1, (sid, [c.state for c in calls])
        for i, call in enumerate(log):  # after a final status: idle stops, then a new session
            if call.kind != "status" or call.state not in FINAL:
                continue
            following = []
            for later in log[i + 1:]:
                if later.kind == "status":
                    break
                following.append(later)
            assert not any(c.moving for c in following[:-1]), following
