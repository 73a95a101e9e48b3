"""Fleet awareness in the control plane: the other robots on a robot's map as moving obstacles,
and the traffic rule's decision for it (:mod:`service.core.traffic`).

Which map a robot is on: the ``map_id`` it publishes in its odometry, else the map of the route
another replica publishes for it, else the map of its latest navigation on this service, else
unknown. A robot of unknown map counts as present on every map (an idle robot that never said
where it is could stand in anyone's way); robots known to be on different maps never interact.

A robot whose odometry is stale stands at its last pose (it may well still be there), unless
it overlaps the footprint of the robot asking (then it cannot be there: two robots do not
overlap) or it has been silent for ``forget_after`` seconds (it left the fleet).

The robots this service drives take part in the yield rule with their remaining waypoints
(:func:`~service.core.traffic.route_of` of their navigator). So do the robots another replica
drives: that replica publishes each one's route ahead when it changes and at least every
``route_interval`` (0.4 ``odom_timeout``; ``RouteAhead`` on
``{prefix}/robots/{id}/route``: waypoints from the current key point, nominal speed, distance
remaining, map, its service id and lease epoch), and a route counts while it is fresh (received
within ``odom_timeout``), comes from another service (this one's own sessions are read
directly, and a live session here wins over any route heard) and is not of a lower epoch than
a fresh route heard before (a replica that lost the robot). So every replica's scheduler sees
the same agents and, the rule being deterministic, reaches the same decisions; each replica
acts on those of the robots it drives (a replica without fleet awareness publishes no routes:
its robots do not follow the rule). The others (idle robots, and robots whose route is
stale or missing) are moving obstacles that navigating robots avoid and, when one stands in
the way, re-plan around (the deadlock rule). The agents of a map are gathered at most once per
control period (by the control loop before it steps the robots: :meth:`FleetTraffic.refresh`)
into arrays with a k-d tree (:class:`MapFleet`), from which each robot gets only the robots
that may come within its reach over its controller's horizon; the traffic decisions of a map
too, but at most every ``SHARE`` times the wall time the latest update took, so that in a crowd
(the rule's cost grows with the square of the robots near each other) the rule takes at most
about a third of the time and the decisions are a few periods old (a yielding robot holds
``crossing_standoff`` before the conflict, more than it travels meanwhile).

What a robot sees, and how old it is. A gathering is made for a time ``at`` [clock s]: every
robot stands where its latest odometry put it, moved on along its heading at its speed for the
time from that odometry's receive time to ``at`` (at most one period; a stale robot is not
moved), its route the latest one (its session's here, read after its latest step). ``at`` is
the time the states of the robots stepped on it start from, their odometry's (a navigator steps
from its robot's odometry, not from the step's time: the others must be of that time too):
gathered ahead, the time the next odometry is due; gathered in a pass (a loop without idle
time), no prediction: the agents stand where their odometry put them, as before. The control
loop gathers each map ahead, in its idle time right after a pass's steps and publishes
(:meth:`FleetTraffic.prepare`), for the time the map's next odometry is due (the oldest
odometry its driven robots stepped on, plus a period), and the traffic rule's update starts
then too, beside the loop; so when the next burst of odometry comes, the pass finds the map
gathered for about now and steps at once, the fleet view off its critical path. Each robot of
that pass thus sees the others as of the previous period's odometry predicted one period on
(a robot that brakes at 2 m/s^2 meanwhile is 1 cm off where it is predicted), its own pose from
its fresh odometry. The sensed returns of a robot's report are matched against the other
robots where their odometry put them, not predicted (:class:`FleetView`'s ``known``: a robot
reports its obstacles with its odometry, so the two are of about the same time, and a return
on a robot is that robot up to a margin of 0.1 m, less than it travels in a period at full
speed). A map not gathered ahead (the loop had no idle time: robots were due at once) is
gathered in the pass, on the critical path, as before.
"""

from __future__ import annotations

import functools
import logging
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.spatial import cKDTree

from schemas.robot import Odometry, RouteAhead
from service import convert
from service.core import GridMap, Obstacle
from service.core import traffic_kernels as kernels
from service.core.dwa.costmap import PointClearance
from service.core.nav.memory import Returns
from service.core.nav.navigator import FusionNavigator
from service.core.nav.planning import PlanPool
from service.core.traffic import (
    NO_ROUTE,
    Agent,
    Decision,
    Route,
    TrafficOptions,
    TrafficScheduler,
    as_obstacle,
    route_of,
)

from .registry import RobotRecord, RobotRegistry

log = logging.getLogger(__name__)

REGATHER = 0.9
"""The agents of a map are gathered again once this many control periods have passed since the
last time: once per period, with room for the jitter of the loop's passes (gathering them is
a few ms per period at 50 robots: every robot's odometry, route and session)."""
SLACK = 0.5
"""[m] A robot that has moved up to this far since the map's refresh (its odometry is newer:
it came in after the gathering) gets its neighbours from those of the refresh's pose with this
much more reach, tested again where it stands, instead of a query of the tree (the robots
within ``reach`` of where it stands are among those within ``reach + SLACK`` of where it was)."""
SHARE = 3.0
"""The traffic decisions of a map are reused for at least this many times the latest update's
wall time (the rule then takes at most about 1 / SHARE of the time)."""



class DrivenSession(Protocol):
    """What the fleet view reads of a navigation session driven here (a
    :class:`~service.control.session.DrivenSession`)."""

    @property
    def final(self) -> bool: ...

    @property
    def navigator(self) -> FusionNavigator: ...


@dataclass(frozen=True)
class MapFleet:
    """The robots of one map at one refresh, as arrays: ``ids``, positions ``xy`` ``(n, 2)``
    [m], footprint ``radius`` ``(n,)`` [m], ``speed`` ``(n,)`` [m/s] (0 when stale),
    ``stale`` ``(n,)``, each one as a moving circle (``obstacles``), as ``circles`` ``(n, 3)``
    ``x, y, radius`` [m] where its odometry put it (unpredicted: module docstring), and a k-d
    tree over ``xy`` (``None`` when empty)."""

    ids: list[str]
    xy: np.ndarray
    radius: np.ndarray
    speed: np.ndarray
    stale: np.ndarray
    obstacles: list[Obstacle]
    tree: cKDTree | None
    circles: np.ndarray
    index: dict[str, int] = field(default_factory=dict)  # robot id -> its row
    any_stale: bool = False  # whether ``stale`` has a true row
    _near: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = field(
        default_factory=dict)  # (reach, horizon) -> every robot's neighbours where it stands

    @classmethod
    def of(cls, agents: Mapping[str, Agent], seen: np.ndarray | None = None) -> MapFleet:
        """The arrays of ``agents``; ``seen`` ``(n, 2)``: where their odometry put them (the
        :attr:`circles` the sensed returns are matched against), the agents' poses when
        ``None``."""
        values = list(agents.values())
        xy = np.array([(a.x, a.y) for a in values], dtype=float).reshape(-1, 2)
        stale = np.array([a.stale for a in values], dtype=bool)
        speed = np.where(stale, 0.0, np.abs([a.v for a in values])) if values else np.zeros(0)
        radius = np.array([a.radius for a in values], dtype=float)
        return cls([a.robot_id for a in values], xy, radius, speed, stale,
                   [as_obstacle(a) for a in values], cKDTree(xy) if values else None,
                   np.column_stack([xy if seen is None else seen, radius]),
                   {a.robot_id: i for i, a in enumerate(values)},
                   bool(stale.any()))

    def known(self, robot_id: str) -> np.ndarray:
        """:attr:`circles` of the robots :meth:`others` gives ``robot_id`` with infinite reach
        (every other robot but a stale one overlapping it), in row order."""
        me = self.index.get(robot_id, -1)
        if me < 0:
            return self.circles
        if not self.any_stale:  # the common case, without the general filter
            return np.delete(self.circles, me, axis=0)
        return self.circles[self.others(robot_id, None, math.inf, 0.0)]

    def known_of(self, robot_id: str) -> tuple[np.ndarray, int]:
        """:meth:`known` as :class:`FleetView` holds it: ``(circles, row)``, the rows but
        ``row`` (``-1``: all rows); without a stale robot, :attr:`circles` itself and the
        robot's own row (no copy per robot)."""
        me = self.index.get(robot_id, -1)
        if me < 0 or not self.any_stale:
            return self.circles, me
        return self.known(robot_id), -1

    def others(self, robot_id: str, at: tuple[float, float] | None, reach: float,
               horizon: float) -> np.ndarray:
        """Indices of the robots other than ``robot_id`` (standing at ``at`` [m]; ``None``:
        where this refresh saw it) that may come within ``reach`` [m] of it in ``horizon``
        [s] at their speed, all when ``reach`` is infinite; a stale robot overlapping its
        footprint is left out (it cannot be there: two robots do not overlap)."""
        n = len(self.ids)
        me = self.index.get(robot_id, -1)
        if at is None and me >= 0:
            at = (float(self.xy[me, 0]), float(self.xy[me, 1]))
        if self.tree is None:
            return np.zeros(0, dtype=np.int64)
        if me >= 0 and at is not None and math.isfinite(reach):
            moved = math.hypot(at[0] - float(self.xy[me, 0]), at[1] - float(self.xy[me, 1]))
            if moved == 0.0:  # where this refresh saw it
                start, near = self._neighbours(reach, horizon)
                return near[start[me]:start[me + 1]].copy()
            if moved <= SLACK:  # near it: among its neighbours with SLACK more reach
                start, near = self._neighbours(reach + SLACK, horizon)
                idx = near[start[me]:start[me + 1]]
                d = np.hypot(self.xy[idx, 0] - at[0], self.xy[idx, 1] - at[1])
                return idx[d - self.radius[idx] - self.speed[idx] * horizon <= reach]
        if at is None or not math.isfinite(reach):
            idx = np.arange(n)
        else:
            far = reach + float(self.radius.max()) + float(self.speed.max()) * horizon
            idx = np.asarray(self.tree.query_ball_point(at, far), dtype=np.int64)
            d = np.hypot(self.xy[idx, 0] - at[0], self.xy[idx, 1] - at[1])
            idx = idx[d - self.radius[idx] - self.speed[idx] * horizon <= reach]
        idx = idx[idx != me]
        if me >= 0 and self.stale[idx].any():
            d = np.hypot(*(self.xy[idx] - self.xy[me]).T)
            idx = idx[~(self.stale[idx] & (d < self.radius[idx] + self.radius[me]))]
        return np.sort(idx)

    def _neighbours(self, reach: float, horizon: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`others` of every robot where this refresh saw it, at once (kept per
        ``reach`` and ``horizon``): robot ``i``'s are ``near[start[i]:start[i + 1]]``, sorted.
        One query of the tree for the pairs within the farthest reach, then the same tests as
        :meth:`others` on each pair both ways (:func:`~service.core.traffic_kernels.
        neighbours`)."""
        key = (reach, horizon)
        if key not in self._near:
            assert self.tree is not None
            far = reach + float(self.radius.max()) + float(self.speed.max()) * horizon
            self._near[key] = kernels.neighbours(
                self.xy, self.radius, self.speed, self.stale,
                self.tree.query_pairs(far, output_type="ndarray"), reach, horizon)
        return self._near[key]


@dataclass(frozen=True)
class FleetView:
    """What one robot's session gets each period: the other robots near it as moving
    ``obstacles``, its traffic ``decision``, ``around``: the circles of the robots of
    ``decision.replan_around``, and ``known``: ``(k, 3)`` ``x, y, radius`` [m] of the robots on
    its map (a sensed return on one of them is that robot, not an obstacle to remember) but the
    row ``me`` (the robot itself: the map's circles are shared by every robot's view, not
    copied; ``-1``: none)."""

    obstacles: list[Obstacle] = field(default_factory=list)
    decision: Decision = Decision()
    around: list[Obstacle] = field(default_factory=list)
    known: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    me: int = -1

    def outside(self, sensed: Sequence[Obstacle], xy: np.ndarray,
                margin: float = 0.1) -> Sequence[Obstacle]:
        """The ``sensed`` returns, centred at ``xy`` ``(N, 2)`` (the caller keeps them: a
        report is read for several periods), that are not one of the :attr:`known` robots:
        those within ``margin`` [m] of a robot's footprint are that robot, which the fleet
        gives as a moving circle instead (and which must not be remembered as a static
        obstacle)."""
        known = self.known
        if len(known) - (self.me >= 0) <= 0 or not len(sensed):
            return sensed if isinstance(sensed, Returns) else list(sensed)
        keep = kernels.apart(xy, known, self.me, margin)
        if isinstance(sensed, Returns):  # the array's rows, no object per return
            return sensed.where(keep)
        return [o for o, k in zip(sensed, keep.tolist(), strict=True) if k]


@dataclass(frozen=True, slots=True)
class _Gathered:
    """A robot not driven here as the latest gathering saw it: the messages ``odom`` and
    ``route`` (its remote route, ``None``: none counted) and the route ``ahead`` made of it
    (its agent is made afresh at each gathering: its pose is predicted to the gathering's
    time)."""

    odom: Odometry
    route: RouteAhead | None
    ahead: Route


@dataclass
class _MapState:
    grid: GridMap
    scheduler: TrafficScheduler
    computed_at: float = -math.inf
    decided_at: float = -math.inf
    cost: float = 0.0  # [s] wall time of the latest traffic update
    agents: dict[str, Agent] = field(default_factory=dict)
    decisions: dict[str, Decision] = field(default_factory=dict)
    fleet: MapFleet = field(default_factory=lambda: MapFleet.of({}))
    pending: Future[dict[str, Decision]] | None = None  # an update beside the loop
    gathered: dict[str, _Gathered] = field(default_factory=dict)  # robots not driven here


class FleetTraffic:
    """The robots of ``registry`` per map, for the sessions of ``sessions()`` (robot id ->
    latest session on this service) and the maps of ``map_of`` (robot id -> map id of its
    latest navigation here), on the service ``service_id`` (its own routes are ignored).
    ``period`` [s]: how long one computation is reused; ``odom_timeout`` [s]: older odometry
    is stale (its robot stands at its last pose), an older route is no route;
    ``forget_after`` [s]: older odometry is forgotten; ``default_radius`` [m]: footprint of a
    robot that publishes none; ``updates``: where the traffic rule runs (``None``: inline, in
    :meth:`refresh`; else beside the control loop, its decisions taken up at the first
    refresh after they are ready, the previous ones standing meanwhile)."""

    def __init__(self, registry: RobotRegistry,
                 sessions: Callable[[], Mapping[str, DrivenSession]],
                 map_of: Callable[[str], str | None], *, service_id: str = "",
                 period: float = 0.1, odom_timeout: float = 0.5, default_radius: float = 0.2,
                 options: TrafficOptions | None = None, forget_after: float = 60.0,
                 clock: Callable[[], float] = time.monotonic,
                 updates: PlanPool | None = None) -> None:
        self.registry = registry
        self.sessions = sessions
        self.map_of = map_of
        self.service_id = service_id
        self.period = period
        self.odom_timeout = odom_timeout
        self.default_radius = default_radius
        self.forget_after = forget_after
        self.options = options or TrafficOptions()
        self.clock = clock
        self.updates = updates
        self._maps: dict[str, _MapState] = {}
        self._epochs: dict[str, tuple[int, float]] = {}  # robot -> highest route epoch, heard at
        self._lock = threading.Lock()
        self.view_time = 0.0  # [s] wall time spent gathering the agents, over all refreshes
        self.view_cpu = 0.0  # [s] the gathering threads' CPU time in it
        self.traffic_time = 0.0  # [s] wall time spent in the traffic rule, over all updates

    def robot_map(self, rec: RobotRecord, odom: Odometry | None = None,
                  route: RouteAhead | None = None) -> str | None:
        """The map ``rec``'s robot is on (module docstring), ``None`` when unknown; ``route``:
        its remote route when already read (:meth:`remote_route`)."""
        odom = odom if odom is not None else rec.odometry()
        if odom is not None and odom.map_id is not None:
            return odom.map_id
        route = route if route is not None else self.remote_route(rec, self.clock())
        return self._map_without_odom(rec.robot_id, route)

    def _map_without_odom(self, robot_id: str, route: RouteAhead | None) -> str | None:
        """The map of a robot whose odometry names none: its remote ``route``'s, else that of
        its latest navigation here."""
        if route is not None and route.map_id is not None:
            return route.map_id
        return self.map_of(robot_id)

    def remote_route(self, rec: RobotRecord, now: float) -> RouteAhead | None:
        """The route ahead another service publishes for ``rec``'s robot, when it counts at
        ``now`` [s] (module docstring), else ``None``."""
        route = rec.route()  # first: a bad payload puts ``route_at`` back to the last good one
        if route is None or route.source == self.service_id or \
                now - rec.route_at > self.odom_timeout:
            return None
        best = self._epochs.get(rec.robot_id)
        if best is not None and route.epoch < best[0] and now - best[1] <= self.odom_timeout:
            return None
        return route

    def refresh(self, map_id: str | None, grid: GridMap) -> _MapState:
        """Bring the robots of ``map_id`` (``grid``) up to date: their agents and arrays at most
        once per control period (``REGATHER``), the traffic decisions as the module docstring
        says."""
        with self._lock:
            return self._refresh(map_id, grid)

    def prepare(self, map_id: str | None, grid: GridMap, at: float) -> bool:
        """:meth:`refresh` ahead, for the time ``at`` [clock s] (now if that is past): the
        agents gathered for ``at`` (module docstring) unless the map's latest gathering is less
        than ``REGATHER`` periods older than ``at``, and the traffic update due by then started;
        whether it gathered."""
        with self._lock:
            key = map_id or ""
            before = self._maps[key].computed_at if key in self._maps else -math.inf
            return self._refresh(map_id, grid, at).computed_at != before

    def _refresh(self, map_id: str | None, grid: GridMap, at: float | None = None
                 ) -> _MapState:
        """:meth:`refresh` (for ``at``: :meth:`prepare`), the lock held."""
        key = map_id or ""
        now = self.clock() if at is None else max(at, self.clock())
        state = self._maps.get(key)
        if state is None or state.grid is not grid:
            scheduler = TrafficScheduler(PointClearance(grid), self.options)
            state = self._maps[key] = _MapState(grid, scheduler)
        if now - state.computed_at >= self.period * REGATHER:
            started, cpu = time.perf_counter(), time.thread_time()
            seen: list[tuple[float, float]] = []
            state.agents = self._agents(map_id, now, state, seen, at)
            state.fleet = MapFleet.of(state.agents, np.array(seen, dtype=float).reshape(-1, 2))
            state.computed_at = now
            self.view_time += time.perf_counter() - started
            self.view_cpu += time.thread_time() - cpu
        if state.pending is not None and state.pending.done():
            try:
                state.decisions = state.pending.result()
            except Exception:  # a bug: the robots keep the last decisions
                log.exception("traffic update of map %r failed", key)
            state.pending = None
        if state.pending is None and \
                now - state.decided_at >= max(self.period * REGATHER, SHARE * state.cost):
            state.decided_at = now
            update = functools.partial(self._update, state, list(state.agents.values()),
                                       now)
            if self.updates is None:
                state.decisions = update()
            else:
                state.pending = self.updates.submit(update)
        return state

    def _update(self, state: _MapState, agents: list[Agent], now: float
                ) -> dict[str, Decision]:
        """The traffic rule's decisions for ``agents`` at ``now``, timed."""
        started = time.perf_counter()
        decisions = state.scheduler.update(agents, now)
        state.cost = time.perf_counter() - started
        self.traffic_time += state.cost
        return decisions

    def view(self, robot_id: str, *, map_id: str | None, grid: GridMap,
             at: tuple[float, float] | None = None, reach: float = math.inf,
             horizon: float = 0.0) -> FleetView:
        """``robot_id``'s view of ``map_id`` (``grid``) now: the other robots that may come
        within ``reach`` [m] of ``at`` (where it stands) in ``horizon`` [s] (all by default)
        and its decision."""
        with self._lock:
            state = self._refresh(map_id, grid)
            fleet = state.fleet
            idx = fleet.others(robot_id, at, reach, horizon)
            decision = state.decisions.get(robot_id, Decision())
            if decision.replan_around:  # handed over once, though the decisions are reused
                state.decisions[robot_id] = Decision()
            around = [as_obstacle(state.agents[rid]) for rid in decision.replan_around
                      if rid in state.agents]
            known, me = fleet.known_of(robot_id)
        return FleetView([fleet.obstacles[i] for i in idx.tolist()], decision, around, known, me)

    def agents(self, map_id: str | None) -> dict[str, Agent]:
        """The robots of ``map_id`` as the latest :meth:`view` of it saw them (the traffic
        rule's input; empty before any)."""
        with self._lock:
            state = self._maps.get(map_id or "")
            return dict(state.agents) if state is not None else {}

    def _agents(self, map_id: str | None, now: float, state: _MapState,
                seen: list[tuple[float, float]] | None = None,
                to: float | None = None) -> dict[str, Agent]:
        """The robots of ``map_id`` (``state``) gathered for ``now`` (module docstring), in the
        registry's order. A robot not driven here
        keeps the route ahead of the map's last gathering while its odometry and its route
        heard are the same messages (robots driven here change at every step: their route is
        read from the navigator each time). ``seen``: gets the position of each agent's
        odometry, unpredicted, in the same order. Each agent is predicted to ``to`` [clock s]
        (gathered ahead: the time the states of the robots stepped next start from, not the
        time of the gathering; on a late loop a robot's own state is as old as its odometry),
        else not at all."""
        sessions = self.sessions()
        agents: dict[str, Agent] = {}
        cache: dict[str, _Gathered] = {}
        records = self.registry.all()
        for rec in records:
            odom = rec.odometry()
            if odom is None or now - rec.odom_at > self.forget_after:
                continue
            rid = rec.robot_id
            route = self.remote_route(rec, now)
            if route is not None:  # counted: its epoch is the one to beat while it is fresh
                self._epochs[rid] = (route.epoch, now)
            where = odom.map_id if odom.map_id is not None else \
                self._map_without_odom(rid, route)  # the route read once, above
            if where is not None and map_id is not None and where != map_id:
                continue
            stale = rec.gone or now - rec.odom_at > self.odom_timeout
            dt = 0.0 if to is None else min(max(to - rec.odom_at, 0.0), self.period)
            if seen is not None:
                seen.append((odom.pose.x, odom.pose.y))
            session = sessions.get(rid)
            if session is not None and not session.final:
                agents[rid] = self._agent(rid, odom, route_of(session.navigator), stale, dt)
                continue
            last = state.gathered.get(rid)
            if last is None or last.odom is not odom or last.route is not route:
                ahead = NO_ROUTE if route is None else convert.route_path(route)
                last = _Gathered(odom, route, ahead)
            cache[rid] = last
            agents[rid] = self._agent(rid, odom, last.ahead, stale, dt)
        state.gathered = cache
        return agents

    def _agent(self, robot_id: str, odom: Odometry, ahead: Route, stale: bool,
               dt: float) -> Agent:
        """The robot as an agent: at its odometry's pose moved on for ``dt`` [s] along its
        heading at its speed (a stale one not moved; module docstring), on the route ``ahead``
        (its session's here when it has a live one, else the route another replica publishes
        for it, else none)."""
        radius = self.default_radius if odom.footprint is None else odom.footprint
        pose = odom.pose
        x, y = pose.x, pose.y
        if not stale and odom.v != 0.0 and dt > 0.0:
            ds = odom.v * dt
            x, y = x + ds * math.cos(pose.theta), y + ds * math.sin(pose.theta)
        return Agent(robot_id, x, y, pose.theta, odom.v, radius, *ahead, stale)
