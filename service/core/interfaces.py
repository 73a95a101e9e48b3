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


class Controller(Protocol):
    """Follows a global path, one velocity command per control period."""

    def new_path(self, path: np.ndarray) -> None: ...

    def compute_command(self, state: RobotState, obstacles: Sequence[Obstacle]) -> Twist: ...
