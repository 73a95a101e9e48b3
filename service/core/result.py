"""The one result type every global planner returns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PathStats:
    """Geometry of one polyline: ``length`` [m], number of ``turns`` (vertices where the heading
    changes), ``turning_angle`` [rad] (sum of absolute heading changes) and ``min_clearance`` [m]
    (exact distance from the polyline to the nearest obstacle cell square)."""

    length: float
    turns: int
    turning_angle: float
    min_clearance: float


@dataclass(frozen=True)
class PlanResult:
    """Outcome of a successful plan.

    ``cells``: ``(N, 2)`` int cell indices ``(cx, cy)`` of the raw search path, start to goal.
    ``path``, ``key_points``, ``smoothed``: ``(N, 2)`` world points [m] (cell centres) of the raw
    path, the key points (paper 2.3) and the Floyd-shortened key points (paper 2.5).
    ``expanded``: nodes expanded by the search; ``fallback``: the pruned search had to re-open
    pruned directions; times in seconds.
    """

    planner: str
    cells: np.ndarray
    path: np.ndarray
    key_points: np.ndarray
    smoothed: np.ndarray
    path_stats: PathStats
    key_points_stats: PathStats
    smoothed_stats: PathStats
    expanded: int
    fallback: bool
    search_time: float
    postprocess_time: float

    @property
    def raw_length(self) -> float:
        """Length of the raw search path [m]."""
        return self.path_stats.length

    @property
    def length(self) -> float:
        """Deprecated alias of :attr:`raw_length` [m] (removed in 0.2): read ``raw_length``, or
        ``smoothed_length`` for the path to follow."""
        return self.raw_length

    @property
    def smoothed_length(self) -> float:
        """Length of the smoothed path, the one to follow [m]."""
        return self.smoothed_stats.length

    @property
    def planning_time(self) -> float:
        """Search plus post-processing [s]."""
        return self.search_time + self.postprocess_time

    @property
    def min_clearance(self) -> float:
        """Minimum clearance of the smoothed path [m]."""
        return self.smoothed_stats.min_clearance
