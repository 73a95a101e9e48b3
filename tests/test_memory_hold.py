"""The re-plans' hold of remembered returns (:mod:`service.core.nav.memory`): a return a ray
passes is forgotten, and re-plans still plan round it for ``hold`` seconds only when it is
known to stand (a static track's); a return without a track may be a mover that walked off."""

from __future__ import annotations

import numpy as np

from service.core import GridMap, Obstacle, RobotState
from service.core.nav.memory import ObstacleMemory


def test_only_returns_of_a_track_are_held_for_the_replans():
    grid = GridMap(np.zeros((60, 60), np.int8), 0.1)
    memory = ObstacleMemory(grid, grid, None, 0.0, hold=30.0)
    memory.remember(np.array([(3.0, 1.0), (3.0, 2.0)]), np.array([0.05, 0.05]), 0.0,
                    np.array([5, -1]))  # a static track's return; one without a track
    robot = RobotState(1.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    beyond = [Obstacle(5.0, 1.0, 0.05), Obstacle(5.0, 3.0, 0.05)]  # rays through both
    memory.unknown(robot, beyond, 1.0)
    assert len(memory) == 0  # both seen through: the controller no longer sees them
    _, plan = memory.discs(robot, 2.0, 0.2, held=True)
    assert np.allclose(plan[:, :2], [(3.0, 1.0)], atol=0.01)  # the static one is still held
    _, plan = memory.discs(robot, 40.0, 0.2, held=True)
    assert len(plan) == 0  # for hold seconds
