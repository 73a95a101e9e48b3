"""Re-plans around remembered returns (service/core/nav/maps.py ``replan_grid``, memory.py's
held returns): on a coarse map they also plan on a finer grid, so the gap beside a remembered
obstacle stays open (that path is taken when it is clearly shorter); and a return forgotten
because a ray passed it is still planned around for ``replan_hold`` seconds, so the robot does
not switch back and forth between two ways. Driven step by step in simulated time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.core import GridMap, Obstacle, RobotState
from service.core.nav.maps import replan_grid
from service.core.nav.navigator import FusionNavigator
from service.core.nav.options import NavigatorOptions
from service.offline import PAPER_PLANNER
from tests.test_navigator import two_corridors

SHORT, LONG = 15.0, 21.25  # [m] the two ways of two_corridors from (2.5, 5.5)


def gap_wall() -> GridMap:
    """An open room of 1 m cells split by a wall at x = 10 with a 2 m gap (4 <= y < 6) and a
    way round its end (y > 9)."""
    data = np.full((11, 20), 100, dtype=np.int8)
    data[1:10, 1:19] = 0
    data[1:9, 10] = 100
    data[4:6, 10] = 0
    return GridMap(data, 1.0)


@pytest.mark.parametrize("cell,factor", [(0.2, 5), (0.25, 5), (0.5, 3), (1.0, 1), (None, 1)])
def test_the_replan_grid_is_refined_by_an_odd_factor(cell: float | None, factor: int) -> None:
    assert replan_grid(gap_wall(), cell).resolution == pytest.approx(1.0 / factor)


@pytest.mark.parametrize("cell", [None, 0.2])
def test_the_finer_replan_grid_keeps_the_gap_beside_a_remembered_obstacle_open(
        cell: float | None) -> None:
    nav = FusionNavigator(gap_wall(), (17.5, 5.0), nav_options=NavigatorOptions(replan_cell=cell))
    here = RobotState(2.5, 5.0, 0.0)
    nav.step(here, [], 0.0)
    # the near half of a 0.35 m disc in the middle of the gap: on the 1 m cells its returns
    # fill both cells of the gap
    half = np.linspace(math.pi / 2, 3 * math.pi / 2, 9)
    nav.step(here, [Obstacle(10.5 + 0.35 * math.cos(a), 5.0 + 0.35 * math.sin(a), 0.05)
                    for a in half], 1.0)
    assert nav.counts.replans == 1
    length = nav.plan.smoothed_stats.length
    if cell is None:
        assert length > 16.0  # round the wall's end
    else:
        assert length == pytest.approx(15.0, abs=0.1)  # beside the disc, through the gap


BLOCK = [Obstacle(6.5, 5.5, 0.1)]  # the short corridor's block
THROUGH = [Obstacle(19.05, 5.5, 0.05)]  # the far wall, on a ray through the remembered block


def lengths_seen(hold: float, steps: int = 6) -> tuple[FusionNavigator, list[float]]:
    """The plan's length after each step of a robot that sees the block, then a ray through it
    (which forgets it), over and over, a re-plan interval apart."""
    nav = FusionNavigator(two_corridors(), (17.5, 5.5), planner_options=PAPER_PLANNER,
                          nav_options=NavigatorOptions(replan_hold=hold))
    here = RobotState(2.5, 5.5, 0.0)
    nav.step(here, [], 0.0)
    lengths, t = [], 1.0
    for i in range(2 * steps):
        nav.step(here, BLOCK if i % 2 == 0 else THROUGH, t)
        lengths.append(nav.plan.smoothed_stats.length)
        t += 1.1
    return nav, lengths


def test_without_the_hold_the_robot_switches_between_two_ways() -> None:
    nav, lengths = lengths_seen(0.0)
    assert lengths[::2] == pytest.approx([LONG] * 6, abs=0.1)
    assert lengths[1::2] == pytest.approx([SHORT] * 6, abs=0.1)
    assert nav.counts.replans == 12


def test_a_return_seen_through_is_held_and_the_robot_stays_on_its_way() -> None:
    nav, lengths = lengths_seen(NavigatorOptions().replan_hold)
    assert lengths == pytest.approx([LONG] * 12, abs=0.1)
    assert nav.counts.replans == 1 and len(nav.memory) == 0 and len(nav.memory.held) == 1


def test_the_hold_ends() -> None:
    hold = 5.0
    nav, _ = lengths_seen(hold, steps=1)  # forgotten at 2.1 s, held until 7.1 s
    here = RobotState(2.5, 5.5, 0.0)
    nav.step(here, [Obstacle(1.5, 1.5, 0.1)], 4.0)  # a new return: still held
    assert nav.counts.replans == 1
    nav.step(here, [Obstacle(1.5, 2.5, 0.1)], 7.5)  # another: the hold is over
    assert nav.counts.replans == 2
    assert nav.plan.smoothed_stats.length == pytest.approx(SHORT, abs=0.1)
    assert not nav.memory.held
