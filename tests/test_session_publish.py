"""The session's hot-path messages (service/control/session.py), built without validation
(``model_construct``): byte for byte the JSON the validated models give, on the steps of a fleet
of robots that see each other and sensed obstacles, in simulated time."""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest

from bench.simfleet import spread_missions, warehouse
from link.config import ZenohSettings, free_tcp_port
from schemas.robot import NavigationStatus, SensedObstacle, VelocityCommand
from service.control import ControlOptions, ControlPlane
from tests.test_control_loop import PERIOD, Bench, Clock, ManualPool


@pytest.fixture
def bench() -> Iterator[tuple[Bench, ManualPool]]:
    clock, pool = Clock(), ManualPool()
    plane = ControlPlane(ZenohSettings(listen=f"tcp/127.0.0.1:{free_tcp_port()}"),
                         options=ControlOptions(control_rate=1 / PERIOD), clock=clock,
                         drive_loop=False, plans=pool)
    with plane:
        yield Bench(plane, clock), pool


def validated_json(message: VelocityCommand | NavigationStatus) -> bytes:
    """The JSON of ``message`` rebuilt from its plain values with full validation."""
    return type(message)(**message.model_dump()).model_dump_json().encode()


def test_constructed_commands_and_statuses_are_the_validated_ones_byte_for_byte(
        bench: tuple[Bench, ManualPool]) -> None:
    b, pool = bench
    grid = warehouse()
    missions = spread_missions(6, seed=3)
    for i, (start, goal) in enumerate(missions):
        b.robot(f"r{i}", *start)
        b.plane.navigate(f"r{i}", grid, goal)
    checked = 0
    for _ in range(60):
        for rid, pose in b.poses.items():  # each robot senses the others as moving circles
            b.seen[rid] = [SensedObstacle(x=p[0], y=p[1], radius=0.2,
                                          vx=p[3] * math.cos(p[2]), vy=p[3] * math.sin(p[2]))
                           for other, p in b.poses.items()
                           if other != rid and math.dist(p[:2], pose[:2]) < 5.0]
        b.period()
        pool.run_all()
        for session in b.plane.sessions():
            command, status = b.plane.channel(session.robot_id).last, session.status
            assert command is not None
            assert command.model_dump_json().encode() == validated_json(command)
            assert status.model_dump_json().encode() == validated_json(status)
            assert NavigationStatus.model_validate_json(status.model_dump_json()) == \
                NavigationStatus(**status.model_dump())
            checked += 1
    assert checked > 100
