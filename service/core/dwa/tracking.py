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

import numpy as np

from .costmap import StaticClearance
from .kernels import advance_key_point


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

    def advance(self, position: np.ndarray, switching_radius: float, static: StaticClearance,
                obs: np.ndarray, radius: float) -> int:
        """Move the local goal forward for a robot at ``position``, the next key point in clear
        sight when a disc of ``radius`` slides to it past ``static`` and the circles of ``obs``
        (:func:`~.kernels.advance_key_point`); return the current index."""
        if self.on_last:
            return self.index
        anchor = self.anchor.copy()  # a new array when it moves: the old one may be held
        index = int(advance_key_point(self.path, self.index, anchor, float(position[0]),
                                      float(position[1]), switching_radius,
                                      *static.lookup_args, obs, radius))
        if index != self.index:
            self.index, self.anchor = index, anchor
        return self.index
