"""Fleet coordination over space and time: the decisions of :class:`TimedTrafficScheduler`,
the same interface as :class:`service.core.traffic.TrafficScheduler` (``update(agents, now)``
-> robot id -> :class:`~service.core.traffic.Decision`), by timed reservations along the
robots' routes (:mod:`service.core.reservations`) instead of pairwise yields.

* **Routes.** A navigating robot's route ahead is its remaining path from where it stands,
  ``lookahead`` seconds long at its nominal speed, extended to the end of any narrow passage it
  enters (:func:`service.core.traffic.stretches`, every robot's in one batch), narrow only
  where the passage across the path (within ``ACROSS`` either side) leaves no room for two
  robots; a robot may pass but not wait within ``passage_standoff`` before a narrow passage
  (it waits for the passage further back, out of the way of the robots coming out, who pass
  it there side by side).
* **Coordination.** In priority order each robot plans its timing along its route (when it is
  where; waits at safe samples) around the space-time reservations of the robots before it
  and reserves its own: robots whose timings allow pass a crossing together; at a one-lane
  passage the robots of one direction go while the others wait before its ends; two robots
  meeting head-on where there is room pass side by side (the DWA); a robot without a route is a
  standing reservation in narrow places, and every robot's current footprint is reserved until
  it has planned. A robot yields (``Decision.yield_to``) when its timing waits: it holds before
  ``hold_at`` [m], the sample it waits at, until the plan lets it go; where the plan spread
  that wait over the way there (speed modulation, :mod:`service.core.reservations`),
  ``Decision.release`` [s] says when it is to get there, and it brakes only while it would
  get there sooner (:func:`~service.core.traffic.must_hold`): it arrives rolling.
* **Open space, from the map.** A route's sample is *confined* where the walls are near
  (clearance below ``walled``: no room to swerve on that side) or where it lies in no free
  disc ``open_width`` across (the morphological opening of free space by that disc, probed
  from the clearance field: :class:`OpenSpace`): the whole of a corridor narrower than that
  is confined, a warehouse's 3.6 m cross aisle between shelf rows included, however far its
  centre line is from the walls; the floor of a hall wider than that is open. Where either
  sample of a crossing is confined the plan keeps the confined rules (its
  ``confined_margin``, ``confined_head_on_cosine``).
* **Crossing boxes.** Where routes cross in a walled-in place (clearance below ``walled``
  wherever they conflict: a crossing of corridors), each robot's stretch
  through the crossing is one place for the robots crossing its way there
  (:mod:`service.core.reservations`): they enter it one conflict at a time and wait
  outside, and a robot inside plans first.
* **Priority.** Robots with the right of way (deadlock breaker), then robots inside a narrow
  passage, or leaving one where ``leaving`` is set (it lies within that behind them: the
  robots waiting at its end plan around the ones coming out, instead of holding them in the
  passage's mouth; off by default, see the option), then the standing order: a robot keeps
  its place from one update to the next, and one new to the plan enters before the first
  with more distance remaining (then the id).
* **Stepping aside.** A robot without a route that stands in a navigating robot's way (that
  robot's timing waits for it) is given the nearest spot it can reach off every route ahead
  (``Decision.step_aside``; reached without squeezing past the others, and off the routes
  by the widest reservation gap); :meth:`TimedTrafficScheduler.occupied` tells when its place
  is off them again (it can come back). So is one standing on the route of a navigating
  robot that the plan lets drive on but that has stood still for ``aside_after`` (pressed
  against it, the DWA finds no way round: a robot done with its task at a drop spot, next to
  the way of another, in a crowded warehouse cross aisle); a robot standing closer to the
  others than the full gap may still leave its place (by ``HOME_GAP``). A navigating
  robot without a safe timing whose blocker is a robot planned before it (it stands in
  that robot's way wherever it goes along its own route: a head-on meeting in a door) is
  given a spot off the others' routes the same way (backtracking off the route, where PIBT
  would push it to a neighbour vertex), and plans its way on from there.
* **Roundabouts** (``roundabouts``): where the ways ahead of ``roundabout_crowd`` robots or
  more meet in one point in open space, each of them is bent round it counter-clockwise
  through a via point on a ring to the right of its direction (``Decision.step_aside`` of
  kind ``ROUNDABOUT``: it drives through that point and on to its goal;
  :mod:`service.core.roundabouts`, the roundabout policy of Pallottino et al. 2007).
* **Deadlock** (below the plan), as :class:`~service.core.traffic.TrafficScheduler`'s: a robot
  standing still for ``deadlock_timeout`` while it has a robot standing still on its route,
  or while its timing is infeasible (the blocker named): of it and those it waits for, the
  one that broke the fewest deadlocks, then with less distance remaining, re-plans around
  the others (``replan_around``) and has the right of way. A robot queueing with a planned
  release is traffic, not a deadlock (the plan has a time for it to go on).

State: the standing order, the deadlock breaker's, and the latest routes; two processes that
saw the same agents in the same order of arrival reach the same decisions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from .aside_kernels import FIRST as ASIDE_FIRST
from .aside_kernels import SPACING as ASIDE_SPACING
from .aside_kernels import RoomySquares, aside_spot
from .options import Checked
from .reservations import Planner, ReservationOptions, Route, Timing
from .roundabouts import Roundabouts
from .traffic import (
    CROSSING,
    PASSAGE,
    Agent,
    Clearance,
    DeadlockBreaker,
    Decision,
    Stretch,
    TrafficOptions,
    standing_on,
    stretches,
)

STEP_ASIDE = "step aside"
ROUNDABOUT = "roundabout"
"""The kind of a navigating robot's decision to drive through ``step_aside`` (a via point on
a roundabout's ring: :mod:`service.core.roundabouts`) and on to its goal from there."""
ACROSS = 1.0
"""[m] how far either side of a route the room for two robots side by side is looked for."""
HOME_GAP = 0.1
"""[m] a robot closer to another than a full gap (it stands pressed against it) still steps
aside: the other's disc is shrunk to leave it this much room around its own place."""
OPEN_CELL = 0.2
"""[m] :class:`OpenSpace` answers per square cell this wide (its centre's answer)."""
OPEN_PROBE = 0.4
"""[m] spacing of :class:`OpenSpace`'s probes for the centre of a free disc."""
ASIDE_MEMO = 64
"""Places whose step-aside grid's clearance is kept (a robot asked about again where it
stood: the grid and the static map's clearance on it are the same; forgotten all at once)."""


@dataclass(frozen=True, slots=True)
class TimedTrafficOptions(Checked):
    """reservations: the plan's options (:class:`~service.core.reservations.ReservationOptions`:
    the gap kept between two footprints, the time margins, the crossing margins and boxes; its
    ``margin`` is also the gap the scheduler keeps round the routes and the robots here);
    lookahead: how far ahead a route is planned [s at the robot's speed];
    deadlock_timeout: waiting longer than this is a deadlock [s]; spacing: sample spacing of
    the routes [m]; max_passage: longest narrow passage a route is extended through [m];
    still_speed: below this a robot counts as standing [m/s]; passage_standoff: how far before
    a narrow passage a robot may not wait [m] (2 m: the robots waiting for a one-lane aisle
    stand clear of the sweep of those coming out, who turn towards their goals there;
    measured in ``bench fleet-traffic`` against 1 m: the aisle's deadlocks 20 -> 0 and its
    time / solo 5.11x -> 2.41x, the corner swap 1.04x -> 1.02x, the corridor 1.01x either
    way); turn_rate: a standing robot turns towards its path
    at this rate before it drives [rad/s]; decel: braking deceleration [m/s^2]; aside_reach:
    how far a robot steps aside at most [m]; aside_after: a robot without a route standing
    on the route of a navigating one that has stood still this long [s] steps aside, even
    where the plan does not wait for it (open space: the DWA is to drive round it; 5 s,
    measured in ``bench fleet-traffic``: 2 s made a robot done at its goal in the four-way
    intersection step aside from one pressing on to the goal next to it, and back, 6
    deadlocks there against none);
    asides_per_update: navigating robots given a spot
    aside in one update at most (the first in the plan's order; it bounds the cost); leaving:
    a robot with a narrow passage within this far behind it [m] is leaving it, and keeps
    the priority of the robots inside (those waiting at the passage's end plan around it;
    0: off, the default: measured in ``bench fleet-traffic``, 1.5 m takes the one-lane
    aisle's deadlocks 20 -> 5 and its time / solo to 2.62x, 1.0 m to 1 deadlock and 2.39x,
    but the corner swap to 1.06x / 1.08x, over its 1.05x target, and 1.5 m lost one robot
    of twelve in the four-way intersection; all with the 1 m standoff, which made it moot:
    with 2 m, 1 m leaves every figure of the aisle unchanged); open_width: a route's sample
    that no free disc this wide [m] covers is confined (in a corridor narrower than this:
    ``Route.confined``, where the plan's confined margin and head-on cone apply; module
    docstring; 0: off, only ``walled`` counts). 4 m: ten footprints of 0.4 m, above the
    warehouse's 3.6 m cross aisles and below the open floor of the circle crossings (20 m);
    walled: a route's sample with less clearance than this [m] has walls near
    (``Route.walled``: a crossing there may be a crossing box) and is confined too (measured
    in ``bench fleet-traffic``: with ``open_width`` alone, the halls at the one-lane aisle's
    ends open space up to its mouth, the aisle took 4 deadlocks and 2.64x solo time, against
    none and 2.41x); roundabouts: bend the ways through a crowded point in open space
    round it counter-clockwise (:class:`~service.core.roundabouts.Roundabouts`; off: every
    robot keeps its path); roundabout_crowd: the ways ahead of at least this many robots
    through one point make it a roundabout (12: the 8-robot circle keeps its paths);
    roundabout_spacing: [m] of the roundabout's ring per robot through it (its radius:
    robots x spacing / 2 pi, at least ``roundabout_radius`` [m]; measured in ``bench
    fleet-traffic``, the 32-robot circle 2.41x solo time without roundabouts, with 0.45 /
    0.5 / 0.55 / 0.6 / 0.7 / 0.9 m: 1.98x / 1.53x / 1.43x / 1.54x / 1.56x / 1.57x (the
    last 97 % arrival, 8 deadlocks): a ring of 2.8 m for 32 robots, where a footprint and
    its gap (0.55 m) fit side by side round it; sensitive, not a smooth optimum; the
    16-robot circle 1.27x -> 1.21x on its 1.5 m ring); lanes: one-way lanes (the
    runner's navigations plan and drive on the map with the lanes they must not take walled
    off: :mod:`service.core.lanes`; off, the default: every corridor both ways, batched by
    direction by the plan). Measured in ``bench fleet-traffic --only "pick tasks 16"
    --lanes``: 100 % -> 94 % arrival, 1.63x -> 2.15x solo time, 3 -> 8 deadlocks, longest
    wait 59.7 -> 113.8 s, since a one-way path is longer by construction: the warehouse's
    aisles meet cross aisles at their two ends only, so a pick in an aisle of the other
    direction costs a shelf row's length twice (the planner's paths of the random pick tasks
    on the lanes are 1.49x the shortest for 16 robots, 1.61x for 32: above the 1.30x target
    before any traffic); the 32-robot one 100 % -> 91 %, 2.34x -> 3.20x, 40 -> 47
    deadlocks; with ``lane_detour`` 10 m: 94 %, 1.56x, 6 deadlocks, 43.0 s (one robot walled
    in after stepping aside out of its aisle), and with a robot that steps aside or breaks a
    deadlock setting out afresh: 100 %, 1.66x, 6 deadlocks, 60.1 s (2026-12-25, round 13);
    lane_detour: [m] a navigation keeps to the lanes only where that lengthens its path
    by at most this much (inf: always)."""

    POSITIVE = ("lookahead", "deadlock_timeout", "spacing", "max_passage", "still_speed",
                "turn_rate", "decel", "aside_reach", "roundabout_spacing", "roundabout_radius")
    NON_NEGATIVE = ("passage_standoff", "leaving", "open_width", "walled", "aside_after")
    COUNTS = ("asides_per_update", "roundabout_crowd")

    reservations: ReservationOptions = ReservationOptions()
    lookahead: float = 10.0
    deadlock_timeout: float = 8.0
    spacing: float = 0.2
    max_passage: float = 30.0
    still_speed: float = 0.05
    passage_standoff: float = 2.0
    turn_rate: float = 1.0
    decel: float = 1.0
    aside_reach: float = 4.0
    asides_per_update: int = 4
    aside_after: float = 5.0
    leaving: float = 0.0
    open_width: float = 4.0
    walled: float = 1.5
    roundabouts: bool = True
    roundabout_crowd: int = 12
    roundabout_spacing: float = 0.55
    roundabout_radius: float = 1.5
    lanes: bool = False
    lane_detour: float = math.inf

    @property
    def margin(self) -> float:
        """[m] the gap kept between two footprints (``reservations.margin``)."""
        return self.reservations.margin

    @property
    def stretch(self) -> TrafficOptions:
        """The options :func:`~service.core.traffic.stretch` reads."""
        return TrafficOptions(lookahead=self.lookahead, margin=self.margin, spacing=self.spacing,
                              max_passage=self.max_passage)


@dataclass
class OpenSpace:
    """Whether points lie in open space: in a free disc ``width`` [m] across, the morphological
    opening of free space by that disc (a corridor narrower than ``width`` is not open
    anywhere; a wider hall is, right up to its walls). Probed from ``clearance``: a point is
    open where its own clearance is ``width / 2`` or more, or a probe within ``width / 2`` of
    it (on a lattice ``OPEN_PROBE`` apart) has that much. Conservative: near the edge of the
    open region, a disc the lattice misses (by up to about ``OPEN_PROBE``) counts as none.
    Memoised per ``OPEN_CELL`` cell (its centre's answer): a place is probed once, the first
    time a route passes it; the map is static for the scheduler's life."""

    clearance: Clearance
    width: float
    _keys: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    _open: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=bool))
    _probes: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        half = self.width / 2.0
        axis = np.arange(-half, half + 1e-9, OPEN_PROBE)
        gx, gy = np.meshgrid(axis, axis)
        probes = np.column_stack([gx.ravel(), gy.ravel()])
        self._probes = probes[np.hypot(probes[:, 0], probes[:, 1]) <= half + 1e-9]

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Per point ``(N, 2)``, whether it lies in open space (its cell's answer)."""
        cells = np.floor(np.asarray(points, dtype=float) / OPEN_CELL).astype(np.int64)
        keys = (cells[:, 0] << 32) + (cells[:, 1] & 0xFFFFFFFF)
        unique, first, back = np.unique(keys, return_index=True, return_inverse=True)
        at = np.minimum(np.searchsorted(self._keys, unique), max(len(self._keys) - 1, 0))
        known = (self._keys[at] == unique) if len(self._keys) else np.zeros(len(unique), bool)
        if not known.all():
            found = self._probe((cells[first[~known]] + 0.5) * OPEN_CELL)
            keys_all = np.concatenate([self._keys, unique[~known]])
            order = np.argsort(keys_all, kind="stable")
            self._keys = keys_all[order]
            self._open = np.concatenate([self._open, found])[order]
            at = np.searchsorted(self._keys, unique)
        out: np.ndarray = self._open[at][back.ravel()]
        return out

    def _probe(self, centres: np.ndarray) -> np.ndarray:
        """Whether each of ``centres`` lies in a free disc ``width`` across (class docstring)."""
        half = self.width / 2.0
        found: np.ndarray = self.clearance(centres) >= half
        rest = np.flatnonzero(~found)
        if rest.size:
            probe = centres[rest, None, :] + self._probes[None, :, :]
            c = self.clearance(probe.reshape(-1, 2)).reshape(len(rest), len(self._probes))
            found[rest] = (c >= half).any(axis=1)
        return found


@dataclass
class TimedTrafficScheduler:
    """The decisions of the robots on one map; call :meth:`update` once per control period with
    every robot on the map (navigating or not) and the time [s].

    State kept between periods, for the deadlock breaker only (the plan itself is made afresh
    from the agents): how long each robot has been waiting, the robots given the right of way
    and how many deadlocks each broke; and the latest routes, for :meth:`occupied`."""

    clearance: Clearance
    options: TimedTrafficOptions = TimedTrafficOptions()
    _deadlocks: DeadlockBreaker = field(init=False)
    _stretch: TrafficOptions = field(init=False)  # options.stretch, made once (it validates)
    _open: OpenSpace = field(init=False)
    _roundabouts: Roundabouts = field(init=False)
    _planner: Planner = field(init=False)  # keeps the latest routes' conflicts
    _routes: dict[str, Route] = field(default_factory=dict)
    _order: list[str] = field(default_factory=list)
    _aside_clear: dict[tuple[float, float, int], np.ndarray] = field(default_factory=dict)
    _roomy: RoomySquares = field(init=False)  # where a step aside's grid is all roomy
    timings: dict[str, Timing] = field(default_factory=dict)
    """The latest update's timing of every navigating robot (read-only)."""

    def __post_init__(self) -> None:
        self._deadlocks = DeadlockBreaker(self.options.deadlock_timeout,
                                          self.options.still_speed)
        self._stretch = self.options.stretch
        self._planner = Planner(self.options.reservations)
        self._open = OpenSpace(self.clearance, self.options.open_width)
        self._roomy = RoomySquares(self.clearance)
        self._roundabouts = Roundabouts(self._open, self.options.roundabout_crowd,
                                        self.options.roundabout_spacing,
                                        self.options.roundabout_radius)

    def update(self, agents: Sequence[Agent], now: float) -> dict[str, Decision]:
        """Every navigating robot's decision, and a step aside for every robot without a route
        standing in one's way (module docstring)."""
        self._deadlocks.expire(now)
        by_id = {a.robot_id: a for a in agents}
        moving = [a for a in agents if a.navigating]
        standing = [a for a in agents if not a.navigating]
        other_radius = max((a.radius for a in agents), default=0.0)
        routes = self._routes_of(moving, other_radius)
        order = self._order_of(moving, other_radius)
        parked = [_parked(a) for a in standing]
        self._routes = routes
        self.timings = self._planner([routes[a.robot_id] for a in order] + parked)
        self._order = list(self.timings)  # the order planned, promotions included
        decisions = {a.robot_id: self._decision(routes[a.robot_id], self.timings[a.robot_id])
                     for a in moving}
        waits = {a.robot_id: self._stalled(a, routes[a.robot_id], self.timings[a.robot_id],
                                           agents, by_id) for a in moving}
        if self.options.roundabouts:
            for rid, via in self._roundabouts.update(moving).items():
                decisions[rid] = Decision(kind=ROUNDABOUT, step_aside=via)
        stalled = {rid for rid, since in self._deadlocks.waiting_since.items()
                   if now - since >= self.options.aside_after and rid in waits}
        crowd: _Crowd | None = None  # made at the first step aside
        for a in standing:
            blocked = sorted(rid for rid, d in decisions.items() if d.yield_to == a.robot_id
                             or (rid in stalled and a.robot_id in waits[rid]
                                 and d.yield_to is None))
            if blocked and not a.stale:
                crowd = crowd or self._crowd(agents)
                spot = self._aside(a, crowd)
                if spot is not None:
                    decisions[a.robot_id] = Decision(blocked[0], math.inf, STEP_ASIDE,
                                                     step_aside=spot)
        stuck = [by_id[rid] for rid, timing in self.timings.items()  # in plan order
                 if not timing.feasible and timing.blocker in routes
                 and rid not in self._deadlocks.right_of_way]
        for a in stuck[:self.options.asides_per_update]:  # in a higher robot's way
            crowd = crowd or self._crowd(agents)
            spot = self._aside(a, crowd, skip=a.robot_id)
            if spot is not None:
                decisions[a.robot_id] = Decision(self.timings[a.robot_id].blocker, math.inf,
                                                 STEP_ASIDE, step_aside=spot)
        self._deadlocks.update(waits, by_id, decisions, now, waits)
        return decisions

    def _stalled(self, agent: Agent, route: Route, timing: Timing, agents: Sequence[Agent],
                 by_id: dict[str, Agent]) -> set[str]:
        """The robots ``agent`` waits for, as the deadlock breaker counts them: while its plan
        has a time to go on (a feasible timing: it queues), only robots standing still on its
        route (it does not move although the plan lets it: the DWA finds no way past them);
        otherwise those too and the robot it waits for. (Counting only those within 1.5 m
        beyond where it is held, measured in ``bench fleet-traffic``: the 32-robot warehouse
        40 -> 37 deadlocks, 2.34x -> 2.30x, but the 16-robot one 3 -> 12 deadlocks, 100 % ->
        94 % arrival, 1.63x -> 1.93x: the far robots it breaks for are a real signal there.
        So was a wait-for graph whose cycles only are deadlocks (an edge to the robot a
        timing waits for, feasible or not, and to those standing within 1.5 m beyond the
        hold; round 12): the 16-robot warehouse 3 -> 7 deadlocks, 1.63x -> 1.94x, the
        longest wait 59.7 -> 165.8 s: a robot waiting at an aisle's mouth while robots keep
        coming out of it (its blocker moves: a queue, no cycle) waited until the stream
        ended, where the break for a far robot had re-planned it through another aisle.
        Breaking a deadlock by stepping the loser aside instead of re-planning it, without
        the right of way: 94 % arrival, 13 deadlocks, 84.1 s there; and, with both, aging (a
        robot held 10 s goes before all but those inside a narrow passage): the one-lane
        aisle 2.41x -> 3.95x, 0 -> 4 deadlocks.)"""
        still = self.options.still_speed
        found = {rid for rid in standing_on(agent, _route_points(route.points), agents,
                                            self.options.margin, still)
                 if abs(by_id[rid].v) <= still}
        if not timing.feasible and timing.blocker is not None:
            found.add(timing.blocker)
        return found

    def _order_of(self, moving: Sequence[Agent], other_radius: float) -> list[Agent]:
        """The priority order (module docstring): robots keep their places from one update to
        the next; a robot new to the plan enters before the first with more distance
        remaining (then the larger id); robots with the right of way, then robots inside or
        leaving a narrow passage, go before the others, in that order."""
        by_id = {a.robot_id: a for a in moving}
        order = [rid for rid in self._order if rid in by_id]
        for a in sorted((a for a in moving if a.robot_id not in order),
                        key=lambda a: (a.distance_remaining, a.robot_id)):
            key = (a.distance_remaining, a.robot_id)
            at = next((n for n, rid in enumerate(order)
                       if (by_id[rid].distance_remaining, rid) > key), len(order))
            order.insert(at, a.robot_id)
        self._order = order
        agents = [by_id[rid] for rid in order]
        within = dict(zip(order, inside(agents, self.clearance, other_radius,
                                        self.options.margin, self.options.leaving).tolist(),
                          strict=True))
        return sorted(agents, key=lambda a: (a.robot_id not in self._deadlocks.right_of_way,
                                             not within[a.robot_id]))

    def occupied(self, x: float, y: float, radius: float) -> bool:
        """Whether a footprint of ``radius`` [m] at ``(x, y)`` would stand on a navigating
        robot's route ahead, as the latest update saw them."""
        return any((np.hypot(r.points[:, 0] - x, r.points[:, 1] - y)
                    < r.radius + radius + self.options.margin).any()
                   for r in self._routes.values())

    def _routes_of(self, moving: Sequence[Agent], other_radius: float) -> dict[str, Route]:
        """Every navigating robot's route (module docstring): the stretches in one batch
        (:func:`~service.core.traffic.stretches`), the room across their narrow samples in
        one probe."""
        if not moving:
            return {}
        o = self.options
        packed = stretches(moving, self.clearance, [other_radius], self._stretch)
        parts = [packed.stretch(i, 0) for i in range(len(moving))]
        narrow = [st.narrow.copy() for st in parts]
        sizes = [int(n.sum()) for n in narrow]
        if sum(sizes):  # probed across where it is narrow only
            need = np.repeat([a.radius + 2.0 * other_radius + o.margin for a in moving], sizes)
            wide = np.split(self._room_across(
                np.vstack([st.points[n] for st, n in zip(parts, narrow, strict=True)]),
                np.vstack([st.tangent[n] for st, n in zip(parts, narrow, strict=True)]),
                need), np.cumsum(sizes)[:-1])
            for n, w in zip(narrow, wide, strict=True):
                n[n] = ~w
        points = np.vstack([st.points for st in parts])
        cuts = np.cumsum([len(st.s) for st in parts])[:-1]
        near = self.clearance(points) < o.walled
        confined = near.copy()
        if o.open_width > 0.0:  # probed only where the walls are not near already
            confined[~near] = ~self._open(points[~near])
        return {a.robot_id: self._route(a, st, n, c, w) for a, st, n, c, w
                in zip(moving, parts, narrow, np.split(confined, cuts), np.split(near, cuts),
                       strict=True)}

    def _route(self, agent: Agent, st: Stretch, narrow: np.ndarray, confined: np.ndarray,
               walled: np.ndarray) -> Route:
        """``agent``'s route along its stretch ``st``, ``narrow`` where it is one-lane,
        ``confined`` where it is not in open space (:class:`OpenSpace`), ``walled`` where the
        walls are near."""
        o = self.options
        reach = max(int(round(o.passage_standoff / o.spacing)), 0)
        zone = ndimage.binary_dilation(narrow, np.ones(2 * reach + 1, dtype=bool)) \
            if reach and narrow.any() else narrow
        delay = 0.0
        if abs(agent.v) <= o.still_speed:
            turn = math.atan2(st.tangent[0, 1], st.tangent[0, 0]) - agent.theta
            delay = abs(math.remainder(turn, math.tau)) / o.turn_rate
        ends = agent.distance_remaining <= float(st.s[-1]) + o.spacing
        return Route(agent.robot_id, st.points, st.s, st.tangent, narrow, agent.radius,
                     agent.speed, delay, agent.v * agent.v / (2.0 * o.decel), ends,
                     no_wait=zone & ~narrow, confined=confined, walled=walled)

    def _room_across(self, points: np.ndarray, tangent: np.ndarray, need: np.ndarray
                     ) -> np.ndarray:
        """Whether the passage across each of ``points`` (heading along ``tangent``) has room
        for two robots side by side: somewhere within ``ACROSS`` [m] either side on the
        normal the clearance reaches ``need`` [m] (per point; a robot driving off a corridor's
        centre line is no sign of a one-lane passage)."""
        normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
        offsets = np.linspace(-ACROSS, ACROSS, 11)
        probe = points[:, None, :] + offsets[None, :, None] * normal[:, None, :]
        c = self.clearance(probe.reshape(-1, 2)).reshape(len(points), len(offsets))
        wide: np.ndarray = c.max(axis=1) >= need
        return wide

    def _decision(self, route: Route, timing: Timing) -> Decision:
        if timing.wait is None:
            return Decision()
        return Decision(timing.blocker, float(route.s[timing.wait]),
                        PASSAGE if timing.passage else CROSSING, release=timing.release)

    def _aside(self, agent: Agent, crowd: _Crowd, skip: str | None = None
               ) -> tuple[float, float] | None:
        """The nearest spot to ``agent`` it can reach (connected free space within
        ``aside_reach``, not past the others) where its footprint is off every route ahead
        (but ``skip``'s: its own) and off the others, in no narrow passage (where the others
        find room to pass it): :func:`~service.core.aside_kernels.aside_spot`."""
        o = self.options
        full = int(o.aside_reach / ASIDE_SPACING)
        me = crowd.index[agent.robot_id]
        skipped = crowd.routes.get(skip, -1) if skip is not None else -1
        widths = np.delete(crowd.route_radius, skipped) if skipped >= 0 else crowd.route_radius
        off = 0.0  # off the routes by more than a reservation's widest gap (where they cross)
        if widths.size:
            off = (agent.radius + float(widths.max()) + 2.0 * o.margin
                   + o.reservations.crossing_margin + o.reservations.confined_margin)
        room = agent.radius + 2.0 * crowd.widest + o.margin  # need: radius + margin, less
        for n in sorted({min(ASIDE_FIRST, full), full}):  # the near square first
            clear = self._aside_clear.get((agent.x, agent.y, n))
            if clear is None and self._roomy(agent.x, agent.y, n * ASIDE_SPACING, room):
                clear = np.full((2 * n + 1) ** 2, np.inf)  # roomy everywhere (not kept)
            if clear is None:  # the map is static: a robot standing where it stood, the same
                inner = self._aside_clear.get((agent.x, agent.y, ASIDE_FIRST))
                if len(self._aside_clear) >= ASIDE_MEMO:
                    self._aside_clear.clear()
                axis = np.arange(-n, n + 1) * ASIDE_SPACING
                gx, gy = np.meshgrid(agent.x + axis, agent.y + axis)
                points = np.column_stack([gx.ravel(), gy.ravel()])
                clear = np.empty(len(points))
                known = np.zeros((2 * n + 1, 2 * n + 1), dtype=bool)
                if inner is not None and n > ASIDE_FIRST:  # the near square's, asked already
                    k = n - ASIDE_FIRST
                    known[k:-k, k:-k] = True
                    clear[known.ravel()] = inner
                clear[~known.ravel()] = self.clearance(points[~known.ravel()])
                self._aside_clear[(agent.x, agent.y, n)] = clear
            best, exact = aside_spot(
                agent.x, agent.y, n, full, clear, agent.radius + o.margin, room, me, crowd.at,
                crowd.radius, 2.0 * o.margin, HOME_GAP, crowd.samples, crowd.owner, skipped, off)
            if exact:
                break
        if best < 0:
            return None
        w = 2 * full + 1
        return (agent.x + (best % w - full) * ASIDE_SPACING,
                agent.y + (best // w - full) * ASIDE_SPACING)

    def _crowd(self, agents: Sequence[Agent]) -> _Crowd:
        """The robots and the latest routes as :meth:`_aside` reads them (made once per
        update, at its first step aside)."""
        routes = list(self._routes.values())
        return _Crowd(
            {a.robot_id: i for i, a in enumerate(agents)},
            np.array([[a.x, a.y] for a in agents], dtype=float).reshape(-1, 2),
            np.array([a.radius for a in agents], dtype=float),
            max((a.radius for a in agents), default=0.0),
            {r.robot_id: i for i, r in enumerate(routes)},
            np.vstack([r.points for r in routes]).astype(float) if routes else np.zeros((0, 2)),
            np.repeat(np.arange(len(routes)), [len(r.points) for r in routes]),
            np.array([r.radius for r in routes], dtype=float))


@dataclass(frozen=True, slots=True)
class _Crowd:
    """Every robot of an update (``index``: id -> row of ``at`` [m] and ``radius`` [m];
    ``widest`` [m]) and the routes ahead (``routes``: id -> index; their ``samples``
    stacked, each one's ``owner`` index; ``route_radius`` [m] per route)."""

    index: dict[str, int]
    at: np.ndarray
    radius: np.ndarray
    widest: float
    routes: dict[str, int]
    samples: np.ndarray
    owner: np.ndarray
    route_radius: np.ndarray


def _route_points(points: np.ndarray) -> Callable[[Agent], np.ndarray]:
    """``points`` (a route's whole way ahead) whichever robot is asked about."""
    def ahead(_other: Agent) -> np.ndarray:
        return points
    return ahead


def inside(agents: Sequence[Agent], clearance: Clearance, other_radius: float,
           margin: float, behind: float = 0.0) -> np.ndarray:
    """Whether each of ``agents`` stands inside a narrow passage (no room beside it for
    another robot of ``other_radius`` [m]) or is leaving one: the passage lies within
    ``behind`` [m] behind it (against its heading; probed every 0.25 m)."""
    if not agents:
        return np.zeros(0, dtype=bool)
    here = np.array([[a.x, a.y] for a in agents])
    back = -np.array([[math.cos(a.theta), math.sin(a.theta)] for a in agents])
    steps = np.arange(0.0, behind + 1e-9, 0.25)
    probe = here[:, None, :] + steps[None, :, None] * back[:, None, :]
    radius = np.array([a.radius for a in agents])
    c = clearance(probe.reshape(-1, 2)).reshape(len(agents), len(steps))
    found: np.ndarray = (c < (radius + 2.0 * other_radius + margin)[:, None]).any(axis=1)
    return found


def _parked(agent: Agent) -> Route:
    """A robot without a route (or stale) as a reservation standing for ever where it is."""
    return Route(agent.robot_id, np.array([[agent.x, agent.y]]), np.zeros(1),
                 np.array([[math.cos(agent.theta), math.sin(agent.theta)]]),
                 np.ones(1, dtype=bool), agent.radius, 0.0, parked=True)
