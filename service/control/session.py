"""One robot's navigation session: the fusion navigator stepped at the control rate on its own
thread, one velocity command, one status and one route ahead (for the traffic rule of the
other replicas, :mod:`service.control.fleet`) per control period. The sessions of one control
plane step through one :class:`~service.control.gate.StepGate`: one at a time in arrival order,
a slow step (a re-plan) delaying the others by at most the gate's ``patience``.

Timing. The session steps as soon as fresh odometry arrives, at most once per period: after a
step, odometry arriving within the next ``0.8 * period`` is stepped on when they have passed
(odometry faster than the control rate, or a step that started late at the gate); when none
arrives within ``1.2 * period`` of the last step, it steps on the latest odometry it has (so
commands keep flowing at the control rate even if odometry is late or slower). A period with no
command (the gap between two commands above ``1.5 * period``) counts as missed.

Safety. When the odometry is older than ``odom_timeout`` or the robot's liveliness token is gone,
the session publishes a zero command and ends ``failed`` with reason ``ROBOT_LOST``. Every end
(goal reached, failure, cancel) publishes a zero command, except a replacement by a new goal,
whose session takes over the command stream at once. The navigator gets the latest obstacle
report with its receive time and applies the stale-sensing rule itself
(:mod:`service.core.nav.sensing`: a stale stream brakes and holds the robot, ``paused`` with
``SENSOR_STALE``; a lost one fails the navigation with ``SENSOR_LOST``), as the offline
simulation does.
"""

from __future__ import annotations

import logging
import math
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import zenoh

from link.codec import JSON, encode, twist_to_cdr
from link.keys import KeySpace, ros2_cmd_vel
from schemas.base import Point2D
from schemas.robot import (
    EventKind,
    Goal,
    NavEvent,
    NavigationStatus,
    NavReason,
    NavState,
    TrajectoryPoint,
    Vector3,
    VelocityCommand,
)
from service import convert
from service.core import GridMap, Obstacle, RobotState, Twist
from service.core.dwa import clip_command
from service.core.nav.interventions import Interventions
from service.core.nav.navigator import FusionNavigator, NavStatus, NavStep
from service.core.traffic import Route, must_hold, outside, route_of

from .gate import StepGate
from .registry import RobotRecord

if TYPE_CHECKING:
    from .fleet import FleetView

log = logging.getLogger(__name__)

ROBOT_LOST, CANCELLED, REPLACED = NavReason.ROBOT_LOST, NavReason.CANCELLED, NavReason.REPLACED
MAX_EVENTS = 200
MAX_TRAJECTORY = 20_000
MAX_REACTIONS = 10_000


@dataclass(frozen=True)
class SessionTiming:
    """period: control period [s]; odom_timeout: odometry older than this [s] means the robot
    is lost."""

    period: float = 0.1
    odom_timeout: float = 0.5


class Channel(Protocol):
    """What a :class:`NavigationSession` publishes through: a :class:`CommandChannel`, or a
    channel that publishes nothing (``coordination.DryChannel``)."""

    last: VelocityCommand | None

    def send(self, command: Twist) -> VelocityCommand | None: ...

    def publish_status(self, status: NavigationStatus) -> None: ...

    def publish_route(self, route: Route, session_id: str, map_id: str | None) -> None: ...


class CommandChannel:
    """The velocity command stream to one robot: JSON ``VelocityCommand`` on its ``cmd_vel``
    key with one ``seq`` per robot across sessions, and optionally the same command as a ROS 2
    ``Twist`` (CDR) on ``{ros2_namespace}/cmd_vel``; next to it the robot's status and its
    route ahead (``RouteAhead``, for the other replicas' traffic rule; only with ``routes``: a
    robot that does not follow the rule must not look as if it did). Each command and route
    carries ``epoch``, the robot's controller lease; past ``valid_until`` [``clock`` s] the
    channel is fenced and publishes nothing (the coordinator moves it on with every lease
    renewal)."""

    def __init__(self, session: zenoh.Session, keys: KeySpace, robot_id: str, source: str,
                 ros2_namespace: str | None = None, *, routes: bool = True,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.source = source
        self.seq = 0
        self.epoch = 0
        self.valid_until = math.inf
        self.clock = clock
        self.last: VelocityCommand | None = None  # read by the live feed
        self._lock = threading.Lock()
        options: dict[str, Any] = dict(express=True,
                                       congestion_control=zenoh.CongestionControl.DROP,
                                       priority=zenoh.Priority.REAL_TIME)
        self._json = session.declare_publisher(keys.cmd_vel(robot_id), encoding=JSON, **options)
        self._cdr = (None if ros2_namespace is None else session.declare_publisher(
            ros2_cmd_vel(ros2_namespace), encoding=zenoh.Encoding.APPLICATION_CDR, **options))
        self._status = session.declare_publisher(keys.status(robot_id), encoding=JSON,
                                                 express=True)
        self._route = (session.declare_publisher(keys.route(robot_id), encoding=JSON,
                                                 express=True) if routes else None)
        self._route_seq = 0

    @property
    def fenced(self) -> bool:
        """Past ``valid_until`` (the ``clock`` time the controller lease may have expired by):
        this replica may have lost the robot, so it publishes nothing."""
        return self.clock() > self.valid_until

    def send(self, command: Twist) -> VelocityCommand | None:
        """Publish ``command`` with the next sequence number and the lease ``epoch``; nothing
        (``None``) when :attr:`fenced`."""
        with self._lock:
            if self.fenced:
                return None
            self.seq += 1
            msg = VelocityCommand(seq=self.seq, stamp=time.time(), source=self.source,
                                  epoch=self.epoch, linear=Vector3(x=command.linear_x),
                                  angular=Vector3(z=command.angular_z))
            self._json.put(encode(msg))
            self.last = msg
            if self._cdr is not None:
                self._cdr.put(twist_to_cdr((command.linear_x, 0.0, 0.0),
                                           (0.0, 0.0, command.angular_z)))
        return msg

    def publish_status(self, status: NavigationStatus) -> None:
        if not self.fenced:
            self._status.put(encode(status))

    def publish_route(self, route: Route, session_id: str, map_id: str | None) -> None:
        """Publish the route ahead (:func:`~service.core.traffic.route_of`) of the navigation
        ``session_id`` on ``map_id``, unless
        :attr:`fenced` (or made without ``routes``)."""
        if self._route is None or self.fenced:
            return
        self._route_seq += 1
        self._route.put(encode(convert.route_ahead(
            *route, seq=self._route_seq, stamp=time.time(), source=self.source,
            epoch=self.epoch, session_id=session_id, map_id=map_id)))

    def close(self) -> None:
        for pub in (self._json, self._cdr, self._status, self._route):
            if pub is not None:
                pub.undeclare()


class NavigationSession:
    """Drives ``record``'s robot with ``navigator`` through ``channel``. Construct with the
    result of the navigator's first step (the plan, made by the caller), then :meth:`start`.

    ``reaction`` holds the latest odometry-in -> command-out delays [s] of the steps that fresh
    odometry triggered (not those of early odometry held for its period). Publishing is
    serialised with the end of the session, so no command ever follows the final zero command.
    """

    def __init__(self, record: RobotRecord, navigator: FusionNavigator, first: NavStep,
                 state: RobotState, channel: Channel, timing: SessionTiming, *,
                 clock: Callable[[], float] = time.monotonic,
                 gate: StepGate | None = None, session_id: str | None = None,
                 fleet: Callable[[str], FleetView] | None = None,
                 map_id: str | None = None) -> None:
        self.record = record
        self.map_id = map_id
        self.robot_id = record.robot_id
        self.session_id = session_id or uuid.uuid4().hex[:12]
        self.navigator = navigator
        self.channel = channel
        self.timing = timing
        self.clock = clock
        self.gate = gate or StepGate()
        self.fleet = fleet
        self.reaction: deque[float] = deque(maxlen=MAX_REACTIONS)
        self.radius = navigator.dwa_options.robot_radius
        self.started = state.stamp
        g = navigator.goal
        self.goal = Goal(x=g[0], y=g[1], theta=navigator.goal_yaw)
        self.events: list[NavEvent] = []
        self.trajectory: list[TrajectoryPoint] = []
        self.travelled = 0.0
        self.min_clearance = math.inf
        self.missed = 0
        self._seq = 0
        self._stride = 1
        self._steps = 0
        self._index = 0
        self._remaining = math.inf
        self._last: RobotState | None = None
        self._last_command_at: float | None = None
        self._final = False
        self._publish = threading.Lock()
        self._stop = threading.Event()
        self._stop_reason: str = CANCELLED
        self._thread = threading.Thread(target=self._run, name=f"nav-{self.robot_id}",
                                        daemon=True)
        self._nav_status: NavStatus = first.status
        status = self._apply(first, state, [])
        assert status is not None  # only an ended session publishes nothing
        self.status: NavigationStatus = status
        if navigator.done:  # e.g. already at the goal
            self._finish_as_navigator()

    # ------------------------------------------------------------------ control
    def start(self) -> None:
        self._thread.start()

    @property
    def final(self) -> bool:
        return self._final

    def stop(self, reason: str = CANCELLED, timeout: float = 5.0) -> NavigationStatus:
        """End the session (``CANCELLED`` or ``REPLACED``) and wait for its thread (at most
        ``timeout`` s; a step still running then publishes nothing more)."""
        self._stop_reason = reason
        self._stop.set()
        self.record.wake.set()
        if self._thread.ident:
            self._thread.join(timeout)
        self._finish(NavState.CANCELLED, reason, _stop_message(reason))
        return self.status

    @property
    def interventions(self) -> Interventions:
        """The safety layers' counts so far (collision guard, rotation shim, recoveries, time
        held on a stale obstacle stream)."""
        return self._nav_status.interventions

    def path(self) -> list[Point2D]:
        """The waypoints being followed (after the latest re-plan)."""
        waypoints = self.navigator.waypoints
        return [] if waypoints is None else [Point2D(x=x, y=y) for x, y in waypoints.tolist()]

    # ------------------------------------------------------------------ loop
    def _run(self) -> None:
        period, timeout = self.timing.period, self.timing.odom_timeout
        last_step = self.clock()
        held = False  # early odometry waiting for its step (not a reaction to it)
        rec = self.record
        try:
            while not self._final:
                rec.wake.wait(max(0.0, last_step + 1.2 * period - self.clock()))
                now = self.clock()
                if self._stop.is_set():
                    self._finish(NavState.CANCELLED, self._stop_reason,
                                 _stop_message(self._stop_reason))
                elif rec.gone or now - rec.odom_at > timeout:
                    why = ("its liveliness token disappeared" if rec.gone else
                           f"no odometry for {now - rec.odom_at:.2f} s")
                    self._finish(NavState.FAILED, ROBOT_LOST, f"robot {self.robot_id} lost: {why}")
                elif now - last_step < 0.8 * period:  # early odometry waits its turn
                    self._stop.wait(last_step + 0.8 * period - now)
                    held = True
                else:
                    triggered, arrived = rec.wake.is_set() and not held, rec.odom_at
                    rec.wake.clear()
                    held = False
                    with self.gate.step():  # the period counts from when the step starts
                        last_step = self.clock()
                        self.step(last_step, arrived if triggered else None)
        except Exception:  # a bug must still stop the robot
            log.exception("navigation session of robot %s crashed", self.robot_id)
            self._finish(NavState.FAILED, NavReason.INTERNAL_ERROR,
                         "the navigation session crashed")

    def step(self, now: float, arrived: float | None = None) -> None:
        """One control period at ``now`` [s, session clock]: step, publish command and status;
        ``arrived``: when the odometry that triggered the step came in."""
        odom = self.record.odometry()
        if odom is None:
            return
        state = convert.robot_state(odom, now)
        obstacles, sensed_at = self._sensed()
        others, hold = self._traffic(state, now)
        obstacles = outside(obstacles, others)
        result = self.navigator.step(state, obstacles, now, sensed_at, hold=hold, agents=others)
        usable = obstacles if self.navigator.sensor.usable(now, sensed_at) else []
        status = self._apply(result, state, usable, arrived)
        if status is not None:
            self.status = status
            if self.navigator.done:
                self._finish_as_navigator()

    def _traffic(self, state: RobotState, now: float) -> tuple[list[Obstacle], str | None]:
        """The other robots on the map as moving obstacles, and the reason to hold (yielding)
        when the traffic rule says so and the robot is within braking distance of its hold
        point; a deadlock decision re-plans around the robots it waited for."""
        if self.fleet is None:
            return [], None
        view = self.fleet(self.robot_id)
        decision = view.decision
        if decision.replan_around:
            self.navigator.replan_around(state, now, "deadlock with " + ", ".join(
                decision.replan_around) + ": re-planning around them", view.around)
            return view.obstacles, None
        if decision.yielding and must_hold(state.v, self.navigator.dwa_options.max_decel,
                                           self.timing.period, decision.hold_at):
            return view.obstacles, f"yielding to {decision.yield_to} ({decision.kind})"
        return view.obstacles, None

    def _sensed(self) -> tuple[list[Obstacle], float | None]:
        """The robot's latest obstacle report and when it arrived [s, session clock] (``None``
        before any)."""
        report = self.record.obstacles()
        if report is None:
            return [], None
        return convert.sensed_obstacles(report), self.record.obstacles_at

    # ------------------------------------------------------------------ helpers
    def _apply(self, result: NavStep, state: RobotState, obstacles: list[Obstacle],
               arrived: float | None = None) -> NavigationStatus | None:
        """Publish ``result``'s command, record the state, publish and return the status
        (``None``, publishing nothing, once the session has ended)."""
        with self._publish:
            if self._final:
                return None
            self.channel.send(clip_command(result.command, self.navigator.dwa_options))
            sent = self.clock()
        if arrived is not None:
            self.reaction.append(sent - arrived)
        if self._last_command_at is not None:
            gap = sent - self._last_command_at
            if gap > 1.5 * self.timing.period:
                self.missed += max(1, round(gap / self.timing.period) - 1)
        self._last_command_at = sent
        self._record_state(state, obstacles)
        self._index = result.status.current_key_point
        self._remaining = result.status.distance_remaining
        wall = time.time()
        new_events = [convert.nav_event(e, wall) for e in result.status.events]
        self.events = (self.events + new_events)[-MAX_EVENTS:]
        self._nav_status = result.status
        status = self._status(new_events)
        self.channel.publish_status(status)
        self.channel.publish_route(route_of(self.navigator), self.session_id, self.map_id)
        return status

    def _record_state(self, state: RobotState, obstacles: list[Obstacle]) -> None:
        """Odometer, clearance (map and sensed obstacles) and the decimated trajectory."""
        if self._last is not None:
            self.travelled += math.hypot(state.x - self._last.x, state.y - self._last.y)
        self._last = state
        clearance = _map_clearance(self.navigator.grid, state.x, state.y)
        for o in obstacles:
            clearance = min(clearance, math.hypot(o.x - state.x, o.y - state.y) - o.radius)
        self.min_clearance = min(self.min_clearance, clearance - self.radius)
        if self._steps % self._stride == 0:
            self.trajectory.append(TrajectoryPoint(t=state.stamp - self.started, x=state.x,
                                                   y=state.y, theta=state.theta, v=state.v,
                                                   omega=state.omega))
            if len(self.trajectory) >= MAX_TRAJECTORY:
                self.trajectory = self.trajectory[::2]
                self._stride *= 2
        self._steps += 1

    def _status(self, events: list[NavEvent], **override: object) -> NavigationStatus:
        """The status: the navigator's part (:func:`convert.status_fields`, with ``override``
        of the session's own ends, the message completed by the robot record's
        :meth:`~service.control.registry.RobotRecord.explain`), the session's figures and
        ``events``."""
        nav = self.navigator
        waypoints = nav.waypoints if nav.waypoints is not None else np.zeros((0, 2))
        i = self._index
        key_point = (Point2D(x=float(waypoints[i][0]), y=float(waypoints[i][1]))
                     if 0 <= i < len(waypoints) else None)
        self._seq += 1
        fields = {**convert.status_fields(self._nav_status), **override}
        fields["message"] = self.record.explain(fields["reason"], fields["message"])
        return NavigationStatus(
            robot_id=self.robot_id, session_id=self.session_id, seq=self._seq, stamp=time.time(),
            **fields, goal=self.goal,
            current_key_point=i, waypoints=len(waypoints), key_point=key_point,
            distance_remaining=self._remaining if math.isfinite(self._remaining) else None,
            elapsed=(self._last.stamp - self.started) if self._last is not None else 0.0,
            travelled=self.travelled,
            min_clearance=self.min_clearance if math.isfinite(self.min_clearance) else None,
            replans=nav.replans, recoveries=nav.recoveries, missed_periods=self.missed,
            events=events)

    def _finish_as_navigator(self) -> None:
        """End as the navigator did (succeeded or failed, with its reason and field)."""
        status = convert.status_fields(self._nav_status)
        self._finish(status["state"], status["reason"], status["message"], status["field"])

    def _finish(self, state: NavState, reason: str | None, message: str | None,
                field: str | None = None) -> None:
        """The final zero command (unless replaced by a new goal's session, which takes over
        the command stream) and status; only the first call acts."""
        with self._publish:
            if self._final:
                return
            self._final = True
            if reason != REPLACED:
                self.channel.send(Twist())
        kind = {NavState.SUCCEEDED: EventKind.SUCCEEDED, NavState.CANCELLED: EventKind.CANCELLED
                }.get(state, EventKind.ROBOT_LOST if reason == ROBOT_LOST else EventKind.FAILED)
        already = bool(self.events) and self.events[-1].kind == kind
        events = [] if already else [NavEvent(stamp=time.time(), kind=kind,
                                              message=message or kind, reason=reason)]
        self.events = (self.events + events)[-MAX_EVENTS:]
        self.status = self._status(events, state=state, reason=reason, message=message,
                                   field=field)
        self.channel.publish_status(self.status)
        if reason != REPLACED:  # no route ahead any more (a new goal's session sends its own)
            self.channel.publish_route(Route(None, self.navigator.dwa_options.max_speed, 0.0),
                                       self.session_id, self.map_id)
        log.info("robot %s session %s ended %s (%s)", self.robot_id, self.session_id,
                 state.value, reason)


def _map_clearance(grid: GridMap, x: float, y: float) -> float:
    """:meth:`GridMap.clearance_at` of the one point ``(x, y)`` [m] in plain Python, the same
    operations in the same order (the array version spends ~50 us on numpy call overhead for a
    single point, once per robot and control period)."""
    clr = grid.clearance
    h, w = clr.shape
    ox, oy = grid.origin[0], grid.origin[1]
    res = grid.resolution
    cx, cy = math.floor((x - ox) / res), math.floor((y - oy) / res)
    if not (0 <= cx < w and 0 <= cy < h) or grid.occupied[cy, cx]:
        return 0.0
    gx = min(max((x - ox) / res - 0.5, 0.0), w - 1.0)
    gy = min(max((y - oy) / res - 0.5, 0.0), h - 1.0)
    x0, y0 = min(math.floor(gx), max(w - 2, 0)), min(math.floor(gy), max(h - 2, 0))
    x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
    fx, fy = gx - x0, gy - y0
    c00, c10 = min(float(clr[y0, x0]), 1e9), min(float(clr[y0, x1]), 1e9)
    c01, c11 = min(float(clr[y1, x0]), 1e9), min(float(clr[y1, x1]), 1e9)
    return (c00 * (1 - fx) * (1 - fy) + c10 * fx * (1 - fy)
            + c01 * (1 - fx) * fy + c11 * fx * fy)


def _stop_message(reason: str) -> str:
    return "replaced by a new goal" if reason == REPLACED else "cancelled"
