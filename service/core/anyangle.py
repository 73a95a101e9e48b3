"""Any-angle shortening of a polyline and the exact any-angle reference length.

Tautening (:func:`tauten`, the last step of the ``jps`` planner). Floyd (paper 2.5) bends only at
cell centres of the grid path, which stay half a cell or more from the obstacle corners the path
wraps around. Here every interior vertex ``v`` between its neighbours ``a`` and ``b`` is, in
turn, dropped when the segment ``a-b`` is admissible, or else slid towards the nearest point
``q`` of the chord ``a-b`` to the farthest admissible point ``v + t (q - v)`` found by bisection
over ``t`` (``_BISECTIONS`` halvings). "Admissible" is the exact test of key points and Floyd:
free on the inflated grid and at least the safe distance from every obstacle square. Moving a
vertex towards its chord never lengthens the path (``|a - p| + |p - b|`` is convex in ``p`` and
least on the chord), and only admissible segments are ever accepted, so the result keeps the safe
distance exactly and is never longer than the input. Passes repeat until one shortens the path by
less than ``_TOL`` cells (at most ``_PASSES``).

Reference (:func:`any_angle_length`, for the benchmark and the tests): the shortest free
polyline from the start to the goal cell centre whose bends are the convex corners of the
blocked (inflated) region, i.e. the visibility-graph optimum of any-angle planning on the grid
(Theta* and Anya's "optimal" on these maps). Each corner is a grid vertex with exactly one of
its four cells blocked (outside the map counts as blocked); it is used pushed ``_CORNER_EPS``
cells diagonally into the free side, so that every edge is free by the same exact test, and the
length is the infimum up to ``_CORNER_EPS`` per bend. Only bitangent edges are tried (the line
does not enter the blocked quadrant at either end, which every bend of a shortest path
satisfies), in an A* over the corners with the Euclidean heuristic, pruned by an upper bound
(any free path, e.g. the planner's own); edges are checked lazily, only when they could improve.
"""

from __future__ import annotations

import heapq

import numpy as np
from numba import njit

from .lineofsight import as_blocked, as_points, segment_free_xy
from .metrics import NO_SAFETY, SafeDistance, keeps_distance

_BISECTIONS = 7
_PASSES = 8
_TOL = 1e-6  # [cells]
_CORNER_EPS = 1e-3  # [cells]


@njit(cache=True, nogil=True)
def _admissible(blocked: np.ndarray, occ: np.ndarray, dist: np.ndarray, res: float,
                radius: float, ax: float, ay: float, bx: float, by: float) -> bool:
    return (segment_free_xy(blocked, ax, ay, bx, by)
            and keeps_distance(occ, dist, res, radius, ax, ay, bx, by))


@njit(cache=True, nogil=True)
def _length(pts: np.ndarray, n: int) -> float:
    total = 0.0
    for i in range(n - 1):
        total += np.hypot(pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1])
    return total


@njit(cache=True, nogil=True)
def tauten_kernel(blocked: np.ndarray, points: np.ndarray, occ: np.ndarray, dist: np.ndarray,
                  res: float, radius: float) -> np.ndarray:
    """See the module docstring; ``points`` ``(N, 2)`` grid coordinates, every segment
    admissible. A vertex is tried again only when it or a neighbour moved in the last pass."""
    pts = points.copy()
    n = pts.shape[0]
    dirty = np.ones(n, dtype=np.bool_)
    before = _length(pts, n)
    for _ in range(_PASSES):
        moved = np.zeros(n, dtype=np.bool_)
        i = 1
        while i < n - 1:
            if not (dirty[i - 1] or dirty[i] or dirty[i + 1]):
                i += 1
                continue
            ax, ay = pts[i - 1, 0], pts[i - 1, 1]
            bx, by = pts[i + 1, 0], pts[i + 1, 1]
            if _admissible(blocked, occ, dist, res, radius, ax, ay, bx, by):
                pts[i:n - 1] = pts[i + 1:n].copy()
                dirty[i:n - 1] = dirty[i + 1:n].copy()
                moved[i:n - 1] = moved[i + 1:n].copy()
                n -= 1
                moved[i - 1] = True
                moved[i] = True
                continue
            vx, vy = pts[i, 0], pts[i, 1]
            ex, ey = bx - ax, by - ay
            den = ex * ex + ey * ey
            t = 0.0 if den == 0.0 else min(1.0, max(0.0, ((vx - ax) * ex + (vy - ay) * ey) / den))
            qx, qy = ax + t * ex, ay + t * ey
            lo, hi = 0.0, 1.0
            for _b in range(_BISECTIONS):
                mid = 0.5 * (lo + hi)
                px, py = vx + mid * (qx - vx), vy + mid * (qy - vy)
                if (_admissible(blocked, occ, dist, res, radius, ax, ay, px, py)
                        and _admissible(blocked, occ, dist, res, radius, px, py, bx, by)):
                    lo = mid
                else:
                    hi = mid
            if lo > 0.0:
                pts[i, 0] = vx + lo * (qx - vx)
                pts[i, 1] = vy + lo * (qy - vy)
                moved[i] = True
            i += 1
        dirty = moved
        after = _length(pts, n)
        if before - after < _TOL:
            break
        before = after
    return pts[:n].copy()


def tauten(blocked: np.ndarray, points: np.ndarray,
           safety: SafeDistance = NO_SAFETY) -> np.ndarray:
    """The polyline ``points`` ``(N, 2)`` (grid coordinates, every segment admissible) with its
    bends pulled tight (module docstring): same endpoints, never longer, every segment free on
    ``blocked`` and keeping ``safety``."""
    pts = as_points(points)
    if len(pts) <= 2:
        return pts.copy()
    return tauten_kernel(as_blocked(blocked), pts, *safety.kernel_args())


@njit(cache=True, nogil=True)
def convex_corners(blocked: np.ndarray) -> np.ndarray:
    """``(C, 4)``: corner x, y (half-integers) and the direction (sx, sy) from it to its one
    blocked cell, for every grid vertex with exactly one blocked cell of four (outside counts)."""
    h, w = blocked.shape
    out = np.empty(((h + 1) * (w + 1), 4))
    k = 0
    for vy in range(h + 1):
        for vx in range(w + 1):
            count = 0
            sx = 0
            sy = 0
            for oy in (-1, 0):
                for ox in (-1, 0):
                    cx = vx + ox
                    cy = vy + oy
                    if cx < 0 or cy < 0 or cx >= w or cy >= h or blocked[cy, cx]:
                        count += 1
                        sx = 1 if ox == 0 else -1
                        sy = 1 if oy == 0 else -1
            if count == 1:
                out[k, 0] = vx - 0.5
                out[k, 1] = vy - 0.5
                out[k, 2] = sx
                out[k, 3] = sy
                k += 1
    return out[:k].copy()


@njit(cache=True, nogil=True)
def _tangent(sx: float, sy: float, dx: float, dy: float) -> bool:
    """The line through a corner along (dx, dy) does not enter its blocked quadrant."""
    return dx * dy * sx * sy <= 0.0


@njit(cache=True, nogil=True)
def _reference_kernel(blocked: np.ndarray, corners: np.ndarray, sx0: float, sy0: float,
                      tx: float, ty: float, upper: float) -> float:
    m: int = corners.shape[0]
    k = m + 2  # nodes: corners, then start (m) and goal (m + 1)
    px = np.empty(k)
    py = np.empty(k)
    for i in range(m):
        px[i] = corners[i, 0] - _CORNER_EPS * corners[i, 2]
        py[i] = corners[i, 1] - _CORNER_EPS * corners[i, 3]
    px[m], py[m], px[m + 1], py[m + 1] = sx0, sy0, tx, ty
    hh = np.hypot(px - tx, py - ty)
    g = np.full(k, np.inf)
    parent = np.full(k, -1, dtype=np.int64)
    closed = np.zeros(k, dtype=np.bool_)
    g[m] = 0.0
    best = upper
    heap: list[tuple[float, int]] = [(hh[m], m)]
    while heap:
        f, u = heapq.heappop(heap)
        if closed[u]:
            continue
        if u == m + 1 or f >= best:
            break
        closed[u] = True
        if u < m:  # the incoming direction, on the unshifted corners
            w = parent[u]
            ix = corners[u, 0] - (corners[w, 0] if w < m else px[w])
            iy = corners[u, 1] - (corners[w, 1] if w < m else py[w])
            turn = ix * corners[u, 3] - iy * corners[u, 2]  # side of u's blocked cell
        for v in range(k):
            if closed[v] or v == m:
                continue
            cand = g[u] + np.hypot(px[v] - px[u], py[v] - py[u])
            if cand >= g[v] or cand + hh[v] >= best:
                continue
            if u < m:  # taut at u: tangent, turning towards u's blocked cell; tangent at v
                dx = corners[v, 0] - corners[u, 0] if v < m else px[v] - corners[u, 0]
                dy = corners[v, 1] - corners[u, 1] if v < m else py[v] - corners[u, 1]
                if not _tangent(corners[u, 2], corners[u, 3], dx, dy):
                    continue
                if (ix * dy - iy * dx) * turn < 0.0:
                    continue
            if v < m:
                dx = corners[v, 0] - (corners[u, 0] if u < m else px[u])
                dy = corners[v, 1] - (corners[u, 1] if u < m else py[u])
                if not _tangent(corners[v, 2], corners[v, 3], dx, dy):
                    continue
            if not segment_free_xy(blocked, px[u], py[u], px[v], py[v]):
                continue
            g[v] = cand
            parent[v] = u
            if v == m + 1:
                best = min(best, cand)
            heapq.heappush(heap, (cand + hh[v], v))
    return min(best, float(g[m + 1]))


def any_angle_length(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
                     upper: float = np.inf) -> float:
    """Exact any-angle shortest length [cells] between the centres of cells ``start`` and
    ``goal`` on ``blocked`` (module docstring); ``upper``: the length of any free path, which
    bounds the search (``inf`` when none is known; then ``inf`` is returned without a path)."""
    arr = as_blocked(blocked)
    pts = as_points(np.array([start, goal], dtype=np.float64))
    if segment_free_xy(arr, pts[0, 0], pts[0, 1], pts[1, 0], pts[1, 1]):
        return float(np.hypot(*(pts[1] - pts[0])))
    return float(_reference_kernel(arr, convex_corners(arr), pts[0, 0], pts[0, 1], pts[1, 0],
                                   pts[1, 1], float(upper) + 1e-9))


def warmup() -> None:
    """Compile (or load from cache) the tautening kernel on a tiny input."""
    tauten(np.zeros((3, 3), dtype=np.bool_),
           np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 1.0], [2.0, 2.0]]))
