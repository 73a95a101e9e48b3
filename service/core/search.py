"""STUB - replaced by the search helper."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cancel import CancelToken


@dataclass(frozen=True)
class SearchOutcome:
    cells: np.ndarray
    expanded: int
    fallback: bool


def astar_grid(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int], *,
               directions: int = 8, heuristic_factor: float = 0.0, fallback: bool = True,
               cancel: CancelToken | None = None) -> SearchOutcome:
    raise NotImplementedError
