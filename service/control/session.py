"""One robot's navigation session: the fusion navigator stepped once per control period by the
control plane's loop (:mod:`service.control.loop`), one velocity command per step, and the
navigation's status and route ahead (for the traffic rule of the other replicas,
:mod:`service.control.fleet`) when they change or are due.

Publishing. The command goes out every step, as JSON of a fixed layout
(:func:`link.codec.velocity_command_json`: what the ``VelocityCommand`` model encodes to,
without building one per step), stamped just before the put, with ``odom_stamp``, the stamp of
the odometry it answers. The status goes out when what it says changes (state, reason, message,
sensing, warning, key point, path, counts, missed periods, events) and otherwise every
``SessionTiming.status_interval`` (the progress figures: elapsed, travelled, distance
remaining); the route ahead when its path or key point changes and otherwise every
``route_interval`` (0.4 ``odom_timeout``: the other replicas count a route for ``odom_timeout``
after they hear it, so one lost refresh does not drop it). Neither is encoded when no one
subscribes (Zenoh's matching status: a put would reach no one); the status model is built
only to be published or read (:attr:`NavigationSession.status`).

Safety. When the odometry is older than ``odom_timeout`` the session holds the robot: a zero
command at once and at every step without fresh odometry, the navigator not stepped, ``paused``
with reason ``ODOM_STALE`` (event ``odom_stale``; ``odom_fresh`` when odometry returns and the
navigation resumes), as a stale obstacle stream holds it. When the odometry is older than
``lost_timeout`` or the robot's liveliness token is gone, the session publishes a zero command
and ends ``failed`` with reason ``ROBOT_LOST``. Every end
(goal reached, failure, cancel) publishes a zero command, except a replacement by a new goal,
whose session takes over the command stream at once. The navigator gets the latest obstacle
report with its receive time and applies the stale-sensing rule itself
(:mod:`service.core.nav.sensing`: a stale stream brakes and holds the robot, ``paused`` with
``SENSOR_STALE``; a lost one fails the navigation with ``SENSOR_LOST``), as the offline
simulation does.

Ordering. A step publishes its command at once, its status and route when the control loop
settles it (:meth:`NavigationSession.settle`, once every robot of the pass has its command).
Commands, statuses, routes and the session's end are published under the session's own lock
(a non-blocking Zenoh put each: express, dropped under congestion, except the final zero
command and the final status, which wait for the queue: a robot must not miss its stop), so no
command and no status ever follows the final zero command and the final status, whichever
thread ends the session (the loop, a cancel, a takeover).
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import zenoh

from link.codec import JSON, encode, twist_to_cdr, velocity_command_json
from link.config import heard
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
from service.core.nav.guard import stops_clear
from service.core.nav.interventions import Interventions
from service.core.nav.memory import Returns, circle_array
from service.core.nav.navigator import FusionNavigator, NavStatus, NavStep
from service.core.nav.options import reverse_limit
from service.core.traffic import Route, must_hold, route_of

from .registry import RobotRecord

if TYPE_CHECKING:
    from .fleet import FleetView

log = logging.getLogger(__name__)

ROBOT_LOST, CANCELLED, REPLACED = NavReason.ROBOT_LOST, NavReason.CANCELLED, NavReason.REPLACED
MAX_EVENTS = 200
MAX_TRAJECTORY = 20_000
MAX_REACTIONS = 10_000
LATE_HOLD = 1.5
"""A command that may be executed for more than this many periods (:meth:`NavigationSession.
_late_guard`) is checked by the collision guard for that long."""
RECENT_GAPS = 10
"""The gaps between commands that predict the next one (the largest of them)."""


@dataclass(frozen=True)
class SessionTiming:
    """period: control period [s]; odom_timeout: odometry older than this [s] holds the robot
    (zero commands, ``paused`` ``ODOM_STALE``); lost_timeout: odometry older than this [s]
    means the robot is lost (``failed`` ``ROBOT_LOST``). 5 s, as the obstacle stream's
    ``sensor_lost_timeout``: on an overloaded host the robots' own processes stall too (100
    simulated robots over 2 control workers on 2 busy cores: ticks 1.3 s apart), and a stall
    of a second or two must pause the navigations, not end them; the robot gets zero commands
    from ``odom_timeout`` on, so the stop is as prompt as before, and a robot whose liveliness
    token goes is lost at once. status_interval: the longest time between two published
    statuses of a navigation [s] (a change goes out at once); command_timeout: the robots'
    watchdog [s] (``docs/robots.md``: a robot executes its latest command until a newer one
    comes, at most this long), the longest a command can be executed for."""

    period: float = 0.1
    odom_timeout: float = 0.5
    lost_timeout: float = 5.0
    status_interval: float = 0.5
    command_timeout: float = 0.5

    @property
    def route_interval(self) -> float:
        """The longest time between two published routes ahead [s]: 0.4 ``odom_timeout``."""
        return ROUTE_SHARE * self.odom_timeout


ROUTE_SHARE = 0.4
"""A route ahead is refreshed every this share of ``odom_timeout`` (the others count it that
long)."""


class Channel(Protocol):
    """What a :class:`NavigationSession` publishes through: a :class:`CommandChannel`, or a
    channel that publishes nothing (``coordination.DryChannel``)."""

    @property
    def last(self) -> VelocityCommand | None: ...

    def send(self, command: Twist, final: bool = False,
             odom_stamp: float | None = None) -> None: ...

    def publish_status(self, status: NavigationStatus, final: bool = False) -> None: ...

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
        self._source_json = json.dumps(source)
        self._sent: tuple[int, float, int, float, float, float | None] | None = None
        self._last: tuple[object, VelocityCommand | None] = (None, None)
        self._lock = threading.Lock()
        options: dict[str, Any] = dict(express=True,
                                       congestion_control=zenoh.CongestionControl.DROP,
                                       priority=zenoh.Priority.REAL_TIME)
        self._session = session
        self._json = session.declare_publisher(keys.cmd_vel(robot_id), encoding=JSON, **options)
        self._cdr = (None if ros2_namespace is None else session.declare_publisher(
            ros2_cmd_vel(ros2_namespace), encoding=zenoh.Encoding.APPLICATION_CDR, **options))
        self._status = session.declare_publisher(keys.status(robot_id), encoding=JSON,
                                                 express=True)
        self._route = (session.declare_publisher(
            keys.route(robot_id), encoding=JSON, express=True,
            allowed_destination=zenoh.Locality.REMOTE) if routes else None)
        self._route_seq = 0

    @property
    def fenced(self) -> bool:
        """Past ``valid_until`` (the ``clock`` time the controller lease may have expired by):
        this replica may have lost the robot, so it publishes nothing."""
        return self.clock() > self.valid_until

    @property
    def last(self) -> VelocityCommand | None:
        """The latest command sent (read by the live feed; built when read)."""
        sent, (of, model) = self._sent, self._last
        if sent is None or of is sent:
            return model
        seq, stamp, epoch, v, w, odom = sent
        model = VelocityCommand(seq=seq, stamp=stamp, source=self.source, epoch=epoch,
                                linear=Vector3(x=v), angular=Vector3(z=w), odom_stamp=odom)
        self._last = (sent, model)
        return model

    def send(self, command: Twist, final: bool = False,
             odom_stamp: float | None = None) -> None:
        """Publish ``command`` with the next sequence number, the lease ``epoch`` and the
        stamp of the odometry it answers (``odom_stamp``), stamped just before the put;
        nothing when :attr:`fenced`. A ``final`` command (a session's last zero) is not
        dropped under congestion, on either key (JSON and the ROS 2 copy): it waits for the
        queue (Zenoh's congestion control BLOCK, bounded by the link's ``wait_before_close``)
        where every other command is dropped."""
        v, w = float(command.linear_x), float(command.angular_z)
        with self._lock:
            if self.fenced:
                return
            self.seq += 1
            stamp = time.time()
            self._put(self._json, velocity_command_json(
                self.seq, stamp, self._source_json, self.epoch, v, w, odom_stamp), final)
            self._sent = (self.seq, stamp, self.epoch, v, w, odom_stamp)
            if self._cdr is not None:
                self._put(self._cdr, twist_to_cdr((v, 0.0, 0.0), (0.0, 0.0, w)), final)

    def publish_status(self, status: NavigationStatus, final: bool = False) -> None:
        """Publish ``status`` unless :attr:`fenced` or no one subscribes; a ``final`` one, as
        :meth:`send`'s, is not dropped under congestion."""
        if not self.fenced and heard(self._status):
            self._put(self._status, encode(status), final)

    def _put(self, publisher: zenoh.Publisher, payload: bytes, final: bool) -> None:
        """``publisher.put``; a ``final`` payload on the publisher's key, encoding and priority
        (express) with congestion control BLOCK instead."""
        if not final:
            publisher.put(payload)
            return
        self._session.put(publisher.key_expr, payload, encoding=publisher.encoding,
                          priority=publisher.priority, express=True,
                          congestion_control=zenoh.CongestionControl.BLOCK)

    def publish_route(self, route: Route, session_id: str, map_id: str | None) -> None:
        """Publish the route ahead (:func:`~service.core.traffic.route_of`) of the navigation
        ``session_id`` on ``map_id``, unless :attr:`fenced`, made without ``routes`` or no
        other session subscribes (this service's own fleet view reads its sessions)."""
        if self._route is None or self.fenced or not heard(self._route):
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
    result of the navigator's first step (the plan, made by the caller), then hand it to the
    plane's :class:`~service.control.loop.ControlLoop`, which calls :meth:`step` once per
    control period.

    ``fleet(robot_id, at)``: the fleet view of the robot standing at ``at`` [m] (fleet
    awareness; ``None``: off). ``reaction`` holds the latest odometry-in -> command-out delays
    [s] of the steps that fresh odometry triggered (not those of early odometry held for its
    period).
    """

    def __init__(self, record: RobotRecord, navigator: FusionNavigator, first: NavStep,
                 state: RobotState, channel: Channel, timing: SessionTiming, *,
                 clock: Callable[[], float] = time.monotonic, session_id: str | None = None,
                 fleet: Callable[..., FleetView] | None = None,
                 map_id: str | None = None) -> None:
        self.record = record
        self.map_id = map_id
        self.robot_id = record.robot_id
        self.session_id = session_id or uuid.uuid4().hex[:12]
        self.navigator = navigator
        self._max_reverse = reverse_limit(navigator.dwa_options, navigator.options)  # [m/s]
        self.channel = channel
        self.timing = timing
        self.clock = clock
        self.fleet = fleet
        self.reaction: deque[float] = deque(maxlen=MAX_REACTIONS)
        self.radius = navigator.dwa_options.robot_radius
        self.started = state.stamp
        g = navigator.goal
        self.goal = Goal(x=g[0], y=g[1], theta=navigator.goal_yaw)
        self.events: list[NavEvent] = []
        self._trajectory: list[tuple[float, float, float, float, float, float]] = []
        self.travelled = 0.0
        self.min_clearance = math.inf
        self.missed = 0
        self.last_step = clock()  # [s, clock] when the latest step started (the loop's)
        self.odom_used = record.odom_at  # receive time of the odometry the latest step used
        self.spent = (0.0, 0.0, 0.0)  # thread CPU [s] of the latest step: view, navigator, command
        self.timed = False  # whether :meth:`step` times its parts into ``spent``
        self._seq = 0
        self._stride = 1
        self._steps = 0
        self._index = 0
        self._remaining = math.inf
        self._last: RobotState | None = None
        self._last_command_at: float | None = None
        self._gaps: deque[float] = deque(maxlen=RECENT_GAPS)  # between the latest commands [s]
        self._final = False
        self._publish = threading.Lock()
        # the decoded report, its circles and their centres (N, 2)
        self._report: tuple[object, Returns, np.ndarray] | None = None
        o = navigator.dwa_options
        self._reach = o.max_speed * o.predict_time + o.robot_radius + o.safety_margin + \
            o.clearance_cap  # [m] how far another robot may matter to a step
        self._nav_status: NavStatus = first.status
        self._status_now: NavigationStatus | None = None  # built for the latest step (or end)
        self._step_events: list[NavEvent] = []  # the latest step's, for its status
        self._said: tuple[object, ...] | None = None  # what the latest published status said
        self._said_at = -math.inf  # when it went out [s, clock]
        self._routed: tuple[object, int] | None = None  # path and key point of the latest route
        self._routed_at = -math.inf
        self._unsettled: tuple[NavStep, RobotState, Sequence[Obstacle]] | None = None
        self._held_since: float | None = None  # [s, clock] held for stale odometry since
        self._resumed: list[NavEvent] = []  # ``odom_fresh``, for the next settled status
        if self._command(first.command):
            self._settle(first, state, [])
        if navigator.done:  # e.g. already at the goal
            self._finish_as_navigator()

    # ------------------------------------------------------------------ control
    @property
    def final(self) -> bool:
        return self._final

    @property
    def status(self) -> NavigationStatus:
        """The navigation's status after the latest step (built when first read or published
        after it; the final one once the session has ended)."""
        status = self._status_now
        if status is None:
            with self._publish:
                status = self._status_now
                if status is None:
                    status = self._status_now = self._status(self._step_events)
        return status

    @property
    def trajectory(self) -> list[TrajectoryPoint]:
        """The states driven through (decimated: at most ``MAX_TRAJECTORY``)."""
        return [TrajectoryPoint(t=t, x=x, y=y, theta=theta, v=v, omega=omega)
                for t, x, y, theta, v, omega in self._trajectory]

    def stop(self, reason: str = CANCELLED) -> NavigationStatus:
        """End the session (``CANCELLED`` or ``REPLACED``) at once: a step still running on
        the loop publishes nothing more."""
        self._finish(NavState.CANCELLED, reason, _stop_message(reason))
        return self.status

    def lost(self, now: float) -> str | None:
        """Why the robot is lost at ``now`` [s, clock] (``None``: it is not)."""
        rec = self.record
        if rec.gone:
            return "its liveliness token disappeared"
        if now - rec.odom_at > self.timing.lost_timeout:
            return f"no odometry for {now - rec.odom_at:.2f} s"
        return None

    @property
    def held(self) -> bool:
        """Whether the robot is held for stale odometry (module docstring)."""
        return self._held_since is not None

    def end_lost(self, why: str) -> None:
        self._finish(NavState.FAILED, ROBOT_LOST, f"robot {self.robot_id} lost: {why}")

    def end_crashed(self) -> None:
        self._finish(NavState.FAILED, NavReason.INTERNAL_ERROR,
                     "the navigation session crashed")

    @property
    def interventions(self) -> Interventions:
        """The safety layers' counts so far (collision guard, rotation shim, recoveries, time
        held on a stale obstacle stream)."""
        return self._nav_status.interventions

    def path(self) -> list[Point2D]:
        """The waypoints being followed (after the latest re-plan)."""
        waypoints = self.navigator.waypoints
        return [] if waypoints is None else [Point2D(x=x, y=y) for x, y in waypoints.tolist()]

    # ------------------------------------------------------------------ one step
    def step(self, now: float, arrived: float | None = None) -> None:
        """One control period at ``now`` [s, session clock]: step, publish command, status and
        route; ``arrived``: when the odometry that triggered the step came in (``None``: not a
        reaction to fresh odometry); the rest (status, route, records) waits for
        :meth:`settle`. With :attr:`timed`, the thread CPU time [s] of its parts goes to
        :attr:`spent` (view, navigator, command; else zeros: a ``time.thread_time`` is a
        system call of about a microsecond)."""
        cpu = time.thread_time if self.timed else _untimed
        self.settle()
        self.last_step = now
        self.odom_used = self.record.odom_at
        self.spent = (0.0, 0.0, 0.0)
        odom = self.record.odometry()
        if odom is None or self._final:
            return
        if now - self.record.odom_at > self.timing.odom_timeout:
            self._hold(now)
            return
        if self._held_since is not None:
            self._resume(now)
        c0 = cpu()
        state = convert.robot_state(odom, now)
        obstacles, sensed_at = self._sensed()
        others, hold, view = self._traffic(state, now)
        if view is not None and self._report is not None:
            obstacles = view.outside(obstacles, self._report[2])
        c1 = cpu()
        result = self.navigator.step(state, obstacles, now, sensed_at, hold=hold, agents=others)
        usable = obstacles if self.navigator.sensor.usable(now, sensed_at) else []
        result = self._late_guard(state, result, now, usable)
        c2 = cpu()
        if self._command(result.command, arrived, odom.stamp):
            self._unsettled = (result, state, usable)
        self.spent = (c1 - c0, c2 - c1, cpu() - c2)

    def settle(self) -> None:
        """The rest of the latest :meth:`step` after its command: the session's records, its
        status and route ahead when due, and its end when the navigator is done (nothing when
        settled already). The control loop settles the robots of a pass once each of them has
        its command, so that a robot's command does not wait for the statuses and routes of
        the robots stepped before it; a step settles the previous one first."""
        pending, self._unsettled = self._unsettled, None
        if pending is not None and self._settle(*pending) and self.navigator.done:
            self._finish_as_navigator()

    def _late_guard(self, state: RobotState, result: NavStep, now: float,
                    reported: Sequence[Obstacle]) -> NavStep:
        """``result``, or a stop when its command, executed until the robot gets its next one,
        may not stop clear of what the navigator senses and of the ``reported`` circles (the
        robot's latest usable report, at its velocities: a standing robot that the obstacle
        memory holds is no circle of the navigator's guard, whose one period the controller's
        map bound covers, but a command held for several periods must stop clear of it too).

        The navigator's guard (:mod:`service.core.nav.guard`) has a command executed for one
        period from the odometry's state. On a late service (an overloaded host) the robot
        executes it from a state already ``now - odom_at`` old, and until the next command
        comes, which the largest of the latest :data:`RECENT_GAPS` gaps between commands
        predicts (at least a period, at most the robot's watchdog, ``command_timeout``). When
        that hold is above :data:`LATE_HOLD` periods, the guard checks the command for it; one
        that does not stop clear becomes a zero speed (the robot brakes at its own limits for
        as long as no command comes, not only by one period's ``decel dt``) at the command's
        turn rate, counted as a guard intervention. So an overloaded service gives slower and
        stopped robots, not closer ones."""
        margin = self.navigator.options.guard_margin
        command = result.command
        if margin is None or (command.linear_x == 0.0 and state.v == 0.0):
            return result
        timing = self.timing
        gap = min(max([timing.period, *self._gaps]), timing.command_timeout)
        hold = max(0.0, now - self.record.odom_at) + gap
        if hold <= LATE_HOLD * timing.period:
            return result
        circles = np.vstack([self.navigator.memory.sensed[:, :5], circle_array(reported)])
        if stops_clear(state, command, circles, self.navigator.dwa_options, margin, hold):
            return result
        self.navigator.counts.guard_interventions += 1
        return replace(result, command=Twist(0.0, command.angular_z))

    def _traffic(self, state: RobotState, now: float
                 ) -> tuple[list[Obstacle], str | None, FleetView | None]:
        """The other robots near this one as moving obstacles, the reason to hold (yielding)
        when the traffic rule says so and the robot is within braking distance of its hold
        point, and the fleet view they come from; a deadlock decision re-plans around the
        robots it waited for."""
        if self.fleet is None:
            return [], None, None
        view = self.fleet(self.robot_id, at=(state.x, state.y), reach=self._reach,
                          horizon=self.navigator.dwa_options.predict_time)
        decision = view.decision
        if decision.replan_around:
            self.navigator.replan_around(state, now, "deadlock with " + ", ".join(
                decision.replan_around) + ": re-planning around them", view.around)
            return view.obstacles, None, view
        if decision.yielding and must_hold(state.v, self.navigator.dwa_options.max_decel,
                                           self.timing.period, decision.hold_at):
            return view.obstacles, f"yielding to {decision.yield_to} ({decision.kind})", view
        return view.obstacles, None, view

    def _sensed(self) -> tuple[Sequence[Obstacle], float | None]:
        """The robot's latest obstacle report (its array as a
        :class:`~service.core.nav.memory.Returns`) and when it arrived [s, session clock]
        (``None`` before any)."""
        report = self.record.obstacles()
        if report is None:
            return [], None
        if self._report is None or self._report[0] is not report:
            circles = Returns(report.circles)
            self._report = (report, circles, np.ascontiguousarray(circles.array[:, :2]))
        return self._report[1], self.record.obstacles_at

    # ------------------------------------------------------------------ helpers
    def _hold(self, now: float) -> None:
        """A step on odometry older than ``odom_timeout``: a zero command, and from the first
        such step on ``paused`` ``ODOM_STALE`` (its status at once, then every
        ``status_interval``), the navigator not stepped (module docstring)."""
        age = now - self.record.odom_at
        if not self._command(Twist()):
            return
        with self._publish:
            if self._final:
                return
            message = f"holding: no odometry for {age:.2f} s (limit " \
                f"{self.timing.odom_timeout:g} s; lost after {self.timing.lost_timeout:g} s)"
            events = []
            if self._held_since is None:
                self._held_since = now
                events = [NavEvent(stamp=time.time(), kind=EventKind.ODOM_STALE,
                                   message=message, reason=NavReason.ODOM_STALE)]
                self.events = (self.events + events)[-MAX_EVENTS:]
            elif not self._due(now, self._said_at, self.timing.status_interval):
                return
            self._said, self._said_at = None, now  # on resuming, its status goes out at once
            self._status_now = self._status(events, state=NavState.PAUSED,
                                            reason=NavReason.ODOM_STALE, message=message)
            self.channel.publish_status(self._status_now)

    def _resume(self, now: float) -> None:
        """Fresh odometry after a hold: the event ``odom_fresh`` goes out with the status of
        the step it triggers."""
        assert self._held_since is not None
        held, self._held_since = now - self._held_since, None
        self._resumed = [NavEvent(stamp=time.time(), kind=EventKind.ODOM_FRESH,
                                  message=f"odometry back after {held:.2f} s held: resuming")]

    def _command(self, twist: Twist, arrived: float | None = None,
                 odom_stamp: float | None = None) -> bool:
        """Publish ``twist`` (answering the odometry stamped ``odom_stamp``), count the periods
        missed before it and its reaction time (``arrived``: when its odometry came in);
        ``False`` (publishing nothing) once the session has ended."""
        if self._final:
            return False
        command = clip_command(twist, self.navigator.dwa_options, self._max_reverse)
        with self._publish:
            if self._final:
                return False
            self.channel.send(command, odom_stamp=odom_stamp)
            sent = self.clock()
            if self._last_command_at is not None:
                gap = sent - self._last_command_at
                self._gaps.append(gap)
                if gap > 1.5 * self.timing.period:
                    self.missed += max(1, round(gap / self.timing.period) - 1)
            self._last_command_at = sent
        if arrived is not None:
            self.reaction.append(sent - arrived)
        return True

    def _settle(self, result: NavStep, state: RobotState,
                obstacles: Sequence[Obstacle]) -> bool:
        """After ``result``'s command: record the state, publish the status and the route ahead
        when due (module docstring), as of the command's time; ``False`` (publishing nothing)
        once the session has ended."""
        if self._final:
            return False
        clearance = self._clearance(state, obstacles)
        new_events = ([convert.nav_event(e, time.time()) for e in result.status.events]
                      if result.status.events else [])
        if self._resumed:
            new_events, self._resumed = self._resumed + new_events, []
        with self._publish:
            if self._final:
                return False
            sent = self._last_command_at
            assert sent is not None
            self._record_state(state, clearance)
            self._index = result.status.current_key_point
            self._remaining = result.status.distance_remaining
            if new_events:
                self.events = (self.events + new_events)[-MAX_EVENTS:]
            self._nav_status = result.status
            self._step_events = new_events
            self._status_now = None
            said = self._says()
            if new_events or said != self._said or \
                    self._due(sent, self._said_at, self.timing.status_interval):
                self._said, self._said_at = said, sent
                self._status_now = self._status(new_events)
                self.channel.publish_status(self._status_now)
            routed = (self.navigator.waypoints, self._index)
            if self._routed is None or routed[0] is not self._routed[0] or \
                    routed[1] != self._routed[1] or \
                    self._due(sent, self._routed_at, self.timing.route_interval):
                self._routed, self._routed_at = routed, sent
                self.channel.publish_route(route_of(self.navigator), self.session_id,
                                           self.map_id)
        return True

    def _due(self, now: float, last: float, interval: float) -> bool:
        """Whether ``interval`` [s] has passed since ``last`` at ``now`` [s, clock], to half a
        period (the steps come once per period, not exactly on time)."""
        return now - last >= interval - 0.5 * self.timing.period

    def _says(self) -> tuple[object, ...]:
        """What a status says besides its progress figures (elapsed, travelled, distance
        remaining, clearance, time held stale): a change of it is published at once."""
        s, counts = self._nav_status, self._nav_status.interventions
        return (s.state, s.reason, s.message, s.field, s.sensing, s.warning, self._index,
                self.navigator.waypoints is None or len(self.navigator.waypoints),
                counts.guard, counts.rotations, counts.recoveries,
                self.navigator.counts.replans, self.missed)

    def _clearance(self, state: RobotState, obstacles: Sequence[Obstacle]) -> float:
        """The footprint's distance [m] to the map and ``obstacles`` at ``state`` (a return
        of NaN ignored: ``np.fmin``, as ``np.nanmin`` without its Python, ~40 us a call)."""
        clearance = _map_clearance(self.navigator.grid, state.x, state.y)
        if len(obstacles):
            c = circle_array(obstacles)
            gaps = np.hypot(c[:, 0] - state.x, c[:, 1] - state.y) - c[:, 2]
            clearance = min(clearance, float(np.fmin.reduce(gaps, initial=np.inf)))
        return clearance - self.radius

    def _record_state(self, state: RobotState, clearance: float) -> None:
        """Odometer, smallest ``clearance`` [m] and the decimated trajectory."""
        if self._last is not None:
            self.travelled += math.hypot(state.x - self._last.x, state.y - self._last.y)
        self._last = state
        self.min_clearance = min(self.min_clearance, clearance)
        if self._steps % self._stride == 0:
            self._trajectory.append((state.stamp - self.started, state.x, state.y, state.theta,
                                     state.v, state.omega))
            if len(self._trajectory) >= MAX_TRAJECTORY:
                self._trajectory = self._trajectory[::2]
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
            replans=nav.counts.replans, recoveries=nav.counts.recoveries,
            missed_periods=self.missed,
            events=events)

    def _finish_as_navigator(self) -> None:
        """End as the navigator did (succeeded or failed, with its reason and field)."""
        status = convert.status_fields(self._nav_status)
        self._finish(status["state"], status["reason"], status["message"], status["field"])

    def _finish(self, state: NavState, reason: str | None, message: str | None,
                field: str | None = None) -> None:
        """The final zero command (unless replaced by a new goal's session, which takes over
        the command stream), status and empty route; only the first call acts."""
        kind = {NavState.SUCCEEDED: EventKind.SUCCEEDED, NavState.CANCELLED: EventKind.CANCELLED
                }.get(state, EventKind.ROBOT_LOST if reason == ROBOT_LOST else EventKind.FAILED)
        with self._publish:
            if self._final:
                return
            self._final = True
            if reason != REPLACED:
                self.channel.send(Twist(), final=True)
            already = bool(self.events) and self.events[-1].kind == kind
            events = [] if already else [NavEvent(stamp=time.time(), kind=kind,
                                                  message=message or kind, reason=reason)]
            self.events = (self.events + events)[-MAX_EVENTS:]
            self._status_now = self._status(events, state=state, reason=reason,
                                            message=message, field=field)
            self.channel.publish_status(self._status_now, final=True)
            if reason != REPLACED:  # no route ahead any more (a new goal's session sends its own)
                self.channel.publish_route(Route(None, self.navigator.dwa_options.max_speed,
                                                 0.0), self.session_id, self.map_id)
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


def _untimed() -> float:
    """The CPU clock of an untimed step (:meth:`NavigationSession.step`)."""
    return 0.0


def _stop_message(reason: str) -> str:
    return "replaced by a new goal" if reason == REPLACED else "cancelled"
