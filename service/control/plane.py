"""The service's side of the robot link: one Zenoh session, the robot registry, one navigation
session per robot and a liveliness token that tells the robots this service is alive.

Open it with ``with ControlPlane(settings) as plane:``. :meth:`ControlPlane.navigate` plans on
the caller's thread (run it off the event loop) and only then replaces the robot's running
session, so a rejected goal leaves the old one driving.
"""

from __future__ import annotations

import functools
import logging
import math
import sys
import threading
import time
import uuid
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from types import TracebackType

import zenoh

from link.config import Declared, ZenohSettings, open_session
from link.keys import KeySpace, check_chunk, ros2_robot_namespace
from schemas.robot import NavigationStatus, RobotDetail, RobotSummary
from service import convert
from service.core import GridMap, PlannerOptions, RobotState, Twist
from service.core.dwa import DWAOptions
from service.core.nav.codes import NavState
from service.core.nav.interventions import Interventions
from service.core.nav.maps import ControlMaps
from service.core.nav.memory import Returns
from service.core.nav.navigator import FusionNavigator, NavStep
from service.core.nav.options import NavigatorOptions
from service.core.nav.planning import PlanPool

from .errors import NavigationRejected, NoOdometry, RobotNotFound
from .fleet import FleetTraffic
from .heap import freeze_heap
from .loop import ControlLoop
from .registry import RegistryLimits, RobotRecord, RobotRegistry
from .replans import IdleFirst
from .session import CANCELLED, REPLACED, CommandChannel, NavigationSession, SessionTiming

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ControlOptions:
    """control_rate: navigation steps per second [Hz]; odom_timeout: odometry older than this
    [s] holds a robot (zero commands, ``paused`` ``ODOM_STALE``); robot_lost_timeout: older
    than this [s] the robot is lost (``failed`` ``ROBOT_LOST``; why 5 s:
    :class:`~.session.SessionTiming`; below ``odom_timeout`` it counts as ``odom_timeout``:
    lost without a hold, as before it existed); ros2_namespace: also publish each robot's
    commands as ROS 2 ``Twist`` CDR on ``{namespace}/cmd_vel``, the namespace this template
    with ``{robot_id}`` replaced (one key per robot), ``None`` (default) to not;
    fleet_awareness: the other robots on a robot's map are moving obstacles for it and the
    traffic rule makes robots yield (:mod:`service.control.fleet`); plan_workers: threads
    making the robots' re-plans beside the control loop (:mod:`service.core.nav.planning`),
    each job started between the loop's passes (:mod:`service.control.replans`);
    freeze_heap: when the first navigation of a plane that drives its loop starts, move the
    objects alive then out of the garbage collector's reach, once per process, so that a full
    collection does not stop every robot's control for a period (:mod:`service.control.heap`);
    hold_collections: no automatic garbage collection during a control loop's pass, the one
    due run between passes (:func:`service.control.heap.collections_held`);
    status_interval: the longest time between two published statuses of a navigation [s] (any
    change of what it says goes out at once: :mod:`service.control.session`);
    switch_interval: the interpreter's GIL switch interval [s] while the control loop runs
    (``sys.setswitchinterval``; the previous one is put back when the plane closes; ``None``:
    left as it is), 0.5 ms where Python's default is 5 ms: a thread waiting for the GIL gets it
    only after that long, so at 5 ms the loop waits up to 5 ms each time it takes the GIL back
    from a re-plan or a traffic update running beside it (a pass releases it at every Zenoh
    put), and the Zenoh callbacks that store the robots' odometry wait as long behind the loop's
    pass (:mod:`service.control.loop`)."""

    control_rate: float = 10.0
    odom_timeout: float = 0.5
    robot_lost_timeout: float = 5.0
    ros2_namespace: str | None = None
    fleet_awareness: bool = True
    plan_workers: int = 2
    freeze_heap: bool = True
    hold_collections: bool = True
    status_interval: float = 0.5
    switch_interval: float | None = 0.0005

    def __post_init__(self) -> None:
        if not 0.5 <= self.control_rate <= 100:
            raise ValueError(f"control_rate must be in [0.5, 100] Hz, got {self.control_rate!r}")
        if not self.odom_timeout > 1.0 / self.control_rate:
            raise ValueError(f"odom_timeout ({self.odom_timeout} s) must exceed the control "
                             f"period ({1.0 / self.control_rate} s)")
        if self.ros2_namespace is not None:
            ros2_robot_namespace(self.ros2_namespace, "robot")
        if not self.status_interval >= 1.0 / self.control_rate:
            raise ValueError(f"status_interval ({self.status_interval} s) must be at least the "
                             f"control period ({1.0 / self.control_rate} s)")
        if self.switch_interval is not None and not 0 < self.switch_interval <= 0.1:
            raise ValueError(f"switch_interval must be in (0, 0.1] s, got {self.switch_interval!r}")
        if not 1 <= self.plan_workers <= 64:
            raise ValueError(f"plan_workers must be in [1, 64], got {self.plan_workers!r}")

    @property
    def timing(self) -> SessionTiming:
        return SessionTiming(period=1.0 / self.control_rate, odom_timeout=self.odom_timeout,
                             lost_timeout=max(self.robot_lost_timeout, self.odom_timeout),
                             status_interval=self.status_interval)


@dataclass(frozen=True)
class Prepared:
    """A navigation planned but not started: the robot, the navigator after its first step
    (``first``, the plan) and the state it stepped on."""

    record: RobotRecord
    navigator: FusionNavigator
    first: NavStep
    state: RobotState


class ControlPlane:
    """Robots and their navigation sessions, over one Zenoh session. ``status_of``, when set
    (by the coordinator of a replicated service), gives the navigation status of a robot this
    plane does not drive."""

    def __init__(self, zenoh_settings: ZenohSettings, *, keys: KeySpace | None = None,
                 options: ControlOptions | None = None, service_id: str | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 limits: RegistryLimits | None = None, drive_loop: bool = True,
                 plans: PlanPool | None = None) -> None:
        self.zenoh_settings = zenoh_settings
        self.keys = keys or KeySpace()
        self.options = options or ControlOptions()
        self.service_id = check_chunk(service_id or f"svc-{uuid.uuid4().hex[:12]}", "service id")
        self.clock = clock
        self.registry = RobotRegistry(self.keys, clock, limits, driven=self._drives)
        self.session: zenoh.Session | None = None
        self._sessions: dict[str, NavigationSession] = {}
        self._channels: dict[str, CommandChannel] = {}
        self._map_ids: dict[str, str | None] = {}
        self._past: dict[str, Interventions] = {}  # counts of each robot's ended sessions
        self._locks: dict[str, threading.Lock] = {}
        self._lock = threading.Lock()  # guards the dictionaries
        self._declared: list[Declared] = []
        self._switch_before: float | None = None  # the GIL switch interval before :meth:`open`
        self.maps = ControlMaps()  # the control grids, shared by the robots on one map
        self.status_of: Callable[[str], NavigationStatus | None] | None = None
        self._own_pool = plans is None
        self._idle = threading.Event()  # the loop is between passes (:mod:`.replans`)
        self._idle.set()
        self.plans: PlanPool = plans or self._new_pool()
        self.fleet = FleetTraffic(self.registry, self._sessions_by_robot, self.map_id_of,
                                  service_id=self.service_id, period=self.options.timing.period,
                                  odom_timeout=self.options.odom_timeout, clock=clock,
                                  updates=self.plans)
        self.drive_loop = drive_loop
        self.loop = ControlLoop(self.options.timing, clock=clock,
                                fleet=self.fleet if self.options.fleet_awareness else None,
                                idle=self._idle,
                                hold_collections=self.options.hold_collections)
        self.registry.listener = self.loop.notify

    # ------------------------------------------------------------------ life
    def __enter__(self) -> ControlPlane:
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def open(self) -> None:
        """Open the Zenoh session, watch the robots and declare this service's token."""
        self.session = open_session(self.zenoh_settings)
        if self._own_pool and getattr(self.plans, "_shutdown", False):  # opened again
            self.plans = self.fleet.updates = self._new_pool()
        self._declared = self.registry.attach(self.session)
        self._declared.append(
            self.session.liveliness().declare_token(self.keys.service_alive(self.service_id)))
        if self.drive_loop:
            if self.options.switch_interval is not None:
                self._switch_before = sys.getswitchinterval()
                sys.setswitchinterval(self.options.switch_interval)
            self.loop.start()
        log.info("control plane %s open (zenoh %s)", self.service_id, self.session.zid())

    def close(self) -> None:
        """Stop every session (zero commands), then leave the Zenoh network."""
        for session in list(self._sessions.values()):
            if not session.final:
                session.stop(CANCELLED)
        self.loop.close()
        if self._switch_before is not None:
            sys.setswitchinterval(self._switch_before)
            self._switch_before = None
        if self._own_pool:  # a re-plan still running is dropped with its session
            assert isinstance(self.plans, ThreadPoolExecutor)
            self.plans.shutdown(wait=False, cancel_futures=True)
        with self._lock:
            for channel in self._channels.values():
                channel.close()
            self._channels.clear()
        for entity in reversed(self._declared):
            entity.undeclare()
        self._declared = []
        if self.session is not None:
            self.session.close()
            self.session = None

    def _new_pool(self) -> ThreadPoolExecutor:
        return IdleFirst(self.options.plan_workers, self._idle, self.options.timing.period)

    # ------------------------------------------------------------------ commands
    def navigate(self, robot_id: str, grid: GridMap, goal: tuple[float, float], *,
                 goal_yaw: float | None = None, map_id: str | None = None,
                 planner_options: PlannerOptions | None = None,
                 dwa_options: DWAOptions | None = None,
                 nav_options: NavigatorOptions | None = None) -> NavigationSession:
        """Plan from the robot's latest odometry and start driving it to ``goal`` [m]
        (:meth:`prepare` then :meth:`start`)."""
        prepared = self.prepare(robot_id, grid, goal, goal_yaw=goal_yaw,
                                planner_options=planner_options, dwa_options=dwa_options,
                                nav_options=nav_options)
        return self.start(prepared, map_id=map_id)

    def prepare(self, robot_id: str, grid: GridMap, goal: tuple[float, float], *,
                goal_yaw: float | None = None, planner_options: PlannerOptions | None = None,
                dwa_options: DWAOptions | None = None,
                nav_options: NavigatorOptions | None = None) -> Prepared:
        """Plan from the robot's latest odometry: the navigator after its first step.

        Raises ``RobotNotFound``, ``NoOdometry`` (none, older than ``odom_timeout``, or the
        robot's liveliness token disappeared),
        ``NavigationRejected`` (the plan failed) or the core's ``InvalidOptions``.
        """
        rec = self._record(robot_id)
        now = self.clock()
        odom = rec.odometry()
        if odom is None:
            raise NoOdometry(f"no odometry has been heard from robot {robot_id}",
                             field="robot_id")
        if rec.gone:
            raise NoOdometry(f"robot {robot_id} is offline: its liveliness token disappeared",
                             field="robot_id")
        if now - rec.odom_at > self.options.odom_timeout:
            raise NoOdometry(f"the odometry of robot {robot_id} is {now - rec.odom_at:.1f} s "
                             f"old (limit {self.options.odom_timeout} s)", field="robot_id")
        dwa = dwa_options or DWAOptions(dt=self.options.timing.period)
        navigator = FusionNavigator(grid, goal, goal_yaw=goal_yaw,
                                    planner_options=planner_options, dwa_options=dwa,
                                    nav_options=nav_options, maps=self.maps, plans=self.plans)
        state = convert.robot_state(odom, now)
        report = rec.obstacles()
        obstacles = Returns(report.circles) if report is not None else []
        first = navigator.step(state, obstacles, now, None if report is None else rec.obstacles_at)
        if first.status.state is NavState.FAILED:
            reason = first.status.reason
            raise NavigationRejected(reason.value if reason else "NAVIGATION_FAILED",
                                     first.status.message or "navigation failed",
                                     field=convert.navigation_field(first.status.field))
        return Prepared(rec, navigator, first, state)

    def start(self, prepared: Prepared, *, map_id: str | None = None,
              session_id: str | None = None, epoch: int = 0,
              valid_until: float = math.inf) -> NavigationSession:
        """Replace the robot's running session by one driving ``prepared``, commanding under
        the lease ``epoch`` until ``valid_until`` [``clock`` s] unless renewed."""
        robot_id = prepared.record.robot_id
        if self.drive_loop and self.options.freeze_heap and (frozen := freeze_heap()):
            # before the loop drives it: the collection first stops every thread once
            log.info("%d objects frozen out of the garbage collector's reach", frozen)
        with self._robot_lock(robot_id):
            old = self._sessions.get(robot_id)
            if old is not None and not old.final:
                old.stop(REPLACED)
            channel = self.channel(robot_id)
            channel.epoch, channel.valid_until = epoch, valid_until
            grid = prepared.navigator.grid
            fleet = (functools.partial(self.fleet.view, map_id=map_id, grid=grid)
                     if self.options.fleet_awareness else None)
            session = NavigationSession(prepared.record, prepared.navigator, prepared.first,
                                        prepared.state, channel, self.options.timing,
                                        clock=self.clock, session_id=session_id,
                                        fleet=fleet, map_id=map_id)
            with self._lock:  # the counts move from the old session to the past at once
                if old is not None:
                    self._past[robot_id] = self._past.get(robot_id, Interventions()) + \
                        old.interventions
                self._sessions[robot_id] = session
            self._map_ids[robot_id] = map_id
            if not session.final:
                self.loop.add(session)
        goal = prepared.navigator.goal
        log.info("robot %s: session %s to (%.2f, %.2f), epoch %d", robot_id, session.session_id,
                 goal[0], goal[1], epoch)
        return session

    def cancel(self, robot_id: str) -> RobotSummary:
        """End the robot's session, if any, and command a stop (always, even without one)."""
        self._record(robot_id)
        with self._robot_lock(robot_id):
            session = self._sessions.get(robot_id)
            if session is not None and not session.final:
                session.stop(CANCELLED)
            else:
                self.channel(robot_id).send(Twist())
        return self.summary(robot_id)

    # ------------------------------------------------------------------ state
    def summaries(self) -> list[RobotSummary]:
        return [self._summary(rec) for rec in self.registry.all()]

    def summary(self, robot_id: str) -> RobotSummary:
        return self._summary(self._record(robot_id))

    def detail(self, robot_id: str) -> RobotDetail:
        """The summary plus, when this plane drives the robot's current navigation, the plan,
        followed path and trajectory."""
        rec = self._record(robot_id)
        summary = self._summary(rec)
        session = self._sessions.get(robot_id)
        current = summary.navigation
        if session is None or current is not session.status:
            return RobotDetail(**dict(summary))  # not driven here: the status only
        nav = session.navigator
        plan = (convert.plan_response(nav.plan, self._map_ids.get(robot_id))
                if nav.plan is not None else None)
        status = session.status.model_copy(update={"events": list(session.events)})
        return RobotDetail(**{**dict(summary), "navigation": status}, plan=plan,
                           path=session.path(), trajectory=list(session.trajectory))

    def navigation_status(self, robot_id: str) -> NavigationStatus | None:
        """The status of the robot's navigation: ``status_of``'s when set, else the latest
        session's here."""
        if self.status_of is not None:
            return self.status_of(robot_id)
        session = self._sessions.get(robot_id)
        return session.status if session is not None else None

    def sessions(self) -> list[NavigationSession]:
        """The latest session of every robot driven here."""
        with self._lock:
            return list(self._sessions.values())

    def session_of(self, robot_id: str) -> NavigationSession | None:
        return self._sessions.get(robot_id)

    def map_id_of(self, robot_id: str) -> str | None:
        """The stored map the robot's latest session navigates on (``None``: none, or a map
        given inline)."""
        return self._map_ids.get(robot_id)

    def _sessions_by_robot(self) -> dict[str, NavigationSession]:
        with self._lock:
            return dict(self._sessions)

    def interventions(self) -> dict[str, Interventions]:
        """Per robot, the safety layers' counts over all its sessions (for ``/metrics``)."""
        with self._lock:
            robots = sorted(set(self._sessions) | set(self._past))
            return {rid: self._past.get(rid, Interventions()) + (
                self._sessions[rid].interventions if rid in self._sessions else Interventions())
                for rid in robots}

    # ------------------------------------------------------------------ helpers
    def _record(self, robot_id: str) -> RobotRecord:
        rec = self.registry.get(robot_id)
        if rec is None:
            raise RobotNotFound(f"robot {robot_id!r} has not been heard of (no odometry, no "
                                f"liveliness token under {self.keys.prefix}/robots/)",
                                field="robot_id")
        return rec

    def _drives(self, robot_id: str) -> bool:
        """Whether a session here drives the robot now (its record must stay)."""
        session = self._sessions.get(robot_id)
        return session is not None and not session.final

    def _robot_lock(self, robot_id: str) -> threading.Lock:
        """The lock serialising one robot's session changes (robots never wait for each
        other)."""
        with self._lock:
            return self._locks.setdefault(robot_id, threading.Lock())

    def channel(self, robot_id: str) -> CommandChannel:
        """The robot's command channel (one per robot, shared by its sessions)."""
        with self._lock:
            channel = self._channels.get(robot_id)
            if channel is None:
                assert self.session is not None, "the control plane is not open"
                template = self.options.ros2_namespace
                channel = CommandChannel(
                    self.session, self.keys, robot_id, self.service_id,
                    None if template is None else ros2_robot_namespace(template, robot_id),
                    routes=self.options.fleet_awareness)
                self._channels[robot_id] = channel
            return channel

    def _summary(self, rec: RobotRecord) -> RobotSummary:
        odom = rec.odometry()
        status = self.navigation_status(rec.robot_id)
        return RobotSummary(robot_id=rec.robot_id, online=rec.online,
                            map_id=self.fleet.robot_map(rec, odom), odometry=odom,
                            odometry_age=self.clock() - rec.odom_at if odom is not None else None,
                            navigation=status, warnings=rec.warnings(self.keys))
