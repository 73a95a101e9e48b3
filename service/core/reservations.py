"""Timed reservations along routes: each robot's timing along its own path, planned in priority
order against the space-time reservations of the robots before it.

The method, named here *timed reservations along routes*, follows

* prioritized planning (Erdmann & Lozano-Perez 1987; Silver 2005, cooperative A*): the robots
  plan one after another in a total priority order; each avoids the space-time reservations of
  those before it and then reserves its own;
* safe-interval path planning, SIPP (Phillips & Likhachev, ICRA 2011): at each place the time
  axis splits into *safe intervals* between the others' reservations; the search keeps the
  earliest arrival per (place, safe interval), and a robot waits only where the whole wait is
  safe;
* path-velocity decomposition (Kant & Zucker 1986): a robot keeps the path its global planner
  gave it and only its timing is planned (when it is where along the path; waits at samples);
* priority inheritance from PIBT (Okumura et al., IJCAI 2019 / AIJ 2022): a robot whose timing
  would wait where a higher robot passes it head-on (it would stand in that robot's way)
  inherits that robot's priority: it moves up right after it in the order and the plans from
  there on are made again (once per robot and update, and within ``replan_budget`` timings
  per robot in all, which bounds the backtracking), so the two pass each other together.
  And, as PIBT's inheritance for an occupied vertex: a robot whose timing would wait, before
  a place neither narrow nor in the standoff before one, for the place where a robot not
  planned yet stands now (reserved until that robot could start) lets that robot go first:
  it moves up right before the waiting one (neither inherited a priority yet in this plan),
  so it plans its way off before the other drives through, instead of finding no way out
  afterwards (measured in ``bench fleet-traffic``: the 16 random goals 1.32x -> 1.28x open,
  1.28x -> 1.26x in rooms; before a narrow place too it took the 32-robot warehouse to 29 of
  32 arrivals and 61 deadlocks, against 32 and 44).

Where it departs from them:

* Continuous space: the places are samples every ``spacing`` along each route; two samples
  conflict when closer than ``r_a + r_b + margin``. A reservation is the time window a robot's
  centre spends at a sample, widened by ``time_margin + time_growth * t`` (the robots follow
  their timing only approximately: the DWA drives them).
* Meeting head-on (directions within about 32 degrees of opposite in open space:
  ``head_on_cosine``; 18 where either sample is confined, in a corridor:
  ``confined_head_on_cosine``) where both samples have room for two footprints side by
  side is no conflict while both
  drive: the DWA passes the two side by side, paths are not lanes (waiting there is: see
  priority inheritance). In a narrow place (the caller marks a standoff before one narrow
  too) it is, so a one-lane aisle is
  used by one direction at a time and the others wait before its ends. Where two routes
  cross at an angle the gap is ``crossing_margin`` wider, so that a robot waiting there
  leaves room to those passing (``confined_margin`` wider still where a route is confined,
  as at a crossing of corridors; the caller decides where: ``Route.confined``).
* Crossing boxes (not in the papers above; the conflict-zone rule of intersection managers,
  e.g. Dresner & Stone's reservation-based intersections, applied to route samples): where
  two routes cross at an angle, the samples of each that conflict with the other are
  seeds; seeds joined by a conflict, or next to each other along a route, make one
  crossing, and a crossing all of whose seeds are walled in (``Route.walled``: walls near,
  a crossing of corridors; one reaching into open space, as in a wide hall, is left to the
  sample-by-sample conflicts) is a box. Each route's stretch through a box runs from its
  first seed there to its last. For
  two routes that cross in a box every sample of one's stretch conflicts with every sample
  of the other's: the box is one place from entry to exit, so a robot enters it only once
  every robot crossing its way there has left it, and waits outside (robots going the same
  way, or meeting head-on where there is room, still share it: the DWA passes them). A
  robot standing in a box goes before every robot outside it in the order (it holds the
  box; a robot that would wait inside it would jam the crossing). A stretch longer than
  ``box_length`` (crossings chained over a hall, as in a warehouse's cross aisle) keeps the
  sample-by-sample conflicts: a box is the size of one crossing. Measured in ``bench
  fleet-traffic``: the four-way intersection of 2 m corridors, 4 streams of 3, 3.12x solo
  time with 25 deadlocks -> 1.42x with none, the longest wait 36.8 -> 5.7 s.
* Where a robot stands now is reserved (its footprint) until it has planned; a robot that
  finds no safe timing holds where it got to and reserves that place for ever.
* Standing for ever at a goal, or without a route, counts only in narrow places: in open space
  the DWA drives around a robot standing there.
* Receding horizon, as windowed MAPF (Li et al., AAAI 2021): the plan covers the routes as
  far as the caller samples them (a lookahead), is made again at every update from where the
  robots stand, and only its first wait is executed (the robot holds before it).
* Speed modulation instead of a stop, as in the velocity-tuning half of path-velocity
  decomposition (Kant & Zucker 1986): SIPP's earliest-arrival timing drives to the last safe
  sample before a conflict and waits there; where every sample on the way there stays safe
  when the robot arrives later and the way is neither narrow nor a place it must not wait,
  the wait is spread over the way (constant speed, ``Timing.release`` the time it reaches
  the wait sample) and the reservations are those of the slower drive. Robots reach a
  crossing rolling instead of from a standstill, so a crossing is passed by robots one
  right after another at speed (measured in ``bench fleet-traffic``: the 8-robot circle
  1.38x -> 1.19x solo time, its deadlocks 3 -> 0).
* Not complete: a robot can end without a safe timing (it then holds and names the robot in
  the way); the caller's deadlock breaker and, below it, the DWA and the collision guard stay
  the last line of safety.

Deterministic: the result is a function of the routes and their order only (no clocks, no
randomness), so two processes given the same routes reserve the same space-time.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import reservation_kernels as kernels
from .options import Checked


@dataclass(frozen=True, slots=True)
class Route:
    """One robot's route ahead: ``points`` ``(k, 2)`` sampled along its path from where it
    stands, their distance ``s`` [m] along it, unit ``tangent`` ``(k, 2)``, ``narrow``: no room
    there to pass another robot side by side; ``radius`` [m], nominal ``speed`` [m/s],
    ``delay`` [s] before it can start (turning towards its path), ``brake`` [m] it needs to
    stop, ``ends``: the last point is its goal (it stays there), ``parked``: it does not move
    (a robot without a route: one point, reserved for ever); ``no_wait``: samples it may pass
    but not wait at (the standoff before a narrow passage, out of the way of those coming
    out); ``confined``: samples in a confined space (a corridor), where two routes crossing
    keep ``ReservationOptions.confined_margin`` more gap and meet head-on only within
    ``confined_head_on_cosine``; ``walled``: samples with walls near, where a crossing may be
    a crossing box (``None``: as ``confined``)."""

    robot_id: str
    points: np.ndarray
    s: np.ndarray
    tangent: np.ndarray
    narrow: np.ndarray
    radius: float
    speed: float = 0.5
    delay: float = 0.0
    brake: float = 0.0
    ends: bool = True
    parked: bool = False
    no_wait: np.ndarray | None = None
    confined: np.ndarray | None = None
    walled: np.ndarray | None = None


@dataclass(frozen=True, slots=True)
class Timing:
    """A robot's planned timing: ``arrive``/``leave`` [s from now] at each sample of its route
    up to ``reach`` (the last sample planned; ``leave`` is infinite where it stays), the first
    sample it ``wait``\\ s at (``None``: it drives through), the robot it waits for there
    (``blocker``) and whether that wait is before a narrow place (``passage``); ``feasible``:
    it found a timing that never enters a reservation (else it holds at ``reach``: ``blocker``
    is in its way); ``promoted``: it inherited a higher robot's priority; ``release`` [s from
    now]: its wait is spread over the way there (speed modulation): it reaches ``wait`` then,
    without stopping (0: it stops there, if it waits)."""

    robot_id: str
    arrive: np.ndarray
    leave: np.ndarray
    reach: int
    wait: int | None
    blocker: str | None
    passage: bool
    feasible: bool = True
    promoted: bool = False
    release: float = 0.0


@dataclass(frozen=True, slots=True)
class ReservationOptions(Checked):
    """margin: gap kept between two footprints [m]; time_margin: each reservation widened by
    this [s] on both sides, plus time_growth [s per s ahead]; wait_min: shorter waits are no
    wait [s]; crossing_margin: more gap [m] where two routes cross (neither the same way nor
    head-on): a robot waiting there leaves room to the robot passing, and to the robots it
    dodges (two meeting head-on pass side by side beside it); the gap widens each
    crossing's reservation in time by gap / speed / cos(half the crossing angle);
    head_on_cosine: two directions meet head-on where the cosine between them is below
    minus this, in open space (0.85: within about 32 degrees of opposite; with 0.95, 18
    degrees, the neighbours of a circle's opposite robot, 22.5 degrees off, cross at a
    shallow angle, which keeps two robots apart for five times as long as at a right angle:
    gap / speed / cos(78.75 degrees)). *The open-space setting* (the defaults:
    ``head_on_cosine=0.85``, ``crossing_margin=0.1``, ``confined_margin=0.2``: 0.3 m where
    confined, as before), measured in ``bench fleet-traffic --method timed``: the 16-robot
    circle 2.05x -> 1.27x solo time (0 deadlocks, longest wait 20.1 -> 1.2 s), the 32-robot
    one 2.68x -> 2.41x (3 -> 0 deadlocks), the 8-robot one 1.18x either way; it needs open
    space decided from the map (``TimedTrafficOptions.open_width``): with open space where
    the walls are 1.5 m away or more, the 16-robot warehouse went from 100 % arrival, 3
    deadlocks, 1.63x to 88 %, 14, 1.72x (its 3.6 m cross aisles counted as open space);
    with the cross aisles confined (no free disc 4 m across) it is the same as with the
    18-degree cone and 0.3 m everywhere (16 robots: 100 %, 3 deadlocks, 1.63x, 23:14 UTC),
    and every ``--quick`` row within 0.01x of it (swap 1.03x / 1.02x, 23:12-23:27 UTC);
    either half alone: the 16-robot circle 1.79x / 1.95x; a 0.75 cone: 5 deadlocks there;
    confined_head_on_cosine: the same where either sample is confined (0.95: about 18
    degrees, as before: the wider cone was measured in open space only, the circles);
    replan_budget: priority
    inheritance plans at most this many timings per moving robot in one plan (a promotion
    that would exceed it is not made: the cost of one plan stays linear in the robots);
    confined_margin: more gap still [m] where two routes cross and one of them is confined
    (``Route.confined``): a robot waiting at a crossing of corridors leaves the robots
    passing it room to get by in the DWA, which has no room to swerve there (0.2 m: the
    open-space setting, see head_on_cosine; measured in ``bench
    fleet-traffic`` on a 0.3 m crossing margin, 0.3 m more takes the four-way intersection of
    2 m corridors from 25 to 11 deadlocks and 3.12x to 2.06x, and leaves the swap, the
    corridor, the aisle and the 8-robot circle within their targets, but the 16 random goals
    in rooms (1.6 m doors) go 1.33x -> 1.62x with 3 deadlocks, 8 in rooms 1.12x -> 1.17x;
    0.5 m: the intersection 21 deadlocks, 2.75x; 0.3 m everywhere, open space too, the
    8-robot circle 1.34x); crossing_boxes:
    where two routes cross in a walled-in place (``Route.walled``), each one's stretch
    through the crossing is
    one place for the other (module docstring: crossing boxes); box_length: a
    route's stretch through a box longer than this [m] keeps the conflicts sample by sample
    (the four-way intersection's stretches are at most 3.0 m; 3.0 lost one robot of 12
    there on the few a hair longer)."""

    POSITIVE = ("replan_budget", "box_length", "head_on_cosine", "confined_head_on_cosine")
    NON_NEGATIVE = ("margin", "time_margin", "time_growth", "wait_min", "crossing_margin",
                    "confined_margin")

    margin: float = 0.15
    time_margin: float = 0.3
    time_growth: float = 0.03
    wait_min: float = 0.3
    crossing_margin: float = 0.1
    replan_budget: float = 2.0
    confined_margin: float = 0.2
    crossing_boxes: bool = True
    box_length: float = 4.0
    head_on_cosine: float = 0.85
    confined_head_on_cosine: float = 0.95


def plan(routes: Sequence[Route], options: ReservationOptions = ReservationOptions()
         ) -> dict[str, Timing]:
    """Every moving route's timing, planned in the order of ``routes`` (highest priority
    first; parked routes are reservations only), with priority inheritance (module
    docstring); the result lists them in the order finally planned. The loops run in
    :mod:`service.core.reservation_kernels` over the routes' samples stacked."""
    return Planner(options)(routes)


@dataclass
class Planner:
    """:func:`plan` with the latest routes' conflicts kept: the routes are stacked in the
    order of their robots' ids (the priority order is the kernels' ``order``, the ties go by
    id either way), so the conflicting sample pairs are a function of the routes alone, and
    called again with the same routes (every route's samples and fields equal: robots
    standing still between two control periods, in any priority order) it plans without
    finding them again. Any route changed: they are found afresh (each sample's others in
    ascending order, :func:`~service.core.reservation_kernels.conflicts`: the timings read in
    memory order, the plan kernel 3.9 -> 2.9 ms in the 50-robot scene)."""

    options: ReservationOptions = ReservationOptions()
    _key: tuple[np.ndarray, ...] = ()
    _conflicts: tuple[np.ndarray, ...] = ()

    def __call__(self, routes: Sequence[Route]) -> dict[str, Timing]:
        """The timings of ``routes`` (:func:`plan`)."""
        if not routes:
            return {}
        by_id = sorted(range(len(routes)), key=lambda r: routes[r].robot_id)
        mine = [routes[r] for r in by_id]  # rank: the index
        stacked = _Stacked.of(mine)
        key = stacked.key()
        if not (len(key) == len(self._key) and all(
                np.array_equal(a, b) for a, b in zip(key, self._key, strict=True))):
            self._conflicts, self._key = _conflicts(stacked, self.options), key
        start, other, close, passable, inside = self._conflicts
        place = np.empty(len(routes), dtype=np.int64)
        place[by_id] = np.arange(len(routes))
        order = place[[not r.parked for r in routes]]
        order = np.concatenate([order[inside[order]], order[~inside[order]]])
        o = self.options
        f = stacked.fields
        order, arrive, leave, result, release = kernels.plan(
            order, stacked.offset, stacked.s, stacked.narrow, stacked.no_wait, stacked.owner,
            f[:, 1].copy(), f[:, 2].copy(), f[:, 3].copy(), f[:, 4] != 0.0, f[:, 5] != 0.0,
            np.arange(len(routes)), start, other, close, passable,
            o.time_margin, o.time_growth, o.wait_min, o.replan_budget)
        out = {}
        offset, rows, released = stacked.offset.tolist(), result.tolist(), release.tolist()
        for i in order.tolist():  # views of this plan's own arrays
            reach, wait, blocker, passage, feasible, promoted = rows[i]
            a, b = offset[i], offset[i + 1]
            out[mine[i].robot_id] = Timing(
                mine[i].robot_id, arrive[a:b], leave[a:b], reach,
                None if wait < 0 else wait, None if blocker < 0 else mine[blocker].robot_id,
                bool(passage), bool(feasible), bool(promoted), released[i])
        return out


@dataclass(frozen=True, slots=True)
class _Stacked:
    """The routes' samples stacked (``offset``: each route's first; ``owner``: each sample's
    route) and their per-route fields, as the kernels read them."""

    offset: np.ndarray
    owner: np.ndarray
    points: np.ndarray
    tangent: np.ndarray
    s: np.ndarray
    narrow: np.ndarray
    no_wait: np.ndarray
    confined: np.ndarray
    walled: np.ndarray
    fields: np.ndarray  # per route: radius, speed, delay, brake, ends, parked

    @staticmethod
    def of(routes: Sequence[Route]) -> _Stacked:
        """``routes`` stacked in their order."""
        sizes = [len(r.points) for r in routes]
        offset = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        confined = np.concatenate([np.zeros(len(r.points), dtype=bool) if r.confined is None
                                   else r.confined for r in routes]).astype(bool)
        return _Stacked(
            offset, np.repeat(np.arange(len(routes)), sizes),
            np.vstack([r.points for r in routes]).astype(float),
            np.vstack([r.tangent for r in routes]).astype(float),
            np.concatenate([r.s for r in routes]).astype(float),
            np.concatenate([r.narrow for r in routes]).astype(bool),
            np.concatenate([np.zeros(len(r.points), dtype=bool) if r.no_wait is None
                            else r.no_wait for r in routes]).astype(bool),
            confined,
            np.concatenate([confined[offset[i]:offset[i + 1]] if r.walled is None
                            else r.walled for i, r in enumerate(routes)]).astype(bool),
            np.array([(r.radius, r.speed, r.delay, r.brake, r.ends, r.parked)
                      for r in routes], dtype=float))

    def key(self) -> tuple[np.ndarray, ...]:
        """The arrays the conflicts are a function of."""
        return (self.offset, self.points, self.tangent, self.s, self.narrow, self.confined,
                self.walled, self.fields[:, [0, 5]])


def _conflicts(stacked: _Stacked, options: ReservationOptions) -> tuple[np.ndarray, ...]:
    """The conflicting sample pairs of the ``stacked`` routes (CSR: ``start``, ``other``,
    ``close``, ``passable``; :func:`~service.core.reservation_kernels.conflicts`), those of
    the crossing boxes added, and per route whether it stands in a box now (``inside``)."""
    confined, radius = stacked.confined, stacked.fields[:, 0].copy()
    parked = stacked.fields[:, 5] != 0.0
    crossing = options.crossing_margin + options.confined_margin * confined
    start, other, close, passable, crossed = kernels.conflicts(
        stacked.points, stacked.tangent, stacked.narrow, stacked.owner, radius, parked,
        options.margin, crossing.astype(float),
        -np.where(confined, options.confined_head_on_cosine, options.head_on_cosine))
    inside = np.zeros(len(radius), dtype=bool)
    if options.crossing_boxes and stacked.walled.any():
        eu, ev, inside = kernels.boxes(stacked.offset, stacked.s, stacked.walled, start, other,
                                       crossed, options.box_length)
        if eu.size:
            start, other, close, passable = _with_pairs(start, other, close, passable, eu, ev)
        else:
            inside = np.zeros(len(radius), dtype=bool)
    return start, other, close, passable, inside


def _with_pairs(start: np.ndarray, other: np.ndarray, close: np.ndarray, passable: np.ndarray,
                eu: np.ndarray, ev: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The conflicts (CSR, as :func:`~service.core.reservation_kernels.conflicts` gives them:
    each row ascending) with the pairs ``(eu[k], ev[k])`` added both ways (neither close nor
    passable; each row still ascending, a pair found already first)."""
    n = start.size - 1
    rows = np.concatenate([np.repeat(np.arange(n), np.diff(start)), eu, ev])
    others = np.concatenate([other, ev, eu])
    by_row = np.argsort(rows * n + others, kind="stable")
    added = np.zeros(2 * eu.size, dtype=bool)
    return (np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n))]).astype(np.int64),
            others[by_row], np.concatenate([close, added])[by_row],
            np.concatenate([passable, added])[by_row])
