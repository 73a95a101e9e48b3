"""Roundabouts in open space: where the ways ahead of many robots meet in one point (a circle
of robots crossing to the opposite side: every way through the centre), each robot's way is
bent round that point counter-clockwise, through one via point on a ring around it to the
right of its direction of travel, so the crossing streams merge into one stream circling the
point instead of queueing at one place (the reservations then time the merges).

The rule follows the *roundabout policy* of Pallottino, Scordio, Bicchi & Frazzoli
("Decentralized cooperative policy for conflict resolution in multivehicle systems", IEEE
T-RO 2007), where vehicles whose straight ways conflict all turn the same way round a common
circle, and the practice of right-hand traffic (keep right: a roundabout is driven
counter-clockwise). Where it departs from them: the ring is fixed once per crowded point
(its radius grows with the robots through it: ``spacing`` [m] of ring per robot, the arc a
footprint and its gap take), a robot's way is bent by one via point (the planner joins it to
the rest of its path), a robot bends once per navigation, and only where the point and the
via point lie in open space (the caller's ``is_open``: in a corridor or an aisle there is no
room to swerve and the reservations keep the one-lane rules).

Deterministic: a function of the robots' ways ahead and of which robots bent already.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .traffic import Agent

ROUND_CELL = 1.0
"""[m] the ways through one point are counted per square cell this wide; a way passing within
this of a roundabout's centre goes through it."""
ROUND_STEP = 0.5
"""[m] spacing of the samples of a robot's way ahead that are counted."""
ROUND_ROOM = 1.0
"""[m] a robot bends only while its way reaches the centre this much beyond the ring's
radius (closer in, bending would turn it sharply: it keeps its path)."""


@dataclass
class Roundabouts:
    """The via points of the robots whose ways ahead go through a crowded point in open
    space (module docstring); ``bent``: the robots given one in their current navigation;
    ``checked``: the robots and goals of the last update that bent none (the same robots
    bound for the same goals again bend none either: they only get nearer their crowded
    points, too near to bend, and fewer ways pass them)."""

    is_open: Callable[[np.ndarray], np.ndarray]
    crowd: int
    spacing: float
    min_radius: float
    bent: set[str] = field(default_factory=set)
    checked: tuple[tuple[str, float, float, int], ...] = ()

    def update(self, moving: Sequence[Agent]) -> dict[str, tuple[float, float]]:
        """Robot id -> its via point ``(x, y)`` [m], for the robots of ``moving`` (navigating)
        newly bent round a roundabout; the others keep their paths."""
        self.bent &= {a.robot_id for a in moving}
        fresh = [a for a in moving if a.robot_id not in self.bent]
        key = tuple((a.robot_id, float(a.path[-1, 0]), float(a.path[-1, 1]), len(a.path))
                    for a in fresh if a.path is not None)
        if key == self.checked:
            return {}
        ways = [_way(a) for a in fresh]
        out: dict[str, tuple[float, float]] = {}
        while len(fresh) >= self.crowd:
            found = self._crowded(ways)
            if found is None:
                break
            centre, through = found
            if self.is_open(centre[None, :])[0]:
                radius = max(len(through) * self.spacing / math.tau, self.min_radius)
                for i in through:
                    via = _via(ways[i], centre, radius)
                    if via is not None and self.is_open(via[None, :])[0]:
                        out[fresh[i].robot_id] = (float(via[0]), float(via[1]))
            for i in sorted(through, reverse=True):
                del fresh[i], ways[i]
        self.bent |= set(out)
        self.checked = () if out else key
        return out

    def _crowded(self, ways: list[tuple[np.ndarray, np.ndarray]]
                 ) -> tuple[np.ndarray, list[int]] | None:
        """The most crowded point of ``ways``: the block of 3 x 3 cells most ways pass (at
        least ``crowd``), its centre the point nearest, in least squares, to the lines of the
        ways there; and the ways passing within ``ROUND_CELL`` of it (``None``: no block is
        that crowded)."""
        points = np.vstack([p for p, _ in ways])
        owner = np.repeat(np.arange(len(ways)), [len(p) for p, _ in ways])
        cells = np.floor(points / ROUND_CELL).astype(np.int64)
        low = cells.min(axis=0) - 1
        ny = int(cells[:, 1].max() - low[1] + 2)
        flat = (cells[:, 0] - low[0]) * ny + (cells[:, 1] - low[1])
        n = len(ways)
        seen = np.unique(flat * n + owner)  # (cell, way) keys: each way once per cell
        shifts = np.array([dx * ny + dy for dx in (-1, 0, 1) for dy in (-1, 0, 1)])
        block = np.unique(((seen // n)[:, None] + shifts[None, :]) * n + (seen % n)[:, None])
        keys, counts = np.unique(block // n, return_counts=True)  # ways per 3 x 3 block
        if not counts.size or counts.max() < self.crowd:
            return None
        top = int(keys[np.argmax(counts)])
        top_cell = np.array([top // ny, top % ny]) + low
        near = np.abs(cells - top_cell).max(axis=1) <= 1
        inside = np.flatnonzero(near)
        at = inside[np.unique(owner[inside], return_index=True)[1]]  # each way's line, once
        u = np.vstack([tangent for _, tangent in ways])[at]
        project = np.eye(2)[None, :, :] - u[:, :, None] * u[:, None, :]
        a, b = project.sum(axis=0), np.einsum("kij,kj->i", project, points[at])
        if abs(np.linalg.det(a)) < 1e-6:  # the ways there are parallel: no single point
            return None
        centre = np.linalg.solve(a, b)
        through = [i for i, (p, _) in enumerate(ways)
                   if np.hypot(*(p - centre).T).min() < ROUND_CELL]
        return (centre, through) if len(through) >= self.crowd else None


def _way(agent: Agent) -> tuple[np.ndarray, np.ndarray]:
    """``agent``'s way ahead from where it stands, sampled every ``ROUND_STEP``, and the unit
    tangent at each sample."""
    assert agent.path is not None
    line = np.vstack([[agent.x, agent.y], agent.path]).astype(float)
    step = np.diff(line, axis=0)
    length = np.hypot(step[:, 0], step[:, 1])
    s = np.concatenate([[0.0], np.cumsum(length)])
    at = np.arange(0.0, s[-1] + 1e-9, ROUND_STEP)
    points = np.column_stack([np.interp(at, s, line[:, 0]), np.interp(at, s, line[:, 1])])
    segment = np.minimum(np.searchsorted(s, at, side="right") - 1, max(len(step) - 1, 0))
    if not len(step):
        return points, np.tile([1.0, 0.0], (len(points), 1))
    unit = np.divide(step, length[:, None], out=np.tile([1.0, 0.0], (len(step), 1)),
                     where=length[:, None] > 1e-9)
    return points, unit[segment]


def _via(way: tuple[np.ndarray, np.ndarray], centre: np.ndarray, radius: float
         ) -> np.ndarray | None:
    """The via point of ``way`` round ``centre``: ``radius`` [m] to the right of the way's
    direction where it passes nearest (the centre on its left: counter-clockwise); ``None``
    when that is less than ``radius + ROUND_ROOM`` ahead."""
    points, tangent = way
    k = int(np.argmin(np.hypot(*(points - centre).T)))
    if k * ROUND_STEP < radius + ROUND_ROOM:
        return None
    right = np.array([tangent[k, 1], -tangent[k, 0]])
    via: np.ndarray = centre + radius * right
    return via
