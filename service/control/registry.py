"""What the service knows of each robot, fed by Zenoh callbacks, with bounded inputs.

The callbacks store each payload with its receive time (:meth:`RobotRecord.store`), which
decodes and checks it there, once (so every bad payload is counted, not only the ones a reader
happens to look at), and wake the robot's session; readers get the latest usable message of
each stream, and only that one and the latest payload are kept.

What a peer on the key space can make the service hold is bounded:

* a record exists only for a robot that declared its liveliness token or published odometry
  that decodes (the first payload of an unknown robot is decoded in the callback: rare and
  cheap); obstacle reports and routes (another replica's, ``RouteAhead``) of robots without a
  record are dropped;
* at most ``max_robots`` records. A record without a liveliness token (never declared, or
  gone) that was heard of (odometry, token) no later than ``expire_after`` ago expires, unless
  its robot is driven here. When the registry is full, a robot declaring its token still gets
  a record: the stalest tokenless record of a robot not driven here is evicted (the one heard
  of least recently: one without odometry in the last seconds whenever there is one), so a
  flood of made-up ids cannot lock real robots out. Samples of other new ids are ignored and
  counted until records expire; a full registry of online or driven robots takes no one;
* robot ids that are not one safe key chunk of at most 64 characters are ignored and counted;
* payloads over ``max_payload_bytes`` are dropped before they are copied or decoded;
* payloads that do not decode (an unknown field included: robots' payloads are read strictly)
  are counted, each one, per robot and key (robots without a record share the robot label
  ``*``) and
  logged at most once per robot per ``log_interval`` (with the number of lines held back). A
  bad odometry payload does not refresh the odometry's age: the age stays the one of the last
  good payload, so a robot sending garbage is lost after ``odom_timeout``.
* a decoded odometry or obstacle report whose ``frame_id`` is not ``map`` is not used either
  (the service cannot transform it); one whose ``stamp`` is more than ``max_stamp_skew`` off the
  service's wall clock at receipt (a monotonic clock) is used, with a warning.

Every such fault is also counted by (robot, key, reason) and, for a robot with a record, kept as
a standing warning of the record (:meth:`RobotRecord.warnings`, ``GET /v1/robots/{id}``) until
a payload on that key is used without it; faults of robots without a record are kept, the
latest per key, in :attr:`LinkFaults.recent` (at most ``MAX_RECENT``).
"""

from __future__ import annotations

import functools
import logging
import threading
import time
from collections import OrderedDict, defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import zenoh

from link.codec import CodecError, decode
from link.config import Declared
from link.keys import MAX_ID_LENGTH, TOPICS, KeySpace
from link.reports import ObstacleReport, decode_obstacles
from schemas.robot import (
    LinkFault,
    LinkWarning,
    NavReason,
    Odometry,
    RouteAhead,
)

log = logging.getLogger(__name__)

UNKNOWN = "*"
"""The robot label of bad payloads from ids without a record."""
MAX_REASON = 300
"""Longest decoding error quoted in a warning [characters] (a report can hold 10,000 errors)."""
MAX_RECENT = 50
"""Faults of robots without a record kept for ``GET /v1/robots`` (the latest per key)."""
FRAMES = ("map",)
"""The ``frame_id`` values the service uses odometry and obstacles in (its map frame)."""
UNUSABLE = (LinkFault.UNDECODABLE, LinkFault.UNKNOWN_FRAME, LinkFault.OVERSIZED)
"""Faults that make the service drop the payload (``clock_skew`` only warns)."""


@dataclass(frozen=True)
class RegistryLimits:
    """max_robots: robot records kept; max_payload_bytes: larger odometry, obstacle and route
    payloads are dropped unread [bytes] (2 MiB holds the largest obstacle report, 10,000
    circles, ~1.5 MB as JSON); log_interval: at most one warning per robot per this long [s];
    expire_after: a record without a liveliness token not heard of for this long is removed
    [s] (checked at most once a second)."""

    max_robots: int = 1000
    max_payload_bytes: int = 2 * 1024 * 1024
    log_interval: float = 10.0
    max_stamp_skew: float = 5.0
    """stamps further than this off the service's wall clock get a ``clock_skew`` warning [s]"""
    expire_after: float = 30.0

    def __post_init__(self) -> None:
        if self.max_robots < 1:
            raise ValueError(f"max_robots must be >= 1, got {self.max_robots}")
        if not self.expire_after > 0:
            raise ValueError(f"expire_after must be > 0 s, got {self.expire_after}")
        if self.max_payload_bytes < 1024:
            raise ValueError(f"max_payload_bytes must be >= 1024, got {self.max_payload_bytes}")
        if not self.log_interval >= 0:
            raise ValueError(f"log_interval must be >= 0 s, got {self.log_interval}")


class LinkFaults:
    """Counts of what the registry refused, and the per-robot rate limit of its warnings."""

    def __init__(self, log_interval: float, clock: Callable[[], float],
                 keys: KeySpace | None = None) -> None:
        self.log_interval = log_interval
        self.clock = clock
        self.keys = keys or KeySpace()
        self.bad_payloads: dict[tuple[str, str], int] = defaultdict(int)
        """(robot id or ``*``, key) -> payloads that did not decode."""
        self.oversized: dict[str, int] = defaultdict(int)
        """key -> payloads over the size limit."""
        self.removed: dict[str, int] = defaultdict(int)
        """reason (``expired``, ``evicted``) -> records removed."""
        self.ignored: dict[str, int] = defaultdict(int)
        """reason (``limit``, ``invalid_id``, ``unknown``) -> samples of robots that get no
        record (``unknown``: obstacle reports or routes of a robot without a record)."""
        self.by_reason: dict[tuple[str, str, LinkFault], int] = defaultdict(int)
        """(robot id or ``*``, key, reason) -> faults (every kind, ``clock_skew`` included)."""
        self.recent: OrderedDict[str, LinkWarning] = OrderedDict()
        """Zenoh key -> the latest fault of a robot without a record (at most MAX_RECENT)."""
        self._lock = threading.Lock()
        self._last_log: dict[str, tuple[float, int]] = {}  # robot -> (logged at, held back)

    def bad(self, robot: str, key: str, error: CodecError, robot_id: str) -> str:
        """Count a bad ``key`` payload of ``robot`` (``*`` for one without a record) sent by
        ``robot_id``; the reason quoted in the warning."""
        with self._lock:
            self.bad_payloads[(robot, key)] += 1
        text = str(error)
        reason = text if len(text) <= MAX_REASON else text[:MAX_REASON] + "..."
        self.fault(robot, key, LinkFault.UNDECODABLE, self.key_of(robot_id, key), reason)
        self.warn(robot, "robot %s: ignoring a bad %s payload: %s", robot_id, key, reason)
        return reason

    def too_big(self, robot: str, key: str, size: int, limit: int, robot_id: str) -> None:
        """Count a ``key`` payload over ``limit`` bytes (warnings as in :meth:`bad`)."""
        with self._lock:
            self.oversized[key] += 1
        self.fault(robot, key, LinkFault.OVERSIZED, self.key_of(robot_id, key),
                   f"a {size}-byte payload, over the limit of {limit} bytes")
        self.warn(robot, "robot %s: dropped a %d-byte %s payload (limit %d bytes)", robot_id,
                  size, key, limit)

    def ignore(self, reason: str, message: str, *args: object, key: str = "",
               fault: LinkFault | None = None) -> None:
        """Count a sample of a robot that gets no record (its warning rate-limited per
        ``reason``, so that one kind of mistake does not hide another); ``key``, ``fault``:
        remember it in :attr:`recent`."""
        with self._lock:
            self.ignored[reason] += 1
        if fault is not None:
            topic = key.rsplit("/", 1)[-1]
            self.fault(UNKNOWN, topic if topic in TOPICS else "liveliness", fault, key,
                       message % args)
        self.warn(f"{UNKNOWN}:{reason}", message, *args)

    def count_removed(self, reason: str) -> None:
        with self._lock:
            self.removed[reason] += 1

    def key_of(self, robot_id: str, key: str) -> str:
        """The Zenoh key of ``robot_id``'s stream ``key`` (``odom``, ``obstacles``...)."""
        return f"{self.keys.prefix}/robots/{robot_id}/{key}"

    def fault(self, robot: str, key: str, reason: LinkFault, where: str,
              message: str | None = None) -> None:
        """Count a ``reason`` fault of ``robot`` (``*``) on the stream ``key``; for ``*`` with a
        ``message``, keep it in :attr:`recent` under the Zenoh key ``where`` (a record keeps
        its own, :meth:`RobotRecord.flag`)."""
        with self._lock:
            self.by_reason[(robot, key, reason)] += 1
            if robot != UNKNOWN or message is None:
                return
            where = where[:200]
            old = self.recent.pop(where, None)
            self.recent[where] = LinkWarning(key=where, reason=reason, message=message,
                                             count=1 if old is None else old.count + 1,
                                             last_seen=time.time())
            while len(self.recent) > MAX_RECENT:
                self.recent.popitem(last=False)

    def recent_warnings(self) -> list[LinkWarning]:
        """The latest faults of robots without a record, newest first."""
        with self._lock:
            return list(reversed(self.recent.values()))

    def warn(self, robot: str, message: str, *args: object) -> None:
        """Log a warning unless one was logged for ``robot`` less than ``log_interval`` ago."""
        now = self.clock()
        with self._lock:
            last, held = self._last_log.get(robot, (float("-inf"), 0))
            if now - last < self.log_interval:
                self._last_log[robot] = (last, held + 1)
                return
            self._last_log[robot] = (now, 0)
        suffix = f" ({held} similar lines held back)" if held else ""
        log.warning(message + suffix, *args)

    def snapshot(self) -> tuple[dict[tuple[str, str], int], dict[str, int], dict[str, int],
                                dict[str, int]]:
        """Copies of ``(bad_payloads, oversized, ignored, removed)``."""
        with self._lock:
            return (dict(self.bad_payloads), dict(self.oversized), dict(self.ignored),
                    dict(self.removed))

    def reasons(self) -> dict[tuple[str, str, LinkFault], int]:
        """A copy of :attr:`by_reason`."""
        with self._lock:
            return dict(self.by_reason)


T = TypeVar("T")


def _as(model: type[T], value: object | None) -> T | None:
    """``value`` as the ``model`` it is (a stream holds only that stream's message)."""
    assert value is None or isinstance(value, model)
    return value


STREAMS: dict[str, Callable[[bytes], object]] = {
    "odom": functools.partial(decode, model=Odometry, unknown="forbid"),
    "obstacles": decode_obstacles,
    "route": functools.partial(decode, model=RouteAhead, unknown="ignore")}
"""Each stream's decoder, raising ``CodecError``: robots' payloads are read strictly (unknown
fields forbidden; an obstacle report straight into one array, :mod:`link.reports`), routes (a
service's message) accept a newer replica's unknown fields."""


@dataclass
class RobotRecord:
    """Latest odometry, obstacle and route payloads of one robot (the route: published by the
    replica that drives it), the latest usable message of each and its monotonic receive time
    [s], whether its liveliness token is there (``online``) or was there and disappeared
    (``gone``; a robot that never declared one is neither), ``heard_at`` the latest of its
    creation, odometry and liveliness change [monotonic s], and ``wake``, set on new odometry
    and on liveliness changes."""

    robot_id: str
    online: bool = False
    gone: bool = False
    heard_at: float = 0.0
    wake: threading.Event = field(default_factory=threading.Event)
    faults: LinkFaults | None = None
    _payloads: dict[str, bytes] = field(default_factory=dict)
    _latest: dict[str, tuple[object, float]] = field(default_factory=dict)
    _flags: dict[tuple[str, LinkFault], tuple[int, str, float]] = field(default_factory=dict)
    max_stamp_skew: float = 5.0
    _storing: threading.Lock = field(default_factory=threading.Lock, repr=False)
    on_odometry: Callable[[str], None] | None = field(default=None, repr=False)
    """Called with the robot's id after each usable odometry is stored (the registry's)."""

    @property
    def odom_payload(self) -> bytes | None:
        """The latest odometry payload, usable or not."""
        return self._payloads.get("odom")

    @property
    def odom_at(self) -> float:
        return self._at("odom")

    @property
    def obstacles_at(self) -> float:
        return self._at("obstacles")

    @property
    def route_at(self) -> float:
        return self._at("route")

    def _at(self, name: str) -> float:
        """Receive time [s] of the stream's latest usable message (0 before any)."""
        return self._latest.get(name, (None, 0.0))[1]

    def _value(self, name: str) -> object | None:
        return self._latest.get(name, (None, 0.0))[0]

    def odometry(self) -> Odometry | None:
        """The latest valid odometry (``None`` before any)."""
        return _as(Odometry, self._value("odom"))

    def obstacles(self) -> ObstacleReport | None:
        """The latest valid obstacle report (``None`` before any): a ``SensedObstacles`` or
        the ROS 2 bridge's scan, as one array."""
        return _as(ObstacleReport, self._value("obstacles"))

    def route(self) -> RouteAhead | None:
        """The latest valid route ahead another service published (``None`` before any)."""
        return _as(RouteAhead, self._value("route"))

    def store(self, name: str, payload: bytes, at: float, value: object | None = None) -> None:
        """The stream ``name``'s (``odom``, ``obstacles``, ``route``) new payload received at
        ``at`` [s], decoded and checked here, once: a bad one is counted and flagged, and the
        stream keeps its last usable message and that one's receive time. ``value``: its
        message, already decoded and checked by the caller (the ROS 2 bridge,
        :mod:`service.ros2.bridge`), used as it is, clearing the stream's warnings."""
        with self._storing:
            self._payloads[name] = payload
            if value is None:
                value = self._checked(name, payload, at)
            else:
                for flag in [f for f in self._flags if f[0] == name]:
                    self._flags.pop(flag, None)
            if value is not None:
                self._latest[name] = (value, at)
        if name == "odom":
            self.heard_at = at
            if value is not None and self.on_odometry is not None:
                self.on_odometry(self.robot_id)

    def _checked(self, name: str, payload: bytes, at: float) -> object | None:
        """``payload`` decoded, in the map frame, its stamp checked; ``None`` when unusable."""
        try:
            value = STREAMS[name](payload)
        except CodecError as exc:
            if self.faults is not None:
                reason = self.faults.bad(self.robot_id, name, exc, self.robot_id)
                self.flag(name, LinkFault.UNDECODABLE, reason)
            return None
        frame = getattr(value, "frame_id", FRAMES[0])
        if frame not in FRAMES:
            self._fault(name, LinkFault.UNKNOWN_FRAME, f"frame_id {frame!r} is not the map "
                        f"frame ({', '.join(FRAMES)}): obstacles and poses must be in the "
                        f"map frame")
            return None
        for reason in UNUSABLE:
            self._flags.pop((name, reason), None)
        self._check_stamp(name, value, at)
        return value

    def _check_stamp(self, name: str, value: object, at: float) -> None:
        """Warn (``clock_skew``) when a stamp is far off the wall clock at receipt (``at`` on
        the registry's clock); the payload is used all the same."""
        stamp = getattr(value, "stamp", None)
        if stamp is None or self.faults is None or name == "route":
            return
        received = time.time() - (self.faults.clock() - at)
        skew = stamp - received
        if abs(skew) <= self.max_stamp_skew:
            self._flags.pop((name, LinkFault.CLOCK_SKEW), None)
            return
        self._fault(name, LinkFault.CLOCK_SKEW,
                    f"stamp {stamp:.3f} is {skew:+.1f} s off the service's wall clock (limit "
                    f"{self.max_stamp_skew:g} s): stamps must be wall-clock UNIX time "
                    f"(time.time()), not a monotonic clock; ages are measured on receipt")

    def _fault(self, name: str, reason: LinkFault, message: str) -> None:
        """Count, log (rate-limited) and flag a fault of this robot's stream ``name``."""
        self.flag(name, reason, message)
        if self.faults is not None:
            self.faults.fault(self.robot_id, name, reason, "")
            self.faults.warn(self.robot_id, "robot %s: %s payload: %s: %s", self.robot_id,
                             name, reason.value, message)

    def flag(self, name: str, reason: LinkFault, message: str) -> None:
        """A standing warning on the stream ``name`` (counted, with the latest message)."""
        count = self._flags.get((name, reason), (0, "", 0.0))[0]
        self._flags[(name, reason)] = (count + 1, message, time.time())

    def warnings(self, keys: KeySpace) -> list[LinkWarning]:
        """The standing warnings of the robot's streams."""
        return [LinkWarning(key=keys.robot_topic(self.robot_id, name), reason=reason,
                            message=message, count=count, last_seen=seen)
                for (name, reason), (count, message, seen) in sorted(dict(self._flags).items())]

    def explain(self, reason: str | None, message: str | None) -> str | None:
        """``message`` of a navigation held or ended with ``reason``, plus why the robot's own
        payloads could not be used when that is the cause (``SENSOR_STALE``/``SENSOR_LOST``:
        obstacle reports, ``ODOM_STALE``/``ROBOT_LOST``: odometry)."""
        streams: dict[str, str] = {NavReason.SENSOR_STALE: "obstacles",
                                   NavReason.SENSOR_LOST: "obstacles", NavReason.ODOM_STALE: "odom",
                                   NavReason.ROBOT_LOST: "odom"}
        name = streams.get(reason or "")
        if name is None:
            return message
        flags = dict(self._flags)
        causes = [f"{r.value}: {flags[(name, r)][1]}" for r in UNUSABLE if (name, r) in flags]
        if not causes:
            return message
        what = "obstacle reports" if name == "obstacles" else "odometry payloads"
        return f"{message or reason}; {what} arrive but cannot be used: {'; '.join(causes)}"


class RobotRegistry:
    """Every robot heard of on the key space; declare its subscriptions with :meth:`attach`."""

    SWEEP_INTERVAL = 1.0
    """Expired records are looked for at most this often [s]."""

    def __init__(self, keys: KeySpace, clock: Callable[[], float] = time.monotonic,
                 limits: RegistryLimits | None = None,
                 driven: Callable[[str], bool] = lambda robot_id: False) -> None:
        """``driven(robot_id)``: whether a session here drives the robot (its record is never
        expired nor evicted: the session holds it)."""
        self.keys = keys
        self.clock = clock
        self.limits = limits or RegistryLimits()
        self.faults = LinkFaults(self.limits.log_interval, clock, keys)
        self.driven = driven
        self._robots: dict[str, RobotRecord] = {}
        self._lock = threading.Lock()
        self._swept_at = float("-inf")
        self.listener: Callable[[str], None] | None = None
        """Called with the robot's id (on the storing thread: Zenoh's) after new usable
        odometry of a robot driven here or a liveliness change: the control loop's wake-up
        (the odometry of a robot another replica or control worker drives, half of what each
        of 2 workers hears, makes nothing due here)."""

    def attach(self, session: zenoh.Session) -> list[Declared]:
        """Declare the odometry, obstacle, route and robot-liveliness subscribers on
        ``session``; routes only from other sessions (this service's own, one per robot and
        control period, would be decoded here only to be ignored by the fleet view)."""
        k = self.keys
        return [
            session.declare_subscriber(k.odom("*"), self._on_odom),
            session.declare_subscriber(k.obstacles("*"), self._on_obstacles),
            session.declare_subscriber(k.route("*"), self._on_route,
                                       allowed_origin=zenoh.Locality.REMOTE),
            session.liveliness().declare_subscriber(k.robot_alive("*"), self._on_liveliness,
                                                    history=True),
        ]

    def get(self, robot_id: str) -> RobotRecord | None:
        return self._robots.get(robot_id)

    def all(self) -> list[RobotRecord]:
        with self._lock:
            self._sweep(self.clock())
            return sorted(self._robots.values(), key=lambda r: r.robot_id)

    def __len__(self) -> int:
        return len(self._robots)

    def record(self, robot_id: str, *, online: bool = False) -> RobotRecord | None:
        """The record of ``robot_id``, created if there is room, or for an ``online`` robot (its
        liveliness token is there) by evicting the stalest tokenless record not driven here;
        else counted, ``None``."""
        rec = self._robots.get(robot_id)
        if rec is not None:
            return rec
        with self._lock:
            rec = self._robots.get(robot_id)
            if rec is None:
                now = self.clock()
                if len(self._robots) >= self.limits.max_robots:
                    self._sweep(now, force=online)
                if len(self._robots) >= self.limits.max_robots and online:
                    self._evict_one()
                if len(self._robots) < self.limits.max_robots:
                    rec = self._robots[robot_id] = RobotRecord(
                        robot_id, online=online, heard_at=now, faults=self.faults,
                        max_stamp_skew=self.limits.max_stamp_skew,
                        on_odometry=self._heard_odometry)
        if rec is None:
            self.faults.ignore("limit", "robot %s ignored: the registry holds its "
                               "limit of %d robots (FUSIONNAV_MAX_ROBOTS)", robot_id,
                               self.limits.max_robots, key=self.keys.robot_alive(robot_id),
                               fault=LinkFault.LIMIT)
        return rec

    def _removable(self, rec: RobotRecord) -> bool:
        return not rec.online and not self.driven(rec.robot_id)

    def _sweep(self, now: float, force: bool = False) -> None:
        """Remove the expired records (caller holds the lock); at most once per
        ``SWEEP_INTERVAL`` unless ``force``."""
        if not force and now - self._swept_at < self.SWEEP_INTERVAL:
            return
        self._swept_at = now
        horizon = now - self.limits.expire_after
        for rid in [rid for rid, rec in self._robots.items()
                    if rec.heard_at < horizon and self._removable(rec)]:
            del self._robots[rid]
            self.faults.count_removed("expired")

    def _evict_one(self) -> None:
        """Evict the tokenless record heard of least recently, of a robot not driven here
        (caller holds the lock); none when every record is online or driven."""
        candidates = [rec for rec in self._robots.values() if self._removable(rec)]
        if candidates:
            stalest = min(candidates, key=lambda rec: rec.heard_at)
            del self._robots[stalest.robot_id]
            self.faults.count_removed("evicted")

    # ------------------------------------------------------------------ zenoh callbacks
    def _robot_id(self, sample: zenoh.Sample) -> str | None:
        key = str(sample.key_expr)
        rid = self.keys.robot_id_of(key)
        if rid is None:
            self.faults.ignore("invalid_id", "ignored a sample on %r: not a valid robot id "
                               "(1 to %d letters, digits, '_' or '-'; no '.', '/', '*')",
                               key[:200], MAX_ID_LENGTH, key=key, fault=LinkFault.INVALID_ID)
        return rid

    def _payload(self, sample: zenoh.Sample, rid: str, key: str) -> bytes | None:
        size = len(sample.payload)
        if size > self.limits.max_payload_bytes:
            rec = self._robots.get(rid)
            self.faults.too_big(rid if rec is not None else UNKNOWN, key, size,
                                self.limits.max_payload_bytes, rid)
            if rec is not None:
                rec.flag(key, LinkFault.OVERSIZED, f"a {size}-byte payload, over the limit of "
                         f"{self.limits.max_payload_bytes} bytes (FUSIONNAV_MAX_PAYLOAD_BYTES)")
            return None
        return sample.payload.to_bytes()

    def _on_odom(self, sample: zenoh.Sample) -> None:
        rid = self._robot_id(sample)
        payload = None if rid is None else self._payload(sample, rid, "odom")
        if rid is None or payload is None:
            return
        at = self.clock()
        rec = self._robots.get(rid)
        if rec is None:  # an unknown robot: only valid odometry makes it known
            try:
                decode(payload, Odometry, unknown="forbid")
            except CodecError as exc:
                self.faults.bad(UNKNOWN, "odom", exc, rid)
                return
            rec = self.record(rid)
            if rec is None:
                return
        rec.store("odom", payload, at)  # a bad payload is counted, keeps the good age
        rec.wake.set()

    def _heard_odometry(self, robot_id: str) -> None:
        """A record's new usable odometry (:meth:`RobotRecord.store`, whoever stored it): the
        listener's, if the robot is driven here (others make nothing due here)."""
        if self.listener is not None and self.driven(robot_id):
            self.listener(robot_id)

    def _on_obstacles(self, sample: zenoh.Sample) -> None:
        self._on_known(sample, "obstacles")

    def _on_route(self, sample: zenoh.Sample) -> None:
        self._on_known(sample, "route")

    def _on_known(self, sample: zenoh.Sample, name: str) -> None:
        """Store a ``name`` payload (``obstacles``, ``route``) of a robot with a record."""
        rid = self._robot_id(sample)
        if rid is None:
            return
        rec = self._robots.get(rid)
        if rec is None:  # obstacle reports and routes alone make no record
            self.faults.ignore("unknown", "robot %s: ignored %s before its odometry or "
                               "liveliness token", rid, name, key=self.faults.key_of(rid, name),
                               fault=LinkFault.UNKNOWN_ROBOT)
            return
        payload = self._payload(sample, rid, name)
        if payload is not None:
            rec.store(name, payload, self.clock())

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        rid = self._robot_id(sample)
        if rid is None:
            return
        online = sample.kind == zenoh.SampleKind.PUT
        rec = self._robots.get(rid) if not online else self.record(rid, online=True)
        if rec is None:
            return
        rec.online, rec.gone = online, not online
        rec.heard_at = self.clock()
        rec.wake.set()
        if self.listener is not None:
            self.listener(rid)
        log.info("robot %s is %s", rec.robot_id, "online" if online else "gone")
