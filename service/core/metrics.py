"""Geometry of a world polyline: length, turns, turning angle and exact minimum clearance.

* ``turns``: interior vertices where the heading changes by more than 1e-9 rad (zero-length
  segments carry no heading and are skipped); ``turning_angle``: sum of the absolute heading
  changes [rad].
* ``min_clearance`` [m]: exact Euclidean distance from the polyline to the nearest occupied cell
  square (``GridMap.occupied``, squares of side ``resolution``; 0 when it touches one, ``inf``
  when the map has no obstacle). Space outside the map is not an obstacle here.

Exact but pruned with the EDT (``GridMap.centre_distance``, D): the polyline is cut into pieces
no longer than one cell; a piece within rho of the centre c of its nearest cell has every point
at least ``D(c) - rho - sqrt(2)/2`` and at most ``rho + max(D(c) - 1/2, 0)`` (cell units) from an
obstacle square. Pieces are visited by increasing lower bound until it exceeds the best distance
found; for each, only obstacle cells whose centre lies in the annulus ``D(c) <= |o - c| <= best +
rho + sqrt(2)/2`` can matter, and their segment-to-square distances are computed exactly.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .grid import GridMap
from .lineofsight import as_points, frozen, segment_touches_cell
from .result import PathStats

_HEADING_TOL = 1e-9  # [rad]
_HALF_DIAG = math.sqrt(0.5)


@njit(cache=True, inline="always")
def _point_segment(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    dx = bx - ax
    dy = by - ay
    den = dx * dx + dy * dy
    t = 0.0
    if den > 0.0:
        t = min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy) / den))
    return np.hypot(px - ax - t * dx, py - ay - t * dy)


@njit(cache=True, inline="always")
def _point_cell(px: float, py: float, cx: float, cy: float) -> float:
    ex = max(abs(px - cx) - 0.5, 0.0)
    ey = max(abs(py - cy) - 0.5, 0.0)
    return np.hypot(ex, ey)


@njit(cache=True)
def segment_cell_distance(ax: float, ay: float, bx: float, by: float,
                          cx: float, cy: float) -> float:
    """Euclidean distance (cell units) from segment a-b to the square of the cell centred at c."""
    if segment_touches_cell(ax, ay, bx, by, cx, cy):
        return 0.0
    d = min(_point_cell(ax, ay, cx, cy), _point_cell(bx, by, cx, cy))
    for qx in (cx - 0.5, cx + 0.5):
        for qy in (cy - 0.5, cy + 0.5):
            d = min(d, _point_segment(qx, qy, ax, ay, bx, by))
    return d


@njit(cache=True)
def _piece_distance(occ: np.ndarray, d2: float, ax: float, ay: float, bx: float, by: float,
                    cx: int, cy: int, r_out: float) -> float:
    """Min distance from the piece to obstacle cells with centre in the annulus around c."""
    h, w = occ.shape
    best = np.inf
    reach = int(np.floor(r_out)) + 1
    for dy in range(-reach, reach + 1):
        y = cy + dy
        if y < 0 or y >= h:
            continue
        rem = r_out * r_out - dy * dy
        if rem < 0.0:
            continue
        x_out = int(np.floor(np.sqrt(rem))) + 1
        inner = d2 - dy * dy
        x_in = max(int(np.ceil(np.sqrt(inner))) - 1, 0) if inner > 0.0 else 0
        for dx in range(x_in, x_out + 1):
            for x in (cx - dx, cx + dx):
                if 0 <= x < w and occ[y, x]:
                    best = min(best, segment_cell_distance(ax, ay, bx, by, float(x), float(y)))
            if best == 0.0:
                return 0.0
    return best


@njit(cache=True)
def min_clearance_cells(occ: np.ndarray, dist: np.ndarray, res: float, pts: np.ndarray) -> float:
    """Exact distance (cell units) from the grid-coordinate polyline ``pts`` to the nearest
    occupied square; ``dist`` is the centre EDT [m], ``res`` [m/cell]. See the module docstring."""
    h, w = occ.shape
    n = pts.shape[0]
    counts = np.ones(max(n - 1, 1), dtype=np.int64)
    for i in range(n - 1):
        seg = np.hypot(pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1])
        counts[i] = max(1, int(np.ceil(seg)))
    total = counts.sum()
    piece = np.empty((total, 4))
    k = 0
    for i in range(max(n - 1, 1)):
        j = min(i + 1, n - 1)
        ex = pts[j, 0] - pts[i, 0]
        ey = pts[j, 1] - pts[i, 1]
        for s in range(counts[i]):
            t0 = s / counts[i]
            piece[k, 0] = pts[i, 0] + t0 * ex
            piece[k, 1] = pts[i, 1] + t0 * ey
            if k > 0 and s > 0:  # pieces of one segment share their cut points exactly
                piece[k - 1, 2] = piece[k, 0]
                piece[k - 1, 3] = piece[k, 1]
            k += 1
        piece[k - 1, 2] = pts[j, 0]
        piece[k - 1, 3] = pts[j, 1]
    cell = np.empty((total, 2), dtype=np.int64)
    rho = np.empty(total)
    lower = np.empty(total)
    bound = np.inf
    for k in range(total):
        mx = 0.5 * (piece[k, 0] + piece[k, 2])
        my = 0.5 * (piece[k, 1] + piece[k, 3])
        cx = min(max(int(np.floor(mx + 0.5)), 0), w - 1)
        cy = min(max(int(np.floor(my + 0.5)), 0), h - 1)
        half = 0.5 * np.hypot(piece[k, 2] - piece[k, 0], piece[k, 3] - piece[k, 1])
        cell[k, 0] = cx
        cell[k, 1] = cy
        rho[k] = np.hypot(mx - cx, my - cy) + half
        dc = dist[cy, cx] / res
        lower[k] = max(dc - rho[k] - _HALF_DIAG, 0.0)
        bound = min(bound, rho[k] + max(dc - 0.5, 0.0))
    best = np.inf
    for k in np.argsort(lower):
        if lower[k] > bound or lower[k] >= best:
            break
        dc = dist[cell[k, 1], cell[k, 0]] / res
        d2 = np.floor(dc * dc + 0.5)  # the EDT is the square root of an integer
        r_out = bound + rho[k] + _HALF_DIAG + 1e-9
        d = _piece_distance(occ, d2, piece[k, 0], piece[k, 1], piece[k, 2], piece[k, 3],
                            cell[k, 0], cell[k, 1], r_out)
        if d < best:
            best = d
            bound = min(bound, d)
            if best == 0.0:
                break
    return best


def _headings_changes(points: np.ndarray) -> np.ndarray:
    seg = np.diff(points, axis=0)
    seg = seg[np.hypot(seg[:, 0], seg[:, 1]) > 0.0]
    if len(seg) < 2:
        return np.zeros(0)
    u, v = seg[:-1], seg[1:]
    cross = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    dot = (u * v).sum(axis=1)
    return np.abs(np.arctan2(cross, dot))


def path_stats(grid: GridMap, points: np.ndarray) -> PathStats:
    """:class:`PathStats` of the world polyline ``points`` ``(N, 2)`` [m] on ``grid``."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        raise ValueError("path_stats needs at least one point")
    length = float(np.hypot(*np.diff(pts, axis=0).T).sum()) if len(pts) > 1 else 0.0
    changes = _headings_changes(pts)
    if not grid.occupied.any():
        clearance = math.inf
    else:
        cells = min_clearance_cells(frozen(grid.occupied, np.bool_),
                                    frozen(grid.centre_distance, np.float64), grid.resolution,
                                    as_points(grid.world_to_grid(pts)))
        clearance = float(cells) * grid.resolution
    return PathStats(length=length, turns=int((changes > _HEADING_TOL).sum()),
                     turning_angle=float(changes[changes > _HEADING_TOL].sum()),
                     min_clearance=clearance)


def warmup() -> None:
    """Compile (or load from cache) the kernels on a tiny input."""
    data = np.zeros((3, 3), dtype=np.int8)
    data[1, 1] = 100
    path_stats(GridMap(data), np.array([[0.5, 0.5], [2.5, 0.5], [2.5, 2.5]]))
