"""The fusion navigator (paper section 4): the improved A* global path followed by DWA.

A steppable state machine with no loop and no clock of its own: call :meth:`FusionNavigator.step`
once per control period with the robot's state, what its sensor sees (and when) and the time.
Its parts have their own modules: following (:mod:`.follow`: route, rotation shim, blocked
checks), recovering (:mod:`.recovery`), guarding (:mod:`.guard`), the sensed-obstacle memory
(:mod:`.memory`), the stale-sensing rule (:mod:`.sensing`) and the intervention counts
(:mod:`.interventions`).

Readings of the paper and of the issues chosen here:

* Global path. The first step plans from the robot's position with ``nav_options.planner``
  (improved A* by default). DWA follows ``nav_options.waypoints`` of the plan: ``"smoothed"``
  (the Floyd-shortened key points, the paper's final global path; default), ``"key_points"`` or
  ``"path"`` (every cell: the paper's baseline of A* + DWA without key points). The first
  waypoint is replaced by the robot's exact position and the last by the exact goal. The
  controller switches key points itself (:class:`~service.core.dwa.DWAController`).
* Control grid. The controller sees the planning grid re-rendered into cells of at most
  ``control_cell`` (the same obstacle squares, :mod:`.maps`), like a local costmap finer than the
  global one: remembered returns then block small cells instead of whole planning cells.
* Goal. Reached when the robot is within ``xy_goal_tolerance`` of it: the navigator brakes inside
  the dynamic window (and, with ``goal_yaw`` and a ``yaw_goal_tolerance``, rotates in place to the
  goal yaw); ``succeeded`` once the command is zero.
* Blocked (:mod:`.follow`): then a recovery, a sequence of behaviours (:mod:`.recovery`). When
  the robot's cell is blocked in the re-planning map, the plan starts from the nearest free cell
  within ``start_search_radius``. After ``max_recoveries`` the navigator checks whether the goal
  is still reachable around what it has seen: ``NO_VALID_PATH`` when not, else
  ``TOO_MANY_RECOVERIES``.
* Failure, with a reason code instead of spinning forever: the planner's error code
  (``NO_VALID_PATH``, ``START_OCCUPIED``, ``GOAL_OCCUPIED``, ``TIMEOUT``...),
  ``TOO_MANY_RECOVERIES``, ``TOO_MANY_REPLANS``, ``SENSOR_LOST`` or ``INVALID_STATE``.
* Every command the navigator makes itself (braking, backing up, rotating) is clipped into the
  dynamic window of the current velocities under the controller's acceleration limits
  (:mod:`.motion`); the controller's command passes the rotation shim and the collision guard.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..dwa import DWAController, DWAOptions
from ..dwa.costmap import StaticClearance
from ..errors import PlanningError, StartOccupied
from ..grid import GridMap
from ..interfaces import Controller
from ..options import PlannerOptions
from ..planners import GridPlanner
from ..result import PlanResult
from ..types import Obstacle, RobotState, Twist
from .codes import EventKind, NavReason, NavState
from .follow import ProgressMonitor, RotationShim, Route
from .guard import stops_clear
from .interventions import EventThrottle, Interventions
from .maps import ControlMaps, refined, replan_grid
from .memory import ObstacleMemory
from .motion import brake, ramp, turn_rate, wrap
from .movers import MoverWatch, aside, drives_clear, escape, stop_hit, yield_speed
from .options import NavigatorOptions, reverse_limit
from .planning import Inline, JobKind, Pending, PlanJob, PlanPool
from .recovery import Recovery, sequence, takes_shortcut
from .sensing import NO_SENSOR_WARNING, Freshness, Sensing, SensorWatch
from .state import Counts, Course, Holds, Mode, NavEvent, Phase, Recovering

NAV_STATES = tuple(NavState)
_REPORTED = {mode: NavState.FOLLOWING if mode is Mode.ARRIVING else NavState(mode)
             for mode in Mode}
"""The state a mode is reported as (a lookup: the status is read several times per step)."""
SENSED_NOW = float("nan")
EVADE_RELEASE = 0.1  # [m] more room to the movers' sweep than needed to start an escape
"""``sensed_at`` of a report sensed at the step's own time (the default of :meth:`step`)."""


@dataclass(frozen=True)
class NavStatus:
    """``state``; ``reason``: failure code when failed, blocked code while recovering,
    ``SENSOR_STALE`` while paused, else ``None``; ``field``: the input at fault of a failure
    (``"goal"`` for ``GOAL_OCCUPIED``...), if any; ``current_key_point``: index of DWA's local
    goal in the waypoints; ``distance_remaining`` [m] along them; ``events`` of this step;
    ``sensing``: the obstacle stream's freshness; ``warning``: a standing caveat (no sensor);
    ``interventions`` so far."""

    state: NavState
    reason: NavReason | None
    current_key_point: int
    distance_remaining: float
    events: list[NavEvent] = field(default_factory=list)
    message: str | None = None
    field: str | None = None
    sensing: Freshness = Freshness.FRESH
    warning: str | None = None
    interventions: Interventions = Interventions()


@dataclass(frozen=True)
class NavStep:
    """One step's ``command``, ``status`` and the current global ``plan``."""

    command: Twist
    status: NavStatus
    plan: PlanResult | None


class FusionNavigator:
    """Drives a robot from where its first :meth:`step` finds it to ``goal_xy`` on ``grid``.

    ``controller`` replaces the :class:`DWAController` (any
    :class:`~service.core.interfaces.Controller`). ``maps``: a cache of control grids shared with
    other navigators (default: this navigator builds its own). ``plans``: where re-plans run
    (:mod:`.planning`; default :class:`~.planning.Inline`, at once inside the step).
    """

    def __init__(self, grid: GridMap, goal_xy: tuple[float, float], *,
                 goal_yaw: float | None = None,
                 planner_options: PlannerOptions | None = None,
                 dwa_options: DWAOptions | None = None,
                 nav_options: NavigatorOptions | None = None,
                 controller: Controller | None = None,
                 maps: ControlMaps | None = None, plans: PlanPool | None = None) -> None:
        self.grid = grid
        self.goal = (float(goal_xy[0]), float(goal_xy[1]))
        self.goal_yaw = None if goal_yaw is None else float(goal_yaw)
        self.planner_options = planner_options or PlannerOptions()
        self.dwa_options = dwa_options or DWAOptions()
        self.options = o = nav_options or NavigatorOptions()
        self.planner = GridPlanner(o.planner, self.planner_options)
        self.plans: PlanPool = plans or Inline()
        self._static: StaticClearance | None = None  # the DWA's base control grid lookup
        if controller is None:
            self.control_grid, static = (maps or ControlMaps(1)).get(
                grid, o.control_cell, self.dwa_options.lookup_resolution)
            controller = DWAController(self.control_grid, self.dwa_options, static=static)
            self._static = static
        else:
            self.control_grid = refined(grid, o.control_cell)
        self.controller = controller
        self._replan_base = replan_grid(grid, o.replan_cell)
        self.memory = ObstacleMemory(grid, self.control_grid, o.obstacle_memory,
                                     o.obstacle_inflation, o.replan_hold)
        self.shim = RotationShim(o.rotate_threshold, o.align_tolerance,
                                 self.dwa_options.switching_radius)
        self.progress = ProgressMonitor(o.progress_distance, o.progress_timeout,
                                        o.oscillation_timeout, o.blocked_timeout)
        self.sensor = SensorWatch(Sensing(o.sensing), o.sensor_timeout, o.sensor_lost_timeout)
        self.movers = MoverWatch(margin=o.mover_margin) if o.tracking else None
        self.evasions = 0  # escapes started out of a mover's way
        self._evading: int | None = None  # the track being evaded
        self._aside_side = -1.0  # the side kept to of a mover coming head-on (-1: right)
        self.counts = Counts()
        self._course = Course()
        self._rec = Recovering()
        self._hold = Holds(Freshness.NONE if o.sensing == Sensing.NONE else Freshness.WAITING)
        self._phase = Phase()
        self._pending = Pending()
        self._throttle = EventThrottle(o.event_interval)

    # ------------------------------------------------------------ public
    @property
    def waypoints(self) -> np.ndarray | None:
        """The waypoints ``(N, 2)`` being followed (``None`` before the first plan)."""
        return None if self.route is None else self.route.waypoints

    @property
    def plan(self) -> PlanResult | None:
        """The current global plan (``None`` before the first)."""
        return self._course.plan

    @property
    def route(self) -> Route | None:
        """The route being followed (``None`` before the first plan)."""
        return self._course.route

    @property
    def rotations(self) -> int:
        return self.shim.takeovers

    @property
    def status(self) -> NavStatus:
        reason: NavReason | None
        message: str | None
        if self._hold.paused_at is not None and not self.done:
            state = NavState.PAUSED
            reason, message = NavReason.SENSOR_STALE, self._hold.pause_message
        elif self._hold.yield_at is not None and not self.done:
            state = NavState.PAUSED
            reason, message = NavReason.YIELDING, self._hold.yield_message
        else:
            mode = self._phase.mode
            state = _REPORTED[mode]
            keep = state in (NavState.FAILED, NavState.RECOVERING)
            reason, message = (self._phase.reason, self._phase.message) if keep else (None, None)
        counts = Interventions(self.counts.guard_interventions, self.rotations,
                               self.counts.recoveries, self.sensor.stale_seconds)
        warning = NO_SENSOR_WARNING if self._hold.freshness is Freshness.NONE else None
        course = self._course
        return NavStatus(state, reason, course.index, course.remaining, list(self._phase.events),
                         message, self._phase.field if state is NavState.FAILED else None,
                         self._hold.freshness, warning, counts)

    @property
    def done(self) -> bool:
        return self._phase.mode in (Mode.SUCCEEDED, Mode.FAILED)

    @property
    def replanning(self) -> bool:
        """A re-plan is under way (its result is accepted at a later step)."""
        return self._pending.replan is not None

    def step(self, state: RobotState, obstacles: Sequence[Obstacle], now: float,
             sensed_at: float | None = SENSED_NOW, hold: str | None = None,
             agents: Sequence[Obstacle] = ()) -> NavStep:
        """One control period: the command for ``state`` seeing ``obstacles`` at ``now`` [s].

        ``sensed_at``: when the robot reported ``obstacles`` [s, the clock of ``now``]; ``None``
        when it has reported nothing yet; default: at ``now``. A stale report holds the robot
        (see :mod:`service.core.nav.sensing`). ``hold``: a reason to brake and hold now, e.g.
        ``"yielding to r2 (crossing)"`` from the fleet's traffic rule (``paused``, reason
        ``YIELDING``; the progress timers do not run while held). ``agents``: the other robots
        as moving circles; the controller and the guard avoid them like sensed obstacles, but
        they are not remembered (they move) and they do not need a fresh sensor."""
        self._phase.events = []
        if not all(math.isfinite(v) for v in (state.x, state.y, state.theta, state.v,
                                              state.omega, now)):
            self._fail(now, NavReason.INVALID_STATE,
                       f"robot state or time is not finite: {state}, {now}")
            return self._result(Twist())
        if not self.done:
            self._collect(state, now)
        if self.done:
            return self._result(brake(state, self.dwa_options))
        if sensed_at is not None and math.isnan(sensed_at):
            sensed_at = now
        held = self._check_sensing(state, now, sensed_at)
        usable = self.sensor.usable(now, sensed_at)
        sensed = self._sense(state, obstacles if usable else (), now, sensed_at if usable else None)
        if agents:
            sensed = [*sensed, *agents]
            self.memory.sensed = np.vstack([self.memory.sensed,
                                            [(a.x, a.y, a.radius, 0.0, 0.0) for a in agents]])
        if self._phase.mode is Mode.PLANNING:
            self._start_plan(state, now)
        if held or self.done:
            return self._result(brake(state, self.dwa_options))
        yielding = self._yield(state, now, hold)
        if yielding or self._pending.verdict is not None:  # braking (out of a mover's way)
            command = brake(state, self.dwa_options)
            return self._result(self._evade(state, command, now, driving=False) if yielding
                                else command)
        handler = {Mode.FOLLOWING: self._follow, Mode.ARRIVING: self._arrive,
                   Mode.RECOVERING: self._recover}[self._phase.mode]
        command = handler(state, sensed, now)
        if not self.done:
            command = self._evade(state, command, now)
        self._update_remaining(state)
        return self._result(command)

    # ------------------------------------------------------------ the recovery host
    def rear_clear(self, state: RobotState, sensed: Sequence[Obstacle]) -> bool:
        """Whether the footprint can move ``backoff_speed`` x 1 s (at least 5 cm) backwards."""
        o = self.dwa_options
        reach = max(0.05, self.options.backoff_speed)
        s = np.linspace(0.0, reach, 4)
        px = state.x - s * math.cos(state.theta)
        py = state.y - s * math.sin(state.theta)
        need = o.robot_radius + 0.5 * o.safety_margin
        if np.any(self.memory.control.clearance_at(np.column_stack([px, py])) < need):
            return False
        remembered = [(x, y, r) for x, y, r, *_ in self.memory.cells.values()
                      if math.hypot(x - state.x, y - state.y) > o.robot_radius]
        circles = np.array([*((ob.x, ob.y, ob.radius) for ob in sensed), *remembered],
                           dtype=float).reshape(-1, 3)
        gaps = np.hypot(px[:, None] - circles[:, 0], py[:, None] - circles[:, 1])
        return bool(np.all(gaps.min(axis=0, initial=np.inf) - circles[:, 2] >= need))

    def replan(self, state: RobotState, now: float, ahead: bool = False,
               around: Sequence[Obstacle] = (), shortcut_only: bool = False) -> bool:
        """Ask for a plan from ``state`` around the remembered returns (and, for this plan
        only, the circles ``around``), to follow once it is accepted (:mod:`.planning`: at
        once with the inline pool). When it turns out impossible, the navigation fails, unless
        re-planning ``ahead`` of a blocked path while following (then it drives on).
        ``shortcut_only``: keep the current path unless the new one passes the detour rule
        (:func:`~service.core.nav.recovery.takes_shortcut`). ``False`` when no plan was asked
        for (too many re-plans: failed)."""
        kind = JobKind.AHEAD if ahead else JobKind.RECOVERY
        if not ahead and self._rec.replans >= self.options.max_replans:
            self._fail(now, NavReason.TOO_MANY_REPLANS,
                       f"the way is still blocked after {self._rec.replans} re-plans")
            return False
        pending = self._pending.replan
        if pending is not None:  # one under way: it serves this request too
            if not ahead:
                pending.kind = kind
            pending.shortcut_only = pending.shortcut_only and shortcut_only
            return True
        if not shortcut_only:
            self._rec.last_replan = now
        discs = self.memory.discs(state, now, self.dwa_options.robot_radius, self.goal,
                                  self.planner_options.inflation_radius, around, held=True)
        here = RobotState(state.x, state.y, state.theta, state.v, state.omega, state.stamp)
        self._pending.replan = PlanJob(self.plans.submit(
            lambda: self._replanned(discs, here, maps=not shortcut_only)), kind, now,
            shortcut_only=shortcut_only)
        self._collect(state, now)
        return True

    def _replanned(self, discs: tuple[np.ndarray, np.ndarray], state: RobotState,
                   maps: bool = True) -> tuple[PlanResult, np.ndarray, np.ndarray,
                                               tuple[GridMap, StaticClearance | None] | None]:
        """A re-plan's work (in the plan pool): the plan from ``state`` on the planning grid
        with ``discs`` and the remembered circles; with ``maps``, also what the controller gets
        (:meth:`_control_maps`). A detour rule's re-plan (``maps=False``) is mostly not
        followed (the way it finds is not clearly shorter), so its controller maps are made
        when it is: a copy of the controller's lookup was most of such a job's cost."""
        circles, plan_discs = discs
        result, waypoints = self._replan_path(plan_discs, state)
        return result, waypoints, circles, self._control_maps(circles) if maps else None

    def _control_maps(self, circles: np.ndarray) -> tuple[GridMap, StaticClearance | None]:
        """The controller's maps with the remembered ``circles`` ``(k, 3)``: for the DWA, the
        shared base control grid and its lookup with the circles
        (:meth:`StaticClearance.with_circles`: no distance transform of the whole map per
        re-plan), for another controller the control grid with the circles."""
        control, static = self.memory.control, None
        if self._static is not None:
            o = self.dwa_options
            reach = o.robot_radius + o.safety_margin + o.clearance_cap
            static = self._static.with_circles(circles, reach) if len(circles) else self._static
        elif len(circles):
            control = control.with_discs(circles)
        return control, static

    def _replan_path(self, discs: np.ndarray, state: RobotState
                     ) -> tuple[PlanResult, np.ndarray]:
        """A re-plan's path around ``discs`` ``(k, 3)``: on the finer re-plan grid
        (``replan_cell``) when it is shorter than the one on the planning grid by the detour
        rule's margin (:func:`~service.core.nav.recovery.takes_shortcut`: the gap beside a
        remembered return that the coarse cells closed) or the planning grid has none, else on
        the planning grid (the fine grid's path hugs the inflation limit, a coarse corridor's
        is down its middle, where DWA does not stall at the mouth)."""
        grids = [self.grid] if self._replan_base is self.grid or not len(discs) else \
            [self.grid, self._replan_base]
        plans: list[tuple[PlanResult, np.ndarray]] = []
        error: PlanningError | None = None
        for grid in grids:
            try:
                plans.append(self._plan_from(grid.with_discs(discs) if len(discs) else grid,
                                             state, relocate=True))
            except PlanningError as exc:
                error = exc
        if error is not None and not plans:
            raise error
        if len(plans) == 2 and takes_shortcut(Route(plans[0][1]).remaining(state, 0),
                                              Route(plans[1][1]).remaining(state, 0),
                                              self.options):
            return plans[1]
        return plans[0]

    def _plan_grid(self, discs: np.ndarray) -> GridMap:
        """The planning grid with ``discs`` ``(k, 3)`` as obstacles, re-rendered into cells of
        at most ``replan_cell`` (:class:`NavigatorOptions`) when there are any."""
        return self._replan_base.with_discs(discs) if len(discs) else self.grid

    def _collect(self, state: RobotState, now: float) -> None:
        """Accept the plans that are done (the re-plan's, the verdict's)."""
        job = self._pending.replan
        if job is not None and job.done:
            self._pending.replan = None
            try:
                result, waypoints, circles, maps = job.future.result()
            except PlanningError as exc:
                if job.kind is not JobKind.AHEAD:
                    self._fail(now, NavReason.of_error(exc),
                               f"no way left around the {len(self.memory)} sensed obstacle "
                               f"cells: {exc.message}", exc.field)
            else:
                if not job.shortcut_only or takes_shortcut(
                        self._course.remaining, Route(waypoints).remaining(state, 0),
                        self.options):
                    self._accept(result, waypoints, circles, maps, job, state, now)
        self._collect_verdict(now)

    def _accept(self, result: PlanResult, waypoints: np.ndarray, circles: np.ndarray,
                maps: tuple[GridMap, StaticClearance | None] | None, job: PlanJob,
                state: RobotState, now: float) -> None:
        """Follow a re-plan's result from now on (its controller ``maps`` made here when the
        job did not make them)."""
        control_grid, static = maps if maps is not None else self._control_maps(circles)
        self.counts.replans += 1
        self._rec.replans += job.kind is not JobKind.AHEAD
        self.control_grid = control_grid
        if static is not None and isinstance(self.controller, DWAController):
            self.controller.set_grid(control_grid, static)
        else:
            self.controller.set_grid(control_grid)
        self._adopt(result, waypoints, state, now)
        self._event(now, EventKind.REPLAN, f"re-plan {self.counts.replans} with {len(circles)} "
                    f"remembered obstacle cells: {len(waypoints)} waypoints")

    def _collect_verdict(self, now: float) -> None:
        """Accept the check before giving up, when it is done (failed either way)."""
        verdict = self._pending.verdict
        if verdict is not None and verdict.done and not self.done:
            self._pending.verdict = None
            try:
                verdict.future.result()
            except PlanningError as exc:
                self._fail(now, NavReason.of_error(exc),
                           f"blocked again ({verdict.message}) and no way is left around the "
                           f"{len(self.memory)} sensed obstacle cells: {exc.message}", exc.field)
                return
            self._fail(now, NavReason.TOO_MANY_RECOVERIES,
                       f"blocked again ({verdict.message}) after "
                       f"{self.counts.recoveries} recoveries")

    def clear_memory(self, now: float) -> None:
        n = self.memory.clear()
        self._event(now, EventKind.RECOVERY, f"cleared {n} remembered obstacle cells")

    def path_heading(self, state: RobotState) -> float:
        assert self.route is not None
        return self.route.heading(state, self.dwa_options.switching_radius, self._course.index)

    def replan_around(self, state: RobotState, now: float, message: str,
                      around: Sequence[Obstacle]) -> None:
        """The traffic rule's way out of a deadlock: re-plan now around the circles ``around``
        (the robots it waited for, as they stand now; they are not remembered, since they move
        on). Keeps the current path when there is no way around them. These re-plans do not
        count towards ``max_replans``; one more than ``max_replans`` of them fails the
        navigation with ``DEADLOCK``."""
        if self.done or self._phase.mode is Mode.PLANNING:
            return
        if self.counts.deadlocks >= self.options.max_replans:
            self._fail(now, NavReason.DEADLOCK, f"{message}: still deadlocked after "
                       f"{self.counts.deadlocks} re-plans around the others")
            return
        self.counts.deadlocks += 1
        self._event(now, EventKind.DEADLOCK, message, NavReason.DEADLOCK)
        self._hold.yield_at = None
        self.replan(state, now, ahead=True, around=around)

    # ------------------------------------------------------------ sensing
    def _sense(self, state: RobotState, obstacles: Sequence[Obstacle], now: float,
               report_at: float | None) -> Sequence[Obstacle]:
        """What the controller sees of the report (:mod:`.memory`, and :mod:`.movers` when
        tracking); sets ``memory.sensed`` for the guard."""
        if self.movers is None:
            return self.memory.sense(state, obstacles, now)
        arr, probe, unknown = self.memory.unknown(state, obstacles, now)
        sensed, self.memory.sensed = self.movers.sense(arr[unknown], probe[unknown], report_at,
                                                       now, self.memory)
        return sensed

    def _yield(self, state: RobotState, now: float, hold: str | None) -> bool:
        """Whether to brake and hold for ``hold`` (another robot's right of way); reports the
        start and the end of each hold, and resumes with fresh progress timers."""
        if hold is not None:
            if self._hold.yield_at is None:
                self._hold.yield_at = now
                self._event(now, EventKind.YIELDING, hold, NavReason.YIELDING)
            self._hold.yield_message = hold
            return True
        if self._hold.yield_at is not None:
            held = now - self._hold.yield_at
            self._event(now, EventKind.YIELD_END, f"right of way after {held:.2f} s: driving on")
            self._hold.yield_at = None
            self._shift_recovery(held, now)
            self.progress.reset(state, self._course.remaining, now)
        return False

    def _shift_recovery(self, held: float, now: float) -> None:
        """A hold does not count against the running recovery's behaviours' time limits."""
        if self._rec.recovery is not None:
            for b in self._rec.recovery.behaviours:
                b.started = getattr(b, "started", now) + held

    def _check_sensing(self, state: RobotState, now: float, sensed_at: float | None) -> bool:
        """Whether the robot must brake and hold because the obstacle stream is stale (paused)
        or lost (failed); resumes a pause when it is fresh again."""
        self._hold.freshness = self.sensor.check(now, sensed_at)
        if self._hold.freshness in (Freshness.WAITING, Freshness.FRESH, Freshness.NONE):
            if self._hold.paused_at is not None:
                held = now - self._hold.paused_at
                self._event(now, EventKind.SENSOR_FRESH,
                            f"obstacle reports are fresh again after {held:.2f} s: driving on")
                self._hold.paused_at = None
                self._shift_recovery(held, now)
                self.progress.reset(state, self._course.remaining, now)
            return False
        age = self.sensor.age(now, sensed_at)
        if self._hold.freshness is Freshness.LOST:
            self._fail(now, NavReason.SENSOR_LOST,
                       f"no obstacle report for {age:.2f} s (sensor_lost_timeout "
                       f"{self.sensor.lost_timeout} s)")
            return True
        if self._hold.paused_at is None:
            self._hold.paused_at = now
            self._hold.pause_message = (f"no obstacle report for {age:.2f} s (sensor_timeout "
                                   f"{self.sensor.timeout} s): braking and holding")
            self._event(now, EventKind.SENSOR_STALE, self._hold.pause_message,
                        NavReason.SENSOR_STALE)
        return True

    # ------------------------------------------------------------ modes
    def _follow(self, state: RobotState, sensed: Sequence[Obstacle], now: float) -> Twist:
        if self._near_goal(state):
            self._phase.mode = Mode.ARRIVING
            return self._arrive(state, sensed, now)
        self._check_returns(state, now)
        self._keep_aside(state, now)
        command = self.controller.compute_command(state, sensed)
        self._track_key_points(now)
        command = self._guard(state, self._rotation_shim(state, command, now), now)
        self._update_remaining(state)
        if self._course.remaining < self._rec.progress_mark - 1.0:  # progress: recoveries anew
            self._rec.attempt = 0
            self._rec.progress_mark = self._course.remaining
        last = self.controller.last
        reason = self.progress.check(state, self._course.remaining, last is None
                                     or last.n_admissible > 0 or self._evading is not None, now)
        if reason is not None:
            return self._start_recovery(state, sensed, now, *reason)
        return command

    def _arrive(self, state: RobotState, sensed: Sequence[Obstacle], now: float) -> Twist:
        if not self._near_goal(state):
            self._phase.mode = Mode.FOLLOWING
            return self._follow(state, sensed, now)
        omega = 0.0
        yaw_tol = self.options.yaw_goal_tolerance
        err = 0.0
        if self.goal_yaw is not None and yaw_tol is not None:
            err = wrap(self.goal_yaw - state.theta)
        if abs(err) > (yaw_tol or 0.0):
            omega = turn_rate(err, self.options.recovery_yaw_rate, self.dwa_options)
        command = ramp(state, 0.0, omega, self.dwa_options)
        if command.linear_x == 0.0 and command.angular_z == 0.0:
            self._phase.mode = Mode.SUCCEEDED
            self._event(now, EventKind.SUCCEEDED, f"goal reached at ({state.x:.2f}, "
                                                  f"{state.y:.2f})")
        return command

    def _recover(self, state: RobotState, sensed: Sequence[Obstacle], now: float) -> Twist:
        assert self._rec.recovery is not None
        command = self._rec.recovery.tick(self, state, sensed, now)
        if self.done:
            return brake(state, self.dwa_options)
        if command is not None:
            return command
        self._rec.recovery = None
        self._phase.mode = Mode.FOLLOWING
        self.progress.reset(state, self._course.remaining, now)
        return self._follow(state, sensed, now)

    def _start_recovery(self, state: RobotState, sensed: Sequence[Obstacle], now: float,
                        reason: NavReason, message: str) -> Twist:
        self._event(now, EventKind.BLOCKED, message, reason)
        if self.counts.recoveries >= self.options.max_recoveries:
            self._give_up(state, now, message)
            return brake(state, self.dwa_options)
        self.counts.recoveries += 1
        self._rec.attempt += 1
        self._rec.progress_mark = self._course.remaining
        self._phase.reason, self._phase.message = reason, message
        self._rec.recovery = Recovery(sequence(self._rec.attempt))
        self._event(now, EventKind.RECOVERY,
                    f"recovery {self.counts.recoveries}: {self._rec.recovery.names}", reason)
        self._phase.mode = Mode.RECOVERING
        return self._recover(state, sensed, now)

    def _give_up(self, state: RobotState, now: float, message: str) -> None:
        """Fail (once the check is done; braking meanwhile): ``NO_VALID_PATH`` when no way is
        left around what was seen, else ``TOO_MANY_RECOVERIES``."""
        discs = self.memory.discs(state, now, self.dwa_options.robot_radius)
        here = RobotState(state.x, state.y, state.theta, state.v, state.omega, state.stamp)
        self._pending.verdict = PlanJob(self.plans.submit(lambda: self._plan_from(
            self._plan_grid(discs[1]), here, relocate=True)), JobKind.VERDICT, now, message)
        self._collect(state, now)

    def _check_returns(self, state: RobotState, now: float) -> None:
        """When returns were remembered since the last check: re-plan ahead when they block
        the rest of the path, at most once per ``replan_interval``; else, on a detour, plan
        from here for the detour rule, at most once per ``replan_interval`` as well. The two
        are timed apart: a detour check that found nothing shorter does not hold back the
        re-plan of a path found blocked a moment later (the robot drove on into the blocked
        way meanwhile: 0.8 m more there and back on the benchmark's worst scene). Returns
        wait for the check that is due. A detour planned round returns that turned out to be
        a mover's (forgotten when its track turned moving, :mod:`.movers`) is re-planned from
        here once the interval allows: it went round where the mover was."""
        interval, rec = self.options.replan_interval, self._rec
        if self.movers is not None and self.movers.forgotten:
            rec.stale = self.counts.replans > 0  # a detour may go round where a mover was
            self.movers.forgotten = 0
        if interval is None or self.route is None:
            return
        if rec.stale and now - rec.last_replan >= interval:
            rec.stale = False
            rec.memory_seen = len(self.memory)
            self.replan(state, now, ahead=True)
            return
        if len(self.memory) == rec.memory_seen:
            return
        if self._path_blocked(state):
            if now - rec.last_replan >= interval:
                rec.memory_seen = len(self.memory)
                self.replan(state, now, ahead=True)
        elif self.counts.replans == 0:  # not on a detour: nothing to compare
            rec.memory_seen = len(self.memory)
        elif now - rec.last_shortcut >= interval:  # on a detour: a clearly shorter way?
            rec.memory_seen = len(self.memory)
            rec.last_shortcut = now
            self.replan(state, now, ahead=True, shortcut_only=True)

    def _path_blocked(self, state: RobotState) -> bool:
        """Whether remembered returns lie on the rest of the path."""
        assert self.route is not None
        circles = self.memory.circles()
        o = self.dwa_options
        return self.route.blocked_by(state, self._course.index, circles,
                                     o.robot_radius + o.safety_margin)

    # ------------------------------------------------------------ planning
    def _start_plan(self, state: RobotState, now: float) -> None:
        try:
            result, waypoints = self._plan_from(self.grid, state, relocate=False)
        except PlanningError as exc:
            self._fail(now, NavReason.of_error(exc), exc.message, exc.field)
            return
        self._adopt(result, waypoints, state, now)
        self._event(now, EventKind.PLANNED, f"global path with {len(waypoints)} waypoints, "
                                            f"{result.smoothed_stats.length:.2f} m")
        self._phase.mode = Mode.FOLLOWING

    def _plan_from(self, grid: GridMap, state: RobotState,
                   relocate: bool) -> tuple[PlanResult, np.ndarray]:
        here = np.array([state.x, state.y])
        try:
            result = self.planner.plan(grid, (state.x, state.y), self.goal)
            prefix = np.empty((0, 2))
        except StartOccupied:
            start = self._free_start(grid, here) if relocate else None
            if start is None:
                raise
            result = self.planner.plan(grid, start, self.goal)
            prefix = here[None, :]
        points = np.array(getattr(result, self.options.waypoints), dtype=float)
        if len(prefix) == 0:
            points[0] = here
        points[-1] = self.goal
        return result, np.vstack([prefix, points])

    def _free_start(self, grid: GridMap, here: np.ndarray) -> tuple[float, float] | None:
        """Centre of the nearest cell free in the inflated ``grid`` within the search radius."""
        res = grid.resolution
        r = self.options.start_search_radius
        cx, cy = grid.world_to_cell(here[0], here[1])
        k = int(math.ceil(r / res))
        x0, y0 = max(cx - k, 0), max(cy - k, 0)
        window = grid.blocked(self.planner_options.inflation_radius)[y0:cy + k + 1, x0:cx + k + 1]
        fy, fx = np.nonzero(~window)
        if fx.size == 0:
            return None
        centres = grid.cells_to_world(np.column_stack([fx + x0, fy + y0]))
        d = np.hypot(*(centres - here).T)
        best = int(np.argmin(d))
        return (float(centres[best, 0]), float(centres[best, 1])) if d[best] <= r else None

    def _adopt(self, result: PlanResult, waypoints: np.ndarray, state: RobotState,
               now: float) -> None:
        self._course.plan = result
        self._course.route = Route(waypoints)
        self.controller.new_path(waypoints)
        self._course.index = self.controller.current_index
        self._update_remaining(state)
        self.progress.reset(state, self._course.remaining, now)

    # ------------------------------------------------------------ safety layers
    def _rotation_shim(self, state: RobotState, command: Twist, now: float) -> Twist:
        """Rotate in place while the local goal is too far off the heading (:mod:`.follow`);
        each takeover is counted and (rate-limited) reported."""
        assert self.route is not None
        waypoints = self.route.waypoints
        target = waypoints[min(self._course.index, len(waypoints) - 1)]
        before = self.shim.takeovers
        err = self.shim.error(state, (float(target[0]), float(target[1])))
        if err is None:
            return command
        if self.shim.takeovers > before:
            self._intervened(now, EventKind.ROTATE, f"rotation shim: turning in place "
                                                    f"{math.degrees(err):.0f} deg to the key point")
        rate = turn_rate(err, self.options.recovery_yaw_rate, self.dwa_options)
        return ramp(state, 0.0, rate, self.dwa_options)

    def _guard(self, state: RobotState, command: Twist, now: float) -> Twist:
        """``command``, or the hardest braking when it cannot stop clear (:mod:`.guard`); each
        replaced command is counted and (rate-limited) reported."""
        margin = self.options.guard_margin
        if margin is None or stops_clear(state, command, self.memory.sensed, self.dwa_options,
                                         margin):
            return command
        self.counts.guard_interventions += 1
        self._intervened(now, EventKind.GUARD,
                         f"collision guard: braking, ({command.linear_x:.2f} m/s, "
                         f"{command.angular_z:.2f} rad/s) would not stop clear")
        return ramp(state, 0.0, command.angular_z, self.dwa_options)

    def _keep_aside(self, state: RobotState, now: float) -> None:
        """Let DWA follow the path shifted aside of a mover coming head-on (:func:`.aside`);
        on the path itself, no faster than lets a crossing mover that gets to the robot's way
        first pass in front (:func:`.yield_speed`)."""
        if self.movers is None or self.options.evade_horizon is None or \
                not isinstance(self.controller, DWAController):
            return
        segment = self.controller.segment
        offset = 0.0 if segment is None else aside(state, *segment, self.movers.oncoming(now),
                                                   self.control_grid, self.dwa_options,
                                                   self._aside_side, self.movers.tracks.moving)
        self._aside_side = math.copysign(1.0, offset) if offset else -1.0
        self.controller.keep_aside(offset)
        limit = None if segment is None or offset else yield_speed(
            state, *segment, self.movers.circles(now), self.dwa_options)
        self.controller.limit_speed(limit)

    def _evade(self, state: RobotState, command: Twist, now: float,
               driving: bool = True) -> Twist:
        """``command``, or an escape when stopping after it lies in a mover's predicted sweep
        (nearer than ``robot_radius + safety_margin``; once evading, until the stop point is
        ``EVADE_RELEASE`` clearer: :mod:`.movers`), or the hardest braking when no escape is
        clear (reported, with the track); but a forward ``command`` of the ``driving`` robot
        (not one braking to yield) that, held, keeps as clear as the clearest escape is kept
        (:func:`.drives_clear`). When an escape ends, the DWA's
        band is relieved (:meth:`DWAController.relieve_band`: the escape may have parked the
        robot beside a wall, where the full band held it standing) and the path is re-planned
        from the refuge (the old one may go round where the mover was remembered). The
        progress timers do not run while a mover is evaded: standing in a refuge until it has
        passed is not being stuck (counted, a wait of 5 s started a recovery that backed up for
        5 s more)."""
        horizon = self.options.evade_horizon
        if self.movers is None or horizon is None:
            return command
        tracks = self.movers.tracks
        movers, ids = self.movers.circles(now), tracks.id[tracks.moving]
        o, margin = self.dwa_options, self.options.guard_margin or 0.0
        room = o.safety_margin + (EVADE_RELEASE if self._evading is not None else 0.0)
        accel = self.options.mover_accel
        hit = stop_hit(state, command, movers, ids, o, max(margin, room), horizon, accel)
        if hit is None:
            if self._evading is not None:
                self._event(now, EventKind.EVADE_END, f"out of track {self._evading}'s way: "
                                                      f"driving on")
                self._evading = None
                self.progress.reset(state, self._course.remaining, now)
                if isinstance(self.controller, DWAController):  # it may be parked in the band
                    self.controller.relieve_band()
                if self.route is not None and self._phase.mode is Mode.FOLLOWING:
                    self.replan(state, now, ahead=True)  # from the refuge, without the mover
            return command
        track, contact = hit
        self.progress.reset(state, self._course.remaining, now)
        still = self.memory.sensed[np.all(self.memory.sensed[:, 3:5] == 0.0, axis=1)]
        static = np.vstack([still[:, :3], self.memory.circles()])
        if driving and command.linear_x > 0.0 and drives_clear(
                state, command, movers, self.control_grid, static, o, margin, horizon, accel):
            return command
        heading = self.path_heading(state) if self.route is not None else state.theta
        target, gap = escape(state, movers, ids, self.control_grid, static, heading, o, margin,
                             horizon, reverse_limit(o, self.options))
        if target is None:
            self._intervened(now, EventKind.NO_ESCAPE,
                             f"track {track} would reach the robot in {contact:.1f} s and no "
                             f"escape is clear: braking")
            return brake(state, o)
        if self._evading != track:
            self.evasions += 1
            self._event(now, EventKind.EVADE,
                        f"evading track {track} (it would reach the robot in {contact:.1f} s): "
                        f"({target.linear_x:.2f} m/s, {target.angular_z:.2f} rad/s), "
                        f"{gap:.2f} m clear")
        self._evading = track
        return ramp(state, target.linear_x, target.angular_z, o)

    # ------------------------------------------------------------ helpers
    def _near_goal(self, state: RobotState) -> bool:
        return math.hypot(state.x - self.goal[0], state.y - self.goal[1]) <= \
            self.options.xy_goal_tolerance

    def _track_key_points(self, now: float) -> None:
        index = self.controller.current_index
        for k in range(self._course.index + 1, index + 1):
            self._event(now, EventKind.KEY_POINT, f"key point {k} is the local goal now",
                        key_point=k)
        self._course.index = index

    def _update_remaining(self, state: RobotState) -> None:
        if self.route is not None:
            self._course.remaining = self.route.remaining(state, self._course.index)

    def _event(self, now: float, kind: EventKind, message: str, reason: NavReason | None = None,
               key_point: int = -1) -> None:
        self._phase.events.append(NavEvent(now, kind, message, reason, key_point))

    def _intervened(self, now: float, kind: EventKind, message: str) -> None:
        """An event for a safety layer's takeover, at most one per ``event_interval``."""
        count = self._throttle.due(kind, now)
        if count:
            self._event(now, kind, message if count == 1 else f"{message} ({count} times "
                                                              f"since the last event)")

    def _fail(self, now: float, reason: NavReason, message: str,
              field: str | None = None) -> None:
        self._phase.mode = Mode.FAILED
        self._phase.reason, self._phase.message, self._phase.field = reason, message, field
        self._event(now, EventKind.FAILED, message, reason)

    def _result(self, command: Twist) -> NavStep:
        return NavStep(command, self.status, self.plan)
