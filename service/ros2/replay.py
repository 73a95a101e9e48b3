"""Replaying a rosbag2 recording (SQLite or MCAP, e.g. written by ``rosbags`` or ``ros2 bag
record``) into the service over Zenoh, as zenoh-bridge-ros2dds would have forwarded it live: the
CDR of every message of a type the service reads (``Odometry``, ``LaserScan``, ``TFMessage``,
``PoseWithCovarianceStamped``) on the key of its topic (``/tb3/scan`` -> ``tb3/scan``, under
``namespace`` when one is given, like the bridge's ``-n``), at the recorded pace times ``rate``.
Other topics (``cmd_vel``, images...) are skipped: the service makes its own commands.

``tf_static`` topics go out latched (an advanced publisher with a cache: the session needs
timestamping), as the bridge serves a transient-local topic. With ``restamp`` (the default)
every header stamp is moved into today's time so that the service's stamp checks pass: a
message recorded at ``t`` after the bag's start is stamped ``t / rate`` after the replay's
start (header stamps keep their offset to the recording times).
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import zenoh
import zenoh.ext
from rosbags.rosbag2 import Reader

from link.codec import CDR, CodecError
from link.config import Publishing
from link.ros2 import LASER_SCAN, ODOMETRY, POSE_WITH_COVARIANCE, TF_MESSAGE, restamp

REPLAYED = frozenset({ODOMETRY, LASER_SCAN, TF_MESSAGE, POSE_WITH_COVARIANCE})


@dataclass(frozen=True)
class ReplayOptions:
    """rate: playback speed (2: twice as fast); restamp: move header stamps to today;
    namespace: key prefix (the bridge's ``-n``); topics: only these topics (empty: every topic
    of a replayed type)."""

    rate: float = 1.0
    restamp: bool = True
    namespace: str = ""
    topics: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not 0.01 <= self.rate <= 100:
            raise ValueError(f"rate must be in [0.01, 100], got {self.rate!r}")


@dataclass
class ReplayReport:
    """Messages ``sent`` and ``bad`` (did not decode for re-stamping) per topic, topics
    ``skipped`` (a type the service does not read) with their message counts."""

    sent: Counter[str] = field(default_factory=Counter)
    bad: Counter[str] = field(default_factory=Counter)
    skipped: dict[str, int] = field(default_factory=dict)


def topic_key(topic: str, namespace: str = "") -> str:
    """The Zenoh key zenoh-bridge-ros2dds gives ``topic`` (under ``namespace``)."""
    parts = [p for p in (namespace.strip("/"), topic.strip("/")) if p]
    return "/".join(parts)


def replay(path: Path, session: zenoh.Session, options: ReplayOptions = ReplayOptions(),
           stop: threading.Event | None = None,
           clock: Callable[[], float] = time.monotonic,
           wall_ns: Callable[[], int] = time.time_ns) -> ReplayReport:
    """Publish the bag at ``path`` on ``session`` until it ends or ``stop`` is set."""
    stop = stop or threading.Event()
    report = ReplayReport()
    with Reader(path) as reader:
        wanted = [c for c in reader.connections if c.msgtype in REPLAYED
                  and (not options.topics or c.topic in options.topics)]
        report.skipped = {c.topic: c.msgcount for c in reader.connections if c not in wanted}
        publishers: dict[int, Publishing] = {}
        for c in wanted:
            key = topic_key(c.topic, options.namespace)
            publishers[c.id] = (zenoh.ext.declare_advanced_publisher(
                session, key, encoding=CDR, cache=zenoh.ext.CacheConfig(1),
                publisher_detection=True) if c.topic.rstrip("/").endswith("tf_static")
                else session.declare_publisher(key, encoding=CDR))
        start_log, start_clock, start_wall = reader.start_time, clock(), wall_ns()

        def today(ns: int) -> int:
            return start_wall + int((ns - start_log) / options.rate)

        try:
            for c, logged, raw in reader.messages(connections=wanted):
                due = start_clock + (logged - start_log) / 1e9 / options.rate
                if stop.wait(max(0.0, due - clock())):
                    break
                try:
                    payload = restamp(raw, c.msgtype, today) if options.restamp else bytes(raw)
                except CodecError:
                    report.bad[c.topic] += 1
                    continue
                publishers[c.id].put(payload)
                report.sent[c.topic] += 1
        finally:
            for pub in publishers.values():
                pub.undeclare()
    return report
