"""Zenoh access control from ``fusionnav certs zenoh-config`` on real sessions over mutual TLS
(loopback): ``fusionnav router`` as a process enforces it between the service and the robots,
and the service enforces its own copy on robots connected to it directly. Robot ``r1``'s
certificate cannot publish for ``r2``, declare ``r2``'s liveliness token, receive ``r2``'s
commands or command ``r2``; the service still drives ``r1``.

Zenoh applies the block on the node whose configuration holds it, to the messages crossing its
links, so a robot's messages to its *own* session's subscribers never cross a link and are not
filtered (see ``test_local_delivery_is_not_filtered``)."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import zenoh

from client.robot_link import CONTROLLER_LOST, RobotLink
from link.codec import decode, encode
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from schemas.robot import Odometry, Pose2D, SensedObstacles, Vector3, VelocityCommand
from service.control import ControlPlane
from service.core import GridMap
from service.security.certs import identities, issue
from service.security.zenoh_acl import access_control

from .tlskit import make_pki, wait_until, write_config

KEYS = KeySpace()
SCENE = Path(__file__).resolve().parent.parent / "maps" / "scene2.yaml"
GRID = GridMap(np.zeros((20, 40), dtype=np.int8), 0.1)


def odometry(x: float = 0.5, y: float = 0.5, seq: int = 1) -> bytes:
    return encode(Odometry(seq=seq, stamp=time.time(), pose=Pose2D(x=x, y=y, theta=0.0)))


class Robot:
    """A robot link on a session of its certificate, publishing odometry at 20 Hz and keeping
    every command it is sent."""

    def __init__(self, config: Path, robot_id: str) -> None:
        self.session = open_session(ZenohSettings(mode="client", config_file=config))
        self.link = RobotLink(self.session, robot_id).__enter__()
        self.commands: list[VelocityCommand] = []
        self.session.declare_subscriber(KEYS.cmd_vel(robot_id), lambda s: self.commands.append(
            decode(s.payload.to_bytes(), VelocityCommand)))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.05):
            self.link.publish_odometry(0.5, 0.5, 0.0, 0.0, 0.0)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.link.close()
        self.session.close()


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_pki(tmp_path_factory.mktemp("pki"))


@pytest.fixture(scope="module")
def router(pki: Path) -> Iterator[str]:
    """``fusionnav router --zenoh-config router.json5`` on a free port; yields its endpoint."""
    endpoint = f"tls/localhost:{free_tcp_port()}"
    config = write_config(pki, "router", listen=[endpoint])
    proc = subprocess.Popen([sys.executable, "-m", "service.cli", "router",
                             "--zenoh-config", str(config)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        assert f"listening on {endpoint}" in proc.stdout.readline()
        yield endpoint
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        finally:
            proc.kill()


@pytest.fixture(scope="module")
def configs(pki: Path, router: str) -> dict[str, Path]:
    return {name: write_config(pki, name, connect=[router])
            for name in ("svc", "svc2", "r1", "r2")}


@pytest.fixture
def plane(configs: dict[str, Path]) -> Iterator[ControlPlane]:
    with ControlPlane(ZenohSettings(mode="client", config_file=configs["svc"])) as plane:
        yield plane


@pytest.fixture
def r1(configs: dict[str, Path]) -> Iterator[Robot]:
    robot = Robot(configs["r1"], "r1")
    yield robot
    robot.close()


@pytest.fixture
def r2(configs: dict[str, Path]) -> Iterator[Robot]:
    robot = Robot(configs["r2"], "r2")
    yield robot
    robot.close()


def test_the_block_lists_each_robot_and_loads(pki: Path) -> None:
    block = access_control(identities(pki))
    assert block["enabled"] is True and block["default_permission"] == "deny"
    subjects = {s["id"]: s["cert_common_names"] for s in block["subjects"]}
    assert subjects == {"robot-r1": ["r1"], "robot-r2": ["r2"], "robots": ["r1", "r2"],
                        "services": ["svc", "svc2"], "routers": ["router"]}
    r1_rules = {r["id"]: r for r in block["rules"] if r["id"].startswith("robot-r1-")}
    assert r1_rules["robot-r1-publishes"]["key_exprs"] == ["fusionnav/robots/r1/odom",
                                                          "fusionnav/robots/r1/obstacles"]
    assert r1_rules["robot-r1-subscribes"]["key_exprs"] == ["fusionnav/robots/r1/cmd_vel"]
    assert all(r["permission"] == "allow" for r in block["rules"])
    zenoh.Config().insert_json5("access_control", json.dumps(block))
    sims = access_control(identities(pki), robots_see_odometry=True)
    extra = {r["id"] for r in sims["rules"]} - {r["id"] for r in block["rules"]}
    assert extra == {"robots-subscribe-odometry", "robots-receive-odometry"}


def test_the_service_drives_r1_through_the_router(plane: ControlPlane, r1: Robot) -> None:
    assert wait_until(lambda: (rec := plane.registry.get("r1")) is not None
                      and rec.online and rec.odometry() is not None)
    plane.navigate("r1", GRID, (3.0, 0.5))
    assert wait_until(lambda: any(c.linear.x > 0 for c in r1.commands))
    assert {c.source for c in r1.commands} == {plane.service_id}
    assert r1.link.counters.accepted > 0
    plane.close()  # the service's liveliness token goes: the robot must see it
    assert wait_until(lambda: r1.link.command().stop_reason == CONTROLLER_LOST, 5)


def test_r1_cannot_speak_for_r2(plane: ControlPlane, configs: dict[str, Path]) -> None:
    with open_session(ZenohSettings(mode="client", config_file=configs["r1"])) as r1:
        token = r1.liveliness().declare_token(KEYS.robot_alive("r2"))
        for seq in range(1, 6):
            r1.put(KEYS.odom("r2"), odometry(seq=seq))
            r1.put(KEYS.obstacles("r2"), encode(SensedObstacles(stamp=time.time())))
            r1.put(KEYS.odom("r1"), odometry(seq=seq))  # allowed: the positive control
            time.sleep(0.05)
        assert wait_until(lambda: (rec := plane.registry.get("r1")) is not None
                          and rec.odometry() is not None)
        time.sleep(0.3)
        assert plane.registry.get("r2") is None
        assert [r.robot_id for r in plane.registry.all()] == ["r1"]
        token.undeclare()


def test_r1_cannot_receive_or_forge_r2s_commands(plane: ControlPlane, r2: Robot,
                                                 configs: dict[str, Path]) -> None:
    spied: list[str] = []
    settings = ZenohSettings(mode="client", config_file=configs["r1"])
    with open_session(settings) as spy, open_session(settings) as forger:
        for key in (KEYS.cmd_vel("r2"), KEYS.cmd_vel("*"), KEYS.status("r2"), KEYS.route("r2"),
                    "fusionnav/**"):
            spy.declare_subscriber(key, lambda s: spied.append(str(s.key_expr)))
        assert wait_until(lambda: plane.registry.get("r2") is not None)
        forged = VelocityCommand(seq=10**6, stamp=time.time(), source="forger",
                                 linear=Vector3(x=1.0), angular=Vector3())
        for _ in range(5):
            forger.put(KEYS.cmd_vel("r2"), encode(forged))
            forger.put(KEYS.status("r2"), b"{}")
            forger.put(KEYS.route("r2"), b"{}")  # a robot cannot pose as a replica's route
            plane.cancel("r2")  # the service's zero command to r2
            time.sleep(0.05)
        assert wait_until(lambda: len(r2.commands) >= 5)
        time.sleep(0.3)
    assert {c.source for c in r2.commands} == {plane.service_id}
    assert spied == []
    rec = plane.registry.get("r2")
    assert rec is not None and rec.route_at == 0.0  # no forged route reached the service


def start_sim(robot_id: str, config: Path) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, "-m", "service.cli", "sim", "--robot-id", robot_id,
                             "--map", str(SCENE), "--start", "30.5,1.5,2.356",
                             "--zenoh-config", str(config)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert f"sim {robot_id} ready" in proc.stdout.readline()
    return proc


def test_fusionnav_sim_gets_in_with_its_certificate_only_as_itself(
        plane: ControlPlane, configs: dict[str, Path]) -> None:
    sims = [start_sim("r2", configs["r1"]), start_sim("r1", configs["r1"])]
    try:
        assert wait_until(lambda: (rec := plane.registry.get("r1")) is not None
                          and rec.online and rec.odometry() is not None, 30)
        time.sleep(0.3)
        assert plane.registry.get("r2") is None  # r1's certificate cannot be robot r2
    finally:
        for proc in sims:
            proc.terminate()
        for proc in sims:
            assert proc.wait(timeout=10) == 0


def test_replicas_hear_each_others_status_routes_and_leases(plane: ControlPlane,
                                                            configs: dict[str, Path]) -> None:
    statuses: list[str] = []
    routes: list[str] = []
    leases: list[str] = []
    with open_session(ZenohSettings(mode="client", config_file=configs["svc2"])) as other:
        other.declare_subscriber(KEYS.status("*"), lambda s: statuses.append(str(s.key_expr)))
        other.declare_subscriber(KEYS.route("*"), lambda s: routes.append(str(s.key_expr)))
        other.liveliness().declare_subscriber(KEYS.lease_alive("*", "*"), lambda s: leases.append(
            str(s.key_expr)), history=True)
        assert plane.session is not None
        token = plane.session.liveliness().declare_token(KEYS.lease_alive("r1", plane.service_id))
        publisher = plane.session.declare_publisher(KEYS.status("r1"))
        route = plane.session.declare_publisher(KEYS.route("r1"))
        assert wait_until(lambda: (publisher.put(b"{}"), statuses)[1])
        assert wait_until(lambda: (route.put(b"{}"), routes)[1])
        assert wait_until(lambda: leases == [KEYS.lease_alive("r1", plane.service_id)])
        publisher.undeclare()
        route.undeclare()
        token.undeclare()


def test_a_certificate_missing_from_the_routers_block_can_do_nothing(
        plane: ControlPlane, pki: Path, router: str) -> None:
    """How a robot is revoked: delete its certificate, write the router's (and service's)
    files again and restart them. Here r9 is issued after the router's file was written."""
    node = issue(pki, "r9", "robot")
    try:
        config = write_config(pki, "r9", connect=[router])
        with open_session(ZenohSettings(mode="client", config_file=config)) as r9:
            assert wait_until(lambda: r9.info.routers_zid())  # its TLS handshake is fine
            token = r9.liveliness().declare_token(KEYS.robot_alive("r9"))
            for seq in range(1, 6):
                r9.put(KEYS.odom("r9"), odometry(seq=seq))
                time.sleep(0.05)
            time.sleep(0.3)
            assert plane.registry.get("r9") is None
            token.undeclare()
    finally:
        for path in (node.certificate, node.private_key, pki / "r9.json5"):
            path.unlink()


def test_local_delivery_is_not_filtered(configs: dict[str, Path]) -> None:
    """Documented Zenoh behaviour, not a leak: a session's own put reaches its own subscriber
    without crossing a link, so no access control applies to it."""
    got: list[bytes] = []
    with open_session(ZenohSettings(mode="client", config_file=configs["r1"])) as r1:
        r1.declare_subscriber(KEYS.cmd_vel("r2"), lambda s: got.append(s.payload.to_bytes()))
        r1.put(KEYS.cmd_vel("r2"), b"to myself")
        assert wait_until(lambda: got == [b"to myself"], 2)


def test_the_service_enforces_its_own_copy_without_a_router(pki: Path, tmp_path: Path) -> None:
    endpoint = f"tls/localhost:{free_tcp_port()}"
    service = write_config(pki, "svc", listen=[endpoint])
    robot = write_config(pki, "r1", connect=[endpoint])
    with ControlPlane(ZenohSettings(config_file=service)) as plane, \
            open_session(ZenohSettings(mode="client", config_file=robot)) as r1:
        got: list[VelocityCommand] = []
        r1.declare_subscriber(KEYS.cmd_vel("r1"), lambda s: got.append(
            decode(s.payload.to_bytes(), VelocityCommand)))
        for seq in range(1, 6):
            r1.put(KEYS.odom("r2"), odometry(seq=seq))
            r1.put(KEYS.odom("r1"), odometry(seq=seq))
            time.sleep(0.05)
        assert wait_until(lambda: plane.registry.get("r1") is not None)
        time.sleep(0.3)
        assert plane.registry.get("r2") is None
        assert wait_until(lambda: (plane.cancel("r1"), got)[1])
        assert got[0].source == plane.service_id
