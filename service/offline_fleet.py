"""Several robots in one process and in simulated time: each one's navigator, simulated robot and
range sensor, stepped in lockstep, seeing each other as the service's fleet awareness makes them
(:mod:`service.core.traffic`). Used by ``python -m bench fleet-traffic`` and the tests.

One control period: every robot scans among the true obstacles and the other robots, the traffic
scheduler decides who yields, every navigator steps (the other robots added to what it senses,
as moving circles), then every robot executes its command for ``dt`` with the others moving at
their velocities (touching one is a collision). A robot's task is its ``via`` points, then its
goal, one navigation after the other. Robots without a goal, and robots done with their task,
stand still, unless the scheduler tells one to step aside (``Decision.step_aside``): it then
drives to that spot, and back to where it stood once that place is off every route ahead
(:meth:`~service.core.traffic.TrafficScheduler.occupied`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from enum import StrEnum, auto

import numpy as np

from service.core import GridMap, RobotState, Twist
from service.core.lanes import Lanes
from service.core.nav.navigator import FusionNavigator
from service.core.planners import GridPlanner
from service.core.timed_traffic import ROUNDABOUT, TimedTrafficOptions, TimedTrafficScheduler
from service.core.traffic import (
    NO_ROUTE,
    Agent,
    Decision,
    TrafficOptions,
    TrafficScheduler,
    as_obstacle,
    must_hold,
    outside,
    route_of,
)
from service.sim import Contact, DiffDriveSim, RangeSensor

from .offline import RunOptions, sim_options_for


@dataclass(frozen=True)
class FleetRobot:
    """One robot: ``start`` (x, y [m], theta [rad]) and ``goal`` [m] (``None``: it stands)."""

    robot_id: str
    start: tuple[float, float, float]
    goal: tuple[float, float] | None = None
    via: tuple[tuple[float, float], ...] = ()

    @property
    def targets(self) -> list[tuple[float, float]]:
        """Where its task takes it, in order (empty: it stands)."""
        return [] if self.goal is None else [*self.via, self.goal]


class RunState(StrEnum):
    """Where a robot's run stands: ``following`` its task, ended (``succeeded``, ``failed``: the
    navigator's final states, a collision or ``max_time``), or ``standing`` without a task."""

    FOLLOWING = auto()
    SUCCEEDED = auto()
    FAILED = auto()
    STANDING = auto()


@dataclass
class RobotResult:
    """How one robot's run ended: its ``state`` and ``reason`` (the navigator's, or
    ``COLLISION``, ``MAX_TIME``), ``travel_time`` [s] until it ended, ``yield_time`` [s] spent
    yielding, ``longest_wait`` [s]: the longest it stood still (below the traffic rule's
    ``still_speed``, not turning) before it ended, its navigators' ``replans``, the ``asides``
    it stepped and the ``collision`` (``what`` it touched, if anything)."""

    robot_id: str
    state: RunState = RunState.FOLLOWING
    reason: str | None = None
    travel_time: float = 0.0
    yield_time: float = 0.0
    longest_wait: float = 0.0
    replans: int = 0
    asides: int = 0
    collision: Contact | None = None


@dataclass
class FleetOutcome:
    """The run: per robot results, the smallest distance between two footprints [m] (negative
    when they overlapped), simulated ``time`` [s],
    ``trajectories`` (robot id -> ``(N, 3)`` of ``t, x, y``), the control ``periods`` and how
    many of them were ``over_budget``: the service's share of the period (the traffic rule and
    every navigator's step, not the simulated robots and sensors) took longer than ``dt`` of
    wall time, which a replica driving these robots in real time would miss;
    ``coordination``: wall time [s] of every period's traffic update; ``timings``: with
    ``keep_timings``, every period's ``(t, {robot id: Timing})`` of the scheduler;
    ``breaks``: every deadlock broken, ``(t, robot id, the robots it re-planned around)``
    (:attr:`deadlocks` counts them)."""

    robots: dict[str, RobotResult]
    min_separation: float
    time: float
    wall_time: float
    trajectories: dict[str, np.ndarray] = field(default_factory=dict)
    periods: int = 0
    over_budget: int = 0
    coordination: list[float] = field(default_factory=list)
    timings: list[tuple[float, dict]] = field(default_factory=list)
    breaks: list[tuple[float, str, tuple[str, ...]]] = field(default_factory=list)

    @property
    def deadlocks(self) -> int:
        """The deadlocks broken (``breaks``)."""
        return len(self.breaks)

    @property
    def arrived(self) -> int:
        return sum(r.state is RunState.SUCCEEDED for r in self.robots.values())

    @property
    def contacts(self) -> int:
        return sum(r.collision is Contact.ROBOT for r in self.robots.values())


def run_fleet(grid: GridMap, robots: Sequence[FleetRobot], *,
              options: RunOptions | None = None, traffic: TrafficOptions | None = None,
              aware: bool = True, max_time: float = 300.0,
              timed: TimedTrafficOptions | None = None,
              keep_timings: bool = False) -> FleetOutcome:
    """Drive ``robots`` on ``grid`` until every navigating one has ended or ``max_time`` [s];
    ``aware=False`` runs them blind to each other (no sensing, no traffic rule: the solo
    baseline when each robot is run alone); ``timed``: coordinate them by timed reservations
    (:class:`~service.core.timed_traffic.TimedTrafficScheduler`) instead of the yield rule
    of ``traffic``; with its ``lanes``, each navigation of a task drives on the map with the
    one-way lanes it must not take walled off (:meth:`~service.core.lanes.Lanes.grid_for`),
    and on the true map once a deadlock is broken for it (the walls may close its way out)."""
    opts = options or RunOptions()
    wall0 = time.perf_counter()
    sims = {r.robot_id: DiffDriveSim(grid, r.start, (), opts.sim or sim_options_for(
        opts.dwa, opts.nav, seed=opts.seed + i)) for i, r in enumerate(robots)}
    sensors = {r.robot_id: RangeSensor(replace(opts.sensor, seed=opts.seed + 100 + i))
               for i, r in enumerate(robots)}
    tasks = {r.robot_id: r.targets for r in robots}
    lanes = Lanes.of(grid, 3.0 * max(s.options.radius for s in sims.values()) + timed.margin,
                     opts.planner.inflation_radius + grid.resolution,
                     detour=timed.lane_detour) if timed is not None and timed.lanes and robots \
        else None
    navs = {r.robot_id: _navigator(grid, tasks[r.robot_id].pop(0), opts, lanes, r.start[:2])
            for r in robots if tasks[r.robot_id]}
    errands: dict[str, _Errand] = {}  # robots stepping aside or coming back
    results = {r.robot_id: RobotResult(r.robot_id, RunState.FOLLOWING if r.goal
                                       else RunState.STANDING) for r in robots}
    scheduler: TrafficScheduler | TimedTrafficScheduler = (
        TrafficScheduler(grid.clearance_at, traffic or TrafficOptions()) if timed is None
        else TimedTrafficScheduler(grid.clearance_at, timed))
    still_since: dict[str, float] = {}
    dt = opts.dwa.dt
    radius = {rid: sim.options.radius for rid, sim in sims.items()}
    tracks: dict[str, list[tuple[float, float, float]]] = {rid: [] for rid in sims}
    min_sep = math.inf
    periods = over_budget = 0
    coordination: list[float] = []
    timings: list[tuple[float, dict]] = []
    breaks: list[tuple[float, str, tuple[str, ...]]] = []
    now = 0.0
    while now < max_time and any(r.state is RunState.FOLLOWING for r in results.values()):
        states = {rid: sim.state for rid, sim in sims.items()}
        for rid, s in states.items():
            tracks[rid].append((now, s.x, s.y))
        min_sep = min(min_sep, _min_separation(states, radius))
        agents = {rid: _agent(rid, states[rid], radius[rid],
                              _driver(rid, navs, errands, results)) for rid in sims}
        t0 = time.perf_counter()
        decisions = scheduler.update(list(agents.values()), now) if aware else {}
        service_time = time.perf_counter() - t0
        if aware:
            coordination.append(service_time)
            if keep_timings and isinstance(scheduler, TimedTrafficScheduler):
                timings.append((now, dict(scheduler.timings)))
        asides = {rid: d for rid, d in decisions.items() if d.step_aside is not None}
        _run_errands(grid, opts, scheduler, asides, states, errands, results, radius, navs, now,
                     lanes)
        commands: dict[str, Twist | None] = {}
        for rid in sims:
            result = results[rid]
            nav = _driver(rid, navs, errands, results)
            others = [as_obstacle(a) for oid, a in agents.items() if oid != rid] if aware else []
            if nav is None:
                commands[rid] = None
                continue
            s = states[rid]
            tasked = result.state is RunState.FOLLOWING
            if tasked:
                if abs(s.v) > scheduler.options.still_speed or abs(s.omega) > 0.1:
                    still_since.pop(rid, None)
                result.longest_wait = max(result.longest_wait,
                                          now - still_since.setdefault(rid, now))
            scan = sensors[rid].scan(grid, (s.x, s.y, s.theta), others)
            t0 = time.perf_counter()
            decision = decisions.get(rid)
            hold = None
            if decision is not None and decision.replan_around:
                breaks.append((now, rid, decision.replan_around))
                if nav.grid is not grid and nav is navs.get(rid):  # off the lanes: a way out
                    nav = navs[rid] = _navigator(grid, nav.goal, opts)
                nav.replan_around(s, now, "deadlock with " + ", ".join(decision.replan_around),
                                  [as_obstacle(agents[a]) for a in decision.replan_around])
            elif decision is not None and decision.yielding and must_hold(
                    s.v, nav.dwa_options.max_decel, dt, decision.hold_at,
                    release=decision.release):
                hold = f"yielding to {decision.yield_to} ({decision.kind})"
                result.yield_time += dt * tasked
            out = nav.step(s, outside(scan.obstacles(), others), now, hold=hold, agents=others)
            commands[rid] = out.command
            service_time += time.perf_counter() - t0
            if nav.done and tasked and nav is navs.get(rid):
                ended = RunState(out.status.state)
                if ended is RunState.SUCCEEDED and tasks[rid]:
                    navs[rid] = _navigator(grid, tasks[rid].pop(0), opts, lanes,
                                           (s.x, s.y))  # the next target
                    continue
                result.state, result.reason = ended, out.status.reason
                result.travel_time = now
        periods += 1
        over_budget += service_time > dt
        for rid, sim in sims.items():
            command = commands[rid]
            peers = [as_obstacle(agents[oid]) for oid in sims if oid != rid] if aware else []
            step = sim.step(command if command is not None else Twist(), dt, peers)
            result = results[rid]
            if step.collision is not None and result.collision is None:
                result.collision = step.collision.what
                if result.state is RunState.FOLLOWING:
                    result.state, result.reason = RunState.FAILED, "COLLISION"
                    result.travel_time = now
        now += dt
    for rid, nav in navs.items():
        results[rid].replans = nav.counts.replans
        if results[rid].state is RunState.FOLLOWING:
            results[rid].state, results[rid].reason = RunState.FAILED, "MAX_TIME"
            results[rid].travel_time = now
    return FleetOutcome(results, min_sep, now, time.perf_counter() - wall0,
                        {rid: np.array(t) for rid, t in tracks.items()}, periods, over_budget,
                        coordination, timings, breaks)


PASS_THROUGH = 0.75
"""[m] a robot driving through a via point (``Decision.step_aside`` of kind ``ROUNDABOUT``) goes
on with its task this close to it, before its errand's navigator would brake for it."""


@dataclass
class _Errand:
    """A robot off to a ``spot`` out of another's way: its navigator; done with its task (or
    without one), then back ``home`` (``back``: on the way); on its task (``resume``), then on
    with its task from there; ``through``: the spot is a via point (a roundabout's), passed
    within ``PASS_THROUGH`` rather than stopped at."""

    navigator: FusionNavigator
    spot: tuple[float, float]
    home: tuple[float, float]
    back: bool = False
    resume: bool = False
    through: bool = False

    def passed(self, state: RobotState) -> bool:
        """Whether the errand is over at ``state``: its navigator is done, or it is ``through``
        and within ``PASS_THROUGH`` of its spot."""
        return self.navigator.done or (self.through and math.hypot(
            state.x - self.spot[0], state.y - self.spot[1]) <= PASS_THROUGH)


def _navigator(grid: GridMap, goal: tuple[float, float], opts: RunOptions,
               lanes: Lanes | None = None, start: tuple[float, float] | None = None
               ) -> FusionNavigator:
    """A navigation to ``goal``; with ``lanes``, on the map with the one-way lanes' wrong-way
    ends walled off for a robot setting out from ``start`` (:meth:`Lanes.grid_for`), unless
    the path there is more than ``lanes.detour`` longer than the shortest (the planner's)."""
    if lanes is not None and start is not None:
        here = (float(start[0]), float(start[1]))
        walled = lanes.grid_for(here, goal)
        if walled is not grid and math.isfinite(lanes.detour):
            planner = GridPlanner(opts.nav.planner, opts.planner)
            longer = (planner.plan(walled, here, goal).raw_length
                      - planner.plan(grid, here, goal).raw_length)
            walled = walled if longer <= lanes.detour else grid
        grid = walled
    return FusionNavigator(grid, goal, planner_options=opts.planner, dwa_options=opts.dwa,
                           nav_options=opts.nav)


def _driver(rid: str, navs: dict[str, FusionNavigator], errands: dict[str, _Errand],
            results: dict[str, RobotResult]) -> FusionNavigator | None:
    """What drives robot ``rid`` now: its errand's navigator while that runs, else its task's
    while it follows its task, else nothing."""
    errand = errands.get(rid)
    if errand is not None and not errand.navigator.done:
        return errand.navigator
    return navs[rid] if results[rid].state is RunState.FOLLOWING and rid in navs else None


def _run_errands(grid: GridMap, opts: RunOptions,
                 scheduler: TrafficScheduler | TimedTrafficScheduler,
                 asides: dict[str, Decision], states: dict[str, RobotState],
                 errands: dict[str, _Errand], results: dict[str, RobotResult],
                 radius: dict[str, float], navs: dict[str, FusionNavigator],
                 now: float, lanes: Lanes | None = None) -> None:
    """Start a step aside to the spot ``asides[rid].step_aside`` the scheduler sends a robot to,
    and the way back home once the robot stands aside and home is off every route ahead; a robot
    on its task steps aside (or drives through a roundabout's via point) and then plans its way
    on from there (``navs``, no way back; with ``lanes``, a new navigation walled off for where
    it stands now)."""
    for rid, decision in asides.items():
        errand = errands.get(rid)
        if errand is not None and not errand.passed(states[rid]) and not errand.back:
            continue  # already on its way aside
        s = states[rid]
        home = errand.home if errand is not None else (s.x, s.y)
        tasked = results[rid].state is RunState.FOLLOWING
        spot = decision.step_aside
        assert spot is not None
        errands[rid] = _Errand(_navigator(grid, spot, opts), spot, home, resume=tasked,
                               through=decision.kind == ROUNDABOUT)
        results[rid].asides += decision.kind != ROUNDABOUT
    for rid, errand in list(errands.items()):
        if not errand.passed(states[rid]):
            continue
        if errand.back or errand.resume:
            del errands[rid]
            if errand.resume and results[rid].state is RunState.FOLLOWING and rid in navs:
                if lanes is not None:  # walled off for where it set out from: afresh
                    s = states[rid]
                    navs[rid] = _navigator(grid, navs[rid].goal, opts, lanes, (s.x, s.y))
                else:
                    navs[rid].replan(states[rid], now)
        elif isinstance(scheduler, TimedTrafficScheduler) and \
                not scheduler.occupied(*errand.home, radius[rid]):
            errands[rid] = _Errand(_navigator(grid, errand.home, opts), errand.home, errand.home,
                                   back=True)


def _agent(rid: str, s: RobotState, radius: float, nav: FusionNavigator | None) -> Agent:
    ahead = route_of(nav) if nav is not None else NO_ROUTE
    return Agent(rid, s.x, s.y, s.theta, s.v, radius, *ahead)


def _min_separation(states: dict[str, RobotState], radius: dict[str, float]) -> float:
    ids = list(states)
    best = math.inf
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            d = math.hypot(states[a].x - states[b].x, states[a].y - states[b].y)
            best = min(best, d - radius[a] - radius[b])
    return best
