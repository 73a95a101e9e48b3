"""STUB - replaced by the geometry helper."""
import numpy as np


def floyd_shorten(blocked: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points
