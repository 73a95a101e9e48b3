"""Payload encodings of the robot link.

* JSON: the ``schemas.robot`` models as UTF-8 JSON, sent with the ``application/json`` encoding.
  :func:`decode` ignores unknown fields (a reader of what the service or a newer peer sends);
  the service passes ``unknown="forbid"`` for what robots send it (see :class:`schemas.WireModel`).
* ROS 2 (optional): ``geometry_msgs/msg/Twist`` serialised as CDR, the bytes
  ``zenoh-bridge-ros2dds`` forwards unchanged to a ROS 2 robot: the 4-byte encapsulation header
  ``00 01 00 00`` (CDR, little endian) then six little-endian float64 (linear x, y, z and
  angular x, y, z), 52 bytes. Float64 needs no padding after the 4-byte header because CDR
  alignment counts from the end of the header.
"""

from __future__ import annotations

import math
import struct
from typing import TypeVar

import zenoh
from pydantic import BaseModel, ValidationError

from schemas.base import Unknown, WireModel

JSON = zenoh.Encoding.APPLICATION_JSON
CDR = zenoh.Encoding.APPLICATION_CDR
CDR_LE_HEADER = b"\x00\x01\x00\x00"
TWIST = struct.Struct("<6d")
TWIST_CDR_SIZE = len(CDR_LE_HEADER) + TWIST.size

M = TypeVar("M", bound=WireModel)


class CodecError(ValueError):
    """A payload that does not decode to the expected message."""


def encode(message: BaseModel) -> bytes:
    """``message`` as JSON bytes (publish them with ``encoding=JSON``)."""
    return message.model_dump_json().encode()


def decode(payload: bytes | bytearray | memoryview, model: type[M], *,
           unknown: Unknown = "ignore") -> M:
    """Parse and validate JSON ``payload`` as ``model``, dropping unknown fields unless
    ``unknown="forbid"``; raises ``CodecError`` with the reason."""
    try:
        return model.from_json(bytes(payload), unknown=unknown)
    except ValidationError as exc:
        raise CodecError(f"bad {model.__name__} payload: {exc.errors(include_url=False)}") from exc


COMMAND_JSON = ('{"seq":%d,"stamp":%r,"source":%s,"epoch":%d,"linear":{"x":%r,"y":0.0,"z":0.0},'
                '"angular":{"x":0.0,"y":0.0,"z":%r},"odom_stamp":%s}')
"""The fixed layout of :func:`velocity_command_json` (the fields in the model's order)."""


def velocity_command_json(seq: int, stamp: float, source_json: str, epoch: int,
                          linear_x: float, angular_z: float, odom_stamp: float | None) -> bytes:
    """The JSON of ``schemas.robot.VelocityCommand(seq=..., stamp=..., source=...,
    epoch=..., linear=Vector3(x=linear_x), angular=Vector3(z=angular_z), odom_stamp=...)``,
    which decodes to that model (``tests/test_zenoh_codec.py``) at a third of the cost of
    building and encoding it (the control loop sends one per robot and period).
    ``source_json``: the source id already as a JSON string (``json.dumps(source)``). Raises
    ``ValueError`` on a non-finite number (the model's ``Finite`` fields)."""
    numbers = (stamp, linear_x, angular_z, 0.0 if odom_stamp is None else odom_stamp)
    if not all(map(math.isfinite, numbers)):
        raise ValueError(f"a velocity command's numbers must be finite, got {numbers}")
    odom = "null" if odom_stamp is None else repr(float(odom_stamp))
    return (COMMAND_JSON % (seq, float(stamp), source_json, epoch, float(linear_x),
                            float(angular_z), odom)).encode()


def twist_to_cdr(linear: tuple[float, float, float], angular: tuple[float, float, float]) -> bytes:
    """A ``geometry_msgs/msg/Twist`` as little-endian CDR (52 bytes)."""
    return CDR_LE_HEADER + TWIST.pack(*linear, *angular)


def twist_from_cdr(payload: bytes | bytearray | memoryview) -> tuple[tuple[float, ...], ...]:
    """``(linear (x, y, z), angular (x, y, z))`` from CDR bytes of a ``Twist`` (little endian
    only); raises ``CodecError`` on anything else."""
    data = bytes(payload)
    if len(data) != TWIST_CDR_SIZE or data[:4] != CDR_LE_HEADER:
        raise CodecError(f"not a little-endian CDR Twist: {len(data)} bytes, header {data[:4]!r}")
    values = TWIST.unpack(data[4:])
    return values[:3], values[3:]
