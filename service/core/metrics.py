"""STUB - replaced by the geometry helper."""
import numpy as np

from .result import PathStats


def path_stats(grid, points: np.ndarray) -> PathStats:
    d = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()) if len(points) > 1 else 0.0
    return PathStats(d, 0, 0.0, 0.0)
