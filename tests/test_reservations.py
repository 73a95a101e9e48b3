"""Timed reservations along routes (service.core.reservations) and the scheduler built on them
(service.core.timed_traffic), in plain values: no two robots reserved into the same space at the
same time, waits before a one-lane passage's ends, crossings passed together when the timings
allow, a robot standing in a passage is asked to step aside."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from service.core import GridMap, InvalidOptions
from service.core.reservations import Planner, ReservationOptions, Route, Timing, plan
from service.core.timed_traffic import (
    STEP_ASIDE,
    OpenSpace,
    TimedTrafficOptions,
    TimedTrafficScheduler,
)
from service.core.traffic import PASSAGE, Agent, must_hold

OPTIONS = ReservationOptions()
CIRCLE = ReservationOptions(head_on_cosine=0.85, crossing_margin=0.1, confined_margin=0.2)
"""The open-space setting (ReservationOptions' docstring; the defaults): the wider head-on cone
and the smaller crossing margin in open space, spelled out for the tests that are about it."""
RADIUS = 0.2


def line(rid: str, start: tuple[float, float], end: tuple[float, float], *,
         narrow: float = 0.0, spacing: float = 0.2, speed: float = 0.5) -> Route:
    """A straight route from ``start`` to ``end``; samples with |x| < ``narrow`` are narrow."""
    a, b = np.array(start, dtype=float), np.array(end, dtype=float)
    length = float(np.hypot(*(b - a)))
    s = np.arange(0.0, length + 1e-9, spacing)
    u = (b - a) / length
    points = a + s[:, None] * u
    return Route(rid, points, s, np.tile(u, (len(s), 1)), np.abs(points[:, 0]) < narrow,
                 RADIUS, speed)


def overlapping(routes: list[Route], timings: dict[str, Timing]) -> list[tuple[str, str]]:
    """Pairs of robots whose reserved windows overlap at samples closer than two footprints
    and the margin (where their conflict counts: not head-on in wide space)."""
    found = []
    for i, a in enumerate(routes):
        for b in routes[i + 1:]:
            ta, tb = timings[a.robot_id], timings[b.robot_id]
            for k in range(ta.reach + 1):
                for m in range(tb.reach + 1):
                    d = float(np.hypot(*(a.points[k] - b.points[m])))
                    if d >= 2 * RADIUS + OPTIONS.margin:
                        continue
                    head_on = float(a.tangent[k] @ b.tangent[m]) < -0.95
                    if head_on and not (a.narrow[k] or b.narrow[m]):
                        continue
                    if ta.arrive[k] <= tb.leave[m] and tb.arrive[m] <= ta.leave[k]:
                        found.append((a.robot_id, b.robot_id))
    return found


def test_crossing_robots_timed_apart_both_drive_through() -> None:
    a = line("a", (-4.0, 0.0), (4.0, 0.0))
    b = line("b", (0.0, -7.0), (0.0, 4.0))  # reaches the crossing 6 s after a
    timings = plan([a, b], OPTIONS)
    assert timings["a"].wait is None and timings["b"].wait is None
    assert overlapping([a, b], timings) == []


def test_crossing_robots_at_once_the_lower_one_waits_before_the_crossing() -> None:
    a = line("a", (-4.0, 0.0), (4.0, 0.0))
    b = line("b", (0.0, -4.0), (0.0, 4.0))
    timings = plan([a, b], OPTIONS)
    assert timings["a"].wait is None
    wait = timings["b"].wait
    assert wait is not None and timings["b"].blocker == "a"
    y = b.points[wait, 1]
    assert y < -(2 * RADIUS + OPTIONS.margin)  # off a's way while a passes
    assert overlapping([a, b], timings) == []


def test_a_robot_waiting_at_a_confined_crossing_waits_further_back() -> None:
    a = line("a", (-4.0, 0.0), (4.0, 0.0))
    b = line("b", (0.0, -4.0), (0.0, 4.0))
    wider = ReservationOptions(confined_margin=0.4)
    open_wait = plan([a, b], wider)["b"].wait
    boxed = [Route(r.robot_id, r.points, r.s, r.tangent, r.narrow, r.radius, r.speed,
                   confined=np.ones(len(r.s), dtype=bool)) for r in (a, b)]
    timings = plan(boxed, wider)
    wait = timings["b"].wait
    assert open_wait is not None and wait is not None and timings["b"].blocker == "a"
    assert b.points[wait, 1] <= b.points[open_wait, 1] - 0.3  # the extra gap, to a sample
    assert overlapping(boxed, timings) == []


def test_many_crossing_robots_are_never_reserved_into_one_place_at_once() -> None:
    n = 8
    routes = []
    for k in range(n):
        p = 6.0 * np.array([math.cos(2 * math.pi * k / n), math.sin(2 * math.pi * k / n)])
        routes.append(line(f"r{k}", (p[0], p[1]), (-p[0], -p[1])))
    timings = plan(routes, OPTIONS)
    assert set(timings) == {r.robot_id for r in routes}
    assert overlapping(routes, timings) == []


def test_a_one_lane_passage_is_used_by_one_direction_and_the_other_waits_outside() -> None:
    east = line("east", (-6.0, 0.0), (6.0, 0.0), narrow=3.0)
    west = line("west", (6.5, 0.0), (-6.0, 0.0), narrow=3.0)
    timings = plan([east, west], OPTIONS)
    assert timings["east"].wait is None
    wait = timings["west"].wait
    assert wait is not None and timings["west"].blocker == "east"
    assert west.points[wait, 0] >= 3.0  # before the passage's end, not inside
    assert overlapping([east, west], timings) == []


def test_head_on_in_wide_space_is_left_to_the_dwa() -> None:
    a = line("a", (-4.0, 0.0), (4.0, 0.0))
    b = line("b", (4.0, 0.0), (-4.0, 0.0))
    timings = plan([a, b], OPTIONS)
    assert timings["a"].wait is None and timings["b"].wait is None


def test_a_robot_parked_in_a_passage_stops_the_route_before_it() -> None:
    a = line("a", (-6.0, 0.0), (6.0, 0.0), narrow=3.0)
    parked = Route("idle", np.array([[1.0, 0.0]]), np.zeros(1), np.array([[1.0, 0.0]]),
                   np.ones(1, dtype=bool), RADIUS, 0.0, parked=True)
    timings = plan([a, parked], OPTIONS)
    t = timings["a"]
    assert "idle" not in timings and t.blocker == "idle"
    assert a.points[t.reach, 0] < 1.0 - 2 * RADIUS


def test_a_robot_waiting_for_where_a_lower_one_stands_lets_that_one_go_first() -> None:
    """PIBT's priority inheritance for the place waited for: ``a`` would wait for the place
    where ``b`` stands now (reserved until ``b`` could start, as it turns), and ``b``, planned
    after it, would then find no way out before ``a`` drives through: ``b`` goes first and
    drives off, ``a`` waits for it."""
    a = line("a", (0.0, 0.0), (4.0, 0.0))
    b = replace(line("b", (0.6, 0.0), (0.6, 4.0)), delay=1.5)
    timings = plan([a, b], OPTIONS)
    assert list(timings) == ["b", "a"] and timings["b"].promoted
    assert timings["b"].feasible and timings["b"].wait is None
    assert timings["a"].feasible and timings["a"].blocker == "b"
    assert overlapping([a, b], timings) == []


def test_the_options_are_held_once_and_checked() -> None:
    options = TimedTrafficOptions(reservations=ReservationOptions(margin=0.2))
    assert options.margin == 0.2 and options.stretch.margin == 0.2
    with pytest.raises(InvalidOptions, match="box_length"):
        ReservationOptions(box_length=0.0)
    with pytest.raises(InvalidOptions, match="margin"):
        ReservationOptions(crossing_margin=-0.1)


def test_the_plan_is_a_function_of_its_input() -> None:
    routes = [line("a", (-4.0, 0.0), (4.0, 0.0)), line("b", (0.0, -4.0), (0.0, 4.0)),
              line("c", (-3.0, -3.0), (3.0, 3.0))]
    first, second = plan(routes, OPTIONS), plan(list(routes), OPTIONS)
    for rid in first:
        assert np.array_equal(first[rid].arrive, second[rid].arrive, equal_nan=True)
        assert first[rid].wait == second[rid].wait


def test_a_planner_keeping_the_conflicts_plans_as_afresh() -> None:
    """The same routes in another priority order (the conflicts kept), then one route moved
    (found afresh): each time the timings of a plan made from nothing, in its order."""
    n = 8
    routes = []
    for k in range(n):
        p = 6.0 * np.array([math.cos(2 * math.pi * k / n), math.sin(2 * math.pi * k / n)])
        routes.append(line(f"r{k}", (p[0], p[1]), (-p[0], -p[1])))
    moved = replace(routes[3], points=routes[3].points + 0.3)
    planner = Planner(OPTIONS)
    for order in (routes, routes[::-1], routes[2:] + routes[:2], [moved, *routes[:3], *routes[4:]]):
        got, want = planner(order), plan(order, OPTIONS)
        assert list(got) == list(want)  # the order planned
        for rid, timing in want.items():
            assert np.array_equal(got[rid].arrive, timing.arrive, equal_nan=True)
            assert np.array_equal(got[rid].leave, timing.leave, equal_nan=True)
            assert (got[rid].wait, got[rid].blocker, got[rid].release) == \
                (timing.wait, timing.blocker, timing.release)
    assert any(t.wait is not None for t in want.values())


def corridor(half_width: float):
    """A corridor along the x axis, ``2 * half_width`` wide for |x| <= 5, open beyond."""
    def clearance(points: np.ndarray) -> np.ndarray:
        inside = np.abs(points[:, 0]) <= 5.0
        return np.where(inside, half_width - np.abs(points[:, 1]),
                        np.minimum(50.0, np.abs(points[:, 0]) - 5.0 + 10.0))
    return clearance


def test_scheduler_holds_the_robot_at_the_passage_end_and_steps_an_idle_one_aside() -> None:
    sched = TimedTrafficScheduler(corridor(0.4))
    inside = Agent("in", -2.0, 0.0, 0.0, 0.5, RADIUS, np.array([[8.0, 0.0]]), 0.5, 10.0)
    outside = Agent("out", 8.0, 0.0, math.pi, 0.0, RADIUS, np.array([[-8.0, 0.0]]), 0.5, 16.0)
    decisions = sched.update([inside, outside], 0.0)
    assert not decisions["in"].yielding
    out = decisions["out"]
    assert out.yield_to == "in" and out.kind == PASSAGE
    assert 8.0 - out.hold_at >= 5.0 - 1e-6  # it stops before the passage's end at x = 5
    idle = Agent("idle", 2.0, 0.0, 0.0, 0.0, RADIUS)
    decisions = sched.update([inside, idle], 0.1)
    assert decisions["in"].yield_to == "idle"
    aside = decisions["idle"]
    assert aside.kind == STEP_ASIDE and aside.step_aside is not None
    x, y = aside.step_aside
    assert abs(x) > 5.0  # out of the passage, off the route
    assert not sched.occupied(x, y, RADIUS) and sched.occupied(2.0, 0.0, RADIUS)


def test_a_robot_leaving_a_passage_plans_before_the_one_waiting_at_its_end() -> None:
    """Out of the passage (it ends at x = 5) but with it just behind (``leaving`` set): the
    robot coming out keeps the priority of those inside over a robot waiting there that
    entered the plan first, and is not held for it."""
    options = TimedTrafficOptions(leaving=1.5)
    sched = TimedTrafficScheduler(corridor(0.4), options)
    leaving = Agent("leaving", 5.6, 0.0, 0.0, 0.5, RADIUS, np.array([[9.0, 3.0]]), 0.5, 20.0)
    waiting = Agent("waiting", 7.5, 1.2, math.pi, 0.0, RADIUS, np.array([[-8.0, 0.0]]), 0.5,
                    10.0)
    decisions = sched.update([leaving, waiting], 0.0)
    assert list(sched.timings) == ["leaving", "waiting"]
    assert not decisions["leaving"].yielding
    far = Agent("leaving", 9.0, 0.0, 0.0, 0.5, RADIUS, np.array([[12.0, 3.0]]), 0.5, 20.0)
    sched = TimedTrafficScheduler(corridor(0.4), options)  # far behind: the standing order
    sched.update([far, waiting], 0.0)
    assert list(sched.timings) == ["waiting", "leaving"]


def test_a_wait_in_open_space_is_spread_over_the_way_there() -> None:
    """Speed modulation: the lower robot drives slower instead of standing before the
    crossing; it reaches its wait sample when the plan lets it go, and stays off the other."""
    a = line("a", (-4.0, 0.0), (4.0, 0.0))
    b = line("b", (0.0, -4.0), (0.0, 4.0))
    timings = plan([a, b], OPTIONS)
    tb = timings["b"]
    assert tb.wait is not None and tb.release > 0.0
    on_the_way = slice(1, tb.wait + 1)
    assert np.allclose(tb.leave[:tb.wait], tb.arrive[on_the_way])  # it never stands
    assert tb.arrive[tb.wait] == tb.release == tb.leave[tb.wait]
    assert np.all(np.diff(tb.arrive[:tb.wait + 1]) > b.s[1] / b.speed)  # slower than nominal
    assert overlapping([a, b], timings) == []


def test_no_speed_modulation_through_a_narrow_place() -> None:
    a = line("a", (-4.0, 0.0), (4.0, 0.0))
    b = line("b", (-0.3, -4.0), (-0.3, 4.0), narrow=1.0)  # the whole way is narrow
    tb = plan([a, b], OPTIONS)["b"]
    assert tb.wait is not None and tb.release == 0.0


def test_must_hold_with_a_release_brakes_while_ahead_of_it() -> None:
    assert must_hold(0.5, 1.0, 0.1, 3.0, release=10.0)  # at 0.5 m/s there in 6 s: too early
    assert not must_hold(0.2, 1.0, 0.1, 3.0, release=10.0)  # there in 15 s: drive on
    assert not must_hold(0.5, 1.0, 0.1, 3.0)  # no release: only its braking distance counts


# ---------------------------------------------------------------- crossing boxes
def confined(route: Route) -> Route:
    """``route`` with every sample confined (walls near: a crossing of corridors)."""
    return Route(route.robot_id, route.points, route.s, route.tangent, route.narrow,
                 route.radius, route.speed, confined=np.ones(len(route.s), dtype=bool))


def in_box(a: Route, b: Route) -> np.ndarray:
    """``a``'s samples that cross ``b``'s route closer than two footprints, the margins and
    the crossing margin where confined: its stretch through the crossing."""
    gap = np.hypot(*(a.points[:, None, :] - b.points[None, :, :]).transpose(2, 0, 1))
    near = (gap < 2 * RADIUS + OPTIONS.margin + OPTIONS.crossing_margin
            + OPTIONS.confined_margin).any(axis=1)
    first, last = np.flatnonzero(near)[[0, -1]]
    box = np.zeros(len(a.s), dtype=bool)
    box[first:last + 1] = True
    return box


def box_time(route: Route, timing: Timing, box: np.ndarray) -> tuple[float, float]:
    """When the robot enters its stretch through the box and when it leaves it [s]."""
    k = np.flatnonzero(box)
    return float(timing.arrive[k[0]]), float(timing.leave[k[-1]])


def test_a_confined_crossing_is_one_place_from_entry_to_exit() -> None:
    """Two routes crossing where both are confined: the lower robot enters its stretch
    through the crossing only after the higher one has left its own, so the two are never
    in the crossing at once; in open space, in a confined place without walls near (a
    3.6 m cross aisle's centre: ``Route.walled`` false), or with stretches longer than
    ``box_length`` (no box), the lower one goes in while the higher one is still inside
    (only the samples near each other are kept apart)."""
    a = line("a", (-4.0, 0.0), (4.0, 0.0))
    b = line("b", (0.0, -4.5), (0.0, 4.0))
    boxed = [confined(a), confined(b)]
    timings = plan(boxed, OPTIONS)
    a_in, a_out = box_time(a, timings["a"], in_box(a, b))
    b_in, b_out = box_time(b, timings["b"], in_box(b, a))
    assert timings["b"].blocker == "a" and b_in >= a_out
    assert overlapping(boxed, timings) == []
    unwalled = [replace(r, walled=np.zeros(len(r.s), dtype=bool)) for r in boxed]
    for loose in (plan([a, b], OPTIONS), plan(boxed, replace(OPTIONS, box_length=1.0)),
                  plan(unwalled, OPTIONS)):
        b_in = box_time(b, loose["b"], in_box(b, a))[0]
        assert b_in < box_time(a, loose["a"], in_box(a, b))[1]  # no box: b goes in earlier


def test_robots_meeting_head_on_share_a_box_and_one_standing_in_it_plans_first() -> None:
    """Head-on in a confined crossing is no crossing (the two pass side by side): the robot
    coming the other way drives through with the first; the crossing robot waits for both.
    A robot already in the box (its route starts inside its stretch) plans before the
    robots outside it, whatever the order given."""
    east = confined(line("east", (-4.0, -0.3), (4.0, -0.3)))
    west = confined(line("west", (4.0, 0.3), (-4.0, 0.3)))
    north = confined(line("north", (0.0, -4.5), (0.0, 4.0)))
    timings = plan([east, west, north], OPTIONS)
    assert timings["east"].wait is None and timings["west"].wait is None
    n_in, _ = box_time(north, timings["north"], in_box(north, east))
    assert n_in >= max(box_time(r, timings[r.robot_id], in_box(r, north))[1]
                       for r in (east, west))
    inside = confined(line("inside", (0.0, -0.3), (0.0, 4.0)))  # in the crossing now
    near = confined(line("east", (-1.5, -0.3), (4.0, -0.3)))  # at the box in 1.3 s
    timings = plan([near, inside], OPTIONS)
    assert list(timings) == ["inside", "east"]
    assert timings["inside"].wait is None and timings["east"].blocker == "inside"


def test_an_idle_robot_pressed_against_a_stalled_one_on_its_route_steps_aside() -> None:
    """In open space the plan lets the navigating robot drive on (the DWA is to get round an
    idle robot there), but pressed against it (0.45 m apart, less than two footprints and
    the margins) it does not move: once it has stood still ``aside_after``, the idle robot
    is given a spot off its route, though it stands too close to leave by the full gap."""
    sched = TimedTrafficScheduler(lambda p: np.full(len(p), 50.0))
    go = Agent("go", 0.0, 0.0, 0.0, 0.0, RADIUS, np.array([[6.0, 0.0]]), 0.5, 6.0)
    idle = Agent("idle", 0.45, 0.0, 0.0, 0.0, RADIUS)
    after = sched.options.aside_after
    decisions = sched.update([go, idle], 0.0)
    assert not decisions["go"].yielding and "idle" not in decisions
    decisions = sched.update([go, idle], 0.5 * after)
    assert "idle" not in decisions  # not before it stood still that long
    decisions = sched.update([go, idle], after + 0.1)
    aside = decisions["idle"]
    assert aside.kind == STEP_ASIDE and aside.yield_to == "go" and aside.step_aside is not None
    assert not sched.occupied(*aside.step_aside, RADIUS)


def test_robots_meeting_nearly_head_on_in_wide_space_are_left_to_the_dwa() -> None:
    """Routes 30 degrees off head-on (a circle crossing's neighbours of the opposite robot)
    are passed side by side as head-on ones are: neither waits for the other; where both
    are confined (a crossing of corridors) the cone stays 18 degrees: one waits."""
    a = line("a", (-4.0, 0.0), (4.0, 0.0))
    u = np.array([-math.cos(math.radians(30.0)), math.sin(math.radians(30.0))])
    b = line("b", (float(4.0 * -u[0]), float(4.0 * -u[1])), (float(4.0 * u[0]), float(4.0 * u[1])))
    timings = plan([a, b], CIRCLE)
    assert timings["a"].wait is None and timings["b"].wait is None
    boxed = plan([confined(a), confined(b)], CIRCLE)  # walls near: the 18-degree cone
    assert boxed["b"].wait is not None and boxed["b"].blocker == "a"


def test_robots_crossing_two_seconds_apart_both_drive_through() -> None:
    """At a right-angle crossing in open space the one behind waits only while the gap between
    the footprints would fall below the margin and the crossing margin: 2 s behind (1 m at
    0.5 m/s) it drives through without a wait, and the two are never reserved into one place."""
    a = line("a", (-4.0, 0.0), (4.0, 0.0))
    b = line("b", (0.0, -5.0), (0.0, 4.0))  # at the crossing 2 s after a
    timings = plan([a, b], CIRCLE)
    assert timings["a"].wait is None and timings["b"].wait is None
    assert overlapping([a, b], timings) == []


def aisle(half_width: float):
    """A straight aisle along the x axis, ``2 * half_width`` wide, without end."""
    def clearance(points: np.ndarray) -> np.ndarray:
        return np.asarray(half_width - np.abs(points[:, 1]), dtype=float)
    return clearance


def test_nearly_head_on_in_a_cross_aisle_one_waits_and_in_a_hall_neither() -> None:
    """Open space is decided by the width of the free space, not the distance to the walls:
    in a 3.6 m cross aisle (its centre 1.8 m from either wall) two robots meeting 30 degrees
    off head-on keep the confined cone (18 degrees): one waits for the other; in a hall the
    wider cone (32 degrees) lets both drive on, side by side in the DWA."""
    u = (math.cos(math.radians(30.0)), math.sin(math.radians(30.0)))
    a = Agent("a", -3.0, 0.0, 0.0, 0.5, RADIUS, np.array([[3.0, 0.0]]), 0.5, 6.0)
    b = Agent("b", 3.0 * u[0], -3.0 * u[1], math.pi - math.radians(30.0), 0.5, RADIUS,
              np.array([[-3.0 * u[0], 3.0 * u[1]]]), 0.5, 6.0)
    hall = TimedTrafficScheduler(lambda p: np.full(len(p), 50.0)).update([a, b], 0.0)
    assert not hall["a"].yielding and not hall["b"].yielding
    cross_aisle = TimedTrafficScheduler(aisle(1.8)).update([a, b], 0.0)
    waiting = [rid for rid, d in cross_aisle.items() if d.yielding]
    assert len(waiting) == 1 and cross_aisle[waiting[0]].yield_to in {"a", "b"} - {waiting[0]}


def test_nearly_head_on_along_a_wall_of_a_hall_one_waits() -> None:
    """In a hall but 1.3 m from its wall (``walled``: no room to swerve on that side) the
    confined cone holds too: of two robots meeting 30 degrees off head-on, one waits."""
    u = (math.cos(math.radians(30.0)), math.sin(math.radians(30.0)))
    a = Agent("a", -2.0, 0.0, 0.0, 0.5, RADIUS, np.array([[2.0, 0.0]]), 0.5, 4.0)
    b = Agent("b", 2.0 * u[0], -2.0 * u[1], math.pi - math.radians(30.0), 0.5, RADIUS,
              np.array([[-2.0 * u[0], 2.0 * u[1]]]), 0.5, 4.0)
    decisions = TimedTrafficScheduler(lambda p: p[:, 1] + 1.3).update([a, b], 0.0)
    assert sum(d.yielding for d in decisions.values()) == 1


def test_open_space_is_a_free_disc_as_wide_as_the_option_up_to_the_walls() -> None:
    """On a map with a 12 m hall joined to a 3.6 m corridor: the hall is open space right up
    to its walls (0.5 m from them), the corridor is confined on its centre line too (1.8 m
    from its walls), and so is a 3 m corridor's for a 3 m disc, but not a 3.6 m one's."""
    data = np.full((124, 244), 100, dtype=np.int8)
    data[2:122, 2:122] = 0  # the hall: x, y in [0.2, 12.2]
    data[44:80, 122:242] = 0  # the corridor: y in [4.4, 8.0], x in [12.2, 24.2]
    clearance = GridMap(data, 0.1).clearance_at
    points = np.array([[0.7, 6.0], [6.0, 0.7], [6.0, 6.0], [18.0, 6.2], [18.0, 5.0]])
    assert OpenSpace(clearance, 4.0)(points).tolist() == [True, True, True, False, False]
    assert OpenSpace(clearance, 3.2)(points[3:4]).tolist() == [True]
