"""Floyd shortening (paper section 2.5): the shortest polyline through the key points.

The graph: nodes are the key points in path order, an edge joins *any* two of them whose segment
is free on the inflated grid (:func:`~service.core.lineofsight.segment_is_free`, i.e. it keeps
the safe distance), weighted by its Euclidean length; the answer is the shortest start -> goal
path (first -> last node).

Choice of method: the paper runs Floyd-Warshall, which needs all ``K(K-1)/2`` visibility checks up
front and ``O(K^3)`` relaxations to answer all pairs, while only the start -> goal pair is used.
We compute the same shortest path (same length; ties broken towards lower node indices) with a
single-pair A* on that graph: Euclidean distance to the goal is a consistent heuristic, and an
edge is checked for visibility only when it could improve its end node and could still beat the
best start -> goal length known so far (initially the input polyline's). Skipping those checks
cannot change the result, so the method is exact; it costs ``O(K^2)`` arithmetic and a fraction of
the checks.

The output is never longer than the input (the input's own edges are in the graph when the input
is free), keeps the first and last points and every segment is free. If the input is not free
end to end, it is returned unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .keypoints import select_key_points
from .lineofsight import as_blocked, as_points, segment_free_xy


@njit(cache=True)
def shortest_visible_chain(blocked: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Node indices of the shortest first -> last path over the visibility graph of ``pts``
    (empty when the last node is not reached below the input length)."""
    k = pts.shape[0]
    goal = k - 1
    h = np.empty(k)
    for i in range(k):
        h[i] = np.hypot(pts[i, 0] - pts[goal, 0], pts[i, 1] - pts[goal, 1])
    upper = 0.0
    for i in range(goal):
        upper += np.hypot(pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1])
    upper += 1e-9 * (1.0 + upper)  # the input itself must stay admissible despite rounding
    g = np.full(k, np.inf)
    parent = np.full(k, -1, dtype=np.int64)
    closed = np.zeros(k, dtype=np.bool_)
    g[0] = 0.0
    while True:
        u = -1
        best_f = np.inf
        for i in range(k):
            if not closed[i] and g[i] + h[i] < best_f:
                best_f = g[i] + h[i]
                u = i
        if u < 0:
            return np.empty(0, dtype=np.int64)
        if u == goal:
            break
        closed[u] = True
        bound = min(upper, g[goal])
        for v in range(k):
            if closed[v]:
                continue
            cand = g[u] + np.hypot(pts[v, 0] - pts[u, 0], pts[v, 1] - pts[u, 1])
            if cand < g[v] and cand + h[v] < bound and segment_free_xy(
                    blocked, pts[u, 0], pts[u, 1], pts[v, 0], pts[v, 1]):
                g[v] = cand
                parent[v] = u
                if v == goal:
                    bound = min(bound, cand)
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


def floyd_shorten(blocked: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Shortest polyline ``(M, 2)`` through the key points ``points`` ``(K, 2)`` (grid
    coordinates) whose segments are all free on ``blocked``; see the module docstring."""
    pts = as_points(points)
    if len(pts) <= 2:
        return pts.copy()
    chain = shortest_visible_chain(as_blocked(blocked), pts)
    return pts[chain] if len(chain) else pts.copy()


@dataclass(frozen=True)
class FloydSmoother:
    """:class:`~service.core.interfaces.Smoother`: key points (paper 2.3, when
    ``select_key_points_first``) then Floyd shortening (paper 2.5) of a grid-coordinate path."""

    select_key_points_first: bool = True

    def smooth(self, blocked: np.ndarray, points: np.ndarray) -> np.ndarray:
        key = select_key_points(blocked, points) if self.select_key_points_first else points
        return floyd_shorten(blocked, key)


def warmup() -> None:
    """Compile (or load from cache) the kernel on a tiny input."""
    FloydSmoother().smooth(np.zeros((3, 3), dtype=np.bool_),
                           np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 1.0], [2.0, 2.0]]))
