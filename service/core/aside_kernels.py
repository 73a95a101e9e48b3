"""The step-aside search of :class:`service.core.timed_traffic.TimedTrafficScheduler` (numba):
the nearest grid point of the robot's reachable free space that is off every route ahead.

The search it replaces (round 10) labelled the free space (``scipy.ndimage.label``), cleared
every grid point within the routes' gap of each route sample (``reservation_kernels.clear_of``:
a window of cells per sample) and took the nearest point left. Here the reachable space is
one flood fill from the robot's own point (4-connected: the component ``label``'s default
structure gives it), and the candidates are tried in order of distance (ties: the lower index
first, as ``argmin`` took them; sorted band by band of distance, the nearest band first), each
against the route samples of its neighbourhood only (a bucket grid wider than the gap): the
first one clear of them is the answer. The comparisons are those of the search it replaces
(``hypot(dx, dy) < gap`` per sample, the same distances), so the same spot comes out; the work
is the candidates tried, not every sample's window. :func:`aside_spot` is the whole search of
one robot (the grid, the others' discs, the distances) in one call, on the ``FIRST`` square
round it first: the map's clearance is asked for the whole grid only where the near square's
answer might not be the whole grid's (a robot moving between two updates is asked afresh each
time: in the 50-robot scene of ``bench fleet-traffic``, 1,681 points instead of 6,561).
:class:`RoomySquares` spares the grid's clearance where a few probes prove every point of it
roomy (open space): the search then reads the same answers (every point passable, every point
roomy) from a constant."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .reservation_kernels import clear_of

BAND = 0.5
"""[m] the first band of distance whose candidates are sorted and tried (then twice as far,
and so on)."""
SPACING = 0.1
"""[m] between two points of the step-aside grid (:func:`aside_spot`)."""
FIRST = 20
"""Grid steps (``SPACING``) either side of the robot that :func:`aside_spot` is asked for first
(its answer is then the whole grid's where it says so; else the caller asks for the whole)."""
PROBE = 1.0
"""[m] spacing of :class:`RoomySquares`' probes."""
LIPSCHITZ = 1.5
"""[m per m] how fast the map's clearance falls at most between two points inside the map:
1 for a distance (the ``Clearance`` contract), sqrt(2) for the bilinear interpolation of a
grid's distances (``GridMap.clearance_at``), with room to spare."""


@dataclass
class RoomySquares:
    """Whether the map's ``clearance`` is at least ``room`` [m] at every point of a square
    round a place (:meth:`__call__`), from probes on a lattice ``PROBE`` apart in the map's
    frame, each asked once (the map is static for the scheduler's life)."""

    clearance: Callable[[np.ndarray], np.ndarray]
    _known: dict[tuple[int, int], float] = field(default_factory=dict)

    def __call__(self, x: float, y: float, half: float, room: float) -> bool:
        """Whether every point within ``half`` [m] of ``(x, y)`` (in both axes) has the
        clearance ``room`` [m]: every probe of the lattice's cells that cover that square
        has more than that plus ``LIPSCHITZ`` x half a cell's diagonal (every point lies
        within that of one), and more than 0, inside the map (so is the whole square:
        ``GridMap.clearance_at`` is 0 outside it). ``False`` says nothing."""
        xs = range(math.floor((x - half) / PROBE), math.ceil((x + half) / PROBE) + 1)
        ys = range(math.floor((y - half) / PROBE), math.ceil((y + half) / PROBE) + 1)
        keys = [(i, j) for j in ys for i in xs]
        missing = [k for k in keys if k not in self._known]
        if missing:
            found = self.clearance(np.array(missing, dtype=float) * PROBE)
            self._known.update(zip(missing, found.tolist(), strict=True))
        least = room + LIPSCHITZ * PROBE * math.sqrt(0.5)
        return all(self._known[k] > least for k in keys)


@njit(cache=True)
def aside_spot(x: float, y: float, n: int, full: int, clear: np.ndarray, need: float,
               room: float, me: int, at: np.ndarray, radius: np.ndarray, gap: float,
               home_gap: float, samples: np.ndarray, owner: np.ndarray, skip: int, off: float
               ) -> tuple[int, bool]:
    """The step aside of the robot ``me`` of ``at`` ``(m, 2)`` (every robot's place; its
    ``radius``) standing at ``(x, y)``: the index of the nearest point of the ``2 full + 1``
    square grid 0.1 m apart round it that it reaches without squeezing past the others
    (passable where the map's clearance ``>= need``, not within ``radius[me] + radius[b] +
    gap`` of another robot ``b``, nor, for one nearer, within its distance less
    ``home_gap``), where the clearance ``>= room`` and off the route ``samples`` (``owner``:
    their robot; ``skip``'s excepted) by ``off`` [m] (:func:`nearest_aside`); -1: none.
    Searched on the inner ``2n + 1`` square only (``clear``: the map's clearance there,
    row-major), and returns whether that is the whole grid's answer: it is nearer than any
    point outside the square, and no point nearer (or as near) that the square's fill does
    not reach would be a spot (the whole grid's fill might reach it round the outside);
    ``n == full``: always. The grid, the gaps and the distances are those the numpy code it
    replaces computed, in the same operations."""
    axis = np.arange(-n, n + 1) * SPACING
    px, py = x + axis, y + axis
    w = 2 * n + 1
    passable = (clear >= need).reshape(w, w)
    others = np.flatnonzero(np.arange(at.shape[0]) != me)
    centres = at[others]
    gaps = np.empty(others.size)
    for k in range(others.size):
        b = others[k]
        near = np.hypot(centres[k, 0] - x, centres[k, 1] - y) - home_gap
        gaps[k] = min(radius[me] + radius[b] + gap, near)
    clear_of(px, py, centres, gaps, passable)  # home stays reachable
    roomy = (clear >= room).reshape(w, w)
    d = np.empty(w * w)
    for iy in range(w):
        for ix in range(w):
            d[iy * w + ix] = np.hypot(px[ix] - x, py[iy] - y)
    routes = samples[owner != skip]
    reached = _reachable(passable, n, n)
    best = _nearest(px, py, reached & roomy, d, routes, off, np.inf)
    exact = n == full or (best >= 0 and d[best] < (n + 1) * SPACING - 1e-6 and _nearest(
        px, py, passable & ~reached & roomy, d, routes, off, d[best] + 1e-9) < 0)
    if best < 0:
        return -1, exact
    return (best // w + full - n) * (2 * full + 1) + best % w + full - n, exact


@njit(cache=True)
def _reachable(passable: np.ndarray, home_y: int, home_x: int) -> np.ndarray:
    """The points of ``passable`` 4-connected to ``(home_y, home_x)`` (none when it is not
    passable)."""
    h, w = passable.shape
    seen = np.zeros((h, w), dtype=np.bool_)
    if not passable[home_y, home_x]:
        return seen
    stack = np.empty(h * w, dtype=np.int64)
    stack[0] = home_y * w + home_x
    seen[home_y, home_x] = True
    top = 1
    while top:
        top -= 1
        k = stack[top]
        y, x = k // w, k % w
        for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            ny, nx = y + dy, x + dx
            if 0 <= ny < h and 0 <= nx < w and passable[ny, nx] and not seen[ny, nx]:
                seen[ny, nx] = True
                stack[top] = ny * w + nx
                top += 1
    return seen


@njit(cache=True)
def nearest_aside(px: np.ndarray, py: np.ndarray, passable: np.ndarray, roomy: np.ndarray,
                  d: np.ndarray, centres: np.ndarray, gap: float) -> int:
    """The index (row-major in the ``len(py)`` x ``len(px)`` grid) of the nearest point, by
    ``d`` (its distance to the robot, per point; ties: the lower index), that is reachable
    (4-connected to the grid's centre through ``passable``), ``roomy`` and not nearer than
    ``gap`` [m] to one of ``centres`` ``(m, 2)`` (the route samples); -1: none."""
    h, w = passable.shape
    return _nearest(px, py, _reachable(passable, h // 2, w // 2) & roomy, d, centres, gap,
                    np.inf)


@njit(cache=True)
def _nearest(px: np.ndarray, py: np.ndarray, ok: np.ndarray, d: np.ndarray,
             centres: np.ndarray, gap: float, limit: float) -> int:
    """:func:`nearest_aside` of the points ``ok`` (reachable and roomy) within ``limit`` [m]."""
    w = ok.shape[1]
    candidates = np.flatnonzero(ok.ravel() & (d <= limit))
    if candidates.size == 0:
        return -1
    # the samples that can come within gap of the grid, in buckets wider than gap
    cell = gap + 0.1
    x0, y0 = px[0] - gap - cell, py[0] - gap - cell
    bw = int((px[-1] + gap + cell - x0) / cell) + 1
    bh = int((py[-1] + gap + cell - y0) / cell) + 1
    bucket = np.full(centres.shape[0], -1, dtype=np.int64)
    count = np.zeros(bw * bh + 1, dtype=np.int64)
    for c in range(centres.shape[0]):
        cx, cy = centres[c, 0], centres[c, 1]
        if x0 <= cx < x0 + bw * cell and y0 <= cy < y0 + bh * cell:
            b = min(int((cy - y0) / cell), bh - 1) * bw + min(int((cx - x0) / cell), bw - 1)
            bucket[c] = b
            count[b + 1] += 1
    first = np.cumsum(count)
    fill = first[:-1].copy()
    members = np.empty(max(first[-1], 1), dtype=np.int64)
    for c in range(centres.shape[0]):
        if bucket[c] >= 0:
            members[fill[bucket[c]]] = c
            fill[bucket[c]] += 1
    dist = d[candidates]
    lo, hi = -np.inf, BAND
    while True:  # the candidates by bands of distance, each sorted (most answers are near)
        band = candidates[(dist > lo) & (dist <= hi)]
        for k in band[np.argsort(d[band], kind="mergesort")]:
            if _clear(px[k % w], py[k // w], centres, gap, members, first, x0, y0, cell,
                      bw, bh):
                return int(k)
        if hi >= dist.max():
            return -1
        lo, hi = hi, 2.0 * hi


@njit(cache=True)
def _clear(qx: float, qy: float, centres: np.ndarray, gap: float, members: np.ndarray,
           first: np.ndarray, x0: float, y0: float, cell: float, bw: int, bh: int) -> bool:
    """Whether ``(qx, qy)`` is not nearer than ``gap`` to one of ``centres``, of those in
    its bucket and the eight around it (``members[first[b]:first[b + 1]]``: bucket ``b``'s
    of the ``bw`` x ``bh`` buckets ``cell`` wide from ``(x0, y0)``)."""
    bx, by = int((qx - x0) / cell), int((qy - y0) / cell)
    for ny in range(max(by - 1, 0), min(by + 2, bh)):
        for nx in range(max(bx - 1, 0), min(bx + 2, bw)):
            b = ny * bw + nx
            for m in range(first[b], first[b + 1]):
                c = members[m]
                if np.hypot(qx - centres[c, 0], qy - centres[c, 1]) < gap:
                    return False
    return True
