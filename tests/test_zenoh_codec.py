"""Payload codecs, the key space and the session configuration (no network)."""

from __future__ import annotations

import json
import math

import pytest

from link.codec import (
    CodecError,
    decode,
    encode,
    twist_from_cdr,
    twist_to_cdr,
    velocity_command_json,
)
from link.config import ZenohSettings, build_config
from link.keys import KeySpace, ros2_cmd_vel
from schemas.robot import (
    Odometry,
    Pose2D,
    SensedObstacle,
    SensedObstacles,
    Vector3,
    VelocityCommand,
)

# geometry_msgs/msg/Twist{linear: {x: 0.5}, angular: {z: 1.0}} as ROS 2 serialises it (CDR LE).
TWIST_CDR = bytes.fromhex(
    "00010000"
    "000000000000e03f" "0000000000000000" "0000000000000000"
    "0000000000000000" "0000000000000000" "000000000000f03f"
)


def test_json_round_trips() -> None:
    messages = [
        VelocityCommand(seq=7, stamp=1.5, source="svc", linear=Vector3(x=0.4),
                        angular=Vector3(z=-0.3)),
        Odometry(seq=3, stamp=2.0, pose=Pose2D(x=1.0, y=-2.0, theta=0.5), v=0.2, omega=0.1),
        SensedObstacles(stamp=3.0, obstacles=[SensedObstacle(x=1, y=2, radius=0.3, vx=0.1)]),
    ]
    for msg in messages:
        assert decode(encode(msg), type(msg)) == msg


def test_command_json_is_twist_like() -> None:
    body = json.loads(encode(VelocityCommand(seq=1, stamp=0.0, linear=Vector3(x=0.5))))
    assert body["linear"] == {"x": 0.5, "y": 0.0, "z": 0.0}
    assert body["angular"]["z"] == 0.0


@pytest.mark.parametrize("payload", [
    b"not json",
    b'{"seq": -1, "stamp": 0}',
    b'{"seq": 1, "stamp": "nan"}',
    b'{"seq": 1, "stamp": 0, "linear": {"x": 1e999}}',
    b'{"seq": 1, "stamp": 0, "extra": 1}',
])
def test_bad_command_payloads_are_rejected(payload: bytes) -> None:
    """(An unknown field only with ``unknown="forbid"``; tests/test_compat.py has the rest.)"""
    with pytest.raises(CodecError, match="VelocityCommand"):
        decode(payload, VelocityCommand, unknown="forbid")


@pytest.mark.parametrize("v, w, odom", [(0.4, -0.3, None), (1e-07, -0.0, 1766000000.123456),
                                         (-0.25, 3.0, 0.0), (0.1 + 0.2, 1 / 3, 1.5e-300)])
def test_the_fixed_layout_command_json_is_the_models(v: float, w: float,
                                                     odom: float | None) -> None:
    model = VelocityCommand(seq=12, stamp=1766000000.5, source="svc-1", epoch=3,
                            linear=Vector3(x=v), angular=Vector3(z=w), odom_stamp=odom)
    payload = velocity_command_json(12, 1766000000.5, json.dumps("svc-1"), 3, v, w, odom)
    assert decode(payload, VelocityCommand, unknown="forbid") == model
    assert json.loads(payload) == json.loads(encode(model))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_the_fixed_layout_command_json_refuses_non_finite_numbers(bad: float) -> None:
    for numbers in ((bad, 0.0, 0.0, None), (1.0, bad, 0.0, None), (1.0, 0.0, bad, None),
                    (1.0, 0.0, 0.0, bad)):
        stamp, v, w, odom = numbers
        with pytest.raises(ValueError, match="finite"):
            velocity_command_json(1, stamp, '"svc"', 0, v, w, odom)


def test_twist_cdr_matches_ros2_bytes() -> None:
    assert twist_to_cdr((0.5, 0.0, 0.0), (0.0, 0.0, 1.0)) == TWIST_CDR
    assert len(TWIST_CDR) == 52
    assert twist_from_cdr(TWIST_CDR) == ((0.5, 0.0, 0.0), (0.0, 0.0, 1.0))


@pytest.mark.parametrize("payload", [TWIST_CDR[:-1], b"\x00\x00\x00\x00" + TWIST_CDR[4:]])
def test_twist_cdr_rejects_other_bytes(payload: bytes) -> None:
    with pytest.raises(CodecError):
        twist_from_cdr(payload)


def test_key_space() -> None:
    keys = KeySpace()
    assert keys.cmd_vel("r1") == "fusionnav/robots/r1/cmd_vel"
    assert keys.odom("r1") == "fusionnav/robots/r1/odom"
    assert keys.obstacles("r1") == "fusionnav/robots/r1/obstacles"
    assert keys.status("r1") == "fusionnav/robots/r1/status"
    assert keys.odom("*") == "fusionnav/robots/*/odom"
    assert keys.robot_alive("r1") == "fusionnav/robots/r1"
    assert keys.service_alive("s-1") == "fusionnav/services/s-1"
    assert keys.robot_id_of("fusionnav/robots/r1/odom") == "r1"
    assert keys.robot_id_of("fusionnav/robots/r1") == "r1"
    assert keys.robot_id_of("other/robots/r1") is None
    assert keys.service_id_of("fusionnav/services/s-1") == "s-1"
    assert KeySpace("site/a").status("r2") == "site/a/robots/r2/status"
    assert ros2_cmd_vel() == "cmd_vel"
    assert ros2_cmd_vel("/bot1") == "bot1/cmd_vel"


@pytest.mark.parametrize("bad", ["a/*", "r 1", "", "r/1", "$x"])
def test_key_space_rejects_unsafe_ids(bad: str) -> None:
    with pytest.raises(ValueError, match="robot id"):
        KeySpace().cmd_vel(bad)


@pytest.mark.parametrize("bad", ["", "a//b", "/a", "a/**"])
def test_key_space_rejects_bad_prefix(bad: str) -> None:
    with pytest.raises(ValueError, match="prefix"):
        KeySpace(bad)


def test_config_from_settings() -> None:
    settings = ZenohSettings(mode="client", connect="tcp/127.0.0.1:1, tcp/127.0.0.1:2")
    config = build_config(settings)
    assert json.loads(config.get_json("mode")) == "client"
    assert json.loads(config.get_json("connect/endpoints")) == ["tcp/127.0.0.1:1",
                                                                "tcp/127.0.0.1:2"]
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    assert json.loads(config.get_json("scouting/gossip/enabled")) is False
    assert json.loads(config.get_json("transport/link/tx/lease")) == 1000
    assert json.loads(config.get_json("connect/retry"))["period_max_ms"] == 500


def test_config_file_is_the_base(tmp_path) -> None:
    path = tmp_path / "zenoh.json5"
    path.write_text("{ // comment\n listen: { endpoints: ['tcp/127.0.0.1:9'] }, }")
    config = build_config(ZenohSettings(config_file=path, multicast=True))
    assert json.loads(config.get_json("listen/endpoints")) == ["tcp/127.0.0.1:9"]
    assert json.loads(config.get_json("scouting/multicast/enabled")) is True


def test_config_errors_name_the_setting(tmp_path) -> None:
    with pytest.raises(ValueError, match="mode"):
        ZenohSettings(mode="bridge")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="not found"):
        build_config(ZenohSettings(config_file=tmp_path / "missing.json5"))
    with pytest.raises(ValueError, match="listen/endpoints"):
        build_config(ZenohSettings(listen="nonsense"))
