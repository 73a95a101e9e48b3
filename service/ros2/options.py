"""Per-robot settings of a ROS 2 robot reached through ``zenoh-bridge-ros2dds``.

One :class:`Ros2Robot` per robot, given to the service as a JSON list in
``FUSIONNAV_ROS2_ROBOTS`` or in the YAML/JSON file ``FUSIONNAV_ROS2_ROBOTS_FILE`` (docs/ros2.md).
Every field but ``robot_id`` has the default a Nav2 robot uses; the smallest entry is
``{"robot_id": "tb3"}`` (namespace ``tb3``: keys ``tb3/odom``, ``tb3/scan``... ).
"""

from __future__ import annotations

import json
import math
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import yaml
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, field_validator, model_validator

from link.keys import PREFIX
from schemas.robot import RobotId

FrameId = Annotated[str, Field(min_length=1, max_length=128, pattern=r"^[A-Za-z0-9_./-]+$",
                               description="a tf2 frame id (a leading '/' is ignored)")]
Topic = Annotated[str, Field(min_length=1, max_length=200,
                             pattern=r"^[A-Za-z0-9_-]+(/[A-Za-z0-9_-]+)*$",
                             description="a topic name relative to the namespace, no leading /")]


class Localisation(StrEnum):
    """Where the robot's ``map -> odom`` comes from: ``tf`` (the transform on ``tf``, e.g.
    AMCL's or a SLAM node's), ``amcl_pose`` (``PoseWithCovarianceStamped`` of the base in the map
    frame, composed with the odometry at its stamp), ``fixed`` (``map_to_odom`` of the
    settings)."""

    TF = "tf"
    AMCL_POSE = "amcl_pose"
    FIXED = "fixed"


class CommandType(StrEnum):
    """The message the commands go out as: ``twist`` (``geometry_msgs/Twist``, Nav2 up to Iron
    and most robot drivers) or ``twist_stamped`` (``TwistStamped``, Nav2 from Jazzy on)."""

    TWIST = "twist"
    TWIST_STAMPED = "twist_stamped"


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class PlanarPose(_Frozen):
    """``x``, ``y`` [m] and ``yaw`` [rad] of a frame in its parent."""

    x: float = Field(0.0, allow_inf_nan=False)
    y: float = Field(0.0, allow_inf_nan=False)
    yaw: float = Field(0.0, allow_inf_nan=False)


class Frames(_Frozen):
    """tf2 frame ids: ``map`` (the service's map frame), ``odom`` (the odometry's
    ``header.frame_id``), ``base`` (its ``child_frame_id``: ``base_footprint`` on a TurtleBot3),
    ``laser``: the scans' ``header.frame_id`` (unset: whatever they carry)."""

    map: FrameId = "map"
    odom: FrameId = "odom"
    base: FrameId = "base_link"
    laser: FrameId | None = None


class Topics(_Frozen):
    """Topic names under the robot's namespace (the bridge keys are ``{namespace}/{topic}``)."""

    odom: Topic = "odom"
    scan: Topic = "scan"
    tf: Topic = "tf"
    tf_static: Topic = "tf_static"
    amcl_pose: Topic = "amcl_pose"
    cmd_vel: Topic = "cmd_vel"


class ScanOptions(_Frozen):
    """Scan -> obstacles (:mod:`service.ros2.scan`): returns are binned on a ``voxel_size`` [m]
    grid in the map frame, one circle per occupied cell covering its returns, at most
    ``max_obstacles`` of them, the nearest to the laser kept."""

    voxel_size: float = Field(0.05, ge=0.01, le=1.0, description="[m]")
    max_obstacles: int = Field(300, ge=1, le=10_000)


class Ros2Robot(_Frozen):
    """One ROS 2 robot.

    ``namespace``: its ROS 2 namespace, the bridge key prefix (default: the robot id; ``""``
    for the un-namespaced single robot, keys ``odom``, ``scan``...). ``map_to_odom``: the fixed
    ``map -> odom`` of ``localisation: fixed``. ``laser_mount``: the laser in the base frame,
    used when ``tf_static`` has no path from the base to the scan's frame (a robot whose
    ``tf_static`` the service cannot get). ``stamp_max_age`` / ``stamp_max_ahead`` [s]: a
    message stamped longer ago / further ahead of the service's wall clock is rejected (the
    robot's clock must be NTP-synchronised; a simulation with ``use_sim_time`` is not).
    ``footprint`` [m]: the robot's radius for the other robots' navigation (unset: the service
    default). ``map_id``: the stored map it is on, when known."""

    robot_id: RobotId
    namespace: str | None = Field(None, max_length=200)
    frames: Frames = Frames()
    topics: Topics = Topics()
    localisation: Localisation = Localisation.TF
    map_to_odom: PlanarPose = PlanarPose()
    laser_mount: PlanarPose | None = None
    command: CommandType = CommandType.TWIST
    scan: ScanOptions = ScanOptions()
    stamp_max_age: float = Field(2.0, gt=0, le=3600, description="[s]")
    stamp_max_ahead: float = Field(1.5, ge=0, le=3600, description="[s]")
    footprint: float | None = Field(None, gt=0, le=100, description="radius [m]")
    map_id: str | None = Field(None, max_length=200)

    @field_validator("namespace")
    @classmethod
    def _namespace_is_key_chunks(cls, value: str | None) -> str | None:
        if value is None:
            return None
        ns = value.strip("/")
        if ns and not PREFIX.match(ns):
            raise ValueError("a ROS 2 namespace is '/'-separated names of letters, digits, '_' "
                             f"or '-', got {value!r}")
        return ns

    @property
    def ns(self) -> str:
        """The namespace the keys start with (``""``: none)."""
        return self.robot_id if self.namespace is None else self.namespace

    def key(self, topic: str) -> str:
        """The bridge key of ``topic`` (a :class:`Topics` field name): ``{ns}/{topic}``."""
        name = getattr(self.topics, topic)
        return f"{self.ns}/{name}" if self.ns else name

    @property
    def map_to_odom_fixed(self) -> tuple[float, float, float]:
        p = self.map_to_odom
        return p.x, p.y, math.remainder(p.yaw, math.tau)


class Ros2Robots(_Frozen):
    """Every ROS 2 robot of the service: robot ids and input keys are unique."""

    robots: tuple[Ros2Robot, ...] = ()

    @model_validator(mode="after")
    def _unique(self) -> Ros2Robots:
        ids = [r.robot_id for r in self.robots]
        dup = {i for i in ids if ids.count(i) > 1}
        if dup:
            raise ValueError(f"ROS 2 robot ids must be unique, repeated: {sorted(dup)}")
        seen: dict[str, str] = {}
        for r in self.robots:
            for topic in Topics.model_fields:
                key = r.key(topic)
                if key in seen and seen[key] != r.robot_id:
                    raise ValueError(f"robots {seen[key]} and {r.robot_id} share the key "
                                     f"{key!r}: give them different namespaces")
                seen[key] = r.robot_id
        return self


_ROBOT_LIST = TypeAdapter(list[Ros2Robot])


def load_robots(text: str | None = None, path: Path | None = None) -> Ros2Robots:
    """The robots of the JSON list ``text`` and of the YAML/JSON file ``path`` (a list, or a
    mapping with a ``robots`` list); raises ``ValueError`` naming what is wrong."""
    robots: list[Ros2Robot] = []
    if text:
        robots += _ROBOT_LIST.validate_python(json.loads(text))
    if path is not None:
        if not path.is_file():
            raise ValueError(f"ROS 2 robots file {str(path)!r} does not exist")
        data = yaml.safe_load(path.read_text())
        if isinstance(data, dict):
            data = data.get("robots")
        robots += _ROBOT_LIST.validate_python(data)
    return Ros2Robots(robots=tuple(robots))
