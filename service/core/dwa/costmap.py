"""Conservative obstacle distance of rollout points: static map plus sensed circles.

Static map: a lower bound of the true distance from a point to the nearest obstacle *square*
(the simulated robot's collision model). The occupancy is supersampled ``k`` times (``k`` the
smallest factor that brings the cells to at most ``lookup_resolution``; the obstacle squares
are the same union) and its :attr:`GridMap.clearance` is looked up at the nearest fine cell
centre ``c``, once per grid. The cell clearance is exact against faces and at most
``(sqrt(2) - 1) / 2`` fine cell optimistic next to a lone corner (see ``grid.py``), and the
true distance ``d`` is 1-Lipschitz, so

    d(p) >= clearance(c) - (sqrt(2) - 1) / 2 * fine_resolution - |p - c|,

which is at most ``2 |p - c| + (sqrt(2) - 1) / 2`` fine cells, i.e. ``(3 sqrt(2) - 1) / 2 =
1.62`` fine cells (4 cm at the default 0.025 m), pessimistic; about 0.9 fine cells on average.
The map boundary counts as an obstacle (as for the simulated robot): the field is also capped by
each cell centre's distance to the map edge, and points outside the map get clearance 0 (like
:meth:`GridMap.clearance_at`). Coarse maps (the paper's 1 m cells) need the
supersampling: the bound at their own cells would be up to 0.9 m pessimistic.

Sensed obstacles: the exact distance from the point to the circle, the circle moved to the
rollout time with its constant velocity.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..grid import GridMap
from ..types import Obstacle

CORNER_ERROR = (np.sqrt(2.0) - 1.0) / 2.0  # cells
MAX_LOOKUP_CELLS = 8_000_000


def supersampling(grid: GridMap, lookup_resolution: float) -> int:
    """Factor ``k >= 1`` of the fine lookup grid: ``resolution / k <= lookup_resolution`` when
    the fine grid stays within ``MAX_LOOKUP_CELLS`` cells (else the largest ``k`` that does)."""
    k = max(1, math.ceil(grid.resolution / lookup_resolution - 1e-9))
    limit = max(1, math.isqrt(MAX_LOOKUP_CELLS // (grid.height * grid.width)))
    return min(k, limit)


class StaticClearance:
    """Lower bound of the distance [m] to the static obstacles of ``grid``, built once."""

    def __init__(self, grid: GridMap, lookup_resolution: float | None = None) -> None:
        """``lookup_resolution`` [m]: supersample to cells of at most this size (``None``: the
        grid's own cells)."""
        self.grid = grid
        k = 1 if lookup_resolution is None else supersampling(grid, lookup_resolution)
        fine = grid
        if k > 1:
            occupied = np.repeat(np.repeat(grid.occupied, k, axis=0), k, axis=1)
            fine = GridMap(occupied.astype(np.int8) * 100, grid.resolution / k, grid.origin)
        self.resolution = res = fine.resolution
        h, w = fine.shape
        to_edge = np.minimum.outer(np.minimum(np.arange(h), np.arange(h)[::-1]),
                                   np.minimum(np.arange(w), np.arange(w)[::-1])) + 0.5
        padded = np.zeros((h + 2, w + 2))
        padded[1:-1, 1:-1] = np.maximum(
            np.minimum(fine.clearance, to_edge * res) - CORNER_ERROR * res, 0.0)
        padded[1:-1, 1:-1][fine.occupied] = 0.0
        self._values = padded.ravel()
        self._stride = fine.width + 2
        self._height = fine.height
        self._origin = np.array(grid.origin[:2])

    def at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Lower bound [m] at world points ``x``, ``y`` (any equal shapes)."""
        res = self.resolution
        gx = (x - self._origin[0]) / res - 0.5
        gy = (y - self._origin[1]) / res - 0.5
        ix = np.clip(np.rint(gx), -1, self._stride - 2)
        iy = np.clip(np.rint(gy), -1, self._height)
        flat = (iy.astype(np.intp) + 1) * self._stride + (ix.astype(np.intp) + 1)
        gx -= ix
        gy -= iy
        gx *= gx
        gy *= gy
        gx += gy
        offset = np.sqrt(gx, out=gx)
        offset *= res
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


def obstacle_clearance(obs: np.ndarray, x: np.ndarray, y: np.ndarray, t: np.ndarray,
                       reach: np.ndarray | None = None, x0: float = 0.0,
                       y0: float = 0.0) -> np.ndarray:
    """Distance [m] from points ``x, y`` ``(n, T)`` at times ``t`` ``(T,)`` to the nearest
    (moving) circle of ``obs`` ``(m, 5)``; ``inf`` without obstacles.

    With ``reach`` ``(T,)`` [m], an obstacle is only measured at the times when it is within
    ``reach[k]`` of ``(x0, y0)`` (the caller knows nothing nearer matters); elsewhere the result
    is a distance to another obstacle or ``inf``."""
    best = np.full(x.shape, np.inf)
    dx, dy = np.empty_like(x), np.empty_like(x)
    for ox, oy, r, vx, vy in obs:
        cx, cy = ox + vx * t, oy + vy * t
        if reach is None:
            k0, k1 = 0, t.size
        else:
            near = np.flatnonzero(np.hypot(cx - x0, cy - y0) - r <= reach)
            if near.size == 0:
                continue
            k0, k1 = int(near[0]), int(near[-1]) + 1
        ax, ay = dx[:, k0:k1], dy[:, k0:k1]
        np.subtract(x[:, k0:k1], cx[k0:k1], out=ax)
        np.subtract(y[:, k0:k1], cy[k0:k1], out=ay)
        ax *= ax
        ay *= ay
        ax += ay
        np.sqrt(ax, out=ax)
        ax -= r
        np.minimum(best[:, k0:k1], ax, out=best[:, k0:k1])
    return best


def segment_is_clear(static: StaticClearance, obs: np.ndarray, a: np.ndarray, b: np.ndarray,
                     radius: float) -> bool:
    """Whether a disc of ``radius`` [m] can slide from ``a`` to ``b`` (world ``(2,)``) keeping
    clear of the static obstacles (points every half cell, the half spacing subtracted) and of
    the sensed circles at their current positions (exact segment-circle distance)."""
    length = float(np.hypot(*(b - a)))
    n = max(2, int(np.ceil(length / (0.5 * static.resolution))) + 1)
    s = np.linspace(0.0, 1.0, n)
    px, py = a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])
    spacing = length / (n - 1)
    if np.any(static.at(px, py) - 0.5 * spacing < radius):
        return False
    gap = point_segment_distance(obs[:, :2], a, b - a) - obs[:, 2]
    return bool(np.all(gap >= radius))
