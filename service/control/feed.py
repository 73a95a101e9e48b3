"""The live feed: every robot's latest state, snapshotted at a fixed rate by one background
thread and handed to subscribers (the viewer's Server-Sent Events streams) and sinks (the
Foxglove server, the MCAP recorder).

It never touches the control loop: the sessions are not told about it, the feed's own thread
reads what they already hold (the registry's latest odometry and obstacles, the session's
status, waypoints and last command). A subscriber gets a bounded queue of encoded frames that
drops the oldest when full, so a slow or vanished viewer only loses frames; a sink is called on
the feed's thread and must not block (a raising sink is logged and dropped).

With no subscriber and no sink the thread only sleeps.

A frame lists the robots that are online (liveliness token) or driven here, never the records
of ids that only published odometry: anyone on an open key space can make those up by the
thousand. Each viewer gets at most one frame per period (``rate``, at most 50 Hz) of at most
``max_frame_bytes`` (64 KiB): a larger frame is thinned first (every k-th waypoint and obstacle,
``k`` doubling), then robots are left out (the driven ones last) and counted in ``omitted``.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from schemas.live import LiveFrame, LiveLimits, LivePose, LiveRobot

from .background import Background

if TYPE_CHECKING:
    from service.core import GridMap

    from .plane import ControlPlane
    from .session import NavigationSession

log = logging.getLogger(__name__)

MAX_PATH_POINTS = 2_000
MAX_OBSTACLES = 500
MAX_FRAME_BYTES = 64 * 1024
"""Largest frame a viewer gets [bytes] (thinned, then robots omitted, to fit)."""


@dataclass(frozen=True)
class Frame:
    """Every robot at one instant (``wire``, what the viewers get) and the robots' session
    objects (``sessions``, for the sinks: the map a robot navigates on...)."""

    wire: LiveFrame
    sessions: dict[str, NavigationSession] = field(default_factory=dict, repr=False)

    def to_json(self, max_bytes: int = MAX_FRAME_BYTES) -> bytes:
        """What a viewer gets: :func:`bounded_json` of ``wire``."""
        return bounded_json(self.wire, max_bytes)

    def grid_of(self, robot_id: str) -> GridMap | None:
        """The map the robot's session navigates on."""
        session = self.sessions.get(robot_id)
        return None if session is None else session.navigator.grid


class Subscription:
    """A bounded queue of encoded frames for one consumer on an asyncio loop; the oldest frame
    is dropped when it is full (``dropped`` counts them)."""

    def __init__(self, size: int, loop: asyncio.AbstractEventLoop) -> None:
        self.frames: deque[bytes] = deque(maxlen=size)
        self.dropped = 0
        self.closed = False
        self._loop = loop
        self._ready = asyncio.Event()

    def push(self, data: bytes) -> None:
        """Called on the feed's thread: never blocks."""
        if len(self.frames) == self.frames.maxlen:
            self.dropped += 1
        self.frames.append(data)
        try:
            self._loop.call_soon_threadsafe(self._ready.set)
        except RuntimeError:  # the loop is closed: the consumer is gone
            self.closed = True

    def close(self) -> None:
        """End the stream: the reader wakes up and finds it closed (any thread)."""
        self.closed = True
        with contextlib.suppress(RuntimeError):  # a closed loop: nobody waits
            self._loop.call_soon_threadsafe(self._ready.set)

    async def get(self, timeout: float) -> bytes | None:
        """The oldest queued frame, waiting at most ``timeout`` [s] (``None`` then)."""
        if not self.frames:
            self._ready.clear()
            try:
                await asyncio.wait_for(self._ready.wait(), timeout)
            except TimeoutError:
                return None
        return self.frames.popleft() if self.frames else None


Sink = Callable[[Frame], None]


class LiveFeed:
    """Snapshots ``plane``'s robots ``rate`` times a second [Hz] while anyone listens."""

    def __init__(self, plane: ControlPlane, rate: float = 10.0,
                 max_frame_bytes: int = MAX_FRAME_BYTES) -> None:
        if not 0.5 <= rate <= 50:
            raise ValueError(f"feed rate must be in [0.5, 50] Hz, got {rate!r}")
        self.plane = plane
        self.max_frame_bytes = max_frame_bytes
        self.period = 1.0 / rate
        self.seq = 0
        self.closing = False
        self._subscribers: list[Subscription] = []
        self._sinks: list[Sink] = []
        self._lock = threading.Lock()
        self._worker = Background(self._run, "live-feed")

    # ------------------------------------------------------------------ life
    def start(self) -> LiveFeed:
        self._worker.start()
        return self

    def stop(self) -> None:
        self._worker.stop()

    # ------------------------------------------------------------------ consumers
    def subscribe(self, size: int = 4) -> Subscription:
        """A queue of encoded frames for the calling asyncio loop."""
        sub = Subscription(size, asyncio.get_running_loop())
        sub.closed = self.closing
        with self._lock:
            self._subscribers.append(sub)
        return sub

    def close_streams(self) -> None:
        """End every viewer's stream (the process is stopping); later subscriptions start
        closed."""
        self.closing = True
        with self._lock:
            subscribers = list(self._subscribers)
        for sub in subscribers:
            sub.close()

    def unsubscribe(self, sub: Subscription) -> None:
        sub.closed = True
        with self._lock:
            if sub in self._subscribers:
                self._subscribers.remove(sub)

    @property
    def subscribers(self) -> int:
        """Viewers connected now."""
        return len(self._subscribers)

    @property
    def dropped(self) -> int:
        """Frames dropped so far for the viewers connected now (too slow to take them)."""
        return sum(sub.dropped for sub in list(self._subscribers))

    def add_sink(self, sink: Sink) -> None:
        with self._lock:
            self._sinks.append(sink)

    def remove_sink(self, sink: Sink) -> None:
        with self._lock:
            if sink in self._sinks:
                self._sinks.remove(sink)

    # ------------------------------------------------------------------ snapshot
    def snapshot(self) -> Frame:
        """Every robot the plane knows that is online or has a session here, now."""
        plane, now = self.plane, self.plane.clock()
        robots, sessions = [], {}
        for rec in plane.registry.all():
            session = plane.session_of(rec.robot_id)
            if session is None and not (rec.online and not rec.gone):
                continue
            odom = rec.odometry()
            report = rec.obstacles()
            fresh = report is not None and now - rec.obstacles_at <= plane.options.odom_timeout
            obstacles = ([tuple(c) for c in report.circles[:MAX_OBSTACLES, :3].tolist()]
                         if fresh and report is not None else [])
            pose = (LivePose(x=odom.pose.x, y=odom.pose.y, theta=odom.pose.theta, v=odom.v,
                             omega=odom.omega) if odom is not None else None)
            robot = LiveRobot(robot_id=rec.robot_id, online=rec.online and not rec.gone,
                               pose=pose, odom_age=now - rec.odom_at if odom else None,
                               obstacles=obstacles,
                               warnings=[f"{w.key.rsplit('/', 1)[-1]}: {w.reason.value}"
                                         for w in rec.warnings(plane.keys)])
            if session is not None:
                sessions[rec.robot_id] = session
                robot = _with_session(robot, session, plane.map_id_of(rec.robot_id))
            robots.append(robot)
        self.seq += 1
        return Frame(LiveFrame(seq=self.seq, stamp=time.time(), robots=robots), sessions)

    def _run(self) -> None:
        deadline = time.monotonic()
        while not self._worker.stopping.wait(max(0.0, deadline - time.monotonic())):
            deadline = max(deadline + self.period, time.monotonic() - self.period)
            with self._lock:
                subscribers, sinks = list(self._subscribers), list(self._sinks)
            if not subscribers and not sinks:
                continue
            try:
                frame = self.snapshot()
                data = frame.to_json(self.max_frame_bytes) if subscribers else b""
            except Exception:  # a bug in the feed must not end it
                log.exception("live feed: snapshot failed")
                continue
            for sub in subscribers:
                sub.push(data)
                if sub.closed:
                    self.unsubscribe(sub)
            for sink in sinks:
                try:
                    sink(frame)
                except Exception:
                    log.exception("live feed: sink %r failed; removed", sink)
                    self.remove_sink(sink)


def _halved(robot: LiveRobot) -> LiveRobot:
    """Every other waypoint (the last one kept) and obstacle of ``robot``."""
    path = robot.path[::2] + (robot.path[-1:] if len(robot.path) % 2 == 0 else [])
    return robot.model_copy(update={"path": path, "obstacles": robot.obstacles[::2],
                                    "key_point": None if robot.key_point is None
                                    else robot.key_point // 2})


def bounded_json(frame: LiveFrame, max_bytes: int) -> bytes:
    """``frame`` as JSON of at most ``max_bytes``: as it is when it fits; else with every k-th
    waypoint and obstacle (k = 2, 4, ... while that shrinks it); else with robots left out,
    those without a session first, counted in ``omitted``."""
    data = frame.model_dump_json().encode()
    while len(data) > max_bytes and any(len(r.path) > 2 or len(r.obstacles) > 1
                                        for r in frame.robots):
        frame = frame.model_copy(update={"robots": [_halved(r) for r in frame.robots]})
        data = frame.model_dump_json().encode()
    if len(data) <= max_bytes:
        return data
    keep = sorted(frame.robots, key=lambda r: r.session_id is None)  # stable: ids stay sorted
    sizes = [len(r.model_dump_json()) + 1 for r in keep]
    budget = max_bytes - len(frame.model_copy(update={"robots": [], "omitted": len(keep)})
                             .model_dump_json())
    taken = 0
    while taken < len(keep) and sizes[taken] <= budget:
        budget -= sizes[taken]
        taken += 1
    kept = {r.robot_id for r in keep[:taken]}
    return frame.model_copy(update={
        "robots": [r for r in frame.robots if r.robot_id in kept],
        "omitted": len(keep) - taken}).model_dump_json().encode()


def _with_session(robot: LiveRobot, session: NavigationSession,
                  map_id: str | None) -> LiveRobot:
    """``robot`` with what its session holds (read, never changed)."""
    status = session.status
    nav = session.navigator
    waypoints = nav.waypoints
    path = [] if waypoints is None else [tuple(p) for p in waypoints[:MAX_PATH_POINTS].tolist()]
    last = session.channel.last
    dwa = nav.dwa_options
    return robot.model_copy(update={
        "session_id": session.session_id, "map_id": map_id, "state": status.state.value,
        "reason": status.reason, "goal": (status.goal.x, status.goal.y), "path": path,
        "key_point": status.current_key_point, "distance_remaining": status.distance_remaining,
        "travelled": status.travelled, "elapsed": status.elapsed,
        "missed_periods": status.missed_periods,
        "command": None if last is None else (last.linear.x, last.angular.z),
        "radius": session.radius,
        "limits": LiveLimits(max_speed=dwa.max_speed, min_speed=dwa.min_speed,
                             max_yaw_rate=dwa.max_yaw_rate)})
