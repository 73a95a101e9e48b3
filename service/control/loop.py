"""The control loop: one thread per control plane steps every robot it drives.

It sleeps until something is due: a robot's fresh odometry (the registry wakes it), or the
deadline of a robot whose odometry is late. Each pass (:meth:`ControlLoop.step_once`) it

1. ends the sessions whose robot is lost (odometry older than ``lost_timeout`` or liveliness
   token gone: a zero command, ``failed`` with ``ROBOT_LOST``; older than ``odom_timeout`` the
   session's step holds the robot instead: :mod:`.session`);
2. brings the fleet view of each map with a due robot up to date, at most once per control
   period per map (:meth:`~service.control.fleet.FleetTraffic.refresh`: the agents as arrays
   with a spatial index, the traffic rule over them); normally there is nothing to do here,
   the map having been gathered ahead (4.);
3. steps every due robot's navigator on its latest odometry and obstacle report and publishes
   its command, the robot whose odometry came in first first (:meth:`ControlLoop._urgency`),
   then the robots whose odometry came in meanwhile (as the rest of a burst does while the
   pass steps its first robots; up to as many steps in the pass as robots driven), then,
   every robot of the pass having its command, publishes their statuses and routes ahead
   (:meth:`~service.control.session.NavigationSession.settle`): a robot whose odometry
   comes during a pass waits for the steps before its own, not for the statuses, routes and
   gathering ahead of the robots stepped before it. A re-plan does not run
   here: the navigator hands it to the plane's planning pool and keeps driving on its current
   path (or brakes) until the new plan is ready, so one robot's re-plan delays neither its own
   commands nor the others' (the pool starts it after the pass: :mod:`.replans`);
4. when no robot is due any more (the loop would sleep), gathers the maps it stepped robots of
   ahead, for the time their next odometry is due, and starts the traffic rule's update
   (:meth:`~service.control.fleet.FleetTraffic.prepare`; what each robot then sees, how old
   and predicted how: :mod:`service.control.fleet`), so that the next burst of odometry is
   stepped at once, without a fleet view built first on its critical path.

Which sessions a pass looks at: those of the robots the registry notified since the last pass
(:meth:`ControlLoop.notify`: fresh odometry, a liveliness change) and those whose fresh odometry
came early and is due now; every session (a full scan) only when the earliest time one of them
may fall due or be lost unnotified has come (their steps only move it later), or after
:meth:`~ControlLoop.add`. So a robot whose odometry comes at its own phase, as independent
robots' does, is stepped by a pass over it and the few that came with it, not over the fleet.

Where a reaction's time goes (odometry in -> command out, :class:`LoopCosts`): the wait from
the odometry's arrival to its step's start (the map's refresh in the pass, the robots stepped
before it), then the step itself in thread CPU time: the robot's fleet view, the navigator
(with the late guard) and its command's publishing; the statuses and routes come after the
pass's commands.

Timing of one robot (as the per-robot threads had it): it steps as soon as fresh odometry
arrives, at most once per period: odometry arriving within ``0.8 * period`` of its last step is
stepped on when that much has passed (odometry faster than the control rate); when none arrives
within ``1.2 * period`` of the last step, it steps on the latest it has, so commands keep flowing
at the control rate. A step triggered by fresh odometry records its odometry-in -> command-out
delay (``reaction``); a period with no command (a gap above ``1.5 * period``) counts as missed.

No automatic garbage collection runs inside a pass (``hold_collections``: one a pass's
allocations trigger would stop every robot still to be stepped in it; it runs right after the
pass: :mod:`.heap`).

In simulated time, make the plane with ``drive_loop=False`` and call :meth:`step_once` with the
plane's clock advanced by hand.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from .fleet import FleetTraffic
from .heap import collections_held
from .session import NavigationSession, SessionTiming

log = logging.getLogger(__name__)

EARLY = 0.8
"""Fresh odometry is stepped on once this many periods have passed since the last step."""
LATE = 1.2
"""Without fresh odometry, a robot steps on its latest after this many periods."""


@dataclass(frozen=True)
class PassStats:
    """What one :meth:`ControlLoop.step_once` did: robots ``stepped``, ``ended`` (lost), the
    wall time [s] of the fleet views (``fleet``) and of the whole pass (``total``), and the
    calling thread's CPU time [s] of the pass (``cpu``: below ``total`` by the time the thread
    waited for the GIL or a core)."""

    stepped: int = 0
    ended: int = 0
    fleet: float = 0.0
    total: float = 0.0
    cpu: float = 0.0


@dataclass
class LoopCosts:
    """Sums over the passes (:meth:`ControlLoop.step_once`), for the benchmarks: ``passes``,
    robot ``steps`` and, of them, ``reactions`` (triggered by fresh odometry); over the
    reactions, ``wait``: arrival of the odometry -> start of its step [s, clock] and its
    largest, ``wait_max``; over the steps, when the loop's ``measure`` is on, thread CPU time
    [s] of the robots' fleet views
    (``view``), of the navigator and the late guard (``navigate``) and of publishing the
    command (``publish``), and of settling them (``settle``: status, route and records, once
    the pass's commands are out); ``fleet``: thread CPU [s] of the maps' refreshes
    in the passes before their steps (on the critical path), ``ahead``: of the maps gathered
    ahead after them (off it, :meth:`~service.control.fleet.FleetTraffic.prepare`), and
    ``gathered_ahead``: how many of those gathered (the others found the map gathered)."""

    passes: int = 0
    steps: int = 0
    reactions: int = 0
    wait: float = 0.0
    wait_max: float = 0.0
    view: float = 0.0
    navigate: float = 0.0
    publish: float = 0.0
    settle: float = 0.0
    fleet: float = 0.0
    ahead: float = 0.0
    gathered_ahead: int = 0


class ControlLoop:
    """Steps the sessions :meth:`add`-ed to it at ``timing``'s rate on one thread
    (:meth:`start`), or pass by pass (:meth:`step_once`) in simulated time; ``fleet``: the
    fleet views to bring up to date before stepping (``None``: fleet awareness off);
    ``hold_collections``: no automatic garbage collection during a pass
    (:func:`~service.control.heap.collections_held`)."""

    def __init__(self, timing: SessionTiming, *, fleet: FleetTraffic | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 idle: threading.Event | None = None, hold_collections: bool = True) -> None:
        self.timing = timing
        self.fleet = fleet
        self.hold_collections = hold_collections
        self.clock = clock
        self.wake = threading.Event()
        self.idle = idle or threading.Event()  # set between passes (:mod:`.replans`)
        self.idle.set()
        self.passes = 0
        self.last = PassStats()
        self.busy = (0.0, 0.0)  # sums over the passes: wall and thread CPU time [s]
        self.costs = LoopCosts()
        self.measure = False  # whether the steps' parts are timed into ``costs`` (benchmarks)
        self._sessions: dict[str, NavigationSession] = {}  # robot -> its running session
        self._lock = threading.Lock()  # guards _sessions, _heard (dictionary operations only)
        self._heard: set[str] = set()  # robots notified (:meth:`notify`) since the last pass
        self._early: dict[str, float] = {}  # robot with fresh odometry -> when it falls due
        self._scan_at = -math.inf  # the next full scan [clock s] (module docstring)
        self._adds = 0  # sessions added so far (a scan started before one is not its)
        self._by_map: list[list[NavigationSession]] = []  # the fleet-aware sessions by map
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------------ life
    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self._thread.start()

    def close(self, timeout: float = 5.0) -> None:
        self._stop.set()
        self.wake.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def add(self, session: NavigationSession) -> None:
        """Drive ``session`` from the next pass on (it replaces the robot's previous one)."""
        session.last_step = self.clock()
        with self._lock:
            self._sessions[session.robot_id] = session
            self._scan_at = -math.inf
            self._adds += 1
        self.wake.set()

    def notify(self, robot_id: str) -> None:
        """``robot_id``'s odometry or liveliness changed (the registry's listener, on Zenoh's
        thread): the next pass looks at its session."""
        with self._lock:
            self._heard.add(robot_id)
        self.wake.set()

    def sessions(self) -> list[NavigationSession]:
        """The sessions driven now (final ones leave at the next pass)."""
        with self._lock:
            return list(self._sessions.values())

    # ------------------------------------------------------------------ passes
    def step_once(self) -> PassStats:
        """One pass at the clock's time: end lost robots, refresh the fleet views of the maps
        with a due robot, step the due robots (module docstring); :attr:`idle` is clear
        meanwhile, and the garbage collector held off (with ``hold_collections``)."""
        self.idle.clear()
        try:
            with collections_held(self.hold_collections):
                return self._pass()
        finally:
            self.idle.set()

    def _pass(self) -> PassStats:
        started, cpu = time.perf_counter(), time.thread_time()
        now = self.clock()
        with self._lock:
            for rid in [r for r, s in self._sessions.items() if s.final]:
                del self._sessions[rid]
            full = now >= self._scan_at
            adds = self._adds
            if full:  # the scan's time stays past until :meth:`_rescan` (a pass that fails)
                self._early.clear()
                self._heard = set()
                sessions = list(self._sessions.values())
            else:
                sessions = self._heard_sessions(now)
            driven = len(self._sessions)
        ended, due = self._select(sessions, now)
        stepped: list[tuple[NavigationSession, float]] = []
        fleet_time = 0.0
        while due:  # then the robots heard meanwhile, before the pass's bookkeeping
            fleet_time += self._refresh(due)
            order = sorted(due, key=self._urgency)
            self._step(order)
            stepped += order
            if len(stepped) >= driven:  # the others heard meanwhile: the next pass's
                break
            now = self.clock()
            with self._lock:
                heard = self._heard_sessions(now, ripe=False)
            more, due = self._select(heard, now)
            ended += more
        c0 = time.thread_time() if self.measure else 0.0
        for session, _ in stepped:
            try:
                session.settle()
            except Exception:  # as a step's
                log.exception("navigation session of robot %s crashed", session.robot_id)
                session.end_crashed()
        if self.measure:
            self.costs.settle += time.thread_time() - c0
        if full:
            self._rescan(sessions, adds)
        if stepped and self.fleet is not None and self._deadline() > self.clock():
            self._gather_ahead()
        self.passes += 1
        self.costs.passes += 1
        self.last = PassStats(len(stepped), ended, fleet_time, time.perf_counter() - started,
                              time.thread_time() - cpu)
        self.busy = (self.busy[0] + self.last.total, self.busy[1] + self.last.cpu)
        return self.last

    def _heard_sessions(self, now: float, ripe: bool = True) -> list[NavigationSession]:
        """The sessions of the robots notified since the last look (and, with ``ripe``, of
        those whose early odometry is due at ``now``), taken off those sets; the lock held."""
        heard, self._heard = self._heard, set()
        if ripe:
            for rid in [r for r, t in self._early.items() if t <= now]:
                del self._early[rid]
                heard.add(rid)
        return [self._sessions[r] for r in heard if r in self._sessions]

    def _select(self, sessions: list[NavigationSession], now: float
                ) -> tuple[int, list[tuple[NavigationSession, float]]]:
        """End the lost sessions of ``sessions`` at ``now``; the number ended and the due ones
        with their odometry's receive time (:meth:`_due`). A session with fresh odometry not
        due yet waits in ``_early`` for its time."""
        ended = 0
        due: list[tuple[NavigationSession, float]] = []
        period = self.timing.period
        for session in sessions:
            self._early.pop(session.robot_id, None)
            lost = session.lost(now)
            if lost is not None:
                session.end_lost(lost)
                ended += 1
                continue
            when = self._due(session, now)
            if when is not None:
                due.append((session, when))
            elif session.record.odom_at > session.odom_used:
                self._early[session.robot_id] = session.last_step + EARLY * period
        return ended, due

    def _refresh(self, due: list[tuple[NavigationSession, float]]) -> float:
        """Bring the fleet view of each map of ``due`` up to date (module docstring, 2.); the
        wall time [s] it took."""
        if self.fleet is None:
            return 0.0
        t0, c0 = time.perf_counter(), time.thread_time()
        for same in self._maps(s for s, _ in due).values():
            self.fleet.refresh(same[0].map_id, same[0].navigator.grid)
        self.costs.fleet += time.thread_time() - c0
        return time.perf_counter() - t0

    def _step(self, order: list[tuple[NavigationSession, float]]) -> None:
        """Step the sessions of ``order`` one by one, each publishing its command at once."""
        costs = self.costs
        for session, arrived in order:
            start = self.clock()
            session.timed = self.measure
            try:
                session.step(start, None if math.isnan(arrived) else arrived)
            except Exception:  # a bug must still stop the robot, and not the others
                log.exception("navigation session of robot %s crashed", session.robot_id)
                session.end_crashed()
            costs.steps += 1
            view, navigate, publish = session.spent
            costs.view += view
            costs.navigate += navigate
            costs.publish += publish
            if not math.isnan(arrived):
                costs.reactions += 1
                costs.wait += start - arrived
                costs.wait_max = max(costs.wait_max, start - arrived)

    @staticmethod
    def _maps(sessions: Iterable[NavigationSession]) -> dict[tuple[str | None, int],
                                                              list[NavigationSession]]:
        """The sessions of ``sessions`` with fleet awareness by map (map id and grid)."""
        out: dict[tuple[str | None, int], list[NavigationSession]] = {}
        for s in sessions:
            if s.fleet is not None:
                out.setdefault((s.map_id, id(s.navigator.grid)), []).append(s)
        return out

    def _rescan(self, sessions: list[NavigationSession], adds: int) -> None:
        """After a full scan of ``sessions`` (every session driven when :meth:`add` had been
        called ``adds`` times): when the next is due, the earliest time one of them may fall
        due or be lost without a notification, and the fleet-aware ones by map for
        :meth:`_gather_ahead`. A step moves a session's times later only, and :meth:`add` asks
        for a scan at once."""
        period = self.timing.period
        at = math.inf
        for session in sessions:
            if session.final:
                continue
            fresh = session.record.odom_at > session.odom_used
            at = min(at, session.last_step + (EARLY if fresh else LATE) * period,
                     session.record.odom_at + self.timing.odom_timeout)
        with self._lock:
            if self._adds == adds:  # no session added since the scan began
                self._scan_at = at
        self._by_map = list(self._maps(sessions).values())

    def _gather_ahead(self) -> None:
        """Gather each map of the sessions driven ahead (module docstring, 4.): for the time
        its next odometry is due, the oldest odometry a live robot of it stepped on plus a
        period."""
        assert self.fleet is not None
        c0 = time.thread_time()
        for same in self._by_map:
            used = [s.odom_used for s in same if not s.final]
            if used:
                one = same[0]
                self.costs.gathered_ahead += self.fleet.prepare(
                    one.map_id, one.navigator.grid, min(used) + self.timing.period)
        self.costs.ahead += time.thread_time() - c0

    def _due(self, session: NavigationSession, now: float) -> float | None:
        """``None`` when ``session`` is not due at ``now``; else the receive time of the
        odometry that triggered it (``nan``: stepped on its latest, not a reaction)."""
        period = self.timing.period
        since = now - session.last_step
        fresh = session.record.odom_at > session.odom_used
        if fresh and since >= EARLY * period:
            early = session.record.odom_at < session.last_step + EARLY * period
            return math.nan if early else session.record.odom_at
        return math.nan if since >= LATE * period else None

    def _urgency(self, item: tuple[NavigationSession, float]) -> float:
        """Sort key of a due robot: when it wanted its command [clock s], the receive time of
        its fresh odometry, else a period after its last step. Odometry arrives in bursts
        (the robots' clocks run together), and a pass steps them one by one over tens of ms: the
        oldest first keeps the longest odometry -> command delay at one pass."""
        session, arrived = item
        return session.last_step + self.timing.period if math.isnan(arrived) else arrived

    def _deadline(self) -> float:
        """When the next pass is due [clock s]: now when a robot was notified since the last,
        else the next full scan's time or a fresh robot's due time, whichever comes first."""
        with self._lock:
            if self._heard:
                return -math.inf
            return min(self._scan_at, min(self._early.values(), default=math.inf))

    def _run(self) -> None:
        while not self._stop.is_set():
            wait = self._deadline() - self.clock()
            if wait > 0:
                self.wake.wait(min(wait, 1.0))
            self.wake.clear()
            if self._stop.is_set():
                return
            try:
                self.step_once()
            except Exception:  # the loop must go on: every robot depends on it
                log.exception("control loop pass failed")
