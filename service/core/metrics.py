"""Geometry of a world polyline: length, turns, turning angle and exact minimum clearance.

* ``turns``: interior vertices where the heading changes by more than 1e-9 rad (zero-length
  segments carry no heading and are skipped); ``turning_angle``: sum of the absolute heading
  changes [rad].
* ``min_clearance`` [m]: exact Euclidean distance from the polyline to the nearest occupied cell
  square (``GridMap.occupied``, squares of side ``resolution``; 0 when it touches one, ``inf``
  when the map has no obstacle). Space outside the map is not an obstacle here.

Exact, and pruned with the EDT D (``GridMap.centre_distance``, in cells): the polyline, its
straight runs merged, is cut into pieces no longer than ``max(1, D/4)`` cells (D where the piece
starts). A piece within rho of the centre c of its nearest cell has every point at least
``D(c) - rho - sqrt(2)/2`` and at most ``rho + max(D(c) - 1/2, 0)`` from an obstacle square.
Pieces are visited by increasing lower bound until it reaches the best distance found. Each visit
is a branch-and-bound over cell blocks: a block is skipped when its box is farther from the piece
than the cutoff, or when the EDT at its centre cell exceeds the block's radius (then it holds no
obstacle); small blocks are scanned and every obstacle square's distance is computed exactly (0
if the piece touches it).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit

from .grid import GridMap
from .lineofsight import drop_collinear, frozen, segment_touches_box
from .result import PathStats

_HEADING_TOL = 1e-9  # [rad]
_HALF_DIAG = math.sqrt(0.5)


@njit(cache=True, nogil=True, inline="always")
def _point_segment(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    dx = bx - ax
    dy = by - ay
    den = dx * dx + dy * dy
    t = 0.0
    if den > 0.0:
        t = min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy) / den))
    return float(np.hypot(px - ax - t * dx, py - ay - t * dy))


@njit(cache=True, nogil=True, inline="always")
def _point_box(px: float, py: float, x0: float, y0: float, x1: float, y1: float) -> float:
    return float(np.hypot(max(x0 - px, 0.0, px - x1), max(y0 - py, 0.0, py - y1)))


@njit(cache=True, nogil=True)
def segment_box_distance(ax: float, ay: float, bx: float, by: float,
                         x0: float, y0: float, x1: float, y1: float) -> float:
    """Euclidean distance from segment a-b to the closed box [x0, x1] x [y0, y1]: 0 when they
    touch (exact test), else the least vertex-to-other-set distance of the two convex sets."""
    if segment_touches_box(ax, ay, bx, by, x0, y0, x1, y1):
        return 0.0
    d = min(_point_box(ax, ay, x0, y0, x1, y1), _point_box(bx, by, x0, y0, x1, y1))
    for qx in (x0, x1):
        for qy in (y0, y1):
            d = min(d, _point_segment(qx, qy, ax, ay, bx, by))
    return d


_LEAF_CELLS = 16
_STACK = 256  # > twice the depth of the block bisection of any allowed map


@njit(cache=True, nogil=True)
def _piece_distance(occ: np.ndarray, dist: np.ndarray, res: float, ax: float, ay: float,
                    bx: float, by: float, cutoff: float, stack: np.ndarray) -> float:
    """Least distance (cells) from the piece a-b to an obstacle square, among those no farther
    than ``cutoff``; ``inf`` when there is none. ``stack``: ``(_STACK, 4)`` int64 scratch."""
    h, w = occ.shape
    best = np.inf
    stack[0, 0] = max(int(np.ceil(min(ax, bx) - cutoff - 0.5)), 0)
    stack[0, 1] = max(int(np.ceil(min(ay, by) - cutoff - 0.5)), 0)
    stack[0, 2] = min(int(np.floor(max(ax, bx) + cutoff + 0.5)), w - 1)
    stack[0, 3] = min(int(np.floor(max(ay, by) + cutoff + 0.5)), h - 1)
    top = 1 if stack[0, 0] <= stack[0, 2] and stack[0, 1] <= stack[0, 3] else 0
    mx = 0.5 * (ax + bx)
    my = 0.5 * (ay + by)
    while top > 0:
        top -= 1
        x0, y0, x1, y1 = stack[top, 0], stack[top, 1], stack[top, 2], stack[top, 3]
        if segment_box_distance(ax, ay, bx, by, x0 - 0.5, y0 - 0.5, x1 + 0.5, y1 + 0.5) > cutoff:
            continue
        qx = (x0 + x1) // 2
        qy = (y0 + y1) // 2
        rx = max(qx - x0, x1 - qx)
        ry = max(qy - y0, y1 - qy)
        dq = dist[qy, qx] / res
        if dq * dq > rx * rx + ry * ry + 0.5:  # EDT: no obstacle centre within dq of q
            continue
        if (x1 - x0 + 1) * (y1 - y0 + 1) <= _LEAF_CELLS:
            for y in range(y0, y1 + 1):
                for x in range(x0, x1 + 1):
                    if occ[y, x]:
                        d = segment_box_distance(ax, ay, bx, by, x - 0.5, y - 0.5, x + 0.5, y + 0.5)
                        if d < best:
                            best = d
                            cutoff = min(cutoff, d)
            if best == 0.0:
                return 0.0
            continue
        # bisect the longer side; push the half farther from the piece first (popped last)
        if x1 - x0 >= y1 - y0:
            lo = (x0, y0, qx, y1)
            hi = (qx + 1, y0, x1, y1)
            near_lo = mx <= qx + 0.5
        else:
            lo = (x0, y0, x1, qy)
            hi = (x0, qy + 1, x1, y1)
            near_lo = my <= qy + 0.5
        first, second = (hi, lo) if near_lo else (lo, hi)
        for blk in (first, second):
            for j in range(4):
                stack[top, j] = blk[j]
            top += 1
    return best


@njit(cache=True, nogil=True)
def _cut_pieces(dist: np.ndarray, res: float, pts: np.ndarray) -> np.ndarray:
    """Pieces ``(P, 4)`` (ax, ay, bx, by) of the polyline, each at most ``max(1, D/4)`` cells
    long with D the EDT where it starts; one point makes one zero-length piece."""
    h, w = dist.shape
    n = pts.shape[0]
    if n == 1:
        out = np.empty((1, 4))
        out[0, 0] = out[0, 2] = pts[0, 0]
        out[0, 1] = out[0, 3] = pts[0, 1]
        return out
    cap = n
    for i in range(n - 1):
        cap += int(np.ceil(np.hypot(pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1])))
    out = np.empty((cap, 4))
    k = 0
    for i in range(n - 1):
        ex = pts[i + 1, 0] - pts[i, 0]
        ey = pts[i + 1, 1] - pts[i, 1]
        seg = np.hypot(ex, ey)
        t = 0.0
        x = pts[i, 0]
        y = pts[i, 1]
        while True:
            cx = min(max(int(np.floor(x + 0.5)), 0), w - 1)
            cy = min(max(int(np.floor(y + 0.5)), 0), h - 1)
            t_next = t + max(1.0, 0.25 * dist[cy, cx] / res) / seg if seg > 0.0 else 1.0
            out[k, 0] = x
            out[k, 1] = y
            if t_next >= 1.0:
                out[k, 2] = pts[i + 1, 0]
                out[k, 3] = pts[i + 1, 1]
                k += 1
                break
            x = pts[i, 0] + t_next * ex
            y = pts[i, 1] + t_next * ey
            out[k, 2] = x
            out[k, 3] = y
            k += 1
            t = t_next
    return out[:k]


@njit(cache=True, nogil=True)
def min_clearance_cells(occ: np.ndarray, dist: np.ndarray, res: float, pts: np.ndarray) -> float:
    """Exact distance (cell units) from the grid-coordinate polyline ``pts`` to the nearest
    occupied square; ``dist`` is the centre EDT [m], ``res`` [m/cell]. See the module docstring."""
    h, w = occ.shape
    # the same point set with straight runs merged: longer pieces where the EDT allows
    piece = _cut_pieces(dist, res, pts[drop_collinear(pts, np.arange(pts.shape[0]))])
    total = piece.shape[0]
    lower = np.empty(total)
    bound = np.inf
    for k in range(total):
        mx = 0.5 * (piece[k, 0] + piece[k, 2])
        my = 0.5 * (piece[k, 1] + piece[k, 3])
        cx = min(max(int(np.floor(mx + 0.5)), 0), w - 1)
        cy = min(max(int(np.floor(my + 0.5)), 0), h - 1)
        rho = (np.hypot(mx - cx, my - cy)
               + 0.5 * np.hypot(piece[k, 2] - piece[k, 0], piece[k, 3] - piece[k, 1]))
        dc = dist[cy, cx] / res
        lower[k] = max(dc - rho - _HALF_DIAG, 0.0)
        bound = min(bound, rho + max(dc - 0.5, 0.0))
    best = np.inf
    stack = np.empty((_STACK, 4), dtype=np.int64)  # one scratch stack for every piece
    for k in np.argsort(lower):
        if lower[k] >= best or lower[k] > bound:
            break
        d = _piece_distance(occ, dist, res, piece[k, 0], piece[k, 1], piece[k, 2], piece[k, 3],
                            min(best, bound), stack)
        if d < best:
            best = d
            if best == 0.0:
                break
    return best


_DISTANCE_TOL = 1e-9  # [cells] a segment exactly at the safe distance keeps it


@njit(cache=True, nogil=True)
def keeps_distance(occ: np.ndarray, dist: np.ndarray, res: float, radius: float,
                   ax: float, ay: float, bx: float, by: float) -> bool:
    """True when the grid-coordinate segment a-b is at least ``radius`` cells from every
    occupied square (exact; always true for ``radius <= 0``)."""
    if radius <= 0.0:
        return True
    seg = np.empty((2, 2))
    seg[0, 0] = ax
    seg[0, 1] = ay
    seg[1, 0] = bx
    seg[1, 1] = by
    return min_clearance_cells(occ, dist, res, seg) >= radius - _DISTANCE_TOL


@dataclass(frozen=True, eq=False)
class SafeDistance:
    """The safe distance that key-point and Floyd segments must keep: ``radius`` [m] from every
    obstacle square of ``grid`` (``None`` or radius 0: no distance test, only line of sight)."""

    grid: GridMap | None = None
    radius: float = 0.0

    @cached_property
    def _args(self) -> tuple[np.ndarray, np.ndarray, float, float]:
        """:meth:`kernel_args`, built once (key points, Floyd and tautening each ask)."""
        g = self.grid
        if g is None or self.radius <= 0.0 or not g.occupied.any():
            return _NO_OCC, _NO_DIST, 1.0, 0.0
        return (frozen(g.occupied, np.bool_), frozen(g.centre_distance, np.float64),
                g.resolution, self.radius / g.resolution)

    def kernel_args(self) -> tuple[np.ndarray, np.ndarray, float, float]:
        """``(occupied, centre_distance [m], resolution [m], radius [cells])`` for the kernels."""
        return self._args


_NO_OCC = frozen(np.zeros((1, 1)), np.bool_)
_NO_DIST = frozen(np.full((1, 1), np.inf), np.float64)
NO_SAFETY = SafeDistance()


@njit(cache=True, nogil=True)
def _shape(pts: np.ndarray) -> tuple[float, int, float]:
    """``(length, turns, turning angle)`` of the polyline ``pts`` (module docstring): one pass
    instead of a chain of small numpy arrays (path_stats runs three times per plan)."""
    length = 0.0
    turns = 0
    angle = 0.0
    ux = uy = 0.0
    have = False  # a previous segment with a heading
    for k in range(pts.shape[0] - 1):
        vx = pts[k + 1, 0] - pts[k, 0]
        vy = pts[k + 1, 1] - pts[k, 1]
        d = math.hypot(vx, vy)
        length += d
        if d <= 0.0:
            continue
        if have:
            change = abs(math.atan2(ux * vy - uy * vx, ux * vx + uy * vy))
            if change > _HEADING_TOL:
                turns += 1
                angle += change
        ux, uy, have = vx, vy, True
    return length, turns, angle


@njit(cache=True, nogil=True)
def _same_rows(pts: np.ndarray, a: int, b: int, c: int, d: int) -> bool:
    """Whether rows ``a:b`` and ``c:d`` of ``pts`` hold the same points."""
    if b - a != d - c:
        return False
    for k in range(b - a):
        if pts[a + k, 0] != pts[c + k, 0] or pts[a + k, 1] != pts[c + k, 1]:
            return False
    return True


@njit(cache=True, nogil=True)
def _measure(occ: np.ndarray, dist: np.ndarray, res: float, world: np.ndarray,
             on_grid: np.ndarray, ends: np.ndarray, clear: bool) -> np.ndarray:
    """``(K, 4)`` rows ``(length, turns, turning angle, min clearance [m])`` of the K polylines
    ``world[ends[i]:ends[i + 1]]`` (their grid coordinates: the same rows of ``on_grid``), in one
    call: a polyline equal to an earlier one (a plan's smoothed path is often its key points)
    copies that row; without ``clear`` (a map without obstacles) the clearance is ``inf``."""
    count = ends.shape[0] - 1
    out = np.empty((count, 4))
    for i in range(count):
        a, b = ends[i], ends[i + 1]
        earlier = -1
        for j in range(i):
            if _same_rows(world, ends[j], ends[j + 1], a, b) and \
                    _same_rows(on_grid, ends[j], ends[j + 1], a, b):
                earlier = j
                break
        if earlier >= 0:
            out[i] = out[earlier]
            continue
        length, turns, angle = _shape(world[a:b])
        out[i, 0] = length
        out[i, 1] = turns
        out[i, 2] = angle
        out[i, 3] = (min_clearance_cells(occ, dist, res, on_grid[a:b]) * res if clear
                     else np.inf)
    return out


@dataclass(frozen=True, eq=False)
class PathMeter:
    """:class:`PathStats` of polylines on one ``grid``: the obstacle arrays for the clearance
    are looked up once, and a plan's three polylines are measured in one kernel call
    (:meth:`measure`)."""

    grid: GridMap

    @cached_property
    def _obstacles(self) -> tuple[np.ndarray, np.ndarray, bool]:
        g = self.grid
        if not g.occupied.any():
            return _NO_OCC, _NO_DIST, False
        return frozen(g.occupied, np.bool_), frozen(g.centre_distance, np.float64), True

    def _stats(self, world: np.ndarray, on_grid: np.ndarray, ends: np.ndarray
               ) -> list[PathStats]:
        occ, dist, clear = self._obstacles
        rows = _measure(occ, dist, self.grid.resolution, world, on_grid, ends, clear).tolist()
        return [PathStats(length=length, turns=int(turns), turning_angle=angle,
                          min_clearance=clearance) for length, turns, angle, clearance in rows]

    def stats(self, points: np.ndarray, grid_points: np.ndarray | None = None) -> PathStats:
        """:class:`PathStats` of the world polyline ``points`` ``(N, 2)`` [m]; ``grid_points``:
        the same polyline in grid coordinates, when the caller has it (spares the conversion)."""
        pts = np.array(points, dtype=np.float64).reshape(-1, 2)  # writable: one kernel type
        if len(pts) == 0:
            raise ValueError("path_stats needs at least one point")
        on_grid = self.grid.world_to_grid(pts) if grid_points is None else grid_points
        return self._stats(pts, np.array(on_grid, dtype=np.float64).reshape(-1, 2),
                           np.array([0, len(pts)]))[0]

    def measure(self, lines: Polylines) -> list[PathStats]:
        """:class:`PathStats` of each of ``lines`` (on this meter's grid), in one kernel call."""
        return self._stats(lines.world, lines.on_grid, lines.ends)


@dataclass(frozen=True, eq=False)
class Polylines:
    """Non-empty polylines in grid coordinates (``on_grid``, stacked) and in world coordinates
    [m] (``world``, :meth:`GridMap.cells_to_world <service.core.grid.GridMap.cells_to_world>`),
    polyline ``i`` in rows ``ends[i]:ends[i + 1]``: one conversion for a plan's three, and one
    :meth:`PathMeter.measure` call."""

    on_grid: np.ndarray
    world: np.ndarray
    ends: np.ndarray

    @classmethod
    def of(cls, grid: GridMap, polylines: tuple[np.ndarray, ...]) -> Polylines:
        on_grid = np.concatenate(polylines, dtype=np.float64).reshape(-1, 2)
        ends = [0]
        for p in polylines:
            ends.append(ends[-1] + len(p))
        return cls(on_grid, grid.cells_to_world(on_grid), np.array(ends))

    def parts(self) -> list[np.ndarray]:
        """The world points of each polyline (views of ``world``)."""
        ends = self.ends.tolist()
        return [self.world[a:b] for a, b in itertools.pairwise(ends)]


def path_stats(grid: GridMap, points: np.ndarray) -> PathStats:
    """:class:`PathStats` of the world polyline ``points`` ``(N, 2)`` [m] on ``grid``."""
    return PathMeter(grid).stats(points)


def warmup() -> None:
    """Compile (or load from cache) the kernels on a tiny input."""
    data = np.zeros((3, 3), dtype=np.int8)
    data[1, 1] = 100
    grid = GridMap(data)
    path_stats(grid, np.array([[0.5, 0.5], [2.5, 0.5], [2.5, 2.5]]))
    keeps_distance(*SafeDistance(grid, 0.1).kernel_args(), 0.0, 0.0, 2.0, 0.0)
