"""Fleet traffic: the other robots as moving obstacles, and a yield rule for paths that conflict.

Pure functions and one small stateful scheduler over plain values; the control plane gathers the
robots of one map once per control period and asks :meth:`TrafficScheduler.update` for every
robot's :class:`Decision`.

The rule, chosen to be explainable in a few sentences (Open-RMF-like negotiation of whole
schedules is out of scope):

* **Prediction.** Every other robot is a circle of its footprint radius moving at its current
  velocity (``v`` along its heading), which the DWA critics already predict at constant velocity
  over their horizon. A robot whose odometry is stale is kept at its last pose with zero velocity,
  never dropped.
* **Stretches.** A navigating robot's next stretch is its remaining path from where it stands,
  ``lookahead`` seconds long at its nominal speed, extended to the end of any *narrow passage* it
  enters: a stretch of path whose clearance (distance to the nearest static obstacle) leaves no
  room for two footprints side by side (``clearance < r_a + 2 r_b + margin``); near its goal
  only when the other robot does not find room on both sides across the path (a goal before a
  wall, such as the end of a room, is where a robot stops, not a passage). Each sample has the
  time the robot reaches it at its nominal speed.
* **Conflicts** between two navigating robots ``a`` and ``b``: points of their stretches closer
  than ``r_a + r_b + margin``.
  - In a narrow passage that they traverse in opposite directions: a *passage* conflict, whatever
    the times (they cannot pass each other in there).
  - Otherwise only when both reach those points within ``crossing_window`` seconds of each
    other; robots going the same way (``cos > 0.7``) only when they would be there together
    (merging; a robot following another at a safe headway is no conflict: the DWA keeps the
    distance). Meeting within about 18 degrees of opposite directions is *head-on*, any other
    angle a *crossing*.
  - Two robots meeting head-on in open space with no other conflict pass each other (the DWA
    avoids the other moving circle); in a crowd, head-on is handled like a crossing.
* **Priority** (stable): the robot already inside the conflict zone (in the passage; for a
  crossing, on the other's route, where standing would block it), then the one with more
  distance remaining, then the smaller id. The winner of a pair is kept while their conflict
  lasts (and ``memory`` seconds after), so that it does not flip as their distances change.
  The other one *yields*: it holds (brakes to zero in its dynamic window) before ``hold_at``
  [m] along its path until the conflict is gone: ``passage_standoff`` before the passage (the
  robot coming out has room to pass it there), or ``crossing_standoff`` before its footprint
  would touch the winner's *whole* remaining route (so that it never waits where the winner
  is going to pass later; a robot already on it holds where it stands).
* **Cost.** One update computes every stretch in one batch, the conflicts of all candidate
  pairs (bounding boxes that come close) and the hold distances in one numba call each
  (:mod:`.traffic_kernels`), so that 200 robots on one map take a few milliseconds.
* **Deadlock.** Robot ``a`` waits for ``b`` when it stands still (below ``still_speed``) and
  yields to ``b`` or has ``b``'s footprint on its stretch (a robot standing in its way,
  navigating or not). Waiting continuously for longer than ``deadlock_timeout`` is a deadlock
  (a cycle of such waits is the usual case, but a short wait is normal traffic, so only the
  duration counts; a robot queueing that long for one that drives slowly by is re-planned
  too, which in the benchmark's crowds pays off): of the waiting robot and those it waits
  for, the one that broke the fewest deadlocks so far, then with less distance remaining, then
  the larger id, re-plans around the others (``replan_around``) and has the *right of way* for
  ``deadlock_timeout``: everybody yields to it while it drives its new way. When that does not
  help (it cannot move either: say, the other stands on its goal), the next deadlock is broken
  by another robot of the group.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Container, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from . import traffic_kernels as kernels
from .nav.navigator import FusionNavigator
from .options import Checked
from .types import Obstacle

Clearance = Callable[[np.ndarray], np.ndarray]
"""Distance [m] from world points ``(k, 2)`` to the nearest static obstacle."""

PASSAGE, CROSSING, HEAD_ON = "passage", "crossing", "head-on"
_SAME_WAY = 0.7  # cosine between two directions above which they are the same way
_HEAD_ON = -0.95  # cosine below which they meet head-on (within about 18 degrees)


@dataclass(frozen=True, slots=True)
class TrafficOptions(Checked):
    """lookahead: how far ahead a stretch reaches [s at the robot's speed]; margin: gap kept
    between two footprints [m]; crossing_window: two robots reaching a common point within this
    of each other conflict [s]; deadlock_timeout: waiting longer than this is a deadlock [s];
    spacing: sample spacing of the stretches [m]; max_passage: longest narrow passage a stretch
    is extended through [m]; still_speed: below this a robot counts as standing [m/s];
    passage_standoff, crossing_standoff: how much further back than the conflict a robot
    yielding at a passage, at a crossing, holds [m]."""

    POSITIVE = ("lookahead", "crossing_window", "deadlock_timeout", "spacing", "max_passage",
                "still_speed")
    NON_NEGATIVE = ("margin", "passage_standoff", "crossing_standoff")

    lookahead: float = 6.0
    margin: float = 0.15
    crossing_window: float = 3.0
    deadlock_timeout: float = 8.0
    spacing: float = 0.1
    max_passage: float = 30.0
    still_speed: float = 0.05
    passage_standoff: float = 1.0
    crossing_standoff: float = 0.5


@dataclass(frozen=True, slots=True)
class Agent:
    """One robot as the fleet sees it: pose ``x, y`` [m], heading ``theta`` [rad], speed ``v``
    [m/s], footprint ``radius`` [m]; when navigating, ``path`` ``(k, 2)`` the waypoints still
    ahead [m], ``speed`` its nominal speed [m/s] and ``distance_remaining`` [m]; ``stale``: its
    odometry is older than the timeout (kept at its last pose, zero velocity)."""

    robot_id: str
    x: float
    y: float
    theta: float = 0.0
    v: float = 0.0
    radius: float = 0.2
    path: np.ndarray | None = None
    speed: float = 0.5
    distance_remaining: float = 0.0
    stale: bool = False

    @property
    def navigating(self) -> bool:
        return self.path is not None and len(self.path) > 0 and not self.stale


class Route(NamedTuple):
    """What the traffic rule needs of a navigation: ``path`` ``(k, 2)`` its waypoints still ahead
    [m] (``None`` for none), its nominal ``speed`` [m/s] and ``distance_remaining`` [m]. A named
    tuple (immutable, and it unpacks as ``path, speed, remaining``)."""

    path: np.ndarray | None
    speed: float
    distance_remaining: float


NO_ROUTE = Route(None, 0.5, 0.0)
"""The route of a robot that is not navigating (``Agent``'s defaults)."""


def route_of(navigator: FusionNavigator) -> Route:
    """``navigator``'s route: its waypoints still ahead (from its current key point; none before
    it has a plan), its nominal speed (``max_speed``) and the distance remaining."""
    waypoints = navigator.waypoints
    status = navigator.status
    i = status.current_key_point
    if waypoints is None or not 0 <= i < len(waypoints):
        return NO_ROUTE
    return Route(np.asarray(waypoints[i:], dtype=float), navigator.dwa_options.max_speed,
                 status.distance_remaining)


def as_obstacle(agent: Agent) -> Obstacle:
    """``agent`` as a moving circle at its constant velocity (a stale one standing still)."""
    v = 0.0 if agent.stale else agent.v
    return Obstacle(agent.x, agent.y, agent.radius, v * math.cos(agent.theta),
                    v * math.sin(agent.theta))


@dataclass(frozen=True, slots=True)
class Stretch:
    """Samples ``points`` ``(k, 2)`` of a robot's next stretch, their distance ``s`` along it
    [m], arrival time ``t`` [s], unit tangent ``tangent`` ``(k, 2)`` and whether each lies in a
    ``narrow`` passage (no room there for the partner beside the robot)."""

    points: np.ndarray
    s: np.ndarray
    t: np.ndarray
    tangent: np.ndarray
    narrow: np.ndarray


@dataclass(frozen=True, slots=True)
class Stretches:
    """The stretches of the robots of one update packed end to end (:mod:`.traffic_kernels`):
    robot ``i``'s remaining path from where it stands, sampled every ``spacing`` up to its
    ``lookahead`` plus ``max_passage`` (``points`` ``(N, 2)``, their ``s`` [m], ``t`` [s at its
    nominal speed], unit ``tangent`` ``(N, 2)``) in rows ``off[i]:off[i + 1]``; for a partner
    of radius ``radii[r]`` [m] its stretch is the first ``length[r, i]`` of them, and
    ``narrow[r]`` ``(N,)`` says which lie in a narrow passage; its route (the part
    :func:`hold_distance` reads) the first ``route[i]``. ``radius`` ``(n,)`` [m] and ``rank``
    ``(n,)`` (the row of ``radii`` of each one's radius), ``xy`` ``(n, 2)`` [m] and nominal
    ``speed`` ``(n,)`` [m/s] of the robots themselves."""

    radii: np.ndarray
    radius: np.ndarray
    rank: np.ndarray
    off: np.ndarray
    points: np.ndarray
    s: np.ndarray
    t: np.ndarray
    tangent: np.ndarray
    narrow: np.ndarray
    length: np.ndarray
    route: np.ndarray
    xy: np.ndarray
    speed: np.ndarray

    def stretch(self, i: int, r: int) -> Stretch:
        """Robot ``i``'s stretch for a partner of radius ``radii[r]`` (views)."""
        a, b = self.off[i], self.off[i] + self.length[r, i]
        return Stretch(self.points[a:b], self.s[a:b], self.t[a:b], self.tangent[a:b],
                       self.narrow[r, a:b])

    def route_points(self, i: int) -> np.ndarray:
        """Robot ``i``'s route: its remaining path sampled up to ``max_passage`` [m]."""
        return self.points[self.off[i]:self.off[i] + self.route[i]]


def stretches(agents: Sequence[Agent], clearance: Clearance, radii: Sequence[float],
              options: TrafficOptions) -> Stretches:
    """The next stretch of every one of the navigating ``agents`` (see the module docstring)
    for a partner of each of ``radii`` [m], sampled every ``options.spacing``: ``lookahead``
    seconds of its path, extended through a narrow passage it has entered by then. The
    resampling is one kernel call; ``clearance`` is asked once for the samples within every
    robot's lookahead and once for the rest of those that end in a passage."""
    n = len(agents)
    paths = [np.asarray(a.path, dtype=float).reshape(-1, 2) for a in agents]
    path_off = np.zeros(n + 1, dtype=np.int64)
    path_off[1:] = np.cumsum([len(p) for p in paths])
    path = np.concatenate(paths) if paths else np.zeros((0, 2))
    rows = np.array([(a.x, a.y, a.speed, a.radius) for a in agents], dtype=float).reshape(-1, 4)
    start, nominal, radius = (np.ascontiguousarray(rows[:, :2]),  # built once per update
                              np.ascontiguousarray(rows[:, 2]), np.ascontiguousarray(rows[:, 3]))
    speed = np.maximum(nominal, 1e-3)
    reach = options.lookahead * speed
    points, s, tangent, off, route, end, t, owner, goal = kernels.resample(
        start, path, path_off,
        reach + options.max_passage, options.max_passage, options.spacing, reach, speed)
    size = np.diff(off)
    radii_arr = np.unique(np.asarray(radii, dtype=float))
    narrow = np.zeros((len(radii_arr), len(s)), dtype=bool)
    length = np.empty((len(radii_arr), n), dtype=np.int64)
    known = np.full(len(s), np.nan)  # the clearance of the samples asked so far

    def narrow_at(idx: np.ndarray, other_radius: float) -> np.ndarray:
        """:func:`_narrow` at the samples ``idx`` for a partner of ``other_radius``."""
        missing = kernels.unknown(known, idx)
        if missing.size:
            known[missing] = clearance(points[missing])
        close, rows, left, right = kernels.narrow_flags(
            points, tangent, idx, owner, radius, goal, known, other_radius, options.margin)
        if rows.size:  # near the goal: not where the partner finds room on both sides
            close[rows] &= ~((clearance(left) >= other_radius)
                             & (clearance(right) >= other_radius))
        return close

    first = _runs(off[:-1], end)
    last = off[:-1] + end - 1
    for r, other_radius in enumerate(radii_arr.tolist()):
        narrow[r, first] = narrow_at(first, other_radius)
        length[r] = end
        ext = np.flatnonzero(narrow[r, last] & (end < size))  # in a passage: to its end
        block = _BLOCK
        while ext.size:  # the passage's samples in ever longer blocks, to its end
            begin = off[ext] + length[r, ext]
            stop = np.minimum(off[ext + 1], begin + block)
            rest = _runs(begin, stop - begin)
            narrow[r, rest] = narrow_at(rest, other_radius)
            more = kernels.through(narrow[r], begin, stop)
            length[r, ext] += more
            ext = ext[narrow[r, begin + more - 1] & (stop < off[ext + 1])]
            block *= 2
    return Stretches(radii_arr, radius, np.searchsorted(radii_arr, radius), off, points, s,
                     t, tangent, narrow, length, route, start, nominal)


_BLOCK = 16
"""Samples of a passage beyond the lookahead checked at first (then twice as many each time)."""


def _runs(begin: np.ndarray, count: np.ndarray) -> np.ndarray:
    """The indices ``begin[q]:begin[q] + count[q]`` of every run ``q``, concatenated."""
    total = int(count.sum())
    return np.asarray(np.arange(total) + np.repeat(begin - np.cumsum(count) + count, count))


def stretch(agent: Agent, clearance: Clearance, other_radius: float,
            options: TrafficOptions) -> Stretch:
    """``agent``'s next stretch (see the module docstring), sampled every ``options.spacing``:
    ``lookahead`` seconds of its path, extended through a narrow passage (for a partner of
    ``other_radius`` [m]) it has entered by then (:func:`stretches` of it alone)."""
    return stretches([agent], clearance, [other_radius], options).stretch(0, 0)


class Geometry:
    """The stretches and routes of the robots of one traffic update, each computed once: for
    the robots of :meth:`pack` in one batch, for any other on demand."""

    def __init__(self, clearance: Clearance, options: TrafficOptions) -> None:
        self.clearance = clearance
        self.options = options
        self._packs: dict[str, tuple[Stretches, int]] = {}
        self._single: dict[tuple[str, float], Stretches] = {}

    def pack(self, agents: Sequence[Agent], radii: Sequence[float]) -> Stretches:
        """The stretches of the navigating ``agents`` for partners of ``radii`` [m], kept."""
        packed = stretches(agents, self.clearance, radii, self.options)
        self._packs.update((a.robot_id, (packed, i)) for i, a in enumerate(agents))
        return packed

    def _of(self, agent: Agent, other_radius: float) -> tuple[Stretches, int]:
        entry = self._packs.get(agent.robot_id)
        if entry is not None and other_radius in entry[0].radii:
            return entry
        key = (agent.robot_id, other_radius)
        if key not in self._single:
            self._single[key] = stretches([agent], self.clearance, [other_radius],
                                          self.options)
        return self._single[key], 0

    def stretch(self, agent: Agent, other_radius: float) -> Stretch:
        packed, i = self._of(agent, other_radius)
        return packed.stretch(i, int(np.searchsorted(packed.radii, other_radius)))

    def route(self, agent: Agent) -> np.ndarray:
        """``agent``'s remaining path from where it stands, sampled every ``spacing`` up to
        ``max_passage`` [m]."""
        packed, i = self._packs.get(agent.robot_id) or self._of(agent, agent.radius)
        return packed.route_points(i)


@dataclass(frozen=True, slots=True)
class Conflict:
    """Robots ``a`` and ``b`` conflict: ``kind`` (``passage`` or ``crossing``), and the distance
    along each one's stretch to its first conflicting point, ``s_a`` and ``s_b`` [m]."""

    a: str
    b: str
    kind: str
    s_a: float
    s_b: float


_KINDS = {kernels.PASSAGE_K: PASSAGE, kernels.CROSSING_K: CROSSING, kernels.HEAD_ON_K: HEAD_ON}


def find_conflict(a: Agent, b: Agent, clearance: Clearance,
                  options: TrafficOptions = TrafficOptions(),
                  geometry: Geometry | None = None) -> Conflict | None:
    """The conflict between two navigating robots' next stretches, if any (module docstring);
    ``geometry``: the update's shared stretches (:func:`~.traffic_kernels.conflict`)."""
    if not (a.navigating and b.navigating):
        return None
    geometry = geometry or Geometry(clearance, options)
    sa, sb = geometry.stretch(a, b.radius), geometry.stretch(b, a.radius)
    gap = a.radius + b.radius + options.margin
    zero = np.zeros(1, dtype=np.int64)
    kind, s_a, s_b = kernels.conflict(
        a.x, a.y, sa.points, sa.s, sa.t, sa.tangent, sa.narrow,
        kernels.chunk_boxes(sa.points, sa.tangent, zero, np.array([len(sa.s)]))[0], b.x, b.y,
        sb.points, sb.s, sb.t, sb.tangent,
        kernels.chunk_boxes(sb.points, sb.tangent, zero, np.array([len(sb.s)]))[0], gap,
        0.5 * gap / max(a.speed, b.speed, 1e-3), options.crossing_window)
    return None if kind == kernels.NONE else Conflict(a.robot_id, b.robot_id, _KINDS[kind],
                                                       s_a, s_b)


def candidate_pairs(moving: Sequence[Agent], geometry: Geometry,
                    options: TrafficOptions) -> list[tuple[int, int]]:
    """The pairs ``(i, j)``, ``i < j`` in order, of navigating robots whose stretches may
    conflict (:func:`_candidates` of their stretches)."""
    if len(moving) < 2:
        return []
    packed = geometry.pack(moving, sorted({a.radius for a in moving}))
    return [(int(i), int(j)) for i, j in _candidates(packed, options)]


def _candidates(packed: Stretches, options: TrafficOptions) -> np.ndarray:
    """The pairs ``(i, j)`` ``(P, 2)``, ``i < j`` in order, whose bounding boxes, grown by the
    pair's gap, overlap (one kernel call instead of a conflict test per pair). Each box is
    that of the robot's stretch for the largest partner radius, which holds its stretch for
    any smaller one (a larger partner finds more of the way narrow) but near the goal, where
    the stretch of a smaller partner's may go on by up to ``2 (radius + partner radius +
    margin)``: with mixed radii the boxes are grown by that much more."""
    radius = packed.radius
    if len(radius) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    widest = float(radius.max())
    pad = np.zeros(len(radius)) if radius.min() == widest else \
        2.0 * (radius + widest + options.margin)
    lo, hi = kernels.boxes(packed.points, packed.off,
                           packed.length[int(np.searchsorted(packed.radii, widest))])
    return kernels.overlapping(lo - pad[:, None], hi + pad[:, None], radius, options.margin)


def hold_distance(loser: Agent, winner: Agent, clearance: Clearance,
                  options: TrafficOptions = TrafficOptions(),
                  geometry: Geometry | None = None) -> float:
    """How far [m] ``loser`` may drive along its stretch before its footprint would touch
    ``winner``'s route: the whole of the winner's remaining path (up to ``max_passage``), not
    only its stretch, so that a robot yielding never waits where the winner is going to pass
    later; 0 when it touches it where it stands (:func:`~.traffic_kernels.hold`)."""
    geometry = geometry or Geometry(clearance, options)
    sa = geometry.stretch(loser, winner.radius)
    return float(kernels.hold(sa.points, sa.s, geometry.route(winner),
                              loser.radius + winner.radius + options.margin))


def priority(agent: Agent, inside: bool) -> tuple[bool, float, str]:
    """Sort key of the stable priority, smallest first: ``inside`` the conflict zone already,
    then more distance remaining, then the id."""
    return (not inside, -agent.distance_remaining, agent.robot_id)


def yielder(a: Agent, b: Agent, conflict: Conflict) -> str:
    """The id of the robot of ``conflict`` that yields when neither has a standing priority
    (inside: at the start of the conflict along its stretch)."""
    ka, kb = priority(a, conflict.s_a == 0.0), priority(b, conflict.s_b == 0.0)
    return b.robot_id if ka < kb else a.robot_id


@dataclass(frozen=True, slots=True)
class Decision:
    """What one robot should do: ``yield_to`` the robot it gives way to (``None``: drive on),
    ``hold_at`` [m] along its path, the point to stop before, ``kind`` of the conflict,
    ``replan_around``: ids of the robots to re-plan around (a deadlock is being broken), and
    ``step_aside``: for a robot without a route that stands in ``yield_to``'s way, the spot
    ``(x, y)`` [m] to move to, and ``release`` [s from now]: when it is to reach ``hold_at``
    driving on (speed modulation; 0: it stops there) (both :mod:`service.core.timed_traffic`;
    this rule gives neither)."""

    yield_to: str | None = None
    hold_at: float = math.inf
    kind: str | None = None
    replan_around: tuple[str, ...] = ()
    step_aside: tuple[float, float] | None = None
    release: float = 0.0

    @property
    def yielding(self) -> bool:
        return self.yield_to is not None


DRIVE_ON = Decision()
"""The decision of a robot that drives on."""


def must_hold(v: float, max_decel: float, dt: float, hold_at: float,
              buffer: float = 0.05, release: float = 0.0) -> bool:
    """Whether a robot at speed ``v`` [m/s] must brake now to stop before ``hold_at`` [m] along
    its path: within its braking distance at ``max_decel`` [m/s^2], plus one control period
    ``dt`` [s] of travel and ``buffer`` [m]; with a ``release`` [s from now] (speed
    modulation), also while at ``v`` it would get there sooner (it brakes for one period and
    drives on: about the speed that gets it there then)."""
    if release > 0.0 and abs(v) * release > hold_at:
        return True
    return hold_at <= v * v / (2.0 * max_decel) + abs(v) * dt + buffer


def outside(obstacles: Sequence[Obstacle], agents: Sequence[Obstacle],
            margin: float = 0.1) -> list[Obstacle]:
    """The sensed ``obstacles`` that are not the ``agents`` (robots) themselves: returns within
    ``margin`` [m] of a robot's footprint are that robot, which the fleet gives as a moving
    circle instead (and which must not be remembered as a static obstacle)."""
    if not agents or not obstacles:
        return list(obstacles)
    a = np.array([(o.x, o.y, o.radius) for o in agents], dtype=float)
    p = np.array([(o.x, o.y) for o in obstacles], dtype=float)
    keep = kernels.apart(p, a, -1, margin).tolist()
    return [o for o, k in zip(obstacles, keep, strict=True) if k]


@dataclass
class TrafficScheduler:
    """The yield decisions of the robots on one map; call :meth:`update` once per control
    period with every robot on the map (navigating or not) and the time [s].

    State kept between periods: the winner of every pair in conflict (the priority is decided
    when their conflict appears and kept while it lasts, ``memory`` [s] after it was last seen,
    so that it does not flip as their distances remaining change), how long each robot has been
    waiting, and the robots given the right of way to break a deadlock."""

    clearance: Clearance
    options: TrafficOptions = TrafficOptions()
    memory: float = 2.0
    _winners: PairMemory = field(default_factory=lambda: PairMemory())
    _deadlocks: DeadlockBreaker = field(init=False)
    _ids: list[str] = field(default_factory=list)  # the robots of :meth:`_ranks`' arrays
    _order: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    _code: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __post_init__(self) -> None:
        self._deadlocks = DeadlockBreaker(self.options.deadlock_timeout,
                                          self.options.still_speed)

    def update(self, agents: Sequence[Agent], now: float) -> dict[str, Decision]:
        """Every navigating robot's decision (module docstring): the stretches, conflicts and
        hold distances of all pairs in one kernel call each, the priorities as arrays."""
        by_id = {a.robot_id: a for a in agents}
        moving = [a for a in agents if a.navigating]
        ids = [a.robot_id for a in moving]
        waits: dict[str, set[str]] = {rid: set() for rid in ids}
        decisions = dict.fromkeys(ids, DRIVE_ON)
        if moving:
            o = self.options
            packed = stretches(moving, self.clearance, sorted({a.radius for a in agents}), o)
            holds, losers, winners = self._yields(moving, packed, now)
            for lost, won in zip(losers, winners, strict=True):
                waits[ids[lost]].add(ids[won])
            for rid, (s_hold, winner, kind) in holds.items():
                decisions[rid] = Decision(winner, s_hold, kind)
            for rid, found in self._obstructions(moving, agents, packed).items():
                waits[rid] |= found
        self._winners.expire(now, self.memory)
        self._deadlocks.expire(now)
        self._deadlocks.update(waits, by_id, decisions, now, decisions)
        return decisions


    def _yields(self, moving: list[Agent], packed: Stretches, now: float
                ) -> tuple[dict[str, tuple[float, str, str]], list[int], list[int]]:
        """The holds of this update (robot id -> ``hold_at``, the robot it yields to and the
        conflict's kind: the nearest of its conflicts, the first of them on a tie), and the
        rows of ``moving`` of every loser and its winner, from the conflicts of all candidate
        pairs."""
        o = self.options
        pairs = _candidates(packed, o)
        kind, s_a, s_b = kernels.conflicts(
            packed.xy, packed.radius, packed.speed, packed.rank, packed.off, packed.points,
            packed.s, packed.t, packed.tangent, packed.narrow, packed.length, pairs, o.margin,
            o.crossing_window)
        hit = kind != kernels.NONE
        pairs, kind, s_a, s_b = pairs[hit], kind[hit], s_a[hit], s_b[hit]
        involved = np.bincount(pairs.ravel(), minlength=len(moving))
        alone = (kind == kernels.HEAD_ON_K) & (involved[pairs[:, 0]] == 1) & \
            (involved[pairs[:, 1]] == 1)  # two robots alone in open space pass (the DWA)
        pairs, kind, s_a, s_b = pairs[~alone], kind[~alone], s_a[~alone], s_b[~alone]
        i, j = pairs[:, 0], pairs[:, 1]
        passage = kind == kernels.PASSAGE_K
        clear_a, clear_b = s_a.copy(), s_b.copy()  # passage: inside, in it; hold before it
        c = np.flatnonzero(~passage)  # else: inside, on the other's route; hold off it
        if c.size:
            clear = kernels.holds(packed.radius, packed.rank, packed.off, packed.points,
                                  packed.s, packed.length, packed.route,
                                  np.concatenate([i[c], j[c]]), np.concatenate([j[c], i[c]]),
                                  o.margin)
            clear_a[c], clear_b[c] = clear[:c.size], clear[c.size:]
        standoff = np.where(passage, o.passage_standoff, o.crossing_standoff)
        a_wins = self._winners_of(moving, i, j, clear_a == 0.0, clear_b == 0.0, now)
        rows = np.flatnonzero(a_wins >= 0)
        first = a_wins[rows] == 1
        loser = np.where(first, j[rows], i[rows])
        winner = np.where(first, i[rows], j[rows])
        room = np.where(first, clear_b[rows], clear_a[rows]) - standoff[rows]
        order = np.lexsort((rows, room, loser))  # each loser's nearest hold, the first on a tie
        keep = order[np.r_[True, loser[order][1:] != loser[order][:-1]]] if rows.size else order
        lost, won, rooms, kinds = (loser[keep].tolist(), winner[keep].tolist(),
                                   room[keep].tolist(), kind[rows[keep]].tolist())
        holds = {moving[a].robot_id: (r, moving[b].robot_id, _KINDS[k])
                 for a, b, r, k in zip(lost, won, rooms, kinds, strict=True)}
        return holds, loser.tolist(), winner.tolist()

    def _winners_of(self, moving: list[Agent], i: np.ndarray, j: np.ndarray,
                    inside_i: np.ndarray, inside_j: np.ndarray, now: float) -> np.ndarray:
        """Per conflict of robots ``i[q]`` and ``j[q]`` of ``moving``, who goes first: 1 for
        ``i``, 0 for ``j``, -1 for both (each has the right of way to break a deadlock): the
        one with the right of way, else the only one inside the conflict zone already
        (``inside_i``, ``inside_j``: it is in the other's way: it goes to clear it), else the
        pair's winner while their conflict lasts, else :func:`priority` (distance remaining,
        id). Every pair's winner is remembered at ``now``."""
        ids = [a.robot_id for a in moving]
        rights = self._deadlocks.right_of_way
        ahead = np.array([rid in rights for rid in ids], dtype=bool) if rights else \
            np.zeros(len(ids), dtype=bool)
        remaining = np.array([a.distance_remaining for a in moving], dtype=float)
        order, code = self._ranks(ids)
        ni, nj, di, dj = ~inside_i, ~inside_j, remaining[i], remaining[j]
        out = np.where(ni != nj, ni < nj,
                       np.where(di != dj, di > dj, order[i] < order[j])).astype(np.int64)
        memory = self._winners
        keys = memory.pairs(code[i], code[j])
        kept = memory.get(keys)
        ai, aj = ahead[i], ahead[j]
        recall = ~(ai | aj) & (inside_i == inside_j) & (kept >= 0)
        out[recall] = kept[recall] == code[i[recall]]
        one = ai ^ aj
        out[one] = ai[one]
        out[ai & aj] = -1
        decided = out >= 0
        memory.put(keys[decided], np.where(out == 1, code[i], code[j])[decided], now)
        return out

    def _ranks(self, ids: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """The rank of each of ``ids`` in sorted order and its :meth:`PairMemory.numbers`,
        kept while the robots of the updates are the same."""
        if self._ids != ids:
            order = np.empty(len(ids), dtype=np.int64)
            order[sorted(range(len(ids)), key=ids.__getitem__)] = np.arange(len(ids))
            self._ids, self._order, self._code = ids, order, self._winners.numbers(ids)
        return self._order, self._code

    def _obstructions(self, moving: list[Agent], agents: Sequence[Agent], packed: Stretches
                      ) -> dict[str, set[str]]:
        """Per navigating robot standing still, the robots whose footprint stands on its next
        stretch (for the radius of each): :func:`standing_on` of all of them in one kernel."""
        still = np.flatnonzero([abs(a.v) <= self.options.still_speed for a in moving])
        if still.size == 0:
            return {}
        row = {a.robot_id: k for k, a in enumerate(moving)}
        radius = np.array([b.radius for b in agents], dtype=float)
        on = kernels.obstructions(
            still, np.array([(b.x, b.y) for b in agents], dtype=float), radius,
            np.searchsorted(packed.radii, radius), packed.radius, packed.off, packed.points,
            packed.length, np.array([row.get(b.robot_id, -1) for b in agents], dtype=np.int64),
            self.options.margin)
        names = [moving[a].robot_id for a in still.tolist()]
        found: dict[str, set[str]] = {rid: set() for rid in names}
        rows, cols = np.nonzero(on)
        for q, b in zip(rows.tolist(), cols.tolist(), strict=True):
            found[names[q]].add(agents[b].robot_id)
        return found


@dataclass
class PairMemory:
    """The winner of pairs of robots and when it was decided: robots as numbers (``codes``, one
    given to each id at first sight), a pair as ``(lower << 32) | higher`` of its numbers;
    ``keys`` sorted, with their ``winner`` (number) and time ``seen`` [s]."""

    codes: dict[str, int] = field(default_factory=dict)
    keys: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    winner: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    seen: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def numbers(self, ids: Sequence[str]) -> np.ndarray:
        """The number of each of ``ids``."""
        return np.array([self.codes.setdefault(rid, len(self.codes)) for rid in ids],
                        dtype=np.int64)

    @staticmethod
    def pairs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The keys of the pairs of numbers ``a[q], b[q]``."""
        return np.asarray((np.minimum(a, b) << 32) | np.maximum(a, b))

    def get(self, keys: np.ndarray) -> np.ndarray:
        """The winner of each pair of ``keys``, -1 for none."""
        at = np.minimum(np.searchsorted(self.keys, keys), max(len(self.keys) - 1, 0))
        if len(self.keys) == 0:
            return np.full(len(keys), -1, dtype=np.int64)
        return np.where(self.keys[at] == keys, self.winner[at], -1)

    def put(self, keys: np.ndarray, winners: np.ndarray, now: float) -> None:
        """Remember the ``winners`` of the pairs of ``keys`` (distinct) at ``now``."""
        given = np.sort(keys)  # the kept keys not given again (np.isin, by a binary search)
        at = np.minimum(np.searchsorted(given, self.keys), max(len(given) - 1, 0))
        old = given[at] != self.keys if len(given) else np.ones(len(self.keys), dtype=bool)
        all_keys = np.concatenate([self.keys[old], keys])
        order = np.argsort(all_keys, kind="stable")
        self.keys = all_keys[order]
        self.winner = np.concatenate([self.winner[old], winners])[order]
        self.seen = np.concatenate([self.seen[old], np.full(len(keys), now)])[order]

    def expire(self, now: float, memory: float) -> None:
        """Forget the pairs decided more than ``memory`` [s] before ``now``."""
        keep = now - self.seen <= memory
        self.keys, self.winner, self.seen = self.keys[keep], self.winner[keep], self.seen[keep]


def standing_on(a: Agent, ahead: Callable[[Agent], np.ndarray], agents: Sequence[Agent],
                margin: float, still_speed: float) -> set[str]:
    """Robots ``b`` whose footprint stands (within ``margin`` [m]) on ``ahead(b)`` (the points
    ``(k, 2)`` of ``a``'s way ahead that could meet ``b``) while ``a`` stands still (``|v| <=
    still_speed`` [m/s])."""
    if abs(a.v) > still_speed:
        return set()
    found = set()
    for b in agents:
        if b.robot_id == a.robot_id:
            continue
        points = ahead(b)
        d = np.hypot(points[:, 0] - b.x, points[:, 1] - b.y)
        if (d < a.radius + b.radius + margin).any():
            found.add(b.robot_id)
    return found


@dataclass
class DeadlockBreaker:
    """The deadlock breaker both schedulers share: how long each robot has been waiting
    (standing still with robots it waits for), the robots given the right of way until a time
    [s] and how many deadlocks each broke."""

    timeout: float
    still_speed: float
    waiting_since: dict[str, float] = field(default_factory=dict)
    right_of_way: dict[str, float] = field(default_factory=dict)
    breaks: Counter[str] = field(default_factory=Counter)

    def expire(self, now: float) -> None:
        """Forget the rights of way that ran out by ``now``."""
        self.right_of_way = {k: t for k, t in self.right_of_way.items() if t > now}

    def update(self, waits: dict[str, set[str]], by_id: dict[str, Agent],
               decisions: dict[str, Decision], now: float, candidates: Container[str]) -> None:
        """Count the waiting of every robot of ``waits``, then let the first robot waiting
        longer than ``timeout`` break its deadlock: of it and those it waits for (among
        ``candidates`` without the right of way), the one that broke the fewest deadlocks so far
        (so that a break that did not help is followed by another robot's), then with less
        distance remaining, then the larger id, re-plans around the others
        (``Decision.replan_around``) and has the right of way for ``timeout``."""
        for rid, targets in waits.items():
            if targets and abs(by_id[rid].v) <= self.still_speed \
                    and rid not in self.right_of_way:
                self.waiting_since.setdefault(rid, now)
            else:
                self.waiting_since.pop(rid, None)
        overdue = sorted(rid for rid, since in self.waiting_since.items()
                         if now - since > self.timeout and rid in decisions)
        for rid in overdue:
            group = {rid, *waits.get(rid, ())}
            members = [by_id[m] for m in sorted(group) if m in candidates
                       and m not in self.right_of_way]
            if not members:
                continue
            loser = min(members, key=lambda a: (self.breaks[a.robot_id], a.distance_remaining,
                                                descending(a.robot_id)))
            self.breaks[loser.robot_id] += 1
            around = tuple(sorted(g for g in group | waits.get(loser.robot_id, set())
                                  if g != loser.robot_id and g in by_id))
            decisions[loser.robot_id] = Decision(replan_around=around)
            self.right_of_way[loser.robot_id] = now + self.timeout
            for m in group:
                self.waiting_since.pop(m, None)
            return


def descending(text: str) -> tuple[int, ...]:
    """A sort key ordering strings in reverse (the larger id first)."""
    return tuple(-ord(c) for c in text) + (0,)
