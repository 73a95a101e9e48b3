"""Key-point tracking: which key point of the global path is DWA's local goal now (paper 4).

The current key point stays the local goal until the robot is within ``switching_radius`` of it
or the *next* key point is in clear sight (a disc of ``robot_radius + safety_margin`` slides to
it along a straight line past the map and the sensed obstacles); then the next one takes over,
repeatedly. The last key point is the goal and is never passed. The tracked segment, used by
the path-alignment critic, runs from an anchor to the current key point: the previous key point
after a switch by radius, the robot's position after a switch by clear sight (so that the
critic pulls towards the line the robot can actually follow).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


class KeyPointTracker:
    """Follows ``path`` ``(N, 2)`` world key points, start..goal."""

    def __init__(self, path: np.ndarray) -> None:
        self.path = path
        self.index = 0
        self.anchor = path[0].copy()

    @property
    def goal(self) -> np.ndarray:
        return np.asarray(self.path[self.index])

    @property
    def on_last(self) -> bool:
        return self.index == len(self.path) - 1

    def advance(self, position: np.ndarray, switching_radius: float,
                in_sight: Callable[[np.ndarray, np.ndarray], bool]) -> int:
        """Move the local goal forward for a robot at ``position``; return the current index."""
        while not self.on_last:
            if np.hypot(*(self.goal - position)) <= switching_radius:
                self.anchor = self.goal.copy()
            elif in_sight(position, self.path[self.index + 1]):
                self.anchor = position.copy()
            else:
                break
            self.index += 1
        return self.index
