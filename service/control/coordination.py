"""Replicas sharing robots through the store: one controller per robot, fenced, with failover.

The :class:`Coordinator` of a replica runs one loop every ``tick`` [s] (default 0.1 s, one
control period):

1. heartbeat its replica row and renew, in one statement, the leases of the robots it drives;
   a renewed lease moves each channel's fence (``valid_until``) to ``renewal start + ttl -
   margin``, so a replica that cannot renew (frozen, cut off from the database) stops
   publishing before the lease can expire in the database and another replica take it;
2. read the active navigations: a robot it drives whose navigation was cancelled or replaced
   on any replica is stopped or re-planned; a session that ended by itself (goal reached,
   failure, robot lost) writes its final state and releases the lease;
3. take the navigations assigned to it, and the orphans (owner not live: killed, frozen,
   handed over) when it is the least-loaded live replica (or the orphan waited
   ``orphan_grace``) and it hears the robot's odometry (a replica whose Zenoh link is down
   leaves it to the others): acquire the lease (a new epoch), re-plan from the robot's current
   odometry with the remembered goal and options, drive on.

A navigate request, on any replica, plans once to validate the goal (the caller's 4xx), then
goes to the robot's current owner if it has a live one, else to the one the placement names
(:mod:`.placement`; replicas: the live one with the fewest active navigations, ties: the
receiving replica). An orphan is taken at once by the replica the placement names, by any live
one after ``orphan_grace``. A navigation whose last lease expired
more than ``resume_window`` ago (a service restarted after a long stop) is failed with
``OWNER_LOST`` instead of resumed: a robot must not start moving on an old goal.
The lease is also announced on Zenoh as the liveliness token
``{prefix}/leases/{robot}/{replica}``.

A coordinator made with ``drives=False`` is the *front* of control workers
(:mod:`.workers`): it validates and records navigations for the workers (``placement``), cancels
and reports statuses like any replica, but is no live replica itself (no heartbeat): it never
holds a lease, takes an orphan or commands a robot except the stop of a cancel.

Concurrency. No lock is held over I/O (the store, planning, stopping a session, publishing):
one change of a robot at a time is a *claim* on it (a request waits for the claim, a round of
the loop skips a claimed robot until the next round), and a takeover plans and starts on a
small pool of its own (``TAKEOVERS``) while the rounds go on renewing every lease, the one being
taken over included.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import zenoh

from link.codec import CodecError, decode, encode
from link.config import Declared
from schemas.robot import NavigateRequest, NavigationStatus, NavReason, NavState, VelocityCommand
from service import convert
from service.core import GridMap, PlanningError, Twist
from service.core.traffic import Route
from service.store import StoreUnavailable
from service.store.navigations import NavigationRecord
from service.store.sql import SqlMapStore

from .errors import ControlError
from .placement import LeastLoaded, Placement
from .plane import ControlPlane, Prepared
from .session import CANCELLED, NavigationSession

log = logging.getLogger(__name__)

HANDOVER = "HANDOVER"
LEASE_LOST = "LEASE_LOST"
OWNER_LOST = NavReason.OWNER_LOST
TAKEOVERS = 2
"""Takeovers (lease, plan, start) made at once, beside the loop."""


@dataclass(frozen=True)
class CoordinationOptions:
    """lease_ttl: a lease lasts this long unrenewed [s]; tick: the loop's period [s] (renewals,
    new goals and cancels are seen within one); margin: the fence closes this long before the
    lease can expire [s]; orphan_grace: any live replica takes an orphan after this long [s];
    resume_window: an orphan whose lease expired longer ago is failed, not resumed [s]."""

    lease_ttl: float = 1.0
    tick: float = 0.1
    margin: float = 0.15
    orphan_grace: float = 0.3
    resume_window: float = 30.0

    def __post_init__(self) -> None:
        if not 0 < self.tick < self.lease_ttl / 3:
            raise ValueError(f"tick ({self.tick} s) must be under a third of lease_ttl "
                             f"({self.lease_ttl} s): a lease is renewed several times")
        if not 0 < self.margin < self.lease_ttl - self.tick:
            raise ValueError(f"margin must be in (0, lease_ttl - tick), got {self.margin}")


class DryChannel:
    """A channel that publishes nothing: the receiving replica's validation of a navigation
    another replica will drive."""

    epoch = 0
    last: VelocityCommand | None = None

    def send(self, command: Twist, final: bool = False, odom_stamp: float | None = None) -> None:
        return None

    def publish_status(self, status: NavigationStatus, final: bool = False) -> None:
        return None

    def publish_route(self, route: Route, session_id: str, map_id: str | None) -> None:
        return None


def _json(status: NavigationStatus) -> str:
    return encode(status).decode()


class Coordinator:
    """The replica ``plane.service_id`` of the robots in ``store``; ``load_grid(map_id)`` gives
    a stored map (cached), ``default_budget_ms`` the planner's time budget when a request
    gives none; ``placement`` chooses owners (default :class:`LeastLoaded`); ``drives=False``:
    a front that drives nothing (module docstring). ``open()`` after the plane, ``close()``
    before it."""

    def __init__(self, plane: ControlPlane, store: SqlMapStore,
                 load_grid: Callable[[str], GridMap], *, default_budget_ms: float = 5000.0,
                 options: CoordinationOptions | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 placement: Placement | None = None, drives: bool = True) -> None:
        self.plane = plane
        self.store = store
        self.load_grid = load_grid
        self.default_budget_ms = default_budget_ms
        self.options = options or CoordinationOptions()
        self.clock = clock
        self.placement: Placement = placement or LeastLoaded()
        self.drives = drives
        self.id = plane.service_id
        self._held: dict[str, int] = {}  # robot -> the epoch this replica drives it under
        self._tokens: dict[str, Declared] = {}
        self._orphans: dict[str, float] = {}  # navigation id -> first seen orphaned
        self._active: dict[str, NavigationRecord] = {}  # the latest tick's snapshot
        self._heard: dict[str, bytes] = {}  # robot -> latest status payload on Zenoh
        self._leasing: dict[str, int] = {}  # robot -> epoch: leased, a takeover under way
        self._busy: set[str] = set()  # robots a request or a takeover is changing now
        self._free = threading.Condition()  # guards _busy (held for no I/O)
        self._takeovers = ThreadPoolExecutor(TAKEOVERS, thread_name_prefix="takeover")
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._subscriber: Declared | None = None
        self._store_ok = True

    # ------------------------------------------------------------------ life
    def open(self) -> None:
        assert self.plane.session is not None, "open the control plane first"
        if self.drives:
            self.store.heartbeat(self.id, self.options.lease_ttl)
        self._subscriber = self.plane.session.declare_subscriber(
            self.plane.keys.status("*"), self._on_status)
        self.plane.status_of = self.status_of
        if getattr(self._takeovers, "_shutdown", False):  # opened again
            self._takeovers = ThreadPoolExecutor(TAKEOVERS, thread_name_prefix="takeover")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="coordinator", daemon=True)
        self._thread.start()

    def close(self, handover: bool = True) -> None:
        """Stop the loop; with ``handover``, stop driving and give every robot up at once (its
        navigation stays active with no owner: another replica takes it within a tick)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        self._takeovers.shutdown(wait=True, cancel_futures=True)
        for robot_id in list(self._held):
            with self._claimed(robot_id):
                session = self.plane.session_of(robot_id)
                if session is not None and not session.final:
                    session.stop(HANDOVER if handover else CANCELLED)
                try:
                    if handover and session is not None and robot_id in self._held:
                        self.store.update_navigation(session.session_id, owner="",
                                                     fence=(self.id, self._held[robot_id]))
                    self._release(robot_id)
                except StoreUnavailable:
                    self._drop(robot_id)
        try:
            if self.drives:
                self.store.remove_replica(self.id)
        except StoreUnavailable:
            log.warning("could not remove replica %s from the store", self.id)
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None
        self.plane.status_of = None

    # ------------------------------------------------------------------ requests
    def submit(self, prepared: Prepared, request: NavigateRequest) -> NavigationSession:
        """Record a validated navigation and hand it to its owner (this replica when it is the
        one: driving at once). The session returned drives the robot here, or is a dry one
        holding the validation's plan and first status."""
        robot_id = prepared.record.robot_id
        nav_id = uuid.uuid4().hex[:12]
        with self._claimed(robot_id):
            loads = self.store.replica_loads()
            current = self._active.get(robot_id) or self.store.latest_navigation(robot_id)
            if current is not None and current.active and current.owner in loads:
                owner = current.owner
            else:
                owner = self.placement.owner(robot_id, request.map_id, loads, self.id)
            dry = NavigationSession(prepared.record, prepared.navigator, prepared.first,
                                    prepared.state, DryChannel(),
                                    self.plane.options.timing, session_id=nav_id)
            goal = prepared.navigator.goal
            nav = self.store.add_navigation(NavigationRecord(
                id=nav_id, robot_id=robot_id, map_id=request.map_id, goal_x=goal[0],
                goal_y=goal[1], goal_yaw=prepared.navigator.goal_yaw,
                request=request.model_dump_json(), state=dry.status.state.value,
                owner=owner, status=_json(dry.status)))
            self._active[robot_id] = nav
            if owner != self.id or not self.drives:
                log.info("robot %s: navigation %s goes to replica %s", robot_id, nav_id, owner)
                return dry
            started = self.clock()
            epoch = self.store.acquire_lease(robot_id, self.id, self.options.lease_ttl)
            if epoch is None:  # the previous owner's lease is still running: the loop waits
                return dry
            try:
                return self._drive(nav, prepared, epoch, started)
            except Exception:
                self._abandon(nav)
                raise

    def _abandon(self, nav: NavigationRecord) -> None:
        """A navigation that could not start (a defect: validation is over by then): recorded
        failed, its lease released, the robot commanded to stop, so that a request answered 5xx
        drives nothing."""
        log.exception("robot %s: navigation %s could not start; stopping the robot",
                      nav.robot_id, nav.id)
        self.store.update_navigation(nav.id, state=NavState.FAILED,
                                     reason=NavReason.INTERNAL_ERROR)
        self._active.pop(nav.robot_id, None)
        self._release(nav.robot_id)
        self.plane.cancel(nav.robot_id)

    def cancel(self, robot_id: str) -> None:
        """Cancel the robot's navigation wherever it runs (its owner stops it within a tick);
        with nothing to stop here, command a stop under the robot's current epoch."""
        with self._claimed(robot_id):
            self.store.cancel_navigation(robot_id)
            self._active.pop(robot_id, None)
            session = self.plane.session_of(robot_id)
            if robot_id in self._held and session is not None and not session.final:
                session.stop(CANCELLED)
                self._release(robot_id)
                return
            lease = self.store.lease(robot_id)
            channel = self.plane.channel(robot_id)
            if lease is not None and lease.owner != self.id:
                channel.epoch = lease.epoch
            channel.valid_until = self.clock() + self.options.lease_ttl
            channel.send(Twist())

    def status_of(self, robot_id: str) -> NavigationStatus | None:
        """The robot's current navigation status: this replica's session when it drives it or
        the navigation ended under it (not an old session of a navigation another replica took
        over), else the owner's latest status heard on Zenoh, else the stored one."""
        session = self.plane.session_of(robot_id)
        nav = self._active.get(robot_id)
        if nav is None:
            try:
                nav = self.store.latest_navigation(robot_id)
            except StoreUnavailable:
                nav = None
        if session is not None and (nav is None or (nav.id == session.session_id and (
                robot_id in self._held or (not nav.active and nav.owner == self.id)))):
            return session.status  # driven here, or it ended here (or only known here)
        if nav is None:
            return None
        heard = self._heard_status(robot_id)
        if heard is not None and heard.session_id == nav.id and nav.active:
            return heard
        status = heard if heard is not None and heard.session_id == nav.id else (
            NavigationStatus.from_json(nav.status) if nav.status else None)
        if status is not None and status.state.value != nav.state:
            status = status.model_copy(update={"state": nav.state, "reason": nav.reason})
        return status

    @property
    def robots(self) -> list[str]:
        """The robots this replica drives now."""
        return sorted(self._held)

    # ------------------------------------------------------------------ the loop
    def _run(self) -> None:
        while not self._stop.wait(self.options.tick):
            try:
                self._tick()
                if not self._store_ok:
                    log.info("coordinator %s: the store is back", self.id)
                self._store_ok = True
            except StoreUnavailable as exc:
                if self._store_ok:
                    log.error("coordinator %s: the store is unavailable, robots stop when "
                              "their fence closes: %s", self.id, exc)
                self._store_ok = False
            except Exception:  # a bug must not end the loop: the fences would close for good
                log.exception("coordinator %s: tick failed", self.id)

    def _tick(self) -> None:
        """One round (module docstring). A robot that a request or a takeover is changing is
        left to it until the next round; a takeover plans on the takeover pool, so the round
        (and the other leases' renewals) never waits for a plan, a request or a session's
        end."""
        opts = self.options
        started = self.clock()
        if not self.drives:  # a front: the snapshot its status reports read, nothing more
            self._active = {nav.robot_id: nav for nav in self.store.active_navigations()}
            return
        self.store.heartbeat(self.id, opts.lease_ttl)
        held = dict(self._held)
        kept = self.store.renew_leases(self.id, {**self._leasing, **held}, opts.lease_ttl)
        for robot_id, epoch in held.items():
            if robot_id in kept:
                self.plane.channel(robot_id).valid_until = started + opts.lease_ttl - opts.margin
            elif self._held.get(robot_id) == epoch:  # not given up or taken anew meanwhile
                self._lose(robot_id)
        active = {nav.robot_id: nav for nav in self.store.active_navigations()}
        self._active = active
        for robot_id in list(self._held):
            if not self._claim(robot_id, wait=False):
                active.pop(robot_id, None)
                continue
            try:
                outcome = self._follow(robot_id, active.get(robot_id))
            finally:
                self._unclaim(robot_id)
            if outcome is False:
                active.pop(robot_id, None)
            elif isinstance(outcome, NavigationRecord):
                self._start_takeover(outcome)
        loads = self.store.replica_loads()
        for nav in active.values():
            if nav.robot_id in self._held or nav.robot_id in self._busy:
                continue
            if nav.owner == self.id:
                self._start_takeover(nav)
            elif nav.owner not in loads:
                first_seen = self._orphans.setdefault(nav.id, started)
                named = self.placement.owner(nav.robot_id, nav.map_id, loads, "")
                if (named == self.id or started - first_seen >= opts.orphan_grace) and \
                        self._start_takeover(nav):  # the next orphan may suit another better
                    loads[self.id] = loads.get(self.id, 0) + 1
        self._orphans = {k: v for k, v in self._orphans.items()
                         if any(n.id == k for n in active.values())}

    def _start_takeover(self, nav: NavigationRecord) -> bool:
        """Take ``nav`` on the takeover pool (:meth:`_take`), unless its robot is being changed
        already; whether it was started."""
        if not self._claim(nav.robot_id, wait=False):
            return False

        def take() -> None:
            try:
                self._take(nav)
            except StoreUnavailable:
                log.warning("robot %s: takeover of %s postponed: the store is unavailable",
                            nav.robot_id, nav.id)
            except Exception:  # a bug must not leave the robot claimed
                log.exception("robot %s: takeover of %s failed", nav.robot_id, nav.id)
            finally:
                self._unclaim(nav.robot_id)

        try:
            self._takeovers.submit(take)
        except RuntimeError:  # closing
            self._unclaim(nav.robot_id)
            return False
        return True

    def _follow(self, robot_id: str, nav: NavigationRecord | None) -> bool | NavigationRecord:
        """Keep a driven robot in line with its active navigation ``nav``; ``False`` when
        ``nav`` ended here (not to be taken again), ``nav`` itself when it is a new goal to
        take (a takeover, started by the caller)."""
        session = self.plane.session_of(robot_id)
        if session is None:
            self._release(robot_id)
            return True
        if session.final:
            self.store.update_navigation(session.session_id, state=session.status.state.value,
                                         reason=session.status.reason,
                                         status=_json(session.status),
                                         fence=(self.id, self._held[robot_id]))
        if nav is None or nav.id == session.session_id:
            if nav is None and not session.final:
                session.stop(CANCELLED)  # cancelled on another replica
            if nav is None or session.final:
                self._release(robot_id)
            return nav is None or not session.final
        if nav.owner in (self.id, "", None):
            return nav  # a new goal for a robot this replica drives
        else:
            session.stop(CANCELLED)
            self._release(robot_id)
        return True

    def _take(self, nav: NavigationRecord) -> None:
        """Drive ``nav``: lease, re-plan from the current odometry, start."""
        lease = self.store.lease(nav.robot_id)
        last = lease.expires_at if lease is not None else nav.updated_at
        if nav.owner != self.id and self.store.now() - last > self.options.resume_window:
            self.store.update_navigation(nav.id, state=NavState.FAILED, reason=OWNER_LOST)
            log.warning("robot %s: navigation %s failed: its owner %s was lost %.0f s ago",
                        nav.robot_id, nav.id, nav.owner, self.store.now() - last)
            return
        if not self._hears(nav.robot_id):
            return  # no fresh odometry here (the robot, or this replica's link, is down)
        started = self.clock()
        held = nav.robot_id in self._held  # a new goal for a robot driven here
        epoch = self.store.acquire_lease(nav.robot_id, self.id, self.options.lease_ttl)
        if epoch is None:
            return  # another replica still holds it: try again next tick
        self._leasing[nav.robot_id] = epoch  # renewed by the rounds while it plans
        try:
            self._plan_and_drive(nav, epoch, started, held)
        finally:
            self._leasing.pop(nav.robot_id, None)

    def _plan_and_drive(self, nav: NavigationRecord, epoch: int, started: float,
                        held: bool) -> None:
        """Re-plan ``nav`` from the current odometry and drive it under ``epoch`` (leased at
        ``started``); ``held``: the robot was driven here already (its lease stays when the
        plan fails)."""
        request = NavigateRequest.from_json(nav.request)
        try:
            grid = self.load_grid(nav.map_id)
            planner, dwa, nav_options = convert.navigate_options(
                request, self.plane.options.timing.period, self.default_budget_ms)
            prepared = self.plane.prepare(nav.robot_id, grid, (nav.goal_x, nav.goal_y),
                                          goal_yaw=nav.goal_yaw, planner_options=planner,
                                          dwa_options=dwa, nav_options=nav_options)
        except (ControlError, PlanningError, LookupError) as exc:
            code = getattr(exc, "code", "MAP_NOT_FOUND")
            self.store.update_navigation(nav.id, state="failed", reason=code,
                                         fence=(self.id, epoch))
            log.warning("robot %s: navigation %s failed on takeover: %s", nav.robot_id, nav.id,
                        exc)
            if not held:
                self._release(nav.robot_id)
            return
        self._drive(nav, prepared, epoch, started)

    def _drive(self, nav: NavigationRecord, prepared: Prepared, epoch: int,
               leased_at: float) -> NavigationSession:
        """Start driving ``prepared`` as ``nav`` under the lease ``epoch`` taken (or renewed)
        at ``leased_at`` [``clock`` s]."""
        robot_id = nav.robot_id
        took_over = nav.owner != self.id
        session = self.plane.start(prepared, map_id=nav.map_id, session_id=nav.id, epoch=epoch,
                                   valid_until=leased_at + self.options.lease_ttl
                                   - self.options.margin)
        self._held[robot_id] = epoch
        if robot_id not in self._tokens:
            assert self.plane.session is not None
            self._tokens[robot_id] = self.plane.session.liveliness().declare_token(
                self.plane.keys.lease_alive(robot_id, self.id))
        if not self.store.update_navigation(nav.id, owner=self.id, epoch=epoch,
                                            state=session.status.state.value,
                                            status=_json(session.status),
                                            fence=(self.id, epoch)):
            session.stop(CANCELLED)  # cancelled while it was planned
            self._release(robot_id)
            return session
        if took_over:
            log.info("robot %s: took navigation %s over from %s (epoch %d)", robot_id, nav.id,
                     nav.owner or "a handover", epoch)
        return session

    # ------------------------------------------------------------------ helpers
    def _claim(self, robot_id: str, wait: bool = True) -> bool:
        """Mark the robot as being changed here (a request, a round, a takeover), waiting
        while another change is under way (``wait``), else ``False`` at once when one is."""
        with self._free:
            while robot_id in self._busy:
                if not wait:
                    return False
                self._free.wait()
            self._busy.add(robot_id)
            return True

    def _unclaim(self, robot_id: str) -> None:
        with self._free:
            self._busy.discard(robot_id)
            self._free.notify_all()

    @contextlib.contextmanager
    def _claimed(self, robot_id: str) -> Iterator[None]:
        self._claim(robot_id)
        try:
            yield
        finally:
            self._unclaim(robot_id)

    def _hears(self, robot_id: str) -> bool:
        """Fresh odometry of the robot has reached this replica."""
        rec = self.plane.registry.get(robot_id)
        return (rec is not None and not rec.gone and rec.odom_payload is not None
                and self.clock() - rec.odom_at <= self.plane.options.odom_timeout)

    def _lose(self, robot_id: str) -> None:
        """The lease expired under this replica: fence at once, end the session silently."""
        channel = self.plane.channel(robot_id)
        channel.valid_until = -math.inf
        session = self.plane.session_of(robot_id)
        if session is not None and not session.final:
            session.stop(LEASE_LOST)
        log.warning("robot %s: lease lost by replica %s", robot_id, self.id)
        self._drop(robot_id)

    def _release(self, robot_id: str) -> None:
        self.store.release_lease(robot_id, self.id)
        self._drop(robot_id)

    def _drop(self, robot_id: str) -> None:
        self._held.pop(robot_id, None)
        token = self._tokens.pop(robot_id, None)
        if token is not None:
            token.undeclare()

    def _on_status(self, sample: zenoh.Sample) -> None:
        rid = self.plane.keys.robot_id_of(str(sample.key_expr))
        if rid is not None:
            self._heard[rid] = sample.payload.to_bytes()

    def _heard_status(self, robot_id: str) -> NavigationStatus | None:
        payload = self._heard.get(robot_id)
        if payload is None:
            return None
        try:
            return decode(payload, NavigationStatus)
        except CodecError:
            return None

