"""Floyd shortening (paper section 2.5): the shortest polyline through the key points.

The graph: nodes are the key points in path order, an edge joins *any* two of them whose segment
is free on the inflated grid (:func:`~service.core.lineofsight.segment_is_free`) and keeps the
exact safe distance from every obstacle square (:class:`~service.core.metrics.SafeDistance`, the
same test as key-point selection), weighted by its Euclidean length; the answer is the shortest
start -> goal path (first -> last node).

Choice of method: the paper runs Floyd-Warshall, which needs all ``K(K-1)/2`` visibility checks
up front and ``O(K^3)`` relaxations to answer all pairs, while only the start -> goal pair is
used. We compute the same shortest path (same length) with a single-pair A* on that graph:
Euclidean distance to the goal is a consistent heuristic, and an edge is checked only when it
could improve its end node and still beat the best start -> goal length known so far (initially
the input polyline's). Skipping those checks cannot change the result, so the method is exact.

Most candidate edges are long and blocked. When a node u is expanded its candidates are visited
nearest-in-path-order first, and each blocked walk leaves a *shadow*: the first blocked cell it
met, grown into its blocked row and column runs, is cached per angular bin around u. A later
segment from u that points into a cached box's closed view cone and is at least as long as the
box's farthest corner must touch the box, so it is rejected without a walk. The test is exact
(integer and half-integer arithmetic; used only when every key point is a cell centre, as search
output is) and only ever rejects blocked segments; every accepted edge is walked exactly.

The output is never longer than the input (the input's own edges are in the graph when the input
is free), keeps the first and last points and every segment is free. If the input is not free
end to end, it is returned unchanged.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
from numba import njit

from .keypoints import select_key_points
from .lineofsight import as_blocked, as_points, first_blocked_cell
from .metrics import NO_SAFETY, SafeDistance, keeps_distance

_BINS = 64  # angular bins of the per-node blocker cache
_RUN_CAP = 32  # [cells] how far a blocker is grown along its row or column
_EXACT_LIMIT = 2.0**24  # integral coordinates below this make every product below exact


@njit(cache=True, nogil=True, inline="always")
def _bin(dx: float, dy: float) -> int:
    """Angular bin of the direction (dx, dy) (a monotone pseudo-angle; only picks a candidate)."""
    s = abs(dx) + abs(dy)
    if dy >= 0.0:
        p = dy / s if dx >= 0.0 else 1.0 - dx / s
    else:
        p = 2.0 - dy / s if dx < 0.0 else 3.0 + dx / s
    return min(int(p * (_BINS / 4.0)), _BINS - 1)


@njit(cache=True, nogil=True)
def _view_cone(ux: float, uy: float, x0: float, y0: float, x1: float,
               y1: float) -> tuple[bool, float, float, float, float, float]:
    """Cone under which u sees the box [x0, x1] x [y0, y1]: (u outside the box, the clockwise-most
    and counter-clockwise-most corners relative to u, squared distance of the farthest corner).
    The two corners that bound the view are the ends of the near side when u is beside the box,
    else the (near x, far y) and (far x, near y) corners; a cross product puts them in order."""
    left, right, below, above = ux < x0, ux > x1, uy < y0, uy > y1
    if not (left or right or below or above):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0
    near_x, far_x = (x0, x1) if left else (x1, x0)
    near_y, far_y = (y0, y1) if below else (y1, y0)
    if not (below or above):
        ax, ay, bx, by = near_x, y0, near_x, y1
    elif not (left or right):
        ax, ay, bx, by = x0, near_y, x1, near_y
    else:
        ax, ay, bx, by = near_x, far_y, far_x, near_y
    ax, ay, bx, by = ax - ux, ay - uy, bx - ux, by - uy
    if ax * by - ay * bx < 0.0:
        ax, ay, bx, by = bx, by, ax, ay
    fx = max(abs(x0 - ux), abs(x1 - ux))
    fy = max(abs(y0 - uy), abs(y1 - uy))
    return True, ax, ay, bx, by, fx * fx + fy * fy


@njit(cache=True, nogil=True, inline="always")
def _in_cone(rx: float, ry: float, lx: float, ly: float, dx: float, dy: float) -> bool:
    """Direction (dx, dy) lies in the closed cone from (rx, ry) counter-clockwise to (lx, ly)."""
    return rx * dy - ry * dx >= 0.0 and dx * ly - dy * lx >= 0.0


@njit(cache=True, nogil=True)
def _cache_box(cache: np.ndarray, ux: float, uy: float, own_bin: int,
               x0: float, y0: float, x1: float, y1: float) -> None:
    """Store the blocked box in the bins its view cone spans (and in ``own_bin``, the bin of the
    segment that found it) where it is nearer than the cached one. ``cache[b]`` holds (right x,
    right y, left x, left y, far distance squared) of that box."""
    ok, rx, ry, lx, ly, far2 = _view_cone(ux, uy, x0, y0, x1, y1)
    if not ok:
        return
    b = _bin(rx, ry)
    last = _bin(lx, ly)
    while True:
        if far2 < cache[b, 4] or b == own_bin:
            cache[b, 0] = rx
            cache[b, 1] = ry
            cache[b, 2] = lx
            cache[b, 3] = ly
            cache[b, 4] = far2
        if b == last:
            break
        b = (b + 1) % _BINS


@njit(cache=True, nogil=True, inline="always")
def _shadowed(cache: np.ndarray, b: int, dx: float, dy: float, d2: float) -> bool:
    """The segment from u along (dx, dy) (squared length d2, angular bin b) touches the box
    cached in bin b: it points into the box's closed view cone and is at least as long as the
    box's farthest corner (so the ray has met the box). Exact: integral dx, dy and
    half-integral corners."""
    return d2 >= cache[b, 4] and _in_cone(cache[b, 0], cache[b, 1], cache[b, 2], cache[b, 3],
                                          dx, dy)


@njit(cache=True, nogil=True)
def _record_blocker(blocked: np.ndarray, cache: np.ndarray, ux: float, uy: float, own_bin: int,
                    cx: int, cy: int) -> None:
    """Grow the blocked cell (cx, cy) into its blocked row run and column run (up to _RUN_CAP
    cells each way) and cache both boxes."""
    h, w = blocked.shape
    inside = 0 <= cy < h and 0 <= cx < w
    lo = cx
    hi = cx
    while inside and lo > 0 and cx - lo < _RUN_CAP and blocked[cy, lo - 1]:
        lo -= 1
    while inside and hi < w - 1 and hi - cx < _RUN_CAP and blocked[cy, hi + 1]:
        hi += 1
    _cache_box(cache, ux, uy, own_bin, lo - 0.5, cy - 0.5, hi + 0.5, cy + 0.5)
    lo = cy
    hi = cy
    while inside and lo > 0 and cy - lo < _RUN_CAP and blocked[lo - 1, cx]:
        lo -= 1
    while inside and hi < h - 1 and hi - cy < _RUN_CAP and blocked[hi + 1, cx]:
        hi += 1
    _cache_box(cache, ux, uy, own_bin, cx - 0.5, lo - 0.5, cx + 0.5, hi + 0.5)


@njit(cache=True, nogil=True)
def shortest_visible_chain(blocked: np.ndarray, pts: np.ndarray, occ: np.ndarray,
                           dist: np.ndarray, res: float, radius: float) -> np.ndarray:
    """Node indices of the shortest first -> last path over the visibility graph of ``pts``
    (empty when the last node is not reached below the input length)."""
    k = pts.shape[0]
    goal = k - 1
    integral = True
    h = np.empty(k)
    for i in range(k):
        h[i] = np.hypot(pts[i, 0] - pts[goal, 0], pts[i, 1] - pts[goal, 1])
        for j in range(2):
            integral &= pts[i, j] == np.floor(pts[i, j]) and abs(pts[i, j]) < _EXACT_LIMIT
    upper = 0.0
    for i in range(goal):
        upper += np.hypot(pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1])
    upper += 1e-9 * (1.0 + upper)  # the input itself must stay admissible despite rounding
    g = np.full(k, np.inf)
    parent = np.full(k, -1, dtype=np.int64)
    closed = np.zeros(k, dtype=np.bool_)
    cache = np.empty((_BINS, 5))
    g[0] = 0.0
    first_open = 0  # every node below it is closed: A* closes them roughly in path order
    heap = [(h[0], 0)]
    while True:
        if not heap:
            return np.empty(0, dtype=np.int64)
        _, u = heapq.heappop(heap)
        if closed[u]:
            continue
        if u == goal:
            break
        closed[u] = True
        while closed[first_open]:  # the goal is never closed here
            first_open += 1
        ux = pts[u, 0]
        uy = pts[u, 1]
        cache[:, 4] = np.inf
        # nearest path neighbours first: their walks record the blockers that shadow the rest;
        # consecutive far nodes on one side mostly share a bin, so try the side's last bin first
        last_bin = [0, 0]
        for off in range(1, k):
            if u - off < first_open and u + off >= k:
                break
            for side in range(2):
                v = u + off if side else u - off
                if v < first_open or v >= k or closed[v]:
                    continue
                dx = pts[v, 0] - ux
                dy = pts[v, 1] - uy
                d2 = dx * dx + dy * dy
                b = 0
                if integral and d2 > 0.0:
                    if _shadowed(cache, last_bin[side], dx, dy, d2):
                        continue
                    b = _bin(dx, dy)
                    last_bin[side] = b
                    if _shadowed(cache, b, dx, dy, d2):
                        continue
                cand = g[u] + np.sqrt(d2)
                if not (cand < g[v] and cand + h[v] < min(upper, g[goal])):
                    continue
                status, cx, cy = first_blocked_cell(blocked, ux, uy, pts[v, 0], pts[v, 1])
                if status == 0 and keeps_distance(occ, dist, res, radius, ux, uy,
                                                  pts[v, 0], pts[v, 1]):
                    g[v] = cand
                    parent[v] = u
                    heapq.heappush(heap, (cand + h[v], v))
                elif status == 1 and integral:
                    _record_blocker(blocked, cache, ux, uy, b, cx, cy)
    n = 1
    v = goal
    while v != 0:
        v = parent[v]
        n += 1
    chain = np.empty(n, dtype=np.int64)
    v = goal
    for i in range(n - 1, -1, -1):
        chain[i] = v
        v = parent[v] if v != 0 else 0
    return chain


def floyd_shorten(blocked: np.ndarray, points: np.ndarray,
                  safety: SafeDistance = NO_SAFETY) -> np.ndarray:
    """Shortest polyline ``(M, 2)`` through the key points ``points`` ``(K, 2)`` (grid
    coordinates) whose segments are all free on ``blocked`` and keep ``safety``; see the module
    docstring."""
    pts = as_points(points)
    if len(pts) <= 2:
        return pts.copy()
    chain = shortest_visible_chain(as_blocked(blocked), pts, *safety.kernel_args())
    return pts[chain] if len(chain) else pts.copy()


@dataclass(frozen=True)
class FloydSmoother:
    """:class:`~service.core.interfaces.Smoother`: key points (paper 2.3, when
    ``select_key_points_first``) then Floyd shortening (paper 2.5) of a grid-coordinate path."""

    select_key_points_first: bool = True
    safety: SafeDistance = NO_SAFETY

    def smooth(self, blocked: np.ndarray, points: np.ndarray) -> np.ndarray:
        key = (select_key_points(blocked, points, self.safety) if self.select_key_points_first
               else points)
        return floyd_shorten(blocked, key, self.safety)


def warmup() -> None:
    """Compile (or load from cache) the kernel on a tiny input."""
    FloydSmoother().smooth(np.zeros((3, 3), dtype=np.bool_),
                           np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 1.0], [2.0, 2.0]]))
