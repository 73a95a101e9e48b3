"""Moving obstacles of the simulated world that do not avoid anything: people, carts, other
robots that go their own way.

A :class:`Mover` is a circle whose centre runs through timed knots, straight and at constant
speed between two knots, standing at the last one after its time (before the first: at the
first). Its position at any time is exact (linear interpolation), so the simulator checks
contact with it at every integration step, wherever the robot is, standing or not. The makers
below build the usual kinds: a crossing, a pacer going back and forth, a random walker.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from service.core import Obstacle


@dataclass(frozen=True)
class Mover:
    """A circle of ``radius`` [m] through the knots ``t`` ``(K,)`` [s, increasing] and ``xy``
    ``(K, 2)`` [m] (module docstring)."""

    radius: float
    t: np.ndarray
    xy: np.ndarray

    def at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centres ``(N, 2)`` [m] and velocities ``(N, 2)`` [m/s] at ``times`` ``(N,)`` [s]."""
        times = np.asarray(times, dtype=float).reshape(-1)
        centre = np.column_stack([np.interp(times, self.t, self.xy[:, 0]),
                                  np.interp(times, self.t, self.xy[:, 1])])
        velocity = np.zeros((len(times), 2))
        if len(self.t) > 1:
            seg = np.clip(np.searchsorted(self.t, times, side="right") - 1, 0, len(self.t) - 2)
            inside = (times >= self.t[0]) & (times < self.t[-1])
            slope = np.diff(self.xy, axis=0) / np.diff(self.t)[:, None]
            velocity[inside] = slope[seg[inside]]
        return centre, velocity

    def obstacle(self, t: float) -> Obstacle:
        """The mover at ``t`` [s] as an :class:`Obstacle` with its velocity."""
        (x, y), (vx, vy) = (a[0] for a in self.at(np.array([t])))
        return Obstacle(float(x), float(y), self.radius, float(vx), float(vy))


def through(points: Sequence[tuple[float, float]], speed: float, radius: float,
            start: float = 0.0) -> Mover:
    """A mover of ``radius`` [m] from ``points[0]`` through the others at ``speed`` [m/s],
    leaving at ``start`` [s]."""
    xy = np.asarray(points, dtype=float).reshape(-1, 2)
    legs = np.hypot(*np.diff(xy, axis=0).T) / speed
    return Mover(float(radius), start + np.concatenate([[0.0], np.cumsum(legs)]), xy)


def pacer(a: tuple[float, float], b: tuple[float, float], speed: float, radius: float,
          until: float, start: float = 0.0) -> Mover:
    """Back and forth between ``a`` and ``b`` at ``speed`` [m/s] until ``until`` [s]."""
    legs = max(1, math.ceil((until - start) * speed / max(math.dist(a, b), 1e-9)))
    return through([a if k % 2 == 0 else b for k in range(legs + 1)], speed, radius, start)


def random_walker(low: tuple[float, float], high: tuple[float, float], speed: float,
                  radius: float, until: float, seed: int, start_xy: tuple[float, float] | None
                  = None) -> Mover:
    """From ``start_xy`` (default: a random point) through random points of the box ``low`` ..
    ``high`` [m] at ``speed`` [m/s] until ``until`` [s], from the seeded RNG ``seed``."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    points = [np.asarray(start_xy, dtype=float) if start_xy is not None else rng.uniform(lo, hi)]
    length = 0.0
    while length < until * speed:
        nxt = rng.uniform(lo, hi)
        length += float(np.hypot(*(nxt - points[-1])))
        points.append(nxt)
    return through([tuple(p) for p in points], speed, radius)


def mover_distance(points: np.ndarray, times: np.ndarray,
                   movers: Sequence[Mover]) -> tuple[np.ndarray, np.ndarray]:
    """Distance [m] from each point ``(N, 2)`` at its time ``(N,)`` [s] to the nearest mover's
    surface (negative inside; ``inf`` when there is none) and that mover's index (``-1``)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if not movers:
        return np.full(len(p), np.inf), np.full(len(p), -1)
    d = np.column_stack([np.hypot(*(p - m.at(times)[0]).T) - m.radius for m in movers])
    best = np.argmin(d, axis=1)
    return d[np.arange(len(p)), best], best
