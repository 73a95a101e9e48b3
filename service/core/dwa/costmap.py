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
:meth:`GridMap.clearance_at`). Coarse maps (the paper's 1 m cells) need the supersampling:
the bound at their own cells would be up to 1.6 m pessimistic.

Sensed obstacles: the exact distance from the point to the circle, the circle moved to the
rollout time with its constant velocity.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import numpy as np
from numba import njit

from ..grid import GridMap
from ..types import Obstacle
from .kernels import (
    grid_clearance,
    lookup,
    lower_to_circles,
)

CORNER_ERROR = (np.sqrt(2.0) - 1.0) / 2.0  # cells
PESSIMISM = (3.0 * np.sqrt(2.0) - 1.0) / 2.0  # cells: how far below the true distance a bound is
MAX_LOOKUP_CELLS = 8_000_000
BLOCK = 8  # fine cells: the side of a block of :attr:`StaticClearance.blocks`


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
        self.lookup_resolution = lookup_resolution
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
        self._blocks = block_minima(padded, BLOCK)
        self._stride = fine.width + 2
        self._height = fine.height
        self._origin = (float(grid.origin[0]), float(grid.origin[1]))
        self._occupied = np.ascontiguousarray(grid.occupied)
        self._circles = np.zeros((0, 3))

    def with_circles(self, circles: np.ndarray, reach: float) -> StaticClearance:
        """This lookup with the ``circles`` ``(k, 3)`` (``x, y, radius`` [m]) as obstacles too:
        each fine cell's value becomes the smaller of its own and its exact distance to the
        circles, written only within ``reach`` [m] of a circle (farther away it keeps its own,
        so the result is exact up to ``reach`` and at least ``reach`` beyond: enough for a
        controller that looks no farther, e.g. ``robot_radius + safety_margin +
        clearance_cap``). The grid stays this one's; the cost is ``k`` windows of ``(2 (radius +
        reach) / fine cell)^2`` cells instead of a distance transform of the whole map (a
        navigation's remembered returns on a map shared by many robots)."""
        out = copy.copy(self)
        values = self._values.copy()
        lower_to_circles(values.reshape(-1, self._stride), *self._origin, self.resolution,
                         np.ascontiguousarray(circles, dtype=float).reshape(-1, 3), float(reach))
        out._values = values
        out._blocks = block_minima(values.reshape(-1, self._stride), BLOCK)
        out._circles = np.vstack([self._circles, np.asarray(circles, dtype=float).reshape(-1, 3)])
        return out

    @property
    def pessimism(self) -> float:
        """How far [m] below the true distance the bound may lie (``PESSIMISM`` fine cells)."""
        return float(PESSIMISM * self.resolution)

    def at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Lower bound [m] at world points ``x``, ``y`` (any equal shapes)."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        out = np.empty(x.shape)
        lookup(self._values, self._stride, self._height, self._origin[0], self._origin[1],
               self.resolution, x.ravel(), y.ravel(), out.reshape(-1))
        return out

    @property
    def lookup_args(self) -> tuple[np.ndarray, int, int, float, float, float]:
        """The lookup as the kernels take it (:func:`~.kernels.lookup`): the flat padded
        values, the padded row stride, the rows without the padding, the origin, the fine
        resolution."""
        return (self._values, self._stride, self._height, self._origin[0], self._origin[1],
                self.resolution)

    @property
    def blocks(self) -> np.ndarray:
        """The smallest value of the padded lookup in each block of ``BLOCK x BLOCK`` cells
        (row ``r // BLOCK``, column ``c // BLOCK`` of padded cell ``(r, c)``): a bound of every
        point whose nearest cell centre lies in the blocks of a box, read in a few values
        (:func:`~.step.rollout_static`'s skipped lookups)."""
        return self._blocks

    def exact_at(self, x: np.ndarray, y: np.ndarray, reach: float) -> np.ndarray:
        """The exact distance [m] from world points ``x``, ``y`` (1-D) to the obstacle
        squares of the grid, the map boundary and the circles of :meth:`with_circles`,
        capped at ``reach`` [m]: at least :meth:`at` there, for the few points where the
        bound's pessimism decides (a robot parked beside a wall, :mod:`.controller`). Scans
        the grid's cells within ``reach`` of each point."""
        x, y = np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(y, dtype=float)
        out = np.empty(x.shape)
        exact_distance(self._occupied, *self._origin, self.grid.resolution, x, y, float(reach),
                       out)
        if len(self._circles):
            c = self._circles
            gap = np.hypot(x[:, None] - c[None, :, 0], y[:, None] - c[None, :, 1]) - c[None, :, 2]
            out = np.minimum(out, np.maximum(gap.min(axis=1), 0.0))
        return out

@njit(cache=True)
def exact_distance(occupied: np.ndarray, ox: float, oy: float, res: float, x: np.ndarray,
                   y: np.ndarray, reach: float, out: np.ndarray) -> None:
    """The loop of :meth:`StaticClearance.exact_at`: ``out[i]``, the distance from ``(x[i],
    y[i])`` to the nearest occupied square of ``occupied`` (cells of ``res`` [m] from the origin
    ``ox, oy``) or the grid's edge, at most ``reach``; 0 inside a square or off the grid."""
    h, w = occupied.shape
    k = int(math.ceil(reach / res)) + 1
    for i in range(x.size):
        px, py = (x[i] - ox) / res, (y[i] - oy) / res  # in cells
        if not (0.0 <= px < w and 0.0 <= py < h):
            out[i] = 0.0
            continue
        best = min(reach / res, px, py, w - px, h - py)
        cx, cy = int(px), int(py)
        for r in range(max(cy - k, 0), min(cy + k + 1, h)):
            dy = max(r - py, 0.0, py - r - 1.0)
            if dy >= best:
                continue
            for c in range(max(cx - k, 0), min(cx + k + 1, w)):
                if occupied[r, c]:
                    dx = max(c - px, 0.0, px - c - 1.0)
                    d = math.sqrt(dx * dx + dy * dy)
                    if d < best:
                        best = d
        out[i] = best * res


@njit(cache=True)
def block_minima(padded: np.ndarray, block: int) -> np.ndarray:
    """The minimum of ``padded`` ``(h, w)`` over each ``block x block`` square (the last ones
    cut at the edges): ``(ceil(h / block), ceil(w / block))``."""
    h, w = padded.shape
    out = np.full(((h + block - 1) // block, (w + block - 1) // block), np.inf)
    for r in range(h):
        br = r // block
        for c in range(w):
            bc = c // block
            if padded[r, c] < out[br, bc]:
                out[br, bc] = padded[r, c]
    return out


class PointClearance:
    """:meth:`GridMap.clearance_at` of ``grid`` as a callable with the same values, one numba
    loop per call (:func:`~.kernels.grid_clearance`): for callers that ask a few dozen points at
    a time, thousands of times, such as the traffic rule."""

    def __init__(self, grid: GridMap) -> None:
        self.grid = grid
        self._clearance = np.ascontiguousarray(grid.clearance)
        self._occupied = np.ascontiguousarray(grid.occupied)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        out = np.empty(len(p))
        g = self.grid
        grid_clearance(self._clearance, self._occupied, g.origin[0], g.origin[1],
                       g.resolution, np.ascontiguousarray(p[:, 0]),
                       np.ascontiguousarray(p[:, 1]), out)
        return out


def obstacle_array(obstacles: Sequence[Obstacle]) -> np.ndarray:
    """``(m, 5)`` array ``x, y, radius, vx, vy`` of the finite obstacles (radius clipped >= 0)."""
    if len(obstacles) == 0:
        return np.empty((0, 5))
    rows = getattr(obstacles, "array", None)  # a sequence over an array (nav.memory.Returns)
    arr = np.array(rows if rows is not None else [(o.x, o.y, o.radius, o.vx, o.vy)
                                                  for o in obstacles], dtype=float)
    return np.asarray(finite_circles(arr.reshape(-1, 5)))


@njit(cache=True)
def finite_circles(arr: np.ndarray) -> np.ndarray:
    """The rows of ``arr`` ``(m, 5)`` whose values are all finite (``arr`` itself when every
    one is), their radius (column 2) clipped at 0 in place: :func:`obstacle_array`'s numpy
    passes in one call."""
    keep = np.empty(arr.shape[0], dtype=np.bool_)
    for i in range(arr.shape[0]):
        keep[i] = True
        for j in range(5):
            keep[i] = keep[i] and math.isfinite(arr[i, j])
    out = arr if keep.all() else arr[keep]
    for i in range(out.shape[0]):
        out[i, 2] = max(out[i, 2], 0.0)
    return out

