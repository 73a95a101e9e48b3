"""Conservative obstacle distance of rollout points: static map plus sensed circles.

Static map: a lower bound of the true distance from a point to the nearest obstacle *square*
(the simulated robot's collision model), from :attr:`GridMap.clearance` looked up at the nearest
cell centre ``c`` once per grid. The cell clearance is exact against faces and at most
``(sqrt(2) - 1) / 2 * resolution`` optimistic next to a lone corner (see ``grid.py``), and the
true distance is 1-Lipschitz, so

    d(p) >= clearance(c) - (sqrt(2) - 1) / 2 * resolution - |p - c|.

Points outside the map get clearance 0 (like :meth:`GridMap.clearance_at`).

Sensed obstacles: the exact distance from the point to the circle, the circle moved to the
rollout time with its constant velocity.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..grid import GridMap
from ..types import Obstacle

CORNER_ERROR = (np.sqrt(2.0) - 1.0) / 2.0  # cells


class StaticClearance:
    """Lower bound of the distance [m] to the static obstacles, built once per grid."""

    def __init__(self, grid: GridMap) -> None:
        self.grid = grid
        res = grid.resolution
        padded = np.zeros((grid.height + 2, grid.width + 2))
        # ``inf`` (no obstacle at all) stays inf; every bound is reduced by the corner error.
        padded[1:-1, 1:-1] = np.maximum(grid.clearance - CORNER_ERROR * res, 0.0)
        padded[1:-1, 1:-1][grid.occupied] = 0.0
        self._values = padded.ravel()
        self._stride = grid.width + 2
        self._origin = np.array(grid.origin[:2])
        self._res = res

    def at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Lower bound [m] at world points ``x``, ``y`` (any equal shapes)."""
        res = self._res
        gx = (x - self._origin[0]) / res - 0.5
        gy = (y - self._origin[1]) / res - 0.5
        ix = np.clip(np.rint(gx), -1, self._stride - 2)
        iy = np.clip(np.rint(gy), -1, self.grid.height)
        offset = np.hypot(gx - ix, gy - iy) * res
        flat = (iy.astype(np.intp) + 1) * self._stride + (ix.astype(np.intp) + 1)
        return self._values[flat] - offset


def obstacle_array(obstacles: Sequence[Obstacle]) -> np.ndarray:
    """``(m, 5)`` array ``x, y, radius, vx, vy`` of the finite obstacles (radius clipped >= 0)."""
    arr = np.array([(o.x, o.y, o.radius, o.vx, o.vy) for o in obstacles], dtype=float)
    arr = arr.reshape(-1, 5)
    arr = arr[np.isfinite(arr).all(axis=1)]
    arr[:, 2] = np.maximum(arr[:, 2], 0.0)
    return arr


def point_segment_distance(p: np.ndarray, a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` ``(m, 2)`` to segments ``a -> a + d`` (broadcast ``(m, 2)`` or
    ``(2,)``)."""
    rel = p - a
    dd = np.sum(d * d, axis=-1)
    s = np.clip(np.sum(rel * d, axis=-1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return np.hypot(*np.moveaxis(rel - s[..., None] * d, -1, 0))


def relevant_obstacles(obs: np.ndarray, x0: float, y0: float, reach: float,
                       horizon: float) -> np.ndarray:
    """Obstacles that can come within ``reach`` [m] of ``(x0, y0)`` within ``horizon`` [s]:
    the distance from the robot to the segment the obstacle sweeps, less its radius."""
    gap = point_segment_distance(np.array([x0, y0]), obs[:, :2], obs[:, 3:5] * horizon)
    return obs[gap - obs[:, 2] <= reach]


def obstacle_clearance(obs: np.ndarray, x: np.ndarray, y: np.ndarray,
                       t: np.ndarray) -> np.ndarray:
    """Distance [m] from points ``x, y`` ``(n, T)`` at times ``t`` ``(T,)`` to the nearest
    (moving) circle of ``obs`` ``(m, 5)``; ``inf`` without obstacles."""
    best = np.full(x.shape, np.inf)
    for ox, oy, r, vx, vy in obs:
        d = np.hypot(x - (ox + vx * t), y - (oy + vy * t)) - r
        np.minimum(best, d, out=best)
    return best


def segment_is_clear(static: StaticClearance, obs: np.ndarray, a: np.ndarray, b: np.ndarray,
                     radius: float) -> bool:
    """Whether a disc of ``radius`` [m] can slide from ``a`` to ``b`` (world ``(2,)``) keeping
    clear of the static obstacles (points every half cell, the half spacing subtracted) and of
    the sensed circles at their current positions (exact segment-circle distance)."""
    length = float(np.hypot(*(b - a)))
    n = max(2, int(np.ceil(length / (0.5 * static.grid.resolution))) + 1)
    s = np.linspace(0.0, 1.0, n)
    px, py = a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])
    spacing = length / (n - 1)
    if np.any(static.at(px, py) - 0.5 * spacing < radius):
        return False
    gap = point_segment_distance(obs[:, :2], a, b - a) - obs[:, 2]
    return bool(np.all(gap >= radius))
