"""Traffic directions on a map's one-lane corridors, as warehouses run them: one-way aisles.

Found once per map from the grid: a *lane* is a corridor too narrow for two robots to pass
side by side (no clearance of ``room`` [m] anywhere across it, the scheduler's test of a narrow
passage) between two places that have that room (*halls*: the cross aisles of a warehouse).
Lanes that join the same two halls are given alternating directions in their order across
(shelf rows: a robot enters an aisle at one end and leaves it at the other, and the next
aisle takes it back). Every other lane (a bridge: the only way between two halls,
as the one-lane aisle between two rooms; a dead end) stays two-way, where the timed
reservations batch it by direction (a convoy of one direction at a time, the others waiting
before its ends: :mod:`service.core.timed_traffic`). The directed map stays strongly
connected: each one-way lane's halls are joined both ways by its bundle (Robbins' theorem
orients every 2-edge-connected graph so; only its simplest case, parallel bundles, is used
here, not a general depth-first orientation: a ring of single lanes stays two-way).

The rule is a hard rule on the path: :meth:`Lanes.grid_for` gives a navigation the map with
virtual walls (``wall`` [m] deep inside a lane's mouth) where it must not go: the entry of the
lane it stands in (behind it: it leaves at the exit), the exit of the lane its goal lies in
(it enters at the entry), and both ends of every other one-way lane that does not lead from
the hall it sets out into to the hall it is bound for (so it passes a lane only in its
direction). A grid has no one-way cells, so the walls are per navigation: they cover one hop
between halls (a warehouse's two cross aisles; where no lane leads there directly, the other
lanes stay open), and a wall is left open where the start or the goal is within ``clear`` of
it (a pick face at an aisle's very end). The navigator plans and its controller drives on that
map; the robots' true map and the reservations are unchanged (one direction per lane leaves
them only robots following each other there). Departs from a warehouse's painted lanes in
that the cross aisles are not split into two lanes (keep right): they are wider than ``room``
and the reservations let robots pass side by side there.

Why directions rather than reservations alone: in a warehouse with random pick tasks the
shortest path into a pick aisle and out again is the same way both times, so every aisle
takes robots of both directions; the reservations then batch each aisle by direction, and a
robot coming out meets the next going in head-on at the mouth (traced in ``bench
fleet-traffic --trace``: 16 of the 40 deadlocks of the 32-robot warehouse in one cross
aisle, 18 in the aisles). One-way aisles remove the head-on meetings at the price of the
detour round the shelf row. Measured, that detour is the larger cost: the random pick tasks'
paths on the lanes are 1.49x (16 robots) / 1.61x (32) the shortest before any traffic, and
the fleet on them did worse than without (figures in ``TimedTrafficOptions.lanes``), so the
timed method keeps them off by default (``bench fleet-traffic --lanes`` runs them). One-way
aisles pay where cross aisles are frequent (short detours); here they are at the ends only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from .grid import GridMap

MIN_LENGTH = 2.0
"""[m] a narrow stretch shorter than this (a door, a gap between two obstacles) is no lane."""


@dataclass(frozen=True, slots=True)
class Lane:
    """One lane: its ``cells`` (boolean mask of the map), the ``walls`` at its two ends (masks
    of the lane's cells next to each end's mouth, walled off against a wrong-way entry), the
    hall at each end (``halls``: labels of the wide space), and ``way``: 0 from end 0 to end 1,
    1 from end 1 to end 0, -1 both ways."""

    cells: np.ndarray
    walls: tuple[np.ndarray, np.ndarray]
    halls: tuple[int, int]
    way: int = -1

    @property
    def entry(self) -> np.ndarray:
        """The wall at its entry end (a one-way lane only)."""
        return self.walls[self.way]

    @property
    def exit(self) -> np.ndarray:
        """The wall at its exit end (a one-way lane only)."""
        return self.walls[1 - self.way]


@dataclass
class Lanes:
    """The lanes of ``grid`` (module docstring), its ``halls`` (labels per cell, 0: none) and
    the walled maps given to navigations (one per set of walls, kept: a map has a handful)."""

    grid: GridMap
    lanes: list[Lane]
    halls: np.ndarray
    clear: float
    detour: float = math.inf
    _maps: dict[tuple[tuple[int, int], ...], GridMap] = field(default_factory=dict)

    @classmethod
    def of(cls, grid: GridMap, room: float, clear: float, wall: float = 0.2,
           detour: float = math.inf) -> Lanes:
        """The lanes of ``grid``: corridors without ``room`` [m] of clearance across them,
        at least ``MIN_LENGTH`` long and with two ends; ``clear`` [m]: a navigation's start or
        goal keeps this far from a wall it gets (else the wall is left open); ``wall`` [m]:
        the depth of a wall; ``detour`` [m]: the caller keeps to the lanes only where that
        makes a navigation's path at most this much longer (a soft rule; inf: always)."""
        res = grid.resolution
        free = ~grid.occupied
        wide = grid.exact_clearance >= room
        near = ndimage.distance_transform_edt(~wide) * res <= room + res  # the halls' reach
        halls, _ = ndimage.label(free & near)
        narrow, n = ndimage.label(free & ~near)
        ring = np.ones((3, 3), dtype=bool)
        deep = ndimage.distance_transform_edt(halls == 0) * res <= wall + 1e-9
        found: list[Lane] = []
        for k in range(1, n + 1):
            cells = narrow == k
            ys, xs = np.nonzero(cells)
            if math.hypot(np.ptp(xs), np.ptp(ys)) * res < MIN_LENGTH:
                continue
            mouth, m = ndimage.label(ndimage.binary_dilation(cells, ring) & (halls > 0), ring)
            if m != 2:
                continue  # a dead end, or a junction of more halls: two-way
            walls = tuple(ndimage.binary_dilation(mouth == e, ring, iterations=-1,
                                                  mask=cells & deep | (mouth == e)) & cells
                          for e in (1, 2))
            ends = tuple(int(np.bincount(halls[mouth == e]).argmax()) for e in (1, 2))
            found.append(Lane(cells, (walls[0], walls[1]), (ends[0], ends[1])))
        return cls(grid, _directed(found), halls, clear, detour)

    def grid_for(self, start: tuple[float, float], goal: tuple[float, float]) -> GridMap:
        """The map a navigation from ``start`` to ``goal`` [m] plans and drives on (module
        docstring): a lane the robot stands in is walled off behind it (its entry), a lane its
        goal lies in at its exit; of the other one-way lanes, those from the hall it sets out
        into to the hall it is bound for stay open and the rest are walled off at both ends
        (none of them, when no lane goes there directly: the rule covers one hop)."""
        here, there = self._lane_at(start), self._lane_at(goal)
        src, dst = self._hall(start, here, 1), self._hall(goal, there, 0)
        ways = [i for i, lane in enumerate(self.lanes) if lane.way >= 0]
        direct = [i for i in ways if (self.lanes[i].halls[self.lanes[i].way],
                                      self.lanes[i].halls[1 - self.lanes[i].way]) == (src, dst)]
        walls: set[tuple[int, int]] = set()
        if here is not None and here != there:
            walls.add((here, self.lanes[here].way))  # behind it
        if there is not None and here != there:
            walls.add((there, 1 - self.lanes[there].way))  # its exit
        if here is None or here != there:
            if src and dst and (src == dst or direct):
                walls |= {(i, e) for i in ways if i not in (here, there) and i not in direct
                          for e in (0, 1)}
        key = tuple(sorted(w for w in walls if self._far(self.lanes[w[0]].walls[w[1]],
                                                          start, goal)))
        if key not in self._maps:
            data = self.grid.data.copy()
            for i, e in key:
                data[self.lanes[i].walls[e]] = 100
            self._maps[key] = GridMap(data, self.grid.resolution, self.grid.origin,
                                      occupied_thresh=self.grid.occupied_thresh,
                                      unknown_is_occupied=self.grid.unknown_is_occupied)
        return self._maps[key]

    def _lane_at(self, point: tuple[float, float]) -> int | None:
        """The one-way lane ``point`` lies in, if any."""
        cx, cy = self._cells(np.array([point]))[0]
        return next((i for i, lane in enumerate(self.lanes)
                     if lane.way >= 0 and lane.cells[cy, cx]), None)

    def _hall(self, point: tuple[float, float], lane: int | None, end: int) -> int:
        """The hall ``point`` lies in; in a one-way ``lane``, the hall at its exit (``end``
        1) or its entry (0); 0: neither (a two-way lane, a pocket)."""
        if lane is not None:
            way = self.lanes[lane].way
            return self.lanes[lane].halls[way if end == 0 else 1 - way]
        cx, cy = self._cells(np.array([point]))[0]
        return int(self.halls[cy, cx])

    def against(self, points: np.ndarray) -> bool:
        """Whether a robot's track ``points`` ``(N, 2)`` [m] enters a one-way lane against its
        direction: it steps from outside the lane onto the lane's exit wall."""
        cells = self._cells(points)
        for lane in self.lanes:
            if lane.way < 0:
                continue
            on = lane.cells[cells[:, 1], cells[:, 0]]
            at_exit = lane.exit[cells[:, 1], cells[:, 0]]
            if (at_exit[1:] & ~on[:-1]).any():
                return True
        return False

    def _cells(self, points: np.ndarray) -> np.ndarray:
        c = np.floor(self.grid.world_to_grid(points) + 0.5).astype(np.int64)
        cells: np.ndarray = np.clip(c, 0, [self.grid.width - 1, self.grid.height - 1])
        return cells

    def _far(self, wall: np.ndarray, *points: tuple[float, float]) -> bool:
        ys, xs = np.nonzero(wall)
        at = self.grid.cells_to_world(np.column_stack([xs, ys]))
        return all(np.hypot(at[:, 0] - x, at[:, 1] - y).min() >= self.clear for x, y in points)


def _directed(lanes: list[Lane]) -> list[Lane]:
    """``lanes`` with directions (module docstring): alternating across each bundle of two or
    more joining the same two halls, in their order across (the centroids projected on the
    normal of the line between the halls' mouths); the rest both ways."""
    bundles: dict[tuple[int, int], list[int]] = {}
    for i, lane in enumerate(lanes):
        if lane.halls[0] != lane.halls[1]:
            bundles.setdefault((min(lane.halls), max(lane.halls)), []).append(i)
    out = list(lanes)
    for pair, members in bundles.items():
        if len(members) < 2:
            continue
        ends = [[_centroid(lanes[i].walls[e]) for e in (0, 1)] for i in members]
        along = np.mean([b - a for a, b in ends], axis=0)
        normal = np.array([-along[1], along[0]])
        across = [float(_centroid(lanes[i].cells) @ normal) for i in members]
        for rank, i in enumerate(np.argsort(across).tolist()):
            lane = lanes[members[i]]
            forward = lane.halls[0] == pair[0]  # end 0 at the bundle's first hall
            out[members[i]] = Lane(lane.cells, lane.walls, lane.halls,
                                   (rank % 2) ^ (not forward))
    return out


def _centroid(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()])
