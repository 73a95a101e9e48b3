"""The planning pool of a control plane (service/control/replans.py): a job starts between the
control loop's passes, or after its patience when the loop is never idle; the loop is not
idle during a pass (events and ordering, no timing)."""

from __future__ import annotations

import threading

from link.config import ZenohSettings, free_tcp_port
from service.control import ControlOptions, ControlPlane
from service.control.replans import IdleFirst
from service.control.simtime import ManualClock
from tests.test_control_loop import Bench, open_grid


def test_a_job_asked_for_during_a_pass_starts_after_it() -> None:
    idle, order = threading.Event(), []
    with IdleFirst(1, idle, patience=60.0) as pool:
        job = pool.submit(lambda: order.append("job"))
        order.append("pass ends")
        idle.set()
        job.result(timeout=30)
    assert order == ["pass ends", "job"]


def test_a_loop_never_idle_still_gets_its_jobs_after_the_patience() -> None:
    with IdleFirst(1, threading.Event(), patience=0.0) as pool:
        assert pool.submit(lambda x: x + 1, 41).result(timeout=30) == 42


def test_the_plane_pool_waits_for_the_loop_that_is_idle_only_between_passes() -> None:
    clock = ManualClock()
    plane = ControlPlane(ZenohSettings(listen=f"tcp/127.0.0.1:{free_tcp_port()}"),
                         options=ControlOptions(control_rate=10.0), clock=clock,
                         drive_loop=False)
    assert isinstance(plane.plans, IdleFirst) and plane.plans.idle is plane.loop.idle
    with plane:
        bench = Bench(plane, clock)
        bench.robot("r0", 1.0, 1.0)
        session = plane.navigate("r0", open_grid(), (7.0, 1.0))
        seen = []
        step = session.step
        session.step = lambda *a: (seen.append(plane.loop.idle.is_set()), step(*a))[1]
        for _ in range(3):
            bench.period()
        assert seen == [False] * 3 and plane.loop.idle.is_set()
