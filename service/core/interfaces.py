"""The small role interfaces of the core, after Nav2's ``nav2_core``."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from .cancel import CancelToken
from .grid import GridMap
from .result import PlanResult
from .types import Obstacle, RobotState, Twist


class GlobalPlanner(Protocol):
    """Plans from a world start ``(x, y)`` [m] to a world goal on a grid."""

    name: str

    def plan(self, grid: GridMap, start: tuple[float, float], goal: tuple[float, float],
             cancel: CancelToken | None = None) -> PlanResult: ...


class Smoother(Protocol):
    """Shortens or smooths a polyline in grid coordinates without leaving free cells."""

    def smooth(self, blocked: np.ndarray, points: np.ndarray) -> np.ndarray: ...


class Diagnostics(Protocol):
    """What a controller reports of its latest command."""

    @property
    def n_admissible(self) -> int:
        """How many sampled commands were admissible (0: none; the robot is blocked)."""
        ...


class Controller(Protocol):
    """Follows a global path, one velocity command per control period
    (:class:`~service.core.dwa.DWAController` is the one the navigator makes)."""

    @property
    def current_index(self) -> int:
        """Index of the local goal in the path (the key point being driven to)."""
        ...

    @property
    def last(self) -> Diagnostics | None:
        """The latest command's diagnostics (``None`` before the first, or none kept)."""
        ...

    def new_path(self, path: np.ndarray) -> None:
        """Follow ``path`` ``(N, 2)`` [m] from its first point."""

    def set_grid(self, grid: GridMap) -> None:
        """See ``grid`` from now on (a re-planning map with the remembered returns)."""

    def compute_command(self, state: RobotState, obstacles: Sequence[Obstacle]) -> Twist:
        """The command for ``state`` among ``obstacles`` (sensed returns, other robots)."""
