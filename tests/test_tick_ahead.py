"""The control loop's fleet view gathered ahead (service/control/loop.py, 4.; what a robot sees:
service/control/fleet.py), in simulated time: after a pass, once no robot is due, each map is
gathered for the time its next odometry is due, so the next pass steps its robots at once; each
robot then sees the others where their previous odometry put them, moved on one period at
their speed; a pass after which robots are already due leaves the gathering to the next one."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from link.config import ZenohSettings, free_tcp_port
from service.control import ControlOptions, ControlPlane
from service.control.fleet import FleetView
from service.control.simtime import ManualClock, ManualPool
from tests.test_control_loop import PERIOD, Bench, open_grid


@pytest.fixture
def bench() -> Iterator[Bench]:
    clock = ManualClock()
    plane = ControlPlane(ZenohSettings(listen=f"tcp/127.0.0.1:{free_tcp_port()}"),
                         options=ControlOptions(control_rate=1 / PERIOD), clock=clock,
                         drive_loop=False, plans=ManualPool())
    with plane:
        yield Bench(plane, clock)


def two_robots(bench: Bench) -> None:
    grid = open_grid()
    bench.robot("r0", 1.0, 1.5, 0.0)
    bench.robot("r1", 1.0, 2.5, 0.0)
    bench.plane.navigate("r0", grid, (7.0, 1.5))
    bench.plane.navigate("r1", grid, (7.0, 2.5))


def test_each_map_is_gathered_once_per_period_ahead_for_the_next_odometry(
        bench: Bench, monkeypatch: pytest.MonkeyPatch) -> None:
    two_robots(bench)
    bench.period()  # the first pass: its map gathered in it (nothing was gathered ahead)
    fleet = bench.plane.fleet
    gathered: list[float] = []
    agents = fleet._agents

    def recorded(map_id: str | None, now: float, *args: object) -> dict:
        gathered.append(now)
        return agents(map_id, now, *args)  # type: ignore[arg-type]


    monkeypatch.setattr(fleet, "_agents", recorded)
    passes = []
    for _ in range(10):
        bench.period()
        passes.append(bench.clock.now)
    # one gathering per pass, after its steps, for the next period's odometry: none in a pass
    assert gathered == pytest.approx([t + PERIOD for t in passes])
    assert bench.plane.loop.costs.gathered_ahead >= 10


def test_a_robot_sees_the_others_odometry_moved_on_one_period(
        bench: Bench, monkeypatch: pytest.MonkeyPatch) -> None:
    two_robots(bench)
    r0 = next(s for s in bench.plane.sessions() if s.robot_id == "r0")
    seen: list[FleetView] = []
    view: Callable[..., FleetView] = r0.fleet  # type: ignore[assignment]

    def recorded(*args: object, **kwargs: object) -> FleetView:
        seen.append(view(*args, **kwargs))
        return seen[-1]

    monkeypatch.setattr(r0, "fleet", recorded)
    bench.period()
    moving = 0
    for _ in range(8):
        x, y, theta, v, _ = bench.poses["r1"]  # r1's odometry of the latest pass
        bench.period()  # the next pass: r0 sees r1 predicted from it
        (r1,) = seen[-1].obstacles
        assert (r1.x, r1.y) == pytest.approx((x + v * PERIOD * math.cos(theta),
                                              y + v * PERIOD * math.sin(theta)))
        assert (r1.vx, r1.vy) == pytest.approx((v * math.cos(theta), v * math.sin(theta)))
        known = np.delete(seen[-1].known, seen[-1].me, axis=0)  # returns matched unpredicted
        assert known[:, :2].ravel().tolist() == pytest.approx([x, y])
        moving += v > 0
    assert moving >= 6  # r1 was driving: its pose moved on


def test_robots_heard_during_a_pass_are_stepped_before_the_map_is_gathered_ahead(
        bench: Bench, monkeypatch: pytest.MonkeyPatch) -> None:
    two_robots(bench)
    bench.period()
    loop = bench.plane.loop
    r0 = next(s for s in loop.sessions() if s.robot_id == "r0")
    step = r0.step
    order: list[str] = []
    prepare = bench.plane.fleet.prepare
    monkeypatch.setattr(bench.plane.fleet, "prepare",
                        lambda *a: (order.append("gathered ahead"), prepare(*a))[1])

    def r1_reports_meanwhile(now: float, arrived: float | None = None) -> None:
        step(now, arrived)
        order.append("r0")
        bench.odometry("r1")  # r1's odometry comes in while r0 steps: r1 is due at once

    monkeypatch.setattr(r0, "step", r1_reports_meanwhile)
    bench.move(PERIOD)
    bench.clock.now += PERIOD
    bench.odometry("r0")
    before = loop.costs.gathered_ahead
    assert loop.step_once().stepped == 2  # r0, then r1 in the same pass
    assert order == ["r0", "gathered ahead"]  # after r1's step too: nothing due any more
    assert loop.costs.gathered_ahead == before + 1


def recording(into: list[tuple[str, str]], call: Callable[..., None], what: str,
              robot_id: str) -> Callable[..., None]:
    """``call``, noting ``(what, robot_id)`` in ``into`` first."""
    def recorded(*args: object, **kwargs: object) -> None:
        into.append((what, robot_id))
        call(*args, **kwargs)

    return recorded


def test_a_pass_publishes_every_robots_command_before_the_statuses_and_routes(
        bench: Bench, monkeypatch: pytest.MonkeyPatch) -> None:
    grid = open_grid()
    for i in range(3):
        bench.robot(f"r{i}", 1.0, 1.0 + i, 0.0)
        bench.plane.navigate(f"r{i}", grid, (7.0, 1.0 + i))
    published: list[tuple[str, str]] = []
    for session in bench.plane.sessions():
        channel = session.channel
        for name in ("send", "publish_status", "publish_route"):
            monkeypatch.setattr(channel, name, recording(published, getattr(channel, name),
                                                         name, session.robot_id))
    kinds: set[str] = set()
    for _ in range(12):
        published.clear()
        bench.period()
        what = [w for w, _ in published]
        assert sorted(rid for w, rid in published if w == "send") == ["r0", "r1", "r2"]
        assert what[:3] == ["send"] * 3  # then the statuses and routes that are due
        kinds.update(what[3:])
    assert kinds == {"publish_status", "publish_route"}
