"""The whole robot in one process: global planner + fusion navigator + simulated robot and
range sensor, in simulated time (no transport, no sleeping). Used by ``fusionnav simulate``, the
paper bench and the tests.

One control period: the sensor scans from the true pose among the true obstacles, the navigator
steps on the robot's state and the returns, and the robot executes the command for ``dwa.dt``.
During a sensor dropout (:class:`~service.sim.Dropout`, simulated time) the sensor reports nothing
and the navigator gets the last report with its time, as a session does from a silent robot.
How the navigator perceives the robot is a :class:`Perception` (default: the true state and the
scan's returns, as on the native link; :class:`service.sim.ros2.Ros2Perception`: through the ROS 2
messages and frames a bridged robot sends).
The run ends when the navigator succeeds or fails, on a collision, or after ``max_time``
simulated seconds.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from service.core import (
    GridMap,
    InvalidOptions,
    Obstacle,
    PlannerOptions,
    PlanningError,
    PlanResult,
    RobotState,
    plan,
)
from service.core.dwa import DWAOptions
from service.core.dwa.window import reachable
from service.core.nav.interventions import Interventions
from service.core.nav.maps import refined
from service.core.nav.navigator import FusionNavigator
from service.core.nav.options import NavigatorOptions, reverse_limit
from service.core.nav.planning import Delayed
from service.core.nav.state import NavEvent
from service.core.scenes import (
    SCENE_ROBOT_RADIUS,
    SCENE_SAFETY_MARGIN,
    Scene,
    make_scene,
    place_unknown_obstacles,
)
from service.sim import (
    Collision,
    DiffDriveSim,
    Dropout,
    Mover,
    RangeSensor,
    Scan,
    SensorOptions,
    SimOptions,
    silent,
)

# The paper's key-point rule: line of sight on the inflated 1 m grid. With the exact safe
# distance, shortcuts keep to the middle of 1 m corridors, where the seeded unknown obstacles
# then block them and the navigator fails in 2 of the 18 paper runs (scene 1).
PAPER_PLANNER = PlannerOptions(robot_radius=SCENE_ROBOT_RADIUS,
                               safety_margin=SCENE_SAFETY_MARGIN, exact_safe_distance=False)
"""The paper experiments' planner: the scenes' robot radius and margin."""
PAPER_DWA = DWAOptions(robot_radius=SCENE_ROBOT_RADIUS, switching_radius=0.25)
"""The paper experiments' controller: DWA defaults (the paper's speed limits), the scenes' robot
radius, and a switching radius of a quarter cell, so that the robot gets near a turning key point
before heading for the next one through a 1 m corridor."""


class Perception(Protocol):
    """How the navigator perceives the simulated robot."""

    def sensor_pose(self, state: RobotState) -> tuple[float, float, float]:
        """Where the range sensor is (x, y [m], heading [rad]) with the robot at ``state``."""
        ...

    def perceive(self, state: RobotState, scan: Scan | None,
                 t: float) -> tuple[RobotState, list[Obstacle] | None]:
        """The state the navigator steps on and the new obstacle report (``None``: none) at
        simulated time ``t`` [s], from the true ``state`` and the ``scan`` (``None`` during a
        dropout)."""
        ...


class DirectPerception:
    """The native link: the true state, the scan's returns as they are, the sensor at the
    robot's centre."""

    def sensor_pose(self, state: RobotState) -> tuple[float, float, float]:
        return state.x, state.y, state.theta

    def perceive(self, state: RobotState, scan: Scan | None,
                 t: float) -> tuple[RobotState, list[Obstacle] | None]:
        return state, None if scan is None else scan.obstacles()


@dataclass(frozen=True)
class RunOptions:
    """Everything a simulated run needs besides the map, endpoints and obstacles.

    Defaults: the paper configuration (:data:`PAPER_PLANNER`, :data:`PAPER_DWA`, navigator and
    sensor defaults). sim: the robot; ``None`` derives it from ``dwa`` (same radius and
    acceleration limits, reverse speed = the navigator's back-off speed), see
    :func:`sim_options_for`. max_time: simulated time limit [s]. seed: seeds the robot's and the
    sensor's noise. sensor_dropouts: windows of simulated time without obstacle reports.
    perception: makes each run's :class:`Perception` (default :class:`DirectPerception`).
    plan_delay: how long each re-plan takes [simulated s]: 0 (default) accepts it at the step
    that asks for it; more drives on (or brakes) meanwhile, as the service does while its
    planning pool works (:mod:`service.core.nav.planning`).
    """

    planner: PlannerOptions = PAPER_PLANNER
    dwa: DWAOptions = PAPER_DWA
    nav: NavigatorOptions = NavigatorOptions()
    sensor: SensorOptions = SensorOptions()
    sim: SimOptions | None = None
    max_time: float = 600.0
    seed: int = 0
    sensor_dropouts: tuple[Dropout, ...] = ()
    perception: Callable[[], Perception] = DirectPerception
    plan_delay: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_time) and self.max_time > 0):
            raise InvalidOptions(f"max_time must be > 0 s, got {self.max_time!r}",
                                 field="max_time", value=self.max_time)
        if not (math.isfinite(self.plan_delay) and self.plan_delay >= 0):
            raise InvalidOptions(f"plan_delay must be >= 0 s, got {self.plan_delay!r}",
                                 field="plan_delay", value=self.plan_delay)

    def with_robot_radius(self, radius: float) -> RunOptions:
        """The same options for a robot of ``radius`` [m] (planner, controller and sim)."""
        sim = None if self.sim is None else replace(self.sim, radius=radius)
        return replace(self, planner=replace(self.planner, robot_radius=radius),
                       dwa=replace(self.dwa, robot_radius=radius), sim=sim)


def sim_options_for(dwa: DWAOptions, nav: NavigatorOptions, **overrides: Any) -> SimOptions:
    """A simulated robot matching the controller's limits (``overrides`` are SimOptions fields)."""
    base: dict[str, Any] = dict(radius=dwa.robot_radius, max_speed=dwa.max_speed,
                max_reverse_speed=reverse_limit(dwa, nav),
                max_yaw_rate=dwa.max_yaw_rate, max_accel=dwa.max_accel, max_decel=dwa.max_decel,
                max_yaw_accel=dwa.max_yaw_accel, max_yaw_decel=dwa.max_yaw_decel)
    base.update(overrides)
    return SimOptions(**base)


@dataclass(frozen=True)
class Outcome:
    """Result of :func:`run_simulation`.

    success: the navigator succeeded without collision. state: ``"succeeded"``/``"failed"``;
    reason: failure code (the navigator's, ``"COLLISION"``, ``"MAX_TIME"``, or
    ``"START_OCCUPIED"`` when the footprint overlaps an obstacle at the start); message.
    travel_time: simulated time until the end [s]; travelled_length [m] (odometer);
    min_clearance: smallest gap [m] between the footprint and any true obstacle (map cell
    squares, map boundary, obstacle circles) over the run, capped at the sim's clearance reach.
    replans, recoveries, collisions (0 or 1: the robot stops at a collision) and the collision.
    interventions: the safety layers' counts (collision guard, rotation shim, recoveries, time
    held on a stale obstacle stream).
    trajectory ``(N + 1, 6)``: ``t, x, y, theta, v, omega`` at each control period (the last row
    after the last command); commands ``(N, 2)``: ``v, omega`` sent at the first N rows.
    plan: the first global plan; final_plan: the one followed at the end; events.
    planning_time: wall time of the first global plan [s]; wall_time: of the whole run [s].
    """

    success: bool
    state: str
    reason: str | None
    message: str | None
    travel_time: float
    travelled_length: float
    min_clearance: float
    replans: int
    recoveries: int
    collisions: int
    collision: Collision | None
    trajectory: np.ndarray
    commands: np.ndarray
    plan: PlanResult | None
    final_plan: PlanResult | None
    events: list[NavEvent] = field(default_factory=list)
    obstacles: list[Obstacle] = field(default_factory=list)
    interventions: Interventions = Interventions()
    planning_time: float = 0.0
    wall_time: float = 0.0


def command_violations(outcome: Outcome, options: RunOptions | None = None,
                       tol: float = 1e-9) -> list[str]:
    """Every command of ``outcome`` outside the robot's limits (``v`` in ``[-reverse,
    max_speed]``, ``|omega| <= max_yaw_rate``) or outside the dynamic window of the previous
    command (the first: of the start velocities) under the acceleration limits; empty when all
    are inside."""
    o = (options or RunOptions()).dwa
    reverse = reverse_limit(o, (options or RunOptions()).nav)
    bad = []
    prev_v, prev_w = outcome.trajectory[0, 4], outcome.trajectory[0, 5]
    for k, (v, w) in enumerate(outcome.commands):
        v_lo, v_hi = reachable(prev_v, o.max_accel, o.max_decel, o.dt)
        w_lo, w_hi = reachable(prev_w, o.max_yaw_accel, o.max_yaw_decel, o.dt)
        if not -reverse - tol <= v <= o.max_speed + tol or abs(w) > o.max_yaw_rate + tol:
            bad.append(f"command {k} ({v:.4f}, {w:.4f}) outside the limits")
        if not (v_lo - tol <= v <= v_hi + tol and w_lo - tol <= w <= w_hi + tol):
            bad.append(f"command {k} ({v:.4f}, {w:.4f}) outside the window "
                       f"[{v_lo:.4f}, {v_hi:.4f}] x [{w_lo:.4f}, {w_hi:.4f}]")
        prev_v, prev_w = v, w
    return bad


def run_simulation(grid: GridMap, start: tuple[float, float, float], goal: tuple[float, float],
                   obstacles: Sequence[Obstacle] = (), *, goal_yaw: float | None = None,
                   options: RunOptions | None = None, movers: Sequence[Mover] = (),
                   observe: Callable[[FusionNavigator, DiffDriveSim], None] | None = None
                   ) -> Outcome:
    """Drive the simulated robot from ``start`` (x, y [m], theta [rad]) to ``goal`` among the
    obstacles of ``grid`` (known), ``obstacles`` (unknown to the planner, sensed only) and the
    ``movers`` (sensed only; they do not avoid the robot, a contact is a collision whether the
    robot moves or stands). ``observe`` is called after every navigator step (e.g. a bench
    comparing the navigator's tracks with the sim's truth)."""
    opts = options or RunOptions()
    wall0 = time.perf_counter()
    sim_opts = opts.sim or sim_options_for(opts.dwa, opts.nav, seed=opts.seed)
    sim = DiffDriveSim(grid, start, obstacles, sim_opts, movers)
    sensor = RangeSensor(replace(opts.sensor, seed=opts.seed + 1))
    perception = opts.perception()
    plans = Delayed(lambda: sim.time, opts.plan_delay) if opts.plan_delay > 0 else None
    nav = FusionNavigator(grid, goal, goal_yaw=goal_yaw, planner_options=opts.planner,
                          dwa_options=opts.dwa, nav_options=opts.nav, plans=plans)
    dt = opts.dwa.dt
    rows: list[tuple[float, ...]] = []
    commands: list[tuple[float, float]] = []
    events: list[NavEvent] = []
    min_clearance = sim.clearance
    report: list[Obstacle] = []
    report_at: float | None = None
    first_plan: PlanResult | None = None
    reason: str | None
    message: str | None
    final_state, reason, message = "failed", "MAX_TIME", f"no arrival within {opts.max_time} s"
    steps = int(math.ceil(opts.max_time / dt - 1e-9))
    for _ in range(steps):
        s = sim.state
        rows.append((s.stamp, s.x, s.y, s.theta, s.v, s.omega))
        if sim.collision is not None:
            break
        scan = (None if silent(opts.sensor_dropouts, sim.time) else
                sensor.scan(grid, perception.sensor_pose(s), sim.obstacles_now()))
        seen, sensed = perception.perceive(s, scan, sim.time)
        if sensed is not None:
            report, report_at = sensed, sim.time
        out = nav.step(seen, report, sim.time, report_at)
        if observe is not None:
            observe(nav, sim)
        if first_plan is None:
            first_plan = out.plan
        events.extend(out.status.events)
        commands.append((out.command.linear_x, out.command.angular_z))
        step = sim.step(out.command, dt)
        min_clearance = min(min_clearance, step.clearance)
        if nav.done:
            final_state = out.status.state
            reason, message = out.status.reason, out.status.message
            break
    s = sim.state
    if len(rows) == len(commands):
        rows.append((s.stamp, s.x, s.y, s.theta, s.v, s.omega))
    start_overlap = sim.collision is not None and not commands
    if start_overlap:
        c = sim.collision
        assert c is not None
        final_state, reason = "failed", "START_OCCUPIED"
        message = (f"the footprint at the start overlaps the {c.what} at ({c.point[0]:.3f}, "
                   f"{c.point[1]:.3f})")
    elif sim.collision is not None:
        c = sim.collision
        final_state, reason = "failed", "COLLISION"
        message = (f"collision with the {c.what} at ({c.point[0]:.3f}, {c.point[1]:.3f}), "
                   f"t={c.t:.2f} s")
    return Outcome(
        success=final_state == "succeeded", state=final_state, reason=reason, message=message,
        travel_time=s.stamp, travelled_length=sim.odometer, min_clearance=float(min_clearance),
        replans=nav.counts.replans, recoveries=nav.counts.recoveries,
        collisions=int(sim.collision is not None and not start_overlap),
        collision=None if start_overlap else sim.collision,
        trajectory=np.array(rows, dtype=float).reshape(-1, 6),
        commands=np.array(commands, dtype=float).reshape(-1, 2), plan=first_plan,
        final_plan=nav.plan, events=events, obstacles=list(obstacles),
        interventions=nav.status.interventions,
        planning_time=0.0 if first_plan is None else first_plan.planning_time,
        wall_time=time.perf_counter() - wall0)


def known_optimum(grid: GridMap, start: tuple[float, float], goal: tuple[float, float],
                  obstacles: Sequence[Obstacle], *, robot_radius: float = SCENE_ROBOT_RADIUS,
                  clearance: float = PAPER_DWA.safety_margin, cell: float = 0.25) -> float:
    """Length [m] of the shortest safe path had the ``obstacles`` been on the map: exact classic
    A* on ``grid`` re-rendered into cells of at most ``cell`` [m] with the obstacles' discs,
    shortened by key points and Floyd, keeping ``robot_radius + clearance`` [m] (the
    controller's footprint and margin) exactly; ``inf`` when the goal is unreachable then."""
    way = _known_way(refined(grid, cell), start, goal, obstacles, robot_radius, clearance)
    return math.inf if way is None else _polyline_length(way)


def sensing_oracle(grid: GridMap, start: tuple[float, float], goal: tuple[float, float],
                   obstacles: Sequence[Obstacle], *, sense_range: float = SensorOptions().max_range,
                   robot_radius: float = SCENE_ROBOT_RADIUS,
                   clearance: float = PAPER_DWA.safety_margin, cell: float = 0.25,
                   step: float = 0.05) -> float:
    """Length [m] an ideal robot travels that knows the map and sees the ``obstacles`` as a
    ``sense_range`` [m] sensor would: it follows the shortest safe way (that of
    :func:`known_optimum`) around the obstacles seen so far, and the moment an unseen disc's
    surface comes within ``sense_range`` in line of sight over the known map (checked every
    ``step`` [m]) it re-plans from where it stands. The reference for what a navigator with that
    sensor could do at best; ``inf`` when the goal is unreachable."""
    known = refined(grid, cell)
    walls = grid.blocked(0.0)
    unseen = list(obstacles)
    seen: list[Obstacle] = []
    here = np.asarray(start, dtype=float)
    travelled = 0.0

    def sees(p: np.ndarray) -> list[Obstacle]:
        return [o for o in unseen if math.hypot(o.x - p[0], o.y - p[1]) - o.radius <= sense_range
                and _in_sight(grid, walls, p, np.array([o.x, o.y]), o.radius)]

    while True:
        new = sees(here)
        seen += new
        unseen = [o for o in unseen if o not in new]
        way = _known_way(known, (float(here[0]), float(here[1])), goal, seen, robot_radius,
                         clearance)
        if way is None:
            return math.inf
        stop = None
        for a, b in zip(way[:-1], way[1:], strict=True):
            n = max(1, int(math.ceil(np.hypot(*(b - a)) / step)))
            for t in np.arange(1, n + 1) / n:
                p = a + t * (b - a)
                if sees(p):
                    stop = p
                    break
            travelled += float(np.hypot(*((stop if stop is not None else b) - a)))
            if stop is not None:
                break
        if stop is None:
            return travelled
        here = stop


def _known_way(known: GridMap, start: tuple[float, float], goal: tuple[float, float],
               obstacles: Sequence[Obstacle], robot_radius: float,
               clearance: float) -> np.ndarray | None:
    """The smoothed exact A* polyline [m] on ``known`` with the obstacles' discs, keeping
    ``robot_radius + clearance`` [m] from everything; ``None`` when there is none."""
    discs = np.array([(o.x, o.y, o.radius) for o in obstacles]).reshape(-1, 3)
    grid = known.with_discs(discs) if len(discs) else known
    try:
        result = plan(grid, start, goal, planner="astar", robot_radius=robot_radius,
                      safety_margin=clearance)
    except PlanningError:
        return None
    return np.asarray(result.smoothed, dtype=float)


def _polyline_length(points: np.ndarray) -> float:
    return float(np.hypot(*np.diff(points, axis=0).T).sum())


def _in_sight(grid: GridMap, walls: np.ndarray, p: np.ndarray, centre: np.ndarray,
              radius: float) -> bool:
    """Whether the nearest point of the disc (``centre``, ``radius``) is visible from ``p``
    over the known ``walls`` (sampled every quarter cell)."""
    d = float(np.hypot(*(centre - p)))
    target = centre - (centre - p) * (radius / d) if d > radius else p
    n = max(2, int(math.ceil(np.hypot(*(target - p)) / (0.25 * grid.resolution))))
    pts = p + np.linspace(0.0, 1.0, n)[:, None] * (target - p)
    cells = np.floor((pts - np.array(grid.origin[:2])) / grid.resolution).astype(int)
    h, w = walls.shape
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < w) & (cells[:, 1] >= 0) & (cells[:, 1] < h)
    return bool(inside.all() and not walls[cells[:, 1], cells[:, 0]].any())


@dataclass(frozen=True)
class PaperRun:
    """One paper configuration: the ``scene``, the unknown ``obstacles`` placed on its improved
    A* path (from ``obstacle_seed``) and the run's ``outcome``."""

    scene: Scene
    obstacles: list[Obstacle]
    obstacle_seed: int
    outcome: Outcome


def paper_run(scene_number: int, n_obstacles: int, seed: int = 0, *,
              nav: NavigatorOptions | None = None, options: RunOptions | None = None) -> PaperRun:
    """Run paper scene ``scene_number`` with ``n_obstacles`` unknown obstacles placed from the
    seed ``100 seed + 10 scene + n`` on the improved A* path, with the paper configuration
    (``nav`` replaces the navigator options, e.g. for the classic A* baseline)."""
    opts = options or RunOptions()
    if nav is not None:
        opts = replace(opts, nav=nav)
    scene = make_scene(scene_number, robot_radius=opts.planner.robot_radius,
                       safety_margin=opts.planner.safety_margin)
    path = plan(scene.grid, scene.start[:2], scene.goal, planner="improved_astar",
                **asdict(opts.planner)).smoothed
    obstacle_seed = 100 * seed + 10 * scene_number + n_obstacles
    obstacles = place_unknown_obstacles(scene.grid, path, n_obstacles, seed=obstacle_seed,
                                        robot_radius=opts.planner.robot_radius,
                                        safety_margin=opts.planner.safety_margin)
    outcome = run_simulation(scene.grid, scene.start, scene.goal, obstacles, options=opts)
    return PaperRun(scene, obstacles, obstacle_seed, outcome)
