"""RobotLink over real Zenoh sessions on a loopback endpoint: the command watchdog, the dropping
of stale and out-of-order commands, the controller's liveliness, odometry out."""

from __future__ import annotations

import time

import pytest
import zenoh

from client.robot_link import COMMAND_TIMEOUT, CONTROLLER_LOST, NO_COMMAND, RobotLink
from link.codec import JSON, decode, encode
from link.keys import KeySpace
from schemas.robot import Odometry, SensedObstacle, SensedObstacles, Vector3, VelocityCommand

from .tlskit import wait_until

KEYS = KeySpace()


class FakeClock:
    """A monotonic clock the test moves by hand."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def command(seq: int, vx: float = 0.3, wz: float = 0.1, source: str = "svc",
            stamp: float | None = None, epoch: int = 0) -> bytes:
    return encode(VelocityCommand(seq=seq, stamp=time.time() if stamp is None else stamp,
                                  source=source, epoch=epoch, linear=Vector3(x=vx),
                                  angular=Vector3(z=wz)))


def send_when_matched(service: zenoh.Session, payloads: list[bytes]) -> None:
    pub = service.declare_publisher(KEYS.cmd_vel("r1"), encoding=JSON)
    assert wait_until(lambda: pub.matching_status.matching)
    for payload in payloads:
        pub.put(payload)


def test_no_command_means_stop(sessions) -> None:
    robot, _ = sessions
    with RobotLink(robot, "r1") as link:
        cmd = link.command()
    assert (cmd.linear_x, cmd.angular_z, cmd.stop_reason) == (0.0, 0.0, NO_COMMAND)


def test_fresh_command_then_watchdog_timeout(sessions) -> None:
    robot, service = sessions
    clock = FakeClock()
    with RobotLink(robot, "r1", command_timeout=0.5, clock=clock) as link:
        send_when_matched(service, [command(1, 0.3, 0.1)])
        assert wait_until(lambda: link.counters.accepted == 1)
        clock.now += 0.4
        cmd = link.command()
        assert (cmd.linear_x, cmd.angular_z, cmd.stop_reason, cmd.seq) == (0.3, 0.1, None, 1)
        clock.now += 0.2
        cmd = link.command()
        assert (cmd.linear_x, cmd.angular_z, cmd.stop_reason) == (0.0, 0.0, COMMAND_TIMEOUT)


def test_out_of_order_stale_and_invalid_commands_are_dropped(sessions) -> None:
    robot, service = sessions
    with RobotLink(robot, "r1", max_age=0.5) as link:
        send_when_matched(service, [
            command(5, 0.2), command(3, 0.4), command(5, 0.4),   # older / repeated seq
            command(6, 0.4, stamp=time.time() - 2.0),            # stale
            b'{"seq": 7}',                                       # invalid
            command(0, 0.1, source="other"),                     # a new controller
        ])
        assert wait_until(lambda: link.counters.accepted == 2 and link.counters.invalid == 1)
        assert link.counters.out_of_order == 2
        assert link.counters.stale == 1
        cmd = link.command()
        assert (cmd.linear_x, cmd.seq) == (0.1, 0)


def test_commands_of_an_older_lease_epoch_are_dropped(sessions) -> None:
    """A replica that lost the robot's lease (epoch 1) cannot steer it once the new owner's
    epoch 2 was seen; the new owner's commands and later epochs are accepted."""
    robot, service = sessions
    with RobotLink(robot, "r1") as link:
        send_when_matched(service, [
            command(1, 0.1, source="svc-a", epoch=1),
            command(1, 0.2, source="svc-b", epoch=2),   # the new owner
            command(2, 0.9, source="svc-a", epoch=1),   # the old owner woke up
            command(2, 0.3, source="svc-b", epoch=2),
        ])
        assert wait_until(lambda: link.counters.accepted == 3 and link.counters.fenced == 1)
        assert (link.command().linear_x, link.epoch) == (0.3, 2)
        send_when_matched(service, [command(9, 0.9, source="hand", epoch=0),
                                    command(3, 0.4, source="svc-a", epoch=3)])
        assert wait_until(lambda: link.counters.accepted == 4)
        assert link.counters.fenced == 2
        assert (link.command().linear_x, link.epoch) == (0.4, 3)


def test_controller_liveliness_loss_stops_the_robot(sessions) -> None:
    robot, service = sessions
    clock = FakeClock()  # frozen: only the liveliness loss can stop the robot
    token = service.liveliness().declare_token(KEYS.service_alive("svc"))
    with RobotLink(robot, "r1", clock=clock) as link:
        send_when_matched(service, [command(1, 0.3)])
        assert wait_until(lambda: link.counters.accepted == 1)
        assert link.command().stop_reason is None
        token.undeclare()
        assert wait_until(lambda: link.command().stop_reason == CONTROLLER_LOST)
        assert link.command().linear_x == 0.0
        # late commands from the lost controller are ignored
        send_when_matched(service, [command(2, 0.3)])
        assert wait_until(lambda: link.counters.orphaned == 1)
        assert link.command().stop_reason == CONTROLLER_LOST


def test_odometry_obstacles_and_liveliness_are_published(sessions) -> None:
    robot, service = sessions
    odoms: list[Odometry] = []
    seen: list[SensedObstacles] = []
    alive: list[str] = []
    service.declare_subscriber(KEYS.odom("*"),
                               lambda s: odoms.append(decode(s.payload.to_bytes(), Odometry)))
    service.declare_subscriber(KEYS.obstacles("r1"), lambda s: seen.append(
        decode(s.payload.to_bytes(), SensedObstacles)))
    service.liveliness().declare_subscriber(
        KEYS.robot_alive("*"),
        lambda s: alive.append(f"{s.kind == zenoh.SampleKind.PUT}:{s.key_expr}"))
    with RobotLink(robot, "r1") as link:
        assert wait_until(lambda: "True:fusionnav/robots/r1" in alive)
        sent = link.publish_odometry(1.0, 2.0, 0.5, 0.2, -0.1)
        link.publish_obstacles([SensedObstacle(x=3.0, y=4.0, radius=0.25)])
        assert wait_until(lambda: odoms and seen)
    assert wait_until(lambda: "False:fusionnav/robots/r1" in alive)
    assert odoms[0] == sent
    assert (odoms[0].pose.x, odoms[0].pose.theta, odoms[0].omega) == (1.0, 0.5, -0.1)
    assert seen[0].obstacles == [SensedObstacle(x=3.0, y=4.0, radius=0.25)]


def test_bad_watchdog_settings_are_rejected(sessions) -> None:
    robot, _ = sessions
    with pytest.raises(ValueError, match="command_timeout"):
        RobotLink(robot, "r1", command_timeout=0)
    with pytest.raises(ValueError, match="robot id"):
        RobotLink(robot, "r/1")
