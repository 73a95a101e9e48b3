"""The fleet traffic rule without Zenoh: prediction, conflicts, priority, deadlocks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.core import InvalidOptions
from service.core.traffic import (
    CROSSING,
    PASSAGE,
    Agent,
    TrafficOptions,
    TrafficScheduler,
    as_obstacle,
    find_conflict,
    hold_distance,
    stretch,
    yielder,
)


def open_space(points: np.ndarray) -> np.ndarray:
    return np.full(len(points), 50.0)


def corridor(half_width: float):
    """A corridor along the x axis, ``2 * half_width`` wide, open beyond |x| > 5."""
    def clearance(points: np.ndarray) -> np.ndarray:
        inside = np.abs(points[:, 0]) <= 5.0
        return np.where(inside, half_width - np.abs(points[:, 1]), 50.0)
    return clearance


def agent(rid: str, x: float, y: float, goal: tuple[float, float], *,
          remaining: float | None = None, v: float = 0.5, radius: float = 0.2) -> Agent:
    theta = math.atan2(goal[1] - y, goal[0] - x)
    dist = math.hypot(goal[0] - x, goal[1] - y)
    return Agent(rid, x, y, theta, v, radius, np.array([goal], dtype=float), 0.5,
                 dist if remaining is None else remaining)


def test_prediction_is_constant_velocity_and_stale_robots_stand() -> None:
    a = Agent("a", 1.0, 2.0, math.pi / 2, 0.4, 0.3)
    o = as_obstacle(a)
    assert (o.x, o.y, o.radius) == (1.0, 2.0, 0.3)
    assert o.vx == pytest.approx(0.0, abs=1e-12) and o.vy == pytest.approx(0.4)
    stale = as_obstacle(Agent("a", 1.0, 2.0, 0.0, 0.4, 0.3, stale=True))
    assert (stale.vx, stale.vy) == (0.0, 0.0)


def test_stretch_covers_lookahead_and_extends_through_a_passage() -> None:
    a = agent("a", -8.0, 0.0, (8.0, 0.0))
    opts = TrafficOptions(lookahead=4.0)
    free = stretch(a, open_space, 0.2, opts)
    assert free.s[-1] == pytest.approx(2.0, abs=0.11)  # 4 s at 0.5 m/s
    assert free.t[-1] == pytest.approx(free.s[-1] / 0.5)
    a_in = agent("a", -4.0, 0.0, (8.0, 0.0))  # inside the 10 m corridor, 0.5 m wide
    narrow = stretch(a_in, corridor(0.25), 0.2, opts)
    assert narrow.points[-1, 0] >= 5.0 - 0.11  # through to the corridor's end


def test_right_angle_crossing_the_robot_with_less_way_to_go_yields() -> None:
    a = agent("a", -3.0, 0.0, (6.0, 0.0))  # 9 m to go
    b = agent("b", 0.0, -3.0, (0.0, 4.0))  # 7 m to go
    c = find_conflict(a, b, open_space)
    assert c is not None and c.kind == CROSSING
    gap = 0.2 + 0.2 + TrafficOptions().margin
    assert 3.0 - gap - 0.11 <= c.s_b <= 3.0 - gap + 0.11
    assert yielder(a, b, c) == "b"


def test_crossing_far_apart_in_time_is_no_conflict() -> None:
    a = agent("a", -1.0, 0.0, (6.0, 0.0))
    b = agent("b", 0.0, -2.9, (0.0, 4.0))  # a is past the crossing 4 s before b arrives
    assert find_conflict(a, b, open_space, TrafficOptions(crossing_window=1.0)) is None


def test_following_at_a_safe_headway_needs_no_yield_but_merging_does() -> None:
    a = agent("a", -3.0, 0.0, (6.0, 0.0))
    assert find_conflict(a, agent("b", -1.0, 0.0, (8.0, 0.0)), open_space) is None
    # 40 degrees apart, both reaching the merge at (0, 0) at the same time
    b = agent("b", -3.0 * math.cos(0.7), -3.0 * math.sin(0.7), (0.0, 0.0))
    b = Agent("b", b.x, b.y, b.theta, 0.5, 0.2, np.array([[0.0, 0.0], [6.0, 0.0]]), 0.5, 9.0)
    c = find_conflict(a, b, open_space)
    assert c is not None and c.kind == CROSSING


def test_head_on_in_open_space_one_holds_off_the_others_route() -> None:
    a = agent("a", -3.0, 0.0, (6.0, 0.0), remaining=9.0)
    b = agent("b", 3.0, 0.0, (-6.0, 0.0), remaining=4.0)
    c = find_conflict(a, b, open_space)
    assert c is not None and yielder(a, b, c) == "b"
    # b stands on a's route already: it holds where it is and a passes it
    assert hold_distance(b, a, open_space) == 0.0


def test_a_yielding_robot_holds_off_the_winners_whole_route() -> None:
    # a crosses at x = 0 and turns back along y = 1.5 towards b: b must not wait there
    a = Agent("a", -3.0, 0.0, 0.0, 0.5, 0.2, np.array([[0.0, 0.0], [0.0, 1.5], [-6.0, 1.5]]),
              0.5, 12.0)
    b = agent("b", 0.0, -3.0, (0.0, 4.0), remaining=7.0)
    gap = 0.2 + 0.2 + TrafficOptions().margin
    assert hold_distance(b, a, open_space) == pytest.approx(3.0 - gap, abs=0.11)


def test_opposite_robots_in_a_narrow_passage_conflict_and_the_one_inside_goes_first() -> None:
    narrow = corridor(0.4)  # 0.8 m wide: one 0.4 m robot, not two side by side
    a = agent("a", -3.0, 0.0, (8.0, 0.0), remaining=1.0)  # inside, little left
    b = agent("b", 8.0, 0.0, (-8.0, 0.0), remaining=100.0)  # outside, far to go
    c = find_conflict(a, b, narrow)
    assert c is not None and c.kind == PASSAGE
    assert c.s_a == 0.0  # a is in the passage where b's stretch runs
    assert yielder(a, b, c) == "b"
    # b holds before the passage (its end at x = 5), not inside it
    assert 8.0 - c.s_b >= 5.0 - 0.11
    wide = corridor(1.0)  # 2 m: they pass side by side
    assert find_conflict(a, b, wide) is None


def test_priority_falls_back_to_distance_then_id() -> None:
    a = agent("a", -3.0, 0.0, (6.0, 0.0), remaining=5.0)
    b = agent("b", 0.0, -3.0, (0.0, 4.0), remaining=5.0)
    c = find_conflict(a, b, open_space)
    assert c is not None and yielder(a, b, c) == "b"  # same distance: "a" < "b"
    b_far = agent("b", 0.0, -3.0, (0.0, 4.0), remaining=50.0)
    c = find_conflict(a, b_far, open_space)
    assert c is not None and yielder(a, b_far, c) == "a"


def test_scheduler_holds_the_yielder_before_the_conflict_then_releases() -> None:
    sched = TrafficScheduler(open_space)
    a = agent("a", -3.0, 0.0, (6.0, 0.0))
    b = agent("b", 0.0, -3.0, (0.0, 4.0))
    d = sched.update([a, b], 0.0)
    assert not d["a"].yielding
    assert d["b"].yield_to == "a" and d["b"].kind == CROSSING and d["b"].hold_at < 3.0
    a_past = agent("a", 2.0, 0.0, (6.0, 0.0))  # a has crossed
    assert not sched.update([a_past, b], 1.0)["b"].yielding


def test_a_robot_standing_in_the_way_triggers_a_replan_after_the_timeout() -> None:
    opts = TrafficOptions(deadlock_timeout=2.0)
    sched = TrafficScheduler(open_space, opts)
    a = agent("a", 0.0, 0.0, (6.0, 0.0), v=0.0)  # stopped in front of the idle robot
    idle = Agent("idle", 1.0, 0.0, 0.0, 0.0, 0.2)
    assert sched.update([a, idle], 0.0)["a"] == sched.update([a, idle], 1.5)["a"]
    d = sched.update([a, idle], 2.5)
    assert d["a"].replan_around == ("idle",)
    assert sched.update([a, idle], 2.6)["a"].replan_around == ()  # suspended while it re-plans


def test_two_robots_stuck_nose_to_nose_the_one_with_less_to_go_replans() -> None:
    sched = TrafficScheduler(open_space, TrafficOptions(deadlock_timeout=2.0))
    # both stopped nose to nose on each other's path: each one is obstructed by the other
    a = agent("a", 0.0, 0.0, (6.0, 0.0), v=0.0, remaining=6.0)
    b = agent("b", 0.5, 0.0, (-6.0, 0.0), v=0.0, remaining=9.0)
    assert sched.update([a, b], 0.0)["a"].replan_around == ()  # short waits are traffic
    d = sched.update([a, b], 2.5)
    assert d["a"].replan_around == ("b",)  # less distance remaining: it gives way
    assert d["b"].replan_around == ()


def test_options_are_checked() -> None:
    with pytest.raises(InvalidOptions, match="lookahead"):
        TrafficOptions(lookahead=0.0)
    with pytest.raises(InvalidOptions, match="margin"):
        TrafficOptions(margin=-1.0)


def test_the_winner_of_a_pair_is_kept_while_their_conflict_lasts() -> None:
    sched = TrafficScheduler(open_space)
    a = agent("a", -3.0, 0.0, (6.0, 0.0), remaining=9.0)
    b = agent("b", 0.0, -3.0, (0.0, 4.0), remaining=7.0)
    assert sched.update([a, b], 0.0)["b"].yield_to == "a"
    b_far = agent("b", 0.0, -3.0, (0.0, 4.0), remaining=20.0)  # b's way got longer
    assert sched.update([a, b_far], 0.1)["b"].yield_to == "a"  # no flip while it lasts
    fresh = TrafficScheduler(open_space)
    assert fresh.update([a, b_far], 0.1)["a"].yield_to == "b"


def test_the_robot_breaking_a_deadlock_gets_the_right_of_way() -> None:
    opts = TrafficOptions(deadlock_timeout=2.0)
    sched = TrafficScheduler(open_space, opts)
    a = agent("a", -3.0, 0.0, (6.0, 0.0), remaining=9.0, v=0.0)
    b = agent("b", 0.0, -3.0, (0.0, 4.0), remaining=7.0, v=0.0)
    assert sched.update([a, b], 0.0)["b"].yield_to == "a"
    d = sched.update([a, b], 2.5)  # b waited too long: it re-plans and goes first
    assert d["b"].replan_around == ("a",)
    d = sched.update([a, b], 2.6)
    assert d["a"].yield_to == "b" and not d["b"].yielding
    # the right of way has run out, and b keeps the pair's priority while their conflict lasts
    d = sched.update([a, b], 4.55)
    assert d["a"].yield_to == "b" and not d["b"].replan_around


def test_a_robot_already_on_the_others_route_goes_first() -> None:
    sched = TrafficScheduler(open_space)
    a = agent("a", -1.5, 0.0, (6.0, 0.0), remaining=20.0)
    b = agent("b", -0.3, -0.2, (-0.3, 4.0), remaining=2.0)  # on a's route, little to go
    d = sched.update([a, b], 0.0)
    assert d["a"].yield_to == "b" and not d["b"].yielding  # b clears the way rather than block


def test_only_standing_still_counts_as_waiting() -> None:
    sched = TrafficScheduler(open_space, TrafficOptions(deadlock_timeout=2.0))
    a = agent("a", -2.5, 0.0, (6.0, 0.0), remaining=14.0)
    b = agent("b", 0.0, -2.5, (0.0, 4.0), remaining=12.0)  # yields, still driving to its hold
    for t in (0.0, 1.0, 2.5, 3.0):
        assert not sched.update([a, b], t)["b"].replan_around
    assert sched.update([a, b], 3.0)["b"].yield_to == "a"
    stopped = agent("b", 0.0, -2.5, (0.0, 4.0), remaining=12.0, v=0.0)
    assert not sched.update([a, stopped], 3.1)["b"].replan_around
    assert sched.update([a, stopped], 5.2)["b"].replan_around == ("a",)


def test_a_deadlock_that_comes_back_is_broken_by_another_robot() -> None:
    sched = TrafficScheduler(open_space, TrafficOptions(deadlock_timeout=2.0))
    a = agent("a", 0.0, 0.0, (6.0, 0.0), v=0.0, remaining=6.0)
    b = agent("b", 0.5, 0.0, (-6.0, 0.0), v=0.0, remaining=9.0)  # nose to nose, both stuck
    sched.update([a, b], 0.0)
    assert sched.update([a, b], 2.5)["a"].replan_around == ("b",)  # less to go: a first
    sched.update([a, b], 4.6)  # a's right of way is over and nothing has moved
    assert sched.update([a, b], 6.7)["b"].replan_around == ("a",)  # now b tries


def test_a_wall_ahead_is_no_passage_but_walls_beside_are() -> None:
    def end_wall(points: np.ndarray) -> np.ndarray:  # a wall across the way at x = 5
        return 5.0 - points[:, 0]

    a = agent("a", 0.0, 0.0, (4.6, 0.0))
    assert not stretch(a, end_wall, 0.2, TrafficOptions()).narrow.any()
    inside = agent("a", -4.0, 0.0, (4.0, 0.0))
    assert stretch(inside, corridor(0.4), 0.2, TrafficOptions()).narrow.all()
