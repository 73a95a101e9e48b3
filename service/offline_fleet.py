"""Several robots in one process and in simulated time: each one's navigator, simulated robot and
range sensor, stepped in lockstep, seeing each other as the service's fleet awareness makes them
(:mod:`service.core.traffic`). Used by ``python -m bench fleet-traffic`` and the tests.

One control period: every robot scans among the true obstacles and the other robots, the traffic
scheduler decides who yields, every navigator steps (the other robots added to what it senses,
as moving circles), then every robot executes its command for ``dt`` with the others moving at
their velocities (touching one is a collision). Robots without a goal stand still (obstacles).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from service.core import GridMap, RobotState, Twist
from service.core.nav.navigator import FusionNavigator
from service.core.traffic import (
    NO_ROUTE,
    Agent,
    TrafficOptions,
    TrafficScheduler,
    as_obstacle,
    must_hold,
    outside,
    route_of,
)
from service.sim import DiffDriveSim, RangeSensor

from .offline import RunOptions, sim_options_for


@dataclass(frozen=True)
class FleetRobot:
    """One robot: ``start`` (x, y [m], theta [rad]) and ``goal`` [m] (``None``: it stands)."""

    robot_id: str
    start: tuple[float, float, float]
    goal: tuple[float, float] | None = None


@dataclass
class RobotResult:
    """How one robot's run ended: ``state`` (``succeeded``, ``failed``, ``standing``), reason,
    ``travel_time`` [s] until it ended, ``yield_time`` [s] spent yielding, ``longest_wait`` [s]:
    the longest it stood still (below the traffic rule's ``still_speed``, not turning) before it
    ended, ``collision`` (``what`` it touched, if anything)."""

    robot_id: str
    state: str = "following"
    reason: str | None = None
    travel_time: float = 0.0
    yield_time: float = 0.0
    longest_wait: float = 0.0
    replans: int = 0
    collision: str | None = None


@dataclass
class FleetOutcome:
    """The run: per robot results, the smallest distance between two footprints [m] (negative
    when they overlapped), the number of deadlocks broken, simulated ``time`` [s],
    ``trajectories`` (robot id -> ``(N, 3)`` of ``t, x, y``), the control ``periods`` and how
    many of them were ``over_budget``: the service's share of the period (the traffic rule and
    every navigator's step, not the simulated robots and sensors) took longer than ``dt`` of
    wall time, which a replica driving these robots in real time would miss."""

    robots: dict[str, RobotResult]
    min_separation: float
    deadlocks: int
    time: float
    wall_time: float
    trajectories: dict[str, np.ndarray] = field(default_factory=dict)
    periods: int = 0
    over_budget: int = 0

    @property
    def arrived(self) -> int:
        return sum(r.state == "succeeded" for r in self.robots.values())

    @property
    def contacts(self) -> int:
        return sum(r.collision == "robot" for r in self.robots.values())


def run_fleet(grid: GridMap, robots: Sequence[FleetRobot], *,
              options: RunOptions | None = None, traffic: TrafficOptions | None = None,
              aware: bool = True, max_time: float = 300.0) -> FleetOutcome:
    """Drive ``robots`` on ``grid`` until every navigating one has ended or ``max_time`` [s];
    ``aware=False`` runs them blind to each other (no sensing, no traffic rule: the solo
    baseline when each robot is run alone)."""
    opts = options or RunOptions()
    wall0 = time.perf_counter()
    sims = {r.robot_id: DiffDriveSim(grid, r.start, (), opts.sim or sim_options_for(
        opts.dwa, opts.nav, seed=opts.seed + i)) for i, r in enumerate(robots)}
    sensors = {r.robot_id: RangeSensor(replace(opts.sensor, seed=opts.seed + 100 + i))
               for i, r in enumerate(robots)}
    navs = {r.robot_id: FusionNavigator(grid, r.goal, planner_options=opts.planner,
                                        dwa_options=opts.dwa, nav_options=opts.nav)
            for r in robots if r.goal is not None}
    results = {r.robot_id: RobotResult(r.robot_id, "following" if r.goal else "standing")
               for r in robots}
    scheduler = TrafficScheduler(grid.clearance_at, traffic or TrafficOptions())
    still_since: dict[str, float] = {}
    dt = opts.dwa.dt
    radius = {rid: sim.options.radius for rid, sim in sims.items()}
    tracks: dict[str, list[tuple[float, float, float]]] = {rid: [] for rid in sims}
    min_sep = math.inf
    deadlocks = periods = over_budget = 0
    now = 0.0
    while now < max_time and any(r.state == "following" for r in results.values()):
        states = {rid: sim.state for rid, sim in sims.items()}
        for rid, s in states.items():
            tracks[rid].append((now, s.x, s.y))
        min_sep = min(min_sep, _min_separation(states, radius))
        t0 = time.perf_counter()
        agents = {rid: _agent(rid, states[rid], radius[rid], navs.get(rid), results[rid])
                  for rid in sims}
        decisions = scheduler.update(list(agents.values()), now) if aware else {}
        service_time = time.perf_counter() - t0
        commands: dict[str, Twist | None] = {}
        for rid in sims:
            nav = navs.get(rid)
            result = results[rid]
            others = [as_obstacle(a) for oid, a in agents.items() if oid != rid] if aware else []
            if nav is None or result.state != "following":
                commands[rid] = None
                continue
            s = states[rid]
            if abs(s.v) > scheduler.options.still_speed or abs(s.omega) > 0.1:
                still_since.pop(rid, None)
            result.longest_wait = max(result.longest_wait, now - still_since.setdefault(rid, now))
            scan = sensors[rid].scan(grid, (s.x, s.y, s.theta), others)
            t0 = time.perf_counter()
            decision = decisions.get(rid)
            hold = None
            if decision is not None and decision.replan_around:
                deadlocks += 1
                nav.replan_around(s, now, "deadlock with " + ", ".join(decision.replan_around),
                                  [as_obstacle(agents[a]) for a in decision.replan_around])
            elif decision is not None and decision.yielding and must_hold(
                    s.v, nav.dwa_options.max_decel, dt, decision.hold_at):
                hold = f"yielding to {decision.yield_to} ({decision.kind})"
                result.yield_time += dt
            out = nav.step(s, outside(scan.obstacles(), others), now, hold=hold, agents=others)
            commands[rid] = out.command
            service_time += time.perf_counter() - t0
            if nav.done:
                result.state, result.reason = str(out.status.state), out.status.reason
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
                if result.state == "following":
                    result.state, result.reason, result.travel_time = "failed", "COLLISION", now
        now += dt
    for rid, nav in navs.items():
        results[rid].replans = nav.replans
        if results[rid].state == "following":
            results[rid].state, results[rid].reason = "failed", "MAX_TIME"
            results[rid].travel_time = now
    return FleetOutcome(results, min_sep, deadlocks, now, time.perf_counter() - wall0,
                        {rid: np.array(t) for rid, t in tracks.items()}, periods, over_budget)


def _agent(rid: str, s: RobotState, radius: float, nav: FusionNavigator | None,
           result: RobotResult) -> Agent:
    ahead = route_of(nav) if nav is not None and result.state == "following" else NO_ROUTE
    return Agent(rid, s.x, s.y, s.theta, s.v, radius, *ahead)


def _min_separation(states: dict[str, RobotState], radius: dict[str, float]) -> float:
    ids = list(states)
    best = math.inf
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            d = math.hypot(states[a].x - states[b].x, states[a].y - states[b].y)
            best = min(best, d - radius[a] - radius[b])
    return best
