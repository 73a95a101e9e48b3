"""What a Zenoh peer can make the service hold is bounded (service/control/registry.py), on real
sessions over loopback: a flood of random payloads for random robot ids leaves no robot record,
a few log lines and exact counters in ``/metrics``; records need a liveliness token or valid
odometry and stop at ``FUSIONNAV_MAX_ROBOTS``, though a robot declaring its token always
displaces a made-up one; oversized payloads are dropped unread."""

from __future__ import annotations

import logging
import random
import re
import time
from collections.abc import Iterator

import httpx
import numpy as np
import pytest
import zenoh

from client.http import PlannerClient
from client.inprocess import InProcessTransport
from link.codec import CodecError, encode
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from schemas.live import LiveFrame
from schemas.robot import Odometry, Pose2D, SensedObstacles
from service.api.control import create_robot_app
from service.control import ControlPlane
from service.control.registry import LinkFaults, RegistryLimits, RobotRegistry
from service.core import GridMap
from service.settings import Settings

from .apikit import app_http
from .test_zenoh_robots_api import ScriptedRobot
from .test_zenoh_robots_api import odometry as robot_odometry
from .tlskit import wait_until

KEYS = KeySpace()
LIMIT = 4096
BLOCK = zenoh.CongestionControl.BLOCK


def odometry(seq: int = 1, x: float = 1.0) -> bytes:
    return encode(Odometry(seq=seq, stamp=time.time(), pose=Pose2D(x=x, y=1.0, theta=0.0)))


def metric(text: str, name: str, **labels: str) -> float:
    """The value of sample ``name{labels}`` in a text exposition (0 when absent)."""
    want = ",".join(f'{k}="{v}"' for k, v in sorted(labels.items()))
    for line in text.splitlines():
        match = re.fullmatch(rf"{name}(?:\{{(.*)\}})? (\S+)", line)
        if match and ",".join(sorted((match.group(1) or "").split(","))) == want:
            return float(match.group(2))
    return 0.0


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_tcp_port()}"


@pytest.fixture
def http(endpoint: str) -> Iterator[httpx.Client]:
    with app_http(Settings(store="memory", zenoh_listen=endpoint, max_payload_bytes=LIMIT,
                           max_robots=3)) as client:
        yield client


@pytest.fixture
def peer(endpoint: str) -> Iterator[zenoh.Session]:
    with open_session(ZenohSettings(connect=endpoint)) as session:
        yield session


def test_a_flood_of_random_payloads_leaves_no_robot(http: httpx.Client, peer: zenoh.Session,
                                                    caplog: pytest.LogCaptureFixture) -> None:
    rng = random.Random(7)
    caplog.set_level(logging.WARNING, logger="service.control.registry")
    expected = {"bad": 0, "oversized": 0, "invalid_id": 0, "unknown": 0}
    kinds = [
        ("bad", lambda: bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200)))),
        ("bad", lambda: b'{"seq": 1, "stamp": "NaN", "pose": {}}'),
        ("bad", lambda: odometry()[:-1]),
        ("oversized", lambda: odometry() + b" " * LIMIT),
        ("invalid_id", odometry),
        ("unknown", lambda: encode(SensedObstacles(stamp=time.time()))),
    ]
    for n in range(2000):
        kind, make = rng.choice(kinds)
        rid = f"r{rng.randrange(10**6)}"
        key = {"invalid_id": f"fusionnav/robots/{'x' * 65}{n}/odom",
               "unknown": KEYS.obstacles(rid)}.get(kind, KEYS.odom(rid))
        peer.put(key, make(), congestion_control=BLOCK)
        expected[kind] += 1

    def counted() -> dict[str, float]:
        text = http.get("/metrics").text
        return {"bad": metric(text, "fusionnav_zenoh_bad_payloads_total", robot="*", key="odom"),
                "oversized": metric(text, "fusionnav_zenoh_oversized_payloads_total",
                                    key="odom"),
                "invalid_id": metric(text, "fusionnav_zenoh_ignored_robots_total",
                                     reason="invalid_id"),
                "unknown": metric(text, "fusionnav_zenoh_ignored_robots_total",
                                  reason="unknown")}

    assert wait_until(lambda: counted() == expected, 30), (counted(), expected)
    assert http.get("/v1/robots").json()["robots"] == []
    assert metric(http.get("/metrics").text, "fusionnav_zenoh_robots") == 0
    lines = [r.getMessage() for r in caplog.records if r.name == "service.control.registry"]
    assert 1 <= len(lines) <= 5, lines
    assert all(len(line) < 600 for line in lines)


def test_records_need_a_token_or_valid_odometry_and_are_capped(
        http: httpx.Client, peer: zenoh.Session) -> None:
    peer.put(KEYS.odom("r1"), odometry(), congestion_control=BLOCK)
    token = peer.liveliness().declare_token(KEYS.robot_alive("r2"))
    peer.put(KEYS.odom("r3"), b"not json", congestion_control=BLOCK)
    assert wait_until(lambda: len(http.get("/v1/robots").json()["robots"]) == 2)
    robots = {r["robot_id"]: r for r in http.get("/v1/robots").json()["robots"]}
    assert robots["r1"]["odometry"]["pose"]["x"] == 1.0 and not robots["r1"]["online"]
    assert robots["r2"]["online"] and robots["r2"]["odometry"] is None
    def ignored() -> float:
        return metric(http.get("/metrics").text, "fusionnav_zenoh_ignored_robots_total",
                      reason="limit")

    for rid in ("r4", "r5", "r6"):
        peer.put(KEYS.odom(rid), odometry(), congestion_control=BLOCK)
    assert wait_until(lambda: ignored() == 2)
    assert sorted(r["robot_id"] for r in http.get("/v1/robots").json()["robots"]) == [
        "r1", "r2", "r4"]
    # robots declaring their token take the places of the stalest tokenless records, r1 then r4
    tokens = [peer.liveliness().declare_token(KEYS.robot_alive(rid)) for rid in ("r7", "r8")]
    assert wait_until(lambda: sorted(r["robot_id"] for r in http.get("/v1/robots").json()[
        "robots"]) == ["r2", "r7", "r8"])
    assert metric(http.get("/metrics").text, "fusionnav_zenoh_removed_robots_total",
                  reason="evicted") == 2
    tokens.append(peer.liveliness().declare_token(KEYS.robot_alive("r9")))
    assert wait_until(lambda: ignored() == 3)  # every record online: no place
    for t in (token, *tokens):
        t.undeclare()


def test_a_known_robots_bad_payloads_are_counted_and_do_not_refresh_its_odometry(
        endpoint: str, peer: zenoh.Session, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, logger="service.control.registry")
    with ControlPlane(ZenohSettings(listen=endpoint),
                      limits=RegistryLimits(max_payload_bytes=LIMIT)) as plane:
        good = odometry(x=2.0)
        assert wait_until(lambda: (peer.put(KEYS.odom("r1"), good, congestion_control=BLOCK),
                                   plane.registry.get("r1"))[1])
        rec = plane.registry.get("r1")
        assert rec is not None and rec.odometry() is not None
        peer.put(KEYS.odom("r1"), odometry(x=3.0), congestion_control=BLOCK)  # the last good
        assert wait_until(lambda: rec.odometry().pose.x == 3.0)
        garbage_from = time.monotonic()  # the plane's clock
        for n in range(20):
            peer.put(KEYS.odom("r1"), b"garbage %d" % n, congestion_control=BLOCK)
            peer.put(KEYS.obstacles("r1"), b"[]", congestion_control=BLOCK)
        peer.put(KEYS.obstacles("r1"), b"x" * (LIMIT + 1), congestion_control=BLOCK)
        assert wait_until(lambda: plane.registry.faults.snapshot()[:2] == (
            {("r1", "odom"): 20, ("r1", "obstacles"): 20}, {"obstacles": 1}))  # each one
        assert rec.odom_payload == b"garbage 19"
        assert rec.odometry().pose.x == 3.0  # the last good one
        assert rec.odom_at < garbage_from  # its age is a good payload's
        assert rec.obstacles() is None
    lines = [r.getMessage() for r in caplog.records if "robot r1" in r.getMessage()]
    assert len(lines) == 1, lines  # one line per robot per 10 s


def test_warnings_are_rate_limited_per_robot() -> None:
    now = [0.0]
    faults = LinkFaults(10.0, lambda: now[0])
    logged: list[str] = []
    handler = logging.Handler()
    handler.emit = lambda record: logged.append(record.getMessage())  # type: ignore[method-assign]
    logger = logging.getLogger("service.control.registry")
    logger.addHandler(handler)
    try:
        for t in (0.0, 1.0, 9.9, 10.0, 10.5, 25.0):
            now[0] = t
            faults.bad("r1", "odom", CodecError("bad"), "r1")
            faults.bad("r2", "odom", CodecError("bad"), "r2")
    finally:
        logger.removeHandler(handler)
    r1 = [line for line in logged if "robot r1" in line]
    assert len(r1) == 3 and len(logged) == 6
    assert "2 similar lines held back" in r1[1] and "1 similar lines held back" in r1[2]
    assert faults.snapshot()[0] == {("r1", "odom"): 6, ("r2", "odom"): 6}


@pytest.mark.parametrize("kwargs", [{"max_robots": 0}, {"max_payload_bytes": 10},
                                    {"log_interval": -1.0}])
def test_limits_are_checked(kwargs: dict) -> None:
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        RegistryLimits(**kwargs)


def test_a_full_registry_takes_a_robot_with_a_token_and_expires_tokenless_records() -> None:
    """Simulated clock: the stalest tokenless record not driven here makes room for a robot
    declaring its token; driven and online records stay; tokenless ones expire."""
    now = [100.0]
    driven = {"d"}
    registry = RobotRegistry(KEYS, lambda: now[0], RegistryLimits(max_robots=3, expire_after=30),
                             driven=lambda rid: rid in driven)
    for rid in ("d", "old", "new"):  # heard of at 100, 101, 102
        assert registry.record(rid) is not None
        now[0] += 1
    assert registry.record("tokenless") is None  # full: odometry alone takes no one's place
    assert registry.record("t1", online=True) is not None
    assert sorted(r.robot_id for r in registry.all()) == ["d", "new", "t1"]  # "old" evicted
    assert registry.record("t2", online=True) is not None  # then "new"; "d" is driven
    assert registry.record("t3", online=True) is None  # every record online or driven
    assert sorted(r.robot_id for r in registry.all()) == ["d", "t1", "t2"]
    registry.get("t2").online, registry.get("t2").gone = False, True  # its token went
    now[0] += 29
    assert len(registry.all()) == 3
    now[0] += 2  # 31 s after: the gone record expires, the driven one and t1 stay
    assert sorted(r.robot_id for r in registry.all()) == ["d", "t1"]
    driven.clear()
    registry.get("d").heard_at = 0.0
    now[0] += 2
    assert [r.robot_id for r in registry.all()] == ["t1"]
    assert registry.faults.snapshot()[3] == {"evicted": 2, "expired": 2}


def test_a_flood_of_made_up_ids_locks_no_real_robot_out(endpoint: str,
                                                         peer: zenoh.Session) -> None:
    """The attack: 10,000 ids of valid odometry fill the registry (1,000 records); a real robot
    that then declares its token and publishes odometry gets a record, is navigated (a 202 and
    commands), and the live frame lists it alone, under 64 KiB (the flood made it ~340 KB)."""
    app = create_robot_app(Settings(store="memory", zenoh_listen=endpoint))
    transport = InProcessTransport(app)
    try:
        with httpx.Client(transport=transport, base_url="http://fusionnav.test") as http:
            api = PlannerClient("http://fusionnav.test", http=http)
            assert wait_until(lambda: api.ready().ready, 120)

            def heard_first() -> bool:  # the service's subscription has reached the peer
                peer.put(KEYS.odom("flood0"), odometry(seq=0), congestion_control=BLOCK)
                return metric(http.get("/metrics").text, "fusionnav_zenoh_robots") >= 1

            assert wait_until(heard_first, 30)
            for n in range(1, 10_000):
                peer.put(KEYS.odom(f"flood{n}"), odometry(seq=n), congestion_control=BLOCK)
            assert wait_until(lambda: metric(http.get("/metrics").text,
                                             "fusionnav_zenoh_robots") == 1000, 60)
            assert wait_until(lambda: metric(http.get("/metrics").text,
                                             "fusionnav_zenoh_ignored_robots_total",
                                             reason="limit") > 0)  # full: later ids refused
            data = np.zeros((20, 40), dtype=np.int8)
            map_id = api.upload_map(GridMap(data, 0.1)).id
            robot = ScriptedRobot(peer, "real")
            try:
                assert wait_until(lambda: robot_odometry(api, "real"), 10)
                started = api.navigate("real", (3.5, 0.5), map_id=map_id)
                assert started.robot_id == "real"
                assert wait_until(lambda: len(robot.commands) > 0, 10)
                frame = app.state.feed.snapshot()
                wire = frame.to_json()
                assert len(wire) <= 64 * 1024
                assert [r.robot_id for r in LiveFrame.from_json(wire).robots] == ["real"]
                api.cancel("real")
            finally:
                robot.close()
    finally:
        transport.close()
