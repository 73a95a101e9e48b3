"""What the robot has seen that the map does not have.

The sensor reports every return, known walls included. A return (the centre of a reported
circle) belongs to the map when it lies within 1 % of a cell of an occupied cell (or outside the
map); such returns are dropped (the controller has the map already). The others go to the
controller and into the memory: one return per control-grid cell, the return nudged a hair
further along its ray from the robot so that it lies in the obstacle; forgotten after
``obstacle_memory`` seconds, or as soon as a ray from the robot to a current return passes
through it (the obstacle has moved; re-plans still count it for ``hold`` seconds, below), when
the track it belongs to turns out to be moving
(:mod:`.movers`: moving returns are never remembered, and those remembered before their track
was known to move are forgotten then), or when a recovery clears the memory. Re-planning adds the
memory to the maps (:meth:`discs`): to the planning grid as discs of ``obstacle_inflation``
(:meth:`GridMap.with_discs`), to the controller's lookup as the returns' own circles
(:meth:`~service.core.dwa.costmap.StaticClearance.with_circles`).

Hysteresis: a return forgotten because a ray passed it is *held* for ``hold`` seconds: the
re-plans ahead (:meth:`discs` with ``held=True``) still plan around it, the controller and the
blocked-path check no longer see it, and seeing it again makes it remembered as before. A ray
grazing a round obstacle passes within half a control cell of returns on its near side, so
without the hold a way found blocked was re-opened a step later, taken, seen blocked again:
on the navigation benchmark two static scenes switched between two ways every second until
``max_time`` (one with 102 re-plans). Only what is known to stand is held: a return of a static
track (the tracker, :mod:`.movers`, gives every remembered return its track; those of a track
that turns moving are dropped from the hold too). A return remembered without a track (the
navigator without tracking) may be a mover that walked off, and holding it made re-plans go
round where a mover had been for ``hold`` seconds: on the mover scenes of the navigation
benchmark with the tracker off, random walkers arrived in 2 of 3 runs with the hold and in 3 of
3 without.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import overload

import numpy as np
from numba import njit

from ..grid import GridMap
from ..types import Obstacle, RobotState

_NUDGE = 1e-3  # cells: how far past a return its cell is looked up
_NEAR = 1e-2  # cells: a return this close to an obstacle cell belongs to the map


class Returns(Sequence[Obstacle]):
    """A sensor report's circles as one array ``array`` ``(N, 5)`` (``x, y, radius, vx, vy``)
    that reads as a sequence of :class:`Obstacle` (each made when it is read). A range sensor
    reports every return, the map's walls included: tens per report, most of which the memory
    drops (module docstring). The memory (:meth:`ObstacleMemory.unknown`) and the control
    plane's filters read the array, so only the returns that the map does not have become
    objects, instead of every return of every report."""

    __slots__ = ("array",)

    def __init__(self, array: np.ndarray) -> None:
        self.array = np.asarray(array, dtype=float).reshape(-1, 5)

    def __len__(self) -> int:
        return len(self.array)

    @overload
    def __getitem__(self, index: int) -> Obstacle: ...

    @overload
    def __getitem__(self, index: slice) -> Returns: ...

    def __getitem__(self, index: int | slice) -> Obstacle | Returns:
        if isinstance(index, slice):
            return Returns(self.array[index])
        return Obstacle(*self.array[index].tolist())

    def __iter__(self) -> Iterator[Obstacle]:
        return (Obstacle(*row) for row in self.array.tolist())

    def where(self, keep: np.ndarray) -> Returns:
        """The returns where the boolean mask ``keep`` ``(N,)`` is true."""
        return Returns(self.array[keep])


def circle_array(obstacles: Sequence[Obstacle]) -> np.ndarray:
    """``obstacles`` as an array ``(N, 5)`` (``x, y, radius, vx, vy``): a :class:`Returns`'s
    own, else one built from the objects."""
    if isinstance(obstacles, Returns):
        return obstacles.array
    return np.array([(o.x, o.y, o.radius, o.vx, o.vy) for o in obstacles],
                    dtype=float).reshape(-1, 5)


class ObstacleMemory:
    """The sensed-return filter and memory of one navigation on ``grid`` (planning) and
    ``control`` (the controller's base grid)."""

    def __init__(self, grid: GridMap, control: GridMap, forget_after: float | None,
                 inflation: float, hold: float = 0.0) -> None:
        self.grid = grid
        self.hold = hold
        self.control = control
        self.forget_after = forget_after
        self.inflation = inflation
        # cell -> x, y, radius, time remembered, id of the return's track (-1: none)
        self.cells: dict[tuple[int, int], tuple[float, float, float, float, int]] = {}
        # cell -> x, y, radius, time seen through, track id: the returns re-plans still hold
        self.held: dict[tuple[int, int], tuple[float, float, float, float, int]] = {}
        self.sensed = np.zeros((0, 5))  # x, y, radius, vx, vy: the latest step's sensed circles
        self._circles: np.ndarray | None = None  # ``cells`` as an array, until they change
        self._near = _NEAR * grid.resolution * np.array([(0, 0), (-1, -1), (-1, 1), (1, -1),
                                                         (1, 1)])  # probes around a return

    def __len__(self) -> int:
        return len(self.cells)

    def circles(self) -> np.ndarray:
        """The remembered returns ``(M, 3)`` (``x, y, radius`` [m], in the order of
        ``cells``): made once per change of the memory for its several readers in a step
        (read-only)."""
        if self._circles is None:
            self._circles = np.array([v[:3] for v in self.cells.values()],
                                     dtype=float).reshape(-1, 3)
            self._circles.flags.writeable = False
        return self._circles

    def sense(self, state: RobotState, obstacles: Sequence[Obstacle],
              now: float) -> list[Obstacle]:
        """The obstacles the map does not have; remembers their cells."""
        arr, probe, unknown = self.unknown(state, obstacles, now)
        self.remember(probe[unknown], arr[unknown, 2], now)
        self.sensed = np.column_stack([arr[unknown, :3], np.zeros((unknown.size, 2))])
        return [obstacles[int(i)] for i in unknown]

    def unknown(self, state: RobotState, obstacles: Sequence[Obstacle], now: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The report as an array ``(N, 5)`` (``x, y, radius, vx, vy``), its probe points
        ``(N, 2)`` (nudged along their rays) and the indices of the returns the map does not
        have (finite ones only); forgets remembered returns that a ray passes through (at
        ``now`` [s])."""
        arr = circle_array(obstacles)
        if not len(arr):
            return arr, np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
        grid = self.grid
        probe, finite, unknown = _probes(arr, state.x, state.y, _NUDGE * grid.resolution,
                                         self._near, float(grid.origin[0]),
                                         float(grid.origin[1]), grid.resolution, grid.occupied)
        self._clear_seen_through(state, probe[finite], now)
        return arr, probe, np.flatnonzero(unknown)

    def remember(self, probe: np.ndarray, radius: np.ndarray, now: float,
                 track: np.ndarray | None = None) -> None:
        """Remember the returns at the probe points ``(k, 2)`` (radii ``(k,)``; ``track``: the
        id of each one's track, if known), one per control cell."""
        if len(probe) == 0:
            return
        cx, cy = cells(self.control, probe)
        ids = np.full(len(probe), -1) if track is None else track
        self._circles = None
        for i in range(len(probe)):
            self.held.pop((int(cx[i]), int(cy[i])), None)
            self.cells[(int(cx[i]), int(cy[i]))] = (float(probe[i, 0]), float(probe[i, 1]),
                                                    float(radius[i]), now, int(ids[i]))

    def forget_tracks(self, ids: np.ndarray) -> int:
        """Forget the remembered returns of the tracks ``ids``; how many were forgotten."""
        if len(ids) == 0 or not self.cells:
            return 0
        gone = set(int(i) for i in ids)
        self.held = {k: v for k, v in self.held.items() if v[4] not in gone}
        before = len(self.cells)
        self.cells = {k: v for k, v in self.cells.items() if v[4] not in gone}
        if len(self.cells) < before:
            self._circles = None
        return before - len(self.cells)

    def clear(self) -> int:
        """Forget every remembered return; how many were forgotten."""
        n = len(self.cells)
        self.cells.clear()
        self.held.clear()
        self._circles = None
        return n

    def discs(self, state: RobotState, now: float, keep_out: float,
              goal: tuple[float, float] | None = None, goal_room: float = 0.0,
              extra: Sequence[Obstacle] = (), held: bool = False
              ) -> tuple[np.ndarray, np.ndarray]:
        """What a re-plan adds to the maps, ``(control circles, planning discs)``, each
        ``(k, 3)`` of ``x, y, radius`` [m]: the remembered returns, none within ``keep_out``
        [m] of the robot (the footprint), and none whose disc would come within ``goal_room``
        [m] of ``goal`` (a return there is most likely something that moves, such as another
        robot, and the controller avoids it when the robot gets there). ``extra``: circles
        added for this plan only, not remembered (other robots to plan around; in the planning
        grid each one's disc is its radius plus ``inflation``). Forgets the returns older than
        ``obstacle_memory`` first. A snapshot: the maps may be made from it on another thread."""
        if self.forget_after is not None:
            before = len(self.cells)
            self.cells = {k: v for k, v in self.cells.items() if now - v[3] <= self.forget_after}
            if len(self.cells) < before:
                self._circles = None
        gx, gy = goal if goal is not None else (math.inf, math.inf)
        room = goal_room + self.inflation
        kept = np.array([v[:3] for v in self.cells.values()
                         if math.hypot(v[0] - state.x, v[1] - state.y) > keep_out
                         and math.hypot(v[0] - gx, v[1] - gy) > room + v[2]]).reshape(-1, 3)
        self.held = {k: v for k, v in self.held.items() if now - v[3] <= self.hold}
        plan = np.vstack([kept[:, :2], self._held_points(state, keep_out, gx, gy, room)]) \
            if held else kept[:, :2]
        plan_discs = np.column_stack([plan, np.full(len(plan), self.inflation)])
        if extra:
            more = np.array([(o.x, o.y, o.radius) for o in extra], dtype=float)
            kept = np.vstack([kept, more])
            plan_discs = np.vstack([plan_discs, more + (0.0, 0.0, self.inflation)])
        return kept, plan_discs

    def _held_points(self, state: RobotState, keep_out: float, gx: float, gy: float,
                     room: float) -> np.ndarray:
        """The held returns ``(k, 2)`` outside the footprint and the goal's room."""
        return np.array([v[:2] for v in self.held.values()
                         if math.hypot(v[0] - state.x, v[1] - state.y) > keep_out
                         and math.hypot(v[0] - gx, v[1] - gy) > room + v[2]]).reshape(-1, 2)

    def _clear_seen_through(self, state: RobotState, returns: np.ndarray,
                            now: float) -> None:
        """Forget remembered returns that a ray from the robot to a current return passes (more
        than a control cell before its end): whatever was there has moved away (held for
        re-plans from ``now``, module docstring)."""
        if not self.cells or len(returns) == 0:
            return
        passed = _passed(self.circles(), returns, state.x, state.y,
                         0.5 * self.control.resolution, self.control.resolution)
        if not passed.any():
            return
        keys = list(self.cells)
        for i in np.flatnonzero(passed):
            x, y, r, _, track = self.cells.pop(keys[i])
            if self.hold > 0 and track >= 0:
                self.held[keys[i]] = (x, y, r, now, track)
        self._circles = None


@njit(cache=True)
def _passed(remembered: np.ndarray, returns: np.ndarray, x: float, y: float, half: float,
            cell: float) -> np.ndarray:
    """Which ``remembered`` returns ``(M, 2+)`` a ray from ``(x, y)`` to one of ``returns``
    ``(N, 2)`` passes within ``half`` [m] across and more than ``cell`` [m] before its end."""
    m, n = remembered.shape[0], returns.shape[0]
    out = np.zeros(m, dtype=np.bool_)
    for j in range(n):
        rx, ry = returns[j, 0] - x, returns[j, 1] - y
        length = math.hypot(rx, ry)
        scale = max(length, 1e-12)
        for i in range(m):
            if out[i]:
                continue
            px, py = remembered[i, 0] - x, remembered[i, 1] - y
            along = (px * rx + py * ry) / scale
            across = abs(px * ry - py * rx) / scale
            out[i] = across < half and along > 0 and along < length - cell
    return out


@njit(cache=True)
def _probes(arr: np.ndarray, x: float, y: float, nudge: float, near: np.ndarray, ox: float,
            oy: float, res: float, occupied: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each return ``(N, 5)`` seen from ``(x, y)``: its probe point ``(N, 2)`` (nudged
    ``nudge`` [m] further along its ray; ``(0, 0)`` for a return that is not finite), whether
    it is finite and whether it is unknown to the map: none of its probes ``near`` (offsets
    ``(P, 2)`` [m]) lies in an obstacle cell of ``occupied`` (origin ``ox, oy``, cells of
    ``res`` [m]) or outside it. The numpy expressions of the earlier version, per return."""
    n = arr.shape[0]
    h, w = occupied.shape
    probe = np.zeros((n, 2))
    finite = np.zeros(n, dtype=np.bool_)
    unknown = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        if not np.isfinite(arr[i]).all():
            continue
        finite[i] = True
        rx, ry = arr[i, 0] - x, arr[i, 1] - y
        dist = math.hypot(rx, ry)
        sx, sy = (rx / dist * nudge, ry / dist * nudge) if dist > 0 else (0.0, 0.0)
        px, py = arr[i, 0] + sx, arr[i, 1] + sy
        probe[i, 0], probe[i, 1] = px, py
        known = False
        for k in range(near.shape[0]):
            cx = math.floor((px + near[k, 0] - ox) / res)
            cy = math.floor((py + near[k, 1] - oy) / res)
            if not (0 <= cx < w and 0 <= cy < h) or occupied[cy, cx]:
                known = True
                break
        unknown[i] = not known
    return probe, finite, unknown


def cells(grid: GridMap, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cell indices of finite world points ``(N, 2)`` (the fast path of ``world_to_cell``)."""
    c = np.floor((points - grid.origin[:2]) / grid.resolution).astype(np.int64)
    return c[:, 0], c[:, 1]
