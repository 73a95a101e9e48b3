"""What the navigator remembers of a mover (service.core.nav.movers.MoverWatch): a return whose
track already moves fast enough to be confirmed moving is not remembered while the tracker
confirms it; a standing return is."""

from __future__ import annotations

from service.core import Obstacle, RobotState
from service.core.nav.navigator import FusionNavigator
from service.core.nav.options import NavigatorOptions
from service.offline import PAPER_PLANNER
from tests.test_navigator import two_corridors

GOAL = (17.5, 5.5)


def remembered(speed: float, steps: int) -> int:
    """Remembered cells after ``steps`` reports of one circle at (1.5, 1.5) moving east at
    ``speed`` [m/s], its velocity reported, the robot standing at (2.5, 5.5)."""
    nav = FusionNavigator(two_corridors(), GOAL, planner_options=PAPER_PLANNER,
                          nav_options=NavigatorOptions())
    here = RobotState(2.5, 5.5, 0.0)
    nav.step(here, [], 0.0)
    for k in range(1, steps + 1):
        t = 0.1 * k
        nav.step(here, [Obstacle(1.5 + speed * t, 1.5, 0.2, speed, 0.0)], t)
    assert nav.movers is not None and not nav.movers.tracks.moving.any()  # not confirmed yet
    return len(nav.memory)


def test_a_return_confirmed_as_moving_is_not_remembered_meanwhile() -> None:
    assert remembered(0.5, 4) == 0


def test_a_standing_return_is_remembered() -> None:
    assert remembered(0.0, 4) == 1
