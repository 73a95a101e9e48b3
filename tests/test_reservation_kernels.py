"""The conflicting sample pairs of :func:`service.core.reservation_kernels.conflicts` against
a brute force over every pair: the same pairs and flags, each sample's others ascending."""

from __future__ import annotations

import math

import numpy as np

from service.core.reservation_kernels import SAME_WAY, conflicts


def _brute(points: np.ndarray, tangent: np.ndarray, narrow: np.ndarray, owner: np.ndarray,
           radius: np.ndarray, parked: np.ndarray, margin: float, crossing: np.ndarray,
           head_on: np.ndarray) -> list[list[tuple[int, bool, bool, bool]]]:
    """Per sample, ``(other, close, passable, crosses)`` of every conflict, ascending."""
    rows: list[list[tuple[int, bool, bool, bool]]] = [[] for _ in points]
    for u in range(len(points)):
        for v in range(len(points)):
            a, b = owner[u], owner[v]
            if a == b or (parked[a] and parked[b]):
                continue
            d = points[u] - points[v]
            gap = math.sqrt(d[0] * d[0] + d[1] * d[1])
            cos = tangent[u, 0] * tangent[v, 0] + tangent[u, 1] * tangent[v, 1]
            near = radius[a] + radius[b] + margin
            lim = min(head_on[u], head_on[v])
            crosses = lim < cos < SAME_WAY
            if gap < near + (max(crossing[u], crossing[v]) if crosses else 0.0):
                rows[u].append((v, gap < near,
                                bool(cos < lim and not narrow[u] and not narrow[v]), crosses))
    return rows


def test_conflicts_are_every_close_pair_listed_in_order() -> None:
    rng = np.random.default_rng(11)
    for _ in range(5):
        routes = 12
        sizes = rng.integers(1, 15, size=routes)
        owner = np.repeat(np.arange(routes), sizes)
        start = rng.uniform(0.0, 6.0, size=(routes, 2))[owner]
        angle = rng.uniform(-math.pi, math.pi, size=routes)[owner]
        step = np.concatenate([np.arange(k) for k in sizes]) * 0.2
        tangent = np.column_stack([np.cos(angle), np.sin(angle)])
        points = start + step[:, None] * tangent
        narrow = rng.random(len(points)) < 0.2
        radius = rng.choice([0.2, 0.3], size=routes)
        parked = rng.random(routes) < 0.3
        crossing = rng.choice([0.1, 0.3], size=len(points))
        head_on = -rng.choice([0.85, 0.95], size=len(points))
        args = (points, tangent, narrow, owner, radius, parked, 0.15, crossing, head_on)
        first, other, close, passable, crosses = conflicts(*args)
        got = [list(zip(other[first[u]:first[u + 1]].tolist(),
                        close[first[u]:first[u + 1]].tolist(),
                        passable[first[u]:first[u + 1]].tolist(),
                        crosses[first[u]:first[u + 1]].tolist(), strict=True))
               for u in range(len(points))]
        assert got == _brute(*args)
        assert sum(map(len, got)) > 50  # crowded enough to mean something
