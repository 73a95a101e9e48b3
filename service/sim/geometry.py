"""Exact distances between points and the true obstacles of a simulated world.

The world is a :class:`~service.core.grid.GridMap` whose obstacle cells are solid squares, the map
outside its bounds (treated as a wall), and circular obstacles, possibly moving with a constant
velocity. These are the sim's ground truth, so unlike the planner's distance fields they are exact.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from service.core import GridMap, Obstacle


def obstacle_arrays(obstacles: Sequence[Obstacle]) -> np.ndarray:
    """``(M, 5)`` array ``x, y, radius, vx, vy`` of ``obstacles``."""
    return np.array([(o.x, o.y, o.radius, o.vx, o.vy) for o in obstacles],
                    dtype=float).reshape(-1, 5)


def obstacles_at(obstacles: np.ndarray, t: float) -> np.ndarray:
    """``(M, 3)`` centres and radii ``x, y, radius`` at time ``t`` [s] of an ``obstacle_arrays``."""
    return np.column_stack([obstacles[:, 0] + obstacles[:, 3] * t,
                            obstacles[:, 1] + obstacles[:, 4] * t, obstacles[:, 2]])


def square_distance(grid: GridMap, points: np.ndarray,
                    reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact distance [m] from each world point ``(N, 2)`` to the nearest occupied cell square or
    the map boundary, capped at ``reach`` [m]; 0 inside an obstacle, negative outside the map.

    Returns ``(distance, nearest)``: ``nearest`` ``(N, 2)`` is the closest obstacle point (the
    point itself when no obstacle lies within ``reach``).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    res = grid.resolution
    x0, y0 = grid.origin[0], grid.origin[1]
    x1, y1 = x0 + grid.width * res, y0 + grid.height * res
    dist = np.full(len(p), float(reach))
    nearest = p.copy()
    if len(p) == 0:
        return dist, nearest
    # Map boundary: distance to the nearest edge from inside, negative outside.
    edge = np.column_stack([p[:, 0] - x0, x1 - p[:, 0], p[:, 1] - y0, y1 - p[:, 1]])
    side = np.argmin(edge, axis=1)
    edge_d = edge[np.arange(len(p)), side]
    use = edge_d < dist
    dist[use] = edge_d[use]
    nearest[use & (side == 0), 0] = x0
    nearest[use & (side == 1), 0] = x1
    nearest[use & (side == 2), 1] = y0
    nearest[use & (side == 3), 1] = y1
    # Occupied squares within the bounding box of the points grown by ``reach``.
    lo = np.floor((p.min(axis=0) - reach - (x0, y0)) / res)
    hi = np.floor((p.max(axis=0) + reach - (x0, y0)) / res)
    c0x, c0y = max(int(lo[0]), 0), max(int(lo[1]), 0)
    c1x, c1y = min(int(hi[0]), grid.width - 1), min(int(hi[1]), grid.height - 1)
    if c0x > c1x or c0y > c1y:
        return dist, nearest
    cy, cx = np.nonzero(grid.occupied[c0y:c1y + 1, c0x:c1x + 1])
    if cx.size == 0:
        return dist, nearest
    lo_x = x0 + (cx + c0x) * res
    lo_y = y0 + (cy + c0y) * res
    nx = np.clip(p[:, :1], lo_x, lo_x + res)
    ny = np.clip(p[:, 1:], lo_y, lo_y + res)
    d = np.hypot(nx - p[:, :1], ny - p[:, 1:])
    best = np.argmin(d, axis=1)
    rows = np.arange(len(p))
    sq_d = d[rows, best]
    use = sq_d < dist
    dist[use] = sq_d[use]
    nearest[use, 0] = nx[rows, best][use]
    nearest[use, 1] = ny[rows, best][use]
    return dist, nearest


def circle_distance(points: np.ndarray, obstacles: np.ndarray,
                    times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance [m] from each point ``(N, 2)`` at its time ``(N,)`` [s] to the nearest surface of
    the moving circles ``obstacles`` (an ``obstacle_arrays``; negative inside, ``inf`` when there
    is none) and the index of that circle (``-1`` when none)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(obstacles) == 0:
        return np.full(len(p), np.inf), np.full(len(p), -1)
    t = np.asarray(times, dtype=float).reshape(-1, 1)
    cx = obstacles[:, 0] + obstacles[:, 3] * t
    cy = obstacles[:, 1] + obstacles[:, 4] * t
    d = np.hypot(p[:, :1] - cx, p[:, 1:] - cy) - obstacles[:, 2]
    best = np.argmin(d, axis=1)
    return d[np.arange(len(p)), best], best
