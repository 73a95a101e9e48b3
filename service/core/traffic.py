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
from scipy.spatial.distance import cdist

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


def _resample(polyline: np.ndarray, spacing: float, length: float) -> tuple[np.ndarray, ...]:
    seg = np.diff(polyline, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = seg_len > 1e-9
    seg, seg_len = seg[keep], seg_len[keep]
    starts = np.concatenate([[0.0], np.cumsum(seg_len)])
    total = min(length, float(starts[-1]))
    s = np.arange(0.0, total + 1e-9, spacing)
    if seg_len.size == 0:
        return polyline[:1].copy(), np.zeros(1), np.array([[1.0, 0.0]])
    i = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, seg_len.size - 1)
    u = seg / seg_len[:, None]
    points = polyline[:-1][keep][i] + u[i] * (s - starts[i])[:, None]
    return points, s, u[i]


def _polyline(agent: Agent) -> np.ndarray:
    """``agent``'s remaining path from where it stands, ``(k + 1, 2)``."""
    assert agent.path is not None
    return np.vstack([[agent.x, agent.y], np.asarray(agent.path, dtype=float)])


def stretch(agent: Agent, clearance: Clearance, other_radius: float,
            options: TrafficOptions) -> Stretch:
    """``agent``'s next stretch (see the module docstring), sampled every ``options.spacing``:
    ``lookahead`` seconds of its path, extended through a narrow passage (for a partner of
    ``other_radius`` [m]) it has entered by then."""
    polyline = _polyline(agent)
    speed = max(agent.speed, 1e-3)
    reach = options.lookahead * speed
    points, s, tangent = _resample(polyline, options.spacing, reach + options.max_passage)
    end = max(int(np.searchsorted(s, reach, side="right")), 1)
    goal = polyline[-1]
    narrow = _narrow(points[:end], tangent[:end], agent.radius, other_radius, clearance,
                     options.margin, goal)
    if narrow[-1] and end < s.size:  # in a narrow passage at the end: through to its end
        rest = _narrow(points[end:], tangent[end:], agent.radius, other_radius, clearance,
                       options.margin, goal)
        wide = np.flatnonzero(~rest)
        more = int(wide[0]) + 1 if wide.size else rest.size
        narrow = np.concatenate([narrow, rest[:more]])
        end += more
    return Stretch(points[:end], s[:end], s[:end] / speed, tangent[:end], narrow)


def _narrow(points: np.ndarray, tangent: np.ndarray, radius: float, other_radius: float,
            clearance: Clearance, margin: float, goal: np.ndarray) -> np.ndarray:
    """Whether a partner of ``other_radius`` [m] lacks the room to pass a robot of ``radius`` at
    each of ``points`` (heading along ``tangent``): closer than ``radius + 2 other_radius +
    margin`` to a static obstacle. Near the robot's ``goal`` (within twice ``radius +
    other_radius + margin``) only when the partner does not find ``other_radius`` of clearance
    on both sides across the path: a goal before a wall, such as the end of a room, is where
    the robot stops, with room to pass it on either side, not a passage it traverses."""
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    close = clearance(points) < radius + 2.0 * other_radius + margin
    side = radius + other_radius + margin
    near_goal = np.hypot(points[:, 0] - goal[0], points[:, 1] - goal[1]) < 2.0 * side
    if not (close & near_goal).any():
        return close
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]]) * side
    both = (clearance(points + normal) >= other_radius) & \
        (clearance(points - normal) >= other_radius)
    return np.asarray(close & ~(both & near_goal))


class Geometry:
    """The stretches and routes of the robots of one traffic update, each computed once."""

    def __init__(self, clearance: Clearance, options: TrafficOptions) -> None:
        self.clearance = clearance
        self.options = options
        self._stretches: dict[tuple[str, float], Stretch] = {}
        self._routes: dict[str, np.ndarray] = {}

    def stretch(self, agent: Agent, other_radius: float) -> Stretch:
        key = (agent.robot_id, other_radius)
        if key not in self._stretches:
            self._stretches[key] = stretch(agent, self.clearance, other_radius, self.options)
        return self._stretches[key]

    def route(self, agent: Agent) -> np.ndarray:
        """``agent``'s remaining path from where it stands, sampled every ``spacing`` up to
        ``max_passage`` [m]."""
        if agent.robot_id not in self._routes:
            self._routes[agent.robot_id] = _resample(_polyline(agent), self.options.spacing,
                                                     self.options.max_passage)[0]
        return self._routes[agent.robot_id]


@dataclass(frozen=True, slots=True)
class Conflict:
    """Robots ``a`` and ``b`` conflict: ``kind`` (``passage`` or ``crossing``), and the distance
    along each one's stretch to its first conflicting point, ``s_a`` and ``s_b`` [m]."""

    a: str
    b: str
    kind: str
    s_a: float
    s_b: float


def find_conflict(a: Agent, b: Agent, clearance: Clearance,
                  options: TrafficOptions = TrafficOptions(),
                  geometry: Geometry | None = None) -> Conflict | None:
    """The conflict between two navigating robots' next stretches, if any (module docstring);
    ``geometry``: the update's shared stretches."""
    if not (a.navigating and b.navigating):
        return None
    geometry = geometry or Geometry(clearance, options)
    sa, sb = geometry.stretch(a, b.radius), geometry.stretch(b, a.radius)
    gap = a.radius + b.radius + options.margin
    if math.hypot(a.x - b.x, a.y - b.y) >= sa.s[-1] + sb.s[-1] + gap:
        return None  # too far apart for their stretches to meet
    close = cdist(sa.points, sb.points) < gap
    if not close.any():
        return None
    ia, ib = np.nonzero(close)
    cos = np.einsum("ij,ij->i", sa.tangent[ia], sb.tangent[ib])
    passage = sa.narrow[ia] & (cos < 0.0)
    if passage.any():
        k = np.flatnonzero(passage)
        return Conflict(a.robot_id, b.robot_id, PASSAGE, float(sa.s[ia[k]].min()),
                        float(sb.s[ib[k]].min()))
    dt = np.abs(sa.t[ia] - sb.t[ib])
    window = np.where(cos > _SAME_WAY, 0.5 * gap / max(a.speed, b.speed, 1e-3),
                      options.crossing_window)
    k = np.flatnonzero(dt <= window)
    if k.size == 0:
        return None
    kind = HEAD_ON if (cos[k] < _HEAD_ON).all() else CROSSING
    return Conflict(a.robot_id, b.robot_id, kind, float(sa.s[ia[k]].min()),
                    float(sb.s[ib[k]].min()))


def candidate_pairs(moving: Sequence[Agent], geometry: Geometry,
                    options: TrafficOptions) -> list[tuple[int, int]]:
    """The pairs ``(i, j)``, ``i < j`` in order, of navigating robots whose stretches may
    conflict: their bounding boxes, grown by the pair's gap, overlap (one vectorised test
    instead of a :func:`find_conflict` per pair). Each box is that of the robot's stretch for
    the largest partner radius, which holds its stretch for any smaller one (a larger partner
    finds more of the way narrow) but near the goal, where the stretch of a smaller partner's
    may go on by up to ``2 (radius + partner radius + margin)``: with mixed radii the boxes
    are grown by that much more."""
    n = len(moving)
    if n < 2:
        return []
    radius = np.array([a.radius for a in moving])
    widest = float(radius.max())
    pad = np.zeros(n) if radius.min() == widest else 2.0 * (radius + widest + options.margin)
    lo = np.array([geometry.stretch(a, widest).points.min(axis=0) for a in moving]) - pad[:, None]
    hi = np.array([geometry.stretch(a, widest).points.max(axis=0) for a in moving]) + pad[:, None]
    gap = radius[:, None] + radius[None, :] + options.margin
    apart = ((lo[:, None, :] - gap[..., None] > hi[None, :, :])
             | (lo[None, :, :] - gap[..., None] > hi[:, None, :])).any(axis=2)
    i, j = np.nonzero(np.triu(~apart, k=1))
    return list(zip(i.tolist(), j.tolist(), strict=True))


def hold_distance(loser: Agent, winner: Agent, clearance: Clearance,
                  options: TrafficOptions = TrafficOptions(),
                  geometry: Geometry | None = None) -> float:
    """How far [m] ``loser`` may drive along its stretch before its footprint would touch
    ``winner``'s route: the whole of the winner's remaining path (up to ``max_passage``), not
    only its stretch, so that a robot yielding never waits where the winner is going to pass
    later; 0 when it touches it where it stands."""
    geometry = geometry or Geometry(clearance, options)
    sa, route = geometry.stretch(loser, winner.radius), geometry.route(winner)
    gap = loser.radius + winner.radius + options.margin
    lo, hi = sa.points.min(axis=0) - gap, sa.points.max(axis=0) + gap
    route = route[((route >= lo) & (route <= hi)).all(axis=1)]  # the part it could touch
    if len(route) == 0:
        return float(sa.s[-1])
    if np.hypot(*(route - sa.points[0]).T).min() < gap:
        return 0.0  # on the winner's route where it stands (the usual case in a crowd)
    d = cdist(sa.points, route).min(axis=1)
    touch = np.flatnonzero(d < gap)
    return float(sa.s[touch[0]]) if touch.size else float(sa.s[-1])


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
    d = cdist(p, a[:, :2]) - a[None, :, 2]
    keep = (d > margin).all(axis=1)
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
    _winners: dict[tuple[str, str], tuple[str, float]] = field(default_factory=dict)
    _deadlocks: DeadlockBreaker = field(init=False)

    def __post_init__(self) -> None:
        self._deadlocks = DeadlockBreaker(self.options.deadlock_timeout,
                                          self.options.still_speed)

    def update(self, agents: Sequence[Agent], now: float) -> dict[str, Decision]:
        """Every navigating robot's decision (module docstring)."""
        by_id = {a.robot_id: a for a in agents}
        moving = [a for a in agents if a.navigating]
        holds: dict[str, tuple[float, str, str]] = {}
        waits: dict[str, set[str]] = {a.robot_id: set() for a in moving}
        geometry = Geometry(self.clearance, self.options)
        conflicts = [c for i, j in candidate_pairs(moving, geometry, self.options) if (
            c := find_conflict(moving[i], moving[j], self.clearance, self.options,
                               geometry)) is not None]
        involved = Counter(r for c in conflicts for r in (c.a, c.b))
        for conflict in conflicts:
            if conflict.kind == HEAD_ON and involved[conflict.a] == involved[conflict.b] == 1:
                continue  # two robots alone in open space pass each other (the DWA)
            a, b = by_id[conflict.a], by_id[conflict.b]
            if conflict.kind == PASSAGE:  # inside: in the passage; hold before the passage
                inside = (conflict.s_a == 0.0, conflict.s_b == 0.0)
                room = (conflict.s_a - self.options.passage_standoff,
                        conflict.s_b - self.options.passage_standoff)
            else:  # inside: on the other's route already; hold off the other's route
                clear = (hold_distance(a, b, self.clearance, self.options, geometry),
                         hold_distance(b, a, self.clearance, self.options, geometry))
                inside = (clear[0] == 0.0, clear[1] == 0.0)
                room = (clear[0] - self.options.crossing_standoff,
                        clear[1] - self.options.crossing_standoff)
            winner = self._winner(a, b, inside, now)
            if winner is None:
                continue
            loser = b.robot_id if winner == a.robot_id else a.robot_id
            s_hold = room[0] if loser == a.robot_id else room[1]
            if loser not in holds or s_hold < holds[loser][0]:
                holds[loser] = (s_hold, winner, conflict.kind)
            waits[loser].add(winner)
        self._winners = {k: v for k, v in self._winners.items() if now - v[1] <= self.memory}
        self._deadlocks.expire(now)
        for a in moving:
            waits[a.robot_id] |= self._obstructions(a, agents, geometry)
        decisions = {a.robot_id: Decision() for a in moving}
        for rid, (s_hold, winner, kind) in holds.items():
            decisions[rid] = Decision(winner, s_hold, kind)
        self._deadlocks.update(waits, by_id, decisions, now, decisions)
        return decisions

    def _winner(self, a: Agent, b: Agent, inside: tuple[bool, bool], now: float) -> str | None:
        """Who of ``a`` and ``b`` goes first (``None``: both go, each having the right of way
        to break a deadlock): the one with the right of way, else the only one ``inside`` the
        conflict zone already (it is in the other's way: it goes to clear it), else the pair's
        winner while their conflict lasts, else :func:`priority` (distance remaining, id)."""
        ids = (a.robot_id, b.robot_id)
        ahead = [r for r in ids if r in self._deadlocks.right_of_way]
        key = (min(ids), max(ids))
        if len(ahead) == 2:
            return None
        if ahead:
            winner = ahead[0]
        elif inside[0] == inside[1] and key in self._winners:
            winner = self._winners[key][0]
        else:
            first = priority(a, inside[0]) < priority(b, inside[1])
            winner = a.robot_id if first else b.robot_id
        self._winners[key] = (winner, now)
        return winner

    def _obstructions(self, a: Agent, agents: Sequence[Agent], geometry: Geometry) -> set[str]:
        """Robots whose footprint stands on the next stretch of ``a`` while ``a`` stands still."""
        return standing_on(a, lambda b: geometry.stretch(a, b.radius).points, agents,
                           self.options.margin, self.options.still_speed)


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
