"""STUB - replaced by the geometry helper."""
import numpy as np


def select_key_points(blocked: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points
