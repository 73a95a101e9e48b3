"""The fusion navigator (paper section 4): the improved A* global path followed by DWA.

A steppable state machine with no loop and no clock of its own: call :meth:`FusionNavigator.step`
once per control period with the robot's state, what its sensor sees and the time.

Readings of the paper and of the issue chosen here:

* Global path. The first step plans from the robot's position with ``nav_options.planner``
  (improved A* by default). DWA follows ``nav_options.waypoints`` of the plan: ``"smoothed"``
  (the Floyd-shortened key points, the paper's final global path; default), ``"key_points"`` or
  ``"path"`` (every cell: the paper's baseline of A* + DWA without key points). The first
  waypoint is replaced by the robot's exact position and the last by the exact goal. The
  controller switches key points itself (:class:`~service.core.dwa.DWAController`).
* Control grid. The controller sees the planning grid re-rendered into cells of at most
  ``control_cell`` (the same obstacle squares), like a local costmap finer than the global one:
  remembered returns then block small cells instead of whole planning cells (1 m in the paper).
* Sensed obstacles. The sensor reports every return, known walls included. A return (the
  centre of a reported circle) belongs to the map when it lies within 1 % of a cell of an
  occupied cell (or outside the map); such returns are dropped (the controller has the map
  already). The others go to the controller and into a memory (one return per control-grid
  cell, the return nudged a hair further along its ray from the robot so that it lies in the
  obstacle; forgotten after ``obstacle_memory`` seconds, or as soon as a ray from the robot to
  a current return passes through it: the obstacle has moved) that is added to the maps when
  re-planning (:meth:`GridMap.with_discs`): to the planning grid as discs of
  ``obstacle_inflation``, to the controller's grid as the returns' own circles.
* Goal. Reached when the robot is within ``xy_goal_tolerance`` of it: the navigator brakes inside
  the dynamic window (and, with ``goal_yaw`` and a ``yaw_goal_tolerance``, rotates in place to the
  goal yaw); ``succeeded`` once the command is zero.
* Blocked. The way counts as blocked when the controller has had no admissible command for
  ``blocked_timeout`` (``NO_ADMISSIBLE_COMMAND``), when the robot stayed within
  ``progress_distance`` of a reference pose for ``progress_timeout`` (``NO_PROGRESS``, stuck), or
  when the distance remaining along the path has not improved on its best by
  ``progress_distance`` for ``oscillation_timeout`` (``OSCILLATION``: moving without getting
  closer). Then a recovery: back off up to ``backoff_distance`` at ``backoff_speed`` while the
  space behind is clear (reversing even when DWA's own ``min_speed`` is 0), re-plan from there
  with the remembered obstacles in the map (the controller gets the new path and grid), and
  rotate in place towards the new path (within ``align_tolerance``); each phase is bounded by
  ``recovery_timeout``. When the robot's cell is blocked in the re-planning map, the plan starts
  from the nearest free cell within ``start_search_radius``.
* Failure, with a reason code instead of spinning forever: the planner's error code
  (``NO_VALID_PATH``, ``START_OCCUPIED``, ``GOAL_OCCUPIED``, ``TIMEOUT``...),
  ``TOO_MANY_RECOVERIES``, ``TOO_MANY_REPLANS`` or ``INVALID_STATE``.
* Every command the navigator makes itself (braking, backing off, rotating) is clipped into the
  dynamic window of the current velocities under the controller's acceleration limits.
* Rotation shim (after Nav2's ``RotationShimController``): while the current key point is more
  than ``rotate_threshold`` off the heading (and farther than the switching radius), the robot
  brakes and rotates in place towards it until within ``align_tolerance``, then DWA drives on;
  this turns into narrow openings that an arc at speed would overshoot.
* Collision guard (a safety layer after the controller, like Nav2's collision monitor): the
  controller's command is executed for one period and then the robot brakes at the deceleration
  limits; when that motion would bring the footprint nearer than ``robot_radius + guard_margin``
  (or than it is now, if nearer already) to a sensed obstacle, the command is replaced by the
  hardest braking the window allows (keeping its turn rate). It covers the sensed obstacles only,
  whose returns move as the robot approaches (the controller's static map bound is exact enough).
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field, fields

import numpy as np

from .dwa import DWAController, DWAOptions
from .dwa.costmap import StaticClearance
from .dwa.window import reachable
from .errors import InvalidOptions, PlanningError, StartOccupied
from .grid import GridMap
from .interfaces import Controller
from .nav.codes import EventKind, NavReason, NavState
from .nav.interventions import EventThrottle, Interventions
from .nav.sensing import NO_SENSOR_WARNING, Freshness, Sensing, SensorWatch
from .options import PlannerOptions
from .planners import PLANNERS, GridPlanner
from .result import PlanResult
from .types import Obstacle, RobotState, Twist

NAV_STATES = tuple(NavState)
SENSED_NOW = float("nan")
"""``sensed_at`` of a report sensed at the step's own time (the default of :meth:`step`)."""
WAYPOINTS = ("smoothed", "key_points", "path")
_NUDGE = 1e-3  # cells: how far past a return its cell is looked up
_NEAR = 1e-2  # cells: a return this close to an obstacle cell belongs to the map
CONTROL_GRID_CELLS = 4_000_000


def refined(grid: GridMap, cell: float | None) -> GridMap:
    """``grid`` with every cell split into ``k x k`` equal cells of at most ``cell`` [m] (the
    largest such ``k`` keeping at most ``CONTROL_GRID_CELLS`` cells); ``grid`` when ``k == 1``."""
    if cell is None:
        return grid
    k = max(1, math.ceil(grid.resolution / cell - 1e-9))
    k = min(k, max(1, math.isqrt(CONTROL_GRID_CELLS // (grid.width * grid.height))))
    if k == 1:
        return grid
    data = np.repeat(np.repeat(grid.data, k, axis=0), k, axis=1)
    return GridMap(data, grid.resolution / k, grid.origin, occupied_thresh=grid.occupied_thresh,
                   unknown_is_occupied=grid.unknown_is_occupied)


class ControlMaps:
    """What the controller derives from a planning grid, built once and shared: the control
    grid (:func:`refined`) and its :class:`StaticClearance`, for the last ``capacity`` distinct
    ``(grid, control_cell, lookup_resolution)`` (grids compared by identity; thread-safe). Many
    robots navigating on one map then share one lookup (about 13 MB and 0.1 s of distance
    transform each for a 640 x 640 control grid) instead of building their own."""

    def __init__(self, capacity: int = 8) -> None:
        self.capacity = capacity
        self._entries: OrderedDict[tuple[int, float | None, float],
                                   tuple[GridMap, GridMap, StaticClearance]] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, grid: GridMap, control_cell: float | None,
            lookup_resolution: float) -> tuple[GridMap, StaticClearance]:
        """The control grid of ``grid`` and its lookup at ``lookup_resolution`` [m]."""
        key = (id(grid), control_cell, lookup_resolution)
        with self._lock:
            entry = self._entries.get(key)
            if entry is None or entry[0] is not grid:
                control = refined(grid, control_cell)
                entry = (grid, control, StaticClearance(control, lookup_resolution))
                self._entries[key] = entry
                while len(self._entries) > self.capacity:
                    self._entries.popitem(last=False)
            self._entries.move_to_end(key)
            return entry[1], entry[2]


@dataclass(frozen=True)
class NavigatorOptions:
    """Options of :class:`FusionNavigator` (see the module docstring for how they act).

    planner: global planner name (``"improved_astar"`` or ``"astar"``).
    waypoints: which polyline of the plan DWA follows: ``"smoothed"``, ``"key_points"``, ``"path"``.
    xy_goal_tolerance [m]; yaw_goal_tolerance [rad] or ``None`` (ignore the goal yaw).
    progress_timeout [s], progress_distance [m]: the stuck check.
    oscillation_timeout [s]: the no-improvement check of the distance remaining.
    blocked_timeout [s]: how long no admissible command is tolerated.
    backoff_distance [m], backoff_speed [m/s]: the back-off of a recovery (0 disables it).
    recovery_yaw_rate [rad/s]: rotation speed in place; align_tolerance [rad].
    recovery_timeout [s]: bound of each recovery phase.
    max_recoveries, max_replans: the run fails when one more would be needed.
    obstacle_memory [s] or ``None`` (forever): how long a sensed return is remembered.
    obstacle_inflation [m]: disc radius of each remembered return in the re-planning map.
    start_search_radius [m]: search radius for a free re-planning start.
    control_cell [m] or ``None``: the controller sees the planning grid re-rendered into cells of
        at most this size (the same obstacle squares; like a local costmap finer than the global
        one, it keeps DWA's conservative distance bound tight on coarse maps), at most
        ``CONTROL_GRID_CELLS`` cells; ``None`` gives it the planning grid itself.
    guard_margin [m] or ``None`` (no guard): the collision guard's margin.
    rotate_threshold [rad] or ``None`` (never): rotate in place when the local goal is further
        off the heading than this, until it is within ``align_tolerance``.
    sensing: ``"required"`` (the robot reports its sensor's view) or ``"none"`` (no obstacle
        sensor); sensor_timeout [s]: a stream older than this holds the robot;
        sensor_lost_timeout [s]: older than this fails the navigation (``SENSOR_LOST``); see
        :mod:`service.core.nav.sensing`.
    event_interval [s]: at most one guard / rotation event per this interval (all are counted).
    """

    planner: str = "improved_astar"
    waypoints: str = "smoothed"
    xy_goal_tolerance: float = 0.25
    yaw_goal_tolerance: float | None = 0.1
    progress_timeout: float = 5.0
    progress_distance: float = 0.2
    oscillation_timeout: float = 20.0
    blocked_timeout: float = 1.0
    backoff_distance: float = 0.25
    backoff_speed: float = 0.1
    recovery_yaw_rate: float = 1.0
    align_tolerance: float = 0.35
    recovery_timeout: float = 8.0
    max_recoveries: int = 8
    max_replans: int = 8
    obstacle_memory: float | None = None
    obstacle_inflation: float = 0.0
    start_search_radius: float = 1.5
    control_cell: float | None = 0.05
    rotate_threshold: float | None = 1.2
    guard_margin: float | None = 0.02
    sensing: str = Sensing.REQUIRED
    sensor_timeout: float = 0.5
    sensor_lost_timeout: float = 5.0
    event_interval: float = 1.0

    def __post_init__(self) -> None:
        if self.sensing not in tuple(Sensing):
            raise InvalidOptions(f"sensing must be one of {tuple(map(str, Sensing))}, got "
                                 f"{self.sensing!r}", field="sensing", value=self.sensing)
        if self.planner not in PLANNERS:
            raise InvalidOptions(f"planner must be one of {PLANNERS}, got {self.planner!r}",
                                 field="planner", value=self.planner)
        if self.waypoints not in WAYPOINTS:
            raise InvalidOptions(f"waypoints must be one of {WAYPOINTS}, got {self.waypoints!r}",
                                 field="waypoints", value=self.waypoints)
        positive = {"xy_goal_tolerance", "progress_timeout", "progress_distance",
                    "oscillation_timeout", "recovery_yaw_rate", "align_tolerance",
                    "recovery_timeout", "yaw_goal_tolerance", "obstacle_memory",
                    "control_cell", "rotate_threshold", "sensor_timeout",
                    "sensor_lost_timeout", "event_interval"}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("planner", "waypoints", "sensing") or value is None:
                continue
            if f.name in ("max_recoveries", "max_replans"):
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise InvalidOptions(f"{f.name} must be an integer >= 0, got {value!r}",
                                         field=f.name, value=value)
                continue
            ok = (not isinstance(value, bool) and isinstance(value, (int, float))
                  and math.isfinite(value) and (value > 0 if f.name in positive else value >= 0))
            if not ok:
                bound = "> 0" if f.name in positive else ">= 0"
                raise InvalidOptions(f"{f.name} must be a finite number {bound}, got {value!r}",
                                     field=f.name, value=value)
        if not self.sensor_lost_timeout > self.sensor_timeout:
            raise InvalidOptions(f"sensor_lost_timeout ({self.sensor_lost_timeout} s) must exceed "
                                 f"sensor_timeout ({self.sensor_timeout} s)",
                                 field="sensor_lost_timeout", value=self.sensor_lost_timeout)


@dataclass(frozen=True)
class NavEvent:
    """Something that happened at time ``t`` [s] (:class:`EventKind`; ``key_point``: the key
    point reached); ``reason`` a code (blocked, paused, failed) and ``message`` a sentence."""

    t: float
    kind: EventKind
    message: str
    reason: NavReason | None = None
    key_point: int = -1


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

    ``controller`` replaces the :class:`DWAController` (it must also offer ``set_grid``,
    ``current_index`` and ``last.n_admissible``). ``maps``: a cache of control grids shared with
    other navigators (default: this navigator builds its own).
    """

    def __init__(self, grid: GridMap, goal_xy: tuple[float, float], *,
                 goal_yaw: float | None = None,
                 planner_options: PlannerOptions | None = None,
                 dwa_options: DWAOptions | None = None,
                 nav_options: NavigatorOptions | None = None,
                 controller: Controller | None = None,
                 maps: ControlMaps | None = None) -> None:
        self.grid = grid
        self.goal = (float(goal_xy[0]), float(goal_xy[1]))
        self.goal_yaw = None if goal_yaw is None else float(goal_yaw)
        self.planner_options = planner_options or PlannerOptions()
        self.dwa_options = dwa_options or DWAOptions()
        self.options = nav_options or NavigatorOptions()
        self.planner = GridPlanner(self.options.planner, self.planner_options)
        if controller is None:
            self.control_grid, static = (maps or ControlMaps(1)).get(
                grid, self.options.control_cell, self.dwa_options.lookup_resolution)
            controller = DWAController(self.control_grid, self.dwa_options, static=static)
        else:
            self.control_grid = refined(grid, self.options.control_cell)
        self._base_control = self.control_grid
        self.controller = controller
        self.plan: PlanResult | None = None
        self.waypoints: np.ndarray | None = None
        self.replans = 0
        self.recoveries = 0
        self.guard_interventions = 0
        self.rotations = 0
        o = self.options
        self.sensor = SensorWatch(Sensing(o.sensing), o.sensor_timeout, o.sensor_lost_timeout)
        self._freshness = Freshness.NONE if o.sensing == Sensing.NONE else Freshness.FRESH
        self._paused_at: float | None = None
        self._yield_at: float | None = None  # holding for another robot (the traffic rule)
        self._yield_message = ""
        self._pause_message = ""
        self._throttle = EventThrottle(o.event_interval)
        self._mode = "planning"
        self._reason: NavReason | None = None
        self._message: str | None = None
        self._field: str | None = None
        self._events: list[NavEvent] = []
        self._memory: dict[tuple[int, int], tuple[float, float, float, float]] = {}
        self._suffix = np.zeros(1)
        self._index = 0
        self._remaining = math.inf
        self._blocked_since: float | None = None
        self._rotating = False
        self._sensed = np.zeros((0, 3))  # x, y, radius of this step's unknown returns
        self._near = _NEAR * grid.resolution * np.array([(0, 0), (-1, -1), (-1, 1), (1, -1),
                                                         (1, 1)])  # probes around a return
        self._ref = (0.0, 0.0, 0.0)
        self._best = (math.inf, 0.0)
        self._phase_start = 0.0
        self._backoff_from = (0.0, 0.0)

    # ------------------------------------------------------------ public
    @property
    def status(self) -> NavStatus:
        if self._paused_at is not None and not self.done:
            state = NavState.PAUSED
            reason, message = NavReason.SENSOR_STALE, self._pause_message
        elif self._yield_at is not None and not self.done:
            state = NavState.PAUSED
            reason, message = NavReason.YIELDING, self._yield_message
        else:
            state = NavState({"arriving": "following", "backoff": "recovering",
                              "align": "recovering"}.get(self._mode, self._mode))
            keep = state in (NavState.FAILED, NavState.RECOVERING)
            reason, message = (self._reason, self._message) if keep else (None, None)
        counts = Interventions(self.guard_interventions, self.rotations, self.recoveries,
                               self.sensor.stale_seconds)
        warning = NO_SENSOR_WARNING if self._freshness is Freshness.NONE else None
        return NavStatus(state, reason, self._index, self._remaining, list(self._events),
                         message, self._field if state is NavState.FAILED else None,
                         self._freshness, warning, counts)

    @property
    def done(self) -> bool:
        return self._mode in ("succeeded", "failed")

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
        self._events = []
        if not all(math.isfinite(v) for v in (state.x, state.y, state.theta, state.v,
                                              state.omega, now)):
            self._fail(now, NavReason.INVALID_STATE,
                       f"robot state or time is not finite: {state}, {now}")
            return self._result(Twist())
        if self.done:
            return self._result(self._ramp(state, 0.0, 0.0))
        if sensed_at is not None and math.isnan(sensed_at):
            sensed_at = now
        held = self._check_sensing(state, now, sensed_at)
        usable = self.sensor.usable(now, sensed_at)
        sensed = self._sense(state, obstacles if usable else (), now)
        if agents:
            sensed = [*sensed, *agents]
            self._sensed = np.vstack([self._sensed, [(a.x, a.y, a.radius) for a in agents]])
        if self._mode == "planning":
            self._start_plan(state, now)
        if held or self._yield(state, now, hold):
            return self._result(self._ramp(state, 0.0, 0.0))
        handler = {"following": self._follow, "arriving": self._arrive,
                   "backoff": self._backoff, "align": self._align}.get(self._mode)
        command = handler(state, sensed, now) if handler else self._ramp(state, 0.0, 0.0)
        self._update_remaining(state)
        return self._result(command)

    # ------------------------------------------------------------ sensing
    def _check_sensing(self, state: RobotState, now: float, sensed_at: float | None) -> bool:
        """Whether the robot must brake and hold because the obstacle stream is stale (paused)
        or lost (failed); resumes a pause when it is fresh again."""
        self._freshness = self.sensor.check(now, sensed_at)
        if self._freshness in (Freshness.FRESH, Freshness.NONE):
            if self._paused_at is not None:
                held = now - self._paused_at
                self._event(now, EventKind.SENSOR_FRESH,
                            f"obstacle reports are fresh again after {held:.2f} s: driving on")
                self._paused_at = None
                self._phase_start += held
                self._reset_progress(state, now)
            return False
        age = self.sensor.age(now, sensed_at)
        if self._freshness is Freshness.LOST:
            self._fail(now, NavReason.SENSOR_LOST,
                       f"no obstacle report for {age:.2f} s (sensor_lost_timeout "
                       f"{self.sensor.lost_timeout} s)")
            return True
        if self._paused_at is None:
            self._paused_at = now
            self._pause_message = (f"no obstacle report for {age:.2f} s (sensor_timeout "
                                   f"{self.sensor.timeout} s): braking and holding")
            self._event(now, EventKind.SENSOR_STALE, self._pause_message, NavReason.SENSOR_STALE)
        return True

    def _yield(self, state: RobotState, now: float, hold: str | None) -> bool:
        """Whether to brake and hold for ``hold`` (another robot's right of way); reports the
        start and the end of each hold, and resumes with fresh progress timers."""
        if hold is not None:
            if self._yield_at is None:
                self._yield_at = now
                self._event(now, EventKind.YIELDING, hold, NavReason.YIELDING)
            self._yield_message = hold
            return True
        if self._yield_at is not None:
            held = now - self._yield_at
            self._event(now, EventKind.YIELD_END, f"right of way after {held:.2f} s: driving on")
            self._yield_at = None
            self._phase_start += held
            self._reset_progress(state, now)
        return False

    def replan_around(self, state: RobotState, now: float, message: str,
                      around: Sequence[Obstacle]) -> None:
        """Re-plan now around the circles ``around`` (the robots it waited for, remembered like
        sensed returns until they move or ``obstacle_memory`` passes): the traffic rule's way
        out of a deadlock."""
        if self.done or self._mode == "planning":
            return
        self._event(now, EventKind.DEADLOCK, message, NavReason.DEADLOCK)
        self._yield_at = None
        for o in around:
            cx, cy = self._base_control.world_to_cell(o.x, o.y)
            self._memory[(int(cx), int(cy))] = (o.x, o.y, o.radius, now)
        self._replan(state, now)

    # ------------------------------------------------------------ modes
    def _follow(self, state: RobotState, sensed: list[Obstacle], now: float) -> Twist:
        if self._near_goal(state):
            self._mode = "arriving"
            return self._arrive(state, sensed, now)
        command = self.controller.compute_command(state, sensed)
        self._track_key_points(now)
        command = self._guard(state, self._rotation_shim(state, command, now), sensed, now)
        self._update_remaining(state)
        reason = self._blocked_reason(state, now)
        if reason is not None:
            return self._start_recovery(state, sensed, now, *reason)
        return command

    def _arrive(self, state: RobotState, sensed: list[Obstacle], now: float) -> Twist:
        if not self._near_goal(state):
            self._mode = "following"
            return self._follow(state, sensed, now)
        omega = 0.0
        yaw_tol = self.options.yaw_goal_tolerance
        err = 0.0
        if self.goal_yaw is not None and yaw_tol is not None:
            err = _wrap(self.goal_yaw - state.theta)
        if abs(err) > (yaw_tol or 0.0):
            omega = self._turn_rate(err)
        command = self._ramp(state, 0.0, omega)
        if command.linear_x == 0.0 and command.angular_z == 0.0:
            self._mode = "succeeded"
            self._event(now, EventKind.SUCCEEDED, f"goal reached at ({state.x:.2f}, {state.y:.2f})")
        return command

    def _backoff(self, state: RobotState, sensed: list[Obstacle], now: float) -> Twist:
        o = self.options
        moved = math.hypot(state.x - self._backoff_from[0], state.y - self._backoff_from[1])
        if (moved >= o.backoff_distance or now - self._phase_start >= o.recovery_timeout
                or not self._rear_clear(state, sensed)):
            self._replan(state, now)
            return self._align(state, sensed, now) if self._mode == "align" else \
                self._ramp(state, 0.0, 0.0)
        return self._ramp(state, -o.backoff_speed, 0.0)

    def _align(self, state: RobotState, sensed: list[Obstacle], now: float) -> Twist:
        err = _wrap(self._path_heading(state) - state.theta)
        if abs(err) <= self.options.align_tolerance or \
                now - self._phase_start >= self.options.recovery_timeout:
            self._mode = "following"
            self._reset_progress(state, now)
            return self._follow(state, sensed, now)
        return self._ramp(state, 0.0, self._turn_rate(err))

    # ------------------------------------------------------------ planning
    def _start_plan(self, state: RobotState, now: float) -> None:
        try:
            result, waypoints = self._plan_from(self.grid, state, relocate=False)
        except PlanningError as exc:
            self._fail(now, NavReason.of_error(exc), exc.message, exc.field)
            return
        self._adopt(result, waypoints, self.grid, state, now)
        self._event(now, EventKind.PLANNED, f"global path with {len(waypoints)} waypoints, "
                                    f"{result.smoothed_stats.length:.2f} m")
        self._mode = "following"

    def _replan(self, state: RobotState, now: float) -> None:
        if self.replans >= self.options.max_replans:
            self._fail(now, NavReason.TOO_MANY_REPLANS,
                       f"the way is still blocked after {self.replans} re-plans")
            return
        self.replans += 1
        grid, control_grid = self._grids_with_memory(state, now)
        try:
            result, waypoints = self._plan_from(grid, state, relocate=True)
        except PlanningError as exc:
            self._fail(now, NavReason.of_error(exc),
                       f"re-planning with the sensed obstacles failed: {exc.message}", exc.field)
            return
        self.control_grid = control_grid
        self.controller.set_grid(self.control_grid)
        self._adopt(result, waypoints, grid, state, now)
        self._event(now, EventKind.REPLAN, f"re-plan {self.replans} with {len(self._memory)} "
                    f"remembered obstacle cells: {len(waypoints)} waypoints")
        self._mode = "align"
        self._phase_start = now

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

    def _adopt(self, result: PlanResult, waypoints: np.ndarray, grid: GridMap,
               state: RobotState, now: float) -> None:
        self.plan = result
        self.waypoints = waypoints
        seg = np.hypot(*np.diff(waypoints, axis=0).T) if len(waypoints) > 1 else np.zeros(0)
        self._suffix = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])
        self.controller.new_path(waypoints)
        self._index = self.controller.current_index
        self._update_remaining(state)
        self._reset_progress(state, now)

    def _grids_with_memory(self, state: RobotState, now: float) -> tuple[GridMap, GridMap]:
        """The planning and the control grid with the remembered returns (none within the
        footprint, none that would block the goal: a return there is most likely something that
        moves, such as another robot, and the controller avoids it when the robot gets there):
        discs of ``obstacle_inflation`` on the planning grid, of each return's own radius on the
        control grid."""
        o = self.options
        if o.obstacle_memory is not None:
            self._memory = {k: v for k, v in self._memory.items()
                            if now - v[3] <= o.obstacle_memory}
        keep_out = self.dwa_options.robot_radius
        goal_room = o.obstacle_inflation + self.planner_options.inflation_radius
        gx, gy = self.goal
        kept = np.array([v[:3] for v in self._memory.values()
                         if math.hypot(v[0] - state.x, v[1] - state.y) > keep_out
                         and math.hypot(v[0] - gx, v[1] - gy) > goal_room + v[2]]).reshape(-1, 3)
        if len(kept) == 0:
            return self.grid, self._base_control
        plan_discs = np.column_stack([kept[:, :2], np.full(len(kept), o.obstacle_inflation)])
        return self.grid.with_discs(plan_discs), self._base_control.with_discs(kept)

    # ------------------------------------------------------------ checks
    def _sense(self, state: RobotState, obstacles: Sequence[Obstacle],
               now: float) -> list[Obstacle]:
        """The obstacles the map does not have; remembers their cells."""
        self._sensed = np.zeros((0, 3))
        if not obstacles:
            return []
        arr = np.array([(o.x, o.y, o.radius) for o in obstacles], dtype=float)
        finite = np.isfinite(arr).all(axis=1)
        rel = arr[:, :2] - (state.x, state.y)
        dist = np.hypot(rel[:, 0], rel[:, 1])
        nudge = _NUDGE * self.grid.resolution
        with np.errstate(invalid="ignore", divide="ignore"):
            step = np.where((dist > 0)[:, None], rel / dist[:, None] * nudge, 0.0)
        probe = np.where(finite[:, None], arr[:, :2] + step, 0.0)
        near = self._near
        known = self._occupied_at((probe[None, :, :] + near[:, None, :]).reshape(-1, 2))
        known = known.reshape(len(near), -1).any(axis=0)
        self._clear_seen_through(state, probe[finite])
        unknown = np.nonzero(finite & ~known)[0]
        if unknown.size == 0:
            return []
        cx, cy = _cells(self._base_control, probe)
        for i in unknown:
            self._memory[(int(cx[i]), int(cy[i]))] = (float(probe[i, 0]), float(probe[i, 1]),
                                                      float(arr[i, 2]), now)
        self._sensed = arr[unknown]
        return [obstacles[i] for i in unknown]

    def _clear_seen_through(self, state: RobotState, returns: np.ndarray) -> None:
        """Forget remembered returns that a ray from the robot to a current return passes (more
        than a control cell before its end): whatever was there has moved away."""
        if not self._memory or len(returns) == 0:
            return
        keys = list(self._memory)
        mem = np.array([self._memory[k][:2] for k in keys])
        cell = self._base_control.resolution
        ray = returns - (state.x, state.y)
        length = np.hypot(ray[:, 0], ray[:, 1])
        rel = mem - (state.x, state.y)
        along = (rel @ ray.T) / np.maximum(length, 1e-12)
        across = np.abs(rel[:, :1] * ray[:, 1] - rel[:, 1:] * ray[:, 0]) / np.maximum(length,
                                                                                      1e-12)
        passed = (across < 0.5 * cell) & (along > 0) & (along < length - cell)
        for i in np.nonzero(passed.any(axis=1))[0]:
            del self._memory[keys[i]]

    def _occupied_at(self, points: np.ndarray) -> np.ndarray:
        """Whether each world point lies in an obstacle cell of the map (or outside it)."""
        cx, cy = _cells(self.grid, points)
        inside = (cx >= 0) & (cx < self.grid.width) & (cy >= 0) & (cy < self.grid.height)
        occ = np.ones(len(points), dtype=bool)
        occ[inside] = self.grid.occupied[cy[inside], cx[inside]]
        return occ

    def _near_goal(self, state: RobotState) -> bool:
        return math.hypot(state.x - self.goal[0], state.y - self.goal[1]) <= \
            self.options.xy_goal_tolerance

    def _blocked_reason(self, state: RobotState, now: float) -> tuple[NavReason, str] | None:
        o = self.options
        last = getattr(self.controller, "last", None)
        if last is not None and last.n_admissible == 0:
            if self._blocked_since is None:
                self._blocked_since = now
            if now - self._blocked_since >= o.blocked_timeout:
                return NavReason.NO_ADMISSIBLE_COMMAND, (f"no admissible command for "
                                                 f"{now - self._blocked_since:.1f} s")
        else:
            self._blocked_since = None
        rx, ry, rt = self._ref
        if math.hypot(state.x - rx, state.y - ry) >= o.progress_distance:
            self._ref = (state.x, state.y, now)
        elif now - rt >= o.progress_timeout:
            return NavReason.NO_PROGRESS, (f"moved less than {o.progress_distance} m in "
                                   f"{now - rt:.1f} s")
        best, best_t = self._best
        if self._remaining <= best - o.progress_distance:
            self._best = (self._remaining, now)
        elif now - best_t >= o.oscillation_timeout:
            return NavReason.OSCILLATION, (f"the distance remaining did not shrink by "
                                   f"{o.progress_distance} m in {now - best_t:.1f} s")
        return None

    def _rotation_shim(self, state: RobotState, command: Twist, now: float) -> Twist:
        """Rotate in place while the local goal is too far off the heading (module docstring);
        each takeover is counted and (rate-limited) reported."""
        threshold = self.options.rotate_threshold
        if threshold is None or self.waypoints is None:
            return command
        gx, gy = self.waypoints[min(self._index, len(self.waypoints) - 1)]
        if math.hypot(gx - state.x, gy - state.y) <= self.dwa_options.switching_radius:
            self._rotating = False
            return command
        err = _wrap(math.atan2(gy - state.y, gx - state.x) - state.theta)
        was = self._rotating
        limit = self.options.align_tolerance if was else threshold
        self._rotating = abs(err) > limit
        if self._rotating and not was:
            self.rotations += 1
            self._intervened(now, EventKind.ROTATE, f"rotation shim: turning in place "
                                                    f"{math.degrees(err):.0f} deg to the key point")
        return self._ramp(state, 0.0, self._turn_rate(err)) if self._rotating else command

    def _guard(self, state: RobotState, command: Twist, sensed: list[Obstacle],
               now: float) -> Twist:
        """``command``, or the hardest braking when it cannot stop clear (module docstring);
        each replaced command is counted and (rate-limited) reported."""
        margin = self.options.guard_margin
        if margin is None or not sensed or (command.linear_x == 0.0 and state.v == 0.0):
            return command
        o = self.dwa_options
        h = 0.5 * o.dt
        vc, wc = command.linear_x, command.angular_z
        k = np.arange(1, math.ceil(abs(vc) / (o.max_decel * h) - 1e-9) + 1)
        va = np.concatenate([[0.5 * (state.v + vc)] * 2,
                             np.sign(vc) * np.maximum(abs(vc) - o.max_decel * h * k, 0.0)])
        wa = np.concatenate([[0.5 * (state.omega + wc)] * 2,
                             np.sign(wc) * np.maximum(abs(wc) - o.max_yaw_decel * h * k, 0.0)])
        theta = state.theta + np.concatenate([[0.0], np.cumsum(wa[:-1] * h)])
        half = 0.5 * wa * h
        chord = va * h * np.sinc(half / np.pi)
        x = state.x + np.concatenate([[0.0], np.cumsum(chord * np.cos(theta + half))])
        y = state.y + np.concatenate([[0.0], np.cumsum(chord * np.sin(theta + half))])
        obs = self._sensed
        clearance = (np.hypot(x[:, None] - obs[:, 0], y[:, None] - obs[:, 1])
                     - obs[:, 2]).min(axis=1)
        limit = min(o.robot_radius + margin, float(clearance[0]))
        if float(clearance[1:].min()) >= limit - 1e-9:
            return command
        self.guard_interventions += 1
        self._intervened(now, EventKind.GUARD, f"collision guard: braking, ({vc:.2f} m/s, "
                                               f"{wc:.2f} rad/s) would not stop clear")
        return self._ramp(state, 0.0, command.angular_z)

    def _reset_progress(self, state: RobotState, now: float) -> None:
        self._blocked_since = None
        self._ref = (state.x, state.y, now)
        self._best = (self._remaining, now)

    def _rear_clear(self, state: RobotState, sensed: list[Obstacle]) -> bool:
        """Whether the footprint can move ``backoff_speed`` x 1 s (at least 5 cm) backwards."""
        o = self.dwa_options
        reach = max(0.05, self.options.backoff_speed)
        s = np.linspace(0.0, reach, 4)
        px = state.x - s * math.cos(state.theta)
        py = state.y - s * math.sin(state.theta)
        need = o.robot_radius + 0.5 * o.safety_margin
        if np.any(self.control_grid.clearance_at(np.column_stack([px, py])) < need):
            return False
        return all(np.min(np.hypot(px - ob.x, py - ob.y)) - ob.radius >= need for ob in sensed)

    def _start_recovery(self, state: RobotState, sensed: list[Obstacle], now: float,
                        reason: NavReason, message: str) -> Twist:
        self._event(now, EventKind.BLOCKED, message, reason)
        if self.recoveries >= self.options.max_recoveries:
            self._fail(now, NavReason.TOO_MANY_RECOVERIES,
                       f"blocked again ({message}) after {self.recoveries} recoveries")
            return self._ramp(state, 0.0, 0.0)
        self.recoveries += 1
        self._reason, self._message = reason, message
        self._event(now, EventKind.RECOVERY,
                    f"recovery {self.recoveries}: back off, re-plan, rotate", reason)
        self._mode = "backoff"
        self._phase_start = now
        self._backoff_from = (state.x, state.y)
        return self._backoff(state, sensed, now)

    # ------------------------------------------------------------ helpers
    def _track_key_points(self, now: float) -> None:
        index = self.controller.current_index
        for k in range(self._index + 1, index + 1):
            self._event(now, EventKind.KEY_POINT, f"key point {k} is the local goal now",
                        key_point=k)
        self._index = index

    def _update_remaining(self, state: RobotState) -> None:
        if self.waypoints is None:
            return
        i = min(self._index, len(self.waypoints) - 1)
        wx, wy = self.waypoints[i]
        self._remaining = math.hypot(wx - state.x, wy - state.y) + float(self._suffix[i])

    def _path_heading(self, state: RobotState) -> float:
        """Bearing to the first waypoint beyond the switching radius (the goal at the end)."""
        assert self.waypoints is not None
        d = np.hypot(self.waypoints[:, 0] - state.x, self.waypoints[:, 1] - state.y)
        ahead = np.nonzero(d > self.dwa_options.switching_radius)[0]
        i = int(ahead[0]) if ahead.size else len(self.waypoints) - 1
        return math.atan2(self.waypoints[i, 1] - state.y, self.waypoints[i, 0] - state.x)

    def _turn_rate(self, err: float) -> float:
        """Rotation speed towards a heading error ``err`` that can still stop on it."""
        o = self.dwa_options
        rate = min(self.options.recovery_yaw_rate, o.max_yaw_rate,
                   math.sqrt(2.0 * o.max_yaw_decel * abs(err)), abs(err) / o.dt)
        return math.copysign(rate, err)

    def _ramp(self, state: RobotState, v: float, omega: float) -> Twist:
        """``(v, omega)`` clipped into the dynamic window of the current velocities."""
        o = self.dwa_options
        v_lo, v_hi = reachable(state.v, o.max_accel, o.max_decel, o.dt)
        w_lo, w_hi = reachable(state.omega, o.max_yaw_accel, o.max_yaw_decel, o.dt)
        return Twist(float(np.clip(v, v_lo, v_hi)), float(np.clip(omega, w_lo, w_hi)))

    def _event(self, now: float, kind: EventKind, message: str, reason: NavReason | None = None,
               key_point: int = -1) -> None:
        self._events.append(NavEvent(now, kind, message, reason, key_point))

    def _intervened(self, now: float, kind: EventKind, message: str) -> None:
        """An event for a safety layer's takeover, at most one per ``event_interval``."""
        count = self._throttle.due(kind, now)
        if count:
            self._event(now, kind, message if count == 1 else f"{message} ({count} times "
                                                              f"since the last event)")

    def _fail(self, now: float, reason: NavReason, message: str,
              field: str | None = None) -> None:
        self._mode = "failed"
        self._reason, self._message, self._field = reason, message, field
        self._event(now, EventKind.FAILED, message, reason)

    def _result(self, command: Twist) -> NavStep:
        return NavStep(command, self.status, self.plan)


def _cells(grid: GridMap, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cell indices of finite world points ``(N, 2)`` (the fast path of ``world_to_cell``)."""
    c = np.floor((points - grid.origin[:2]) / grid.resolution).astype(np.int64)
    return c[:, 0], c[:, 1]


def _wrap(angle: float) -> float:
    return math.remainder(angle, math.tau)
