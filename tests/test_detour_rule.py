"""The detour rule (service.core.nav.recovery.takes_shortcut): on a re-planned path, new returns
that do not block it make the navigator plan from where the robot stands and switch only to a
way shorter by the margin (hysteresis)."""

from __future__ import annotations

import numpy as np
import pytest

from service.core import Obstacle, RobotState
from service.core.nav.navigator import FusionNavigator
from service.core.nav.options import NavigatorOptions
from service.core.nav.recovery import takes_shortcut
from service.offline import PAPER_PLANNER
from tests.test_navigator import two_corridors

GOAL = (17.5, 5.5)
SHORT, LONG = 16.0, 20.0  # [m] the smoothed ways through the short and the long corridor


@pytest.mark.parametrize("remaining,replanned,switch", [
    (30.0, 26.9, True),    # 3.1 m shorter: more than 10 % of 30 m
    (30.0, 27.1, False),   # 2.9 m shorter: less than 10 %
    (5.0, 4.1, False),     # 0.9 m shorter: less than the 1 m margin
    (5.0, 3.9, True),
    (10.0, 10.0, False),
    (10.0, 12.0, False),   # longer
])
def test_a_way_must_be_shorter_by_the_margin_and_the_fraction(remaining: float,
                                                             replanned: float,
                                                             switch: bool) -> None:
    assert takes_shortcut(remaining, replanned, NavigatorOptions()) is switch


def test_no_margin_never_switches() -> None:
    assert not takes_shortcut(100.0, 1.0, NavigatorOptions(detour_switch_margin=None))


def on_the_detour(options: NavigatorOptions) -> tuple[FusionNavigator, RobotState]:
    """A navigator that saw the short corridor blocked and took the long one, then forgot the
    block (as its memory does when the sensor sees through the remembered cells)."""
    nav = FusionNavigator(two_corridors(), GOAL, planner_options=PAPER_PLANNER,
                          nav_options=options)  # the footprint: no way past the block
    here = RobotState(2.5, 5.5, 0.0)
    nav.step(here, [], 0.0)
    assert nav.plan.smoothed_stats.length == pytest.approx(SHORT - 1.0)
    nav.step(here, [Obstacle(6.5, 5.5, 0.1)], 1.0)  # the block, seen ahead
    assert nav.counts.replans == 1 and nav.plan.smoothed_stats.length > LONG - 1.0
    nav.memory.clear()
    return nav, here


OFF_THE_PATH = [Obstacle(1.5, 1.5, 0.1), Obstacle(1.5, 2.5, 0.1)]  # new returns, two cells


def test_a_new_return_on_a_detour_switches_to_the_clearly_shorter_way() -> None:
    nav, here = on_the_detour(NavigatorOptions())
    nav.step(here, OFF_THE_PATH, 2.5)
    assert nav.counts.replans == 2
    assert nav.plan.smoothed_stats.length == pytest.approx(SHORT - 1.0)


def test_without_the_rule_the_robot_stays_on_the_detour() -> None:
    nav, here = on_the_detour(NavigatorOptions(detour_switch_margin=None))
    nav.step(here, OFF_THE_PATH, 2.5)
    assert nav.counts.replans == 1 and nav.plan.smoothed_stats.length > LONG - 1.0


def test_the_rule_waits_for_the_replan_interval() -> None:
    nav = FusionNavigator(two_corridors(), GOAL, planner_options=PAPER_PLANNER,
                          nav_options=NavigatorOptions())
    here = RobotState(2.5, 5.5, 0.0)
    block = Obstacle(6.5, 5.5, 0.1)
    nav.step(here, [], 0.0)
    nav.step(here, [block], 1.0)  # the long way round the block
    nav.step(here, [block, OFF_THE_PATH[0]], 1.5)  # a detour check: nothing shorter yet
    assert nav.counts.replans == 1
    nav.memory.clear()
    nav.step(here, [OFF_THE_PATH[1]], 2.0)  # half a second after the check: not yet
    assert nav.counts.replans == 1
    nav.step(here, [], 2.5)  # the return seen then counts once the interval has passed
    assert nav.counts.replans == 2 and nav.plan.smoothed_stats.length == pytest.approx(SHORT - 1.0)


def test_a_detour_check_does_not_hold_back_the_replan_of_a_blocked_path() -> None:
    """A detour check that found nothing shorter, then, 0.3 s later, the detour seen blocked:
    re-planned at once (it used to wait for the interval since the check, driving on into
    the blocked way)."""
    nav = FusionNavigator(two_corridors(), GOAL, planner_options=PAPER_PLANNER,
                          nav_options=NavigatorOptions())
    here = RobotState(2.5, 5.5, 0.0)
    block = Obstacle(6.5, 5.5, 0.1)
    nav.step(here, [], 0.0)
    nav.step(here, [block], 1.0)
    assert nav.counts.replans == 1 and nav.plan.smoothed_stats.length > LONG - 1.0
    nav.step(here, [block, *OFF_THE_PATH], 2.5)  # the detour rule: nothing shorter
    assert nav.counts.replans == 1
    nav.memory.clear()  # the short corridor open again, the long one blocked
    nav.step(here, [Obstacle(10.5, 9.5, 0.1)], 2.8)
    assert nav.counts.replans == 2
    assert nav.plan.smoothed_stats.length == pytest.approx(SHORT - 1.0)


def test_a_detour_round_a_mover_is_replanned_once_it_is_known_to_move() -> None:
    """Returns in the short corridor make the robot take the long one; then they move off
    east at 0.4 m/s: once the tracker knows they move they are forgotten, and the detour
    round where they were is re-planned from where the robot stands (the short way)."""
    nav = FusionNavigator(two_corridors(), GOAL, planner_options=PAPER_PLANNER,
                          nav_options=NavigatorOptions())
    here = RobotState(2.5, 5.5, 0.0)
    nav.step(here, [], 0.0)
    lengths = []
    for k in range(1, 60):
        t = 0.1 * k
        nav.step(here, [Obstacle(6.0 + 0.4 * max(t - 1.0, 0.0), 5.5, 0.2)], t)
        lengths.append(nav.plan.smoothed_stats.length)
    assert max(lengths) > LONG - 1.0  # it took the long way round the returns
    assert nav.movers is not None and nav.movers.tracks.moving.any()
    assert len(nav.memory) == 0
    assert lengths[-1] == pytest.approx(SHORT - 1.0)  # and the short one once they moved


def test_a_followed_detour_check_gives_the_controller_the_remembered_returns() -> None:
    """A detour check's re-plan makes the controller's lookup only once it is followed
    (:meth:`FusionNavigator._accept`); followed, the lookup has the remembered returns."""
    nav, here = on_the_detour(NavigatorOptions())
    nav.step(here, OFF_THE_PATH, 2.5)
    assert nav.counts.replans == 2
    at = nav.controller._static.at(np.array([1.5, 1.5]), np.array([1.5, 2.5]))
    assert at.max() <= 0.0  # inside the returns' circles
    base = nav._static.at(np.array([1.5, 1.5]), np.array([1.5, 2.5]))
    assert base.min() > 0.0  # not in the map
