"""Wire models of the robot link (Zenoh payloads, JSON) and of the ``/v1/robots`` endpoints.

SI units, REP-103 frames (x forward, y left, yaw counter-clockwise [rad]). Stamps are wall-clock
seconds since the Unix epoch (``time.time()``), as ROS ``header.stamp``; both ends of a link are
expected to run NTP-synchronised clocks. Velocity commands are Twist-like (``linear.x`` [m/s],
``angular.z`` [rad/s]); the other Twist components exist for ROS compatibility and must be 0 for
a differential-drive robot.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

Finite = Annotated[float, Field(allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
RobotId = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_-]+$",
                               description="robot id: letters, digits, '_' and '-' (a Zenoh key "
                                           "chunk, so no '/', '*', '$' or '?')")]


class WireModel(BaseModel):
    """Base of the robot-link models: strict about unknown fields, immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class Vector3(WireModel):
    """A 3-vector (ROS ``geometry_msgs/Vector3``)."""

    x: Finite = 0.0
    y: Finite = 0.0
    z: Finite = 0.0


class Pose2D(WireModel):
    """Planar pose: ``x``, ``y`` [m] and heading ``theta`` [rad, CCW from +x]."""

    x: Finite
    y: Finite
    theta: Finite = 0.0


class VelocityCommand(WireModel):
    """Service -> robot on ``{prefix}/robots/{id}/cmd_vel``.

    ``seq`` increases by one per command of one controlling ``source`` (the service id whose
    liveliness token the robot watches); the robot drops a command whose ``seq`` is not newer than
    the last one it applied from the same source, or whose ``stamp`` [s] is too old.
    """

    seq: int = Field(ge=0)
    stamp: Finite
    source: str = Field(default="", max_length=64, description="controlling service id")
    linear: Vector3 = Vector3()
    angular: Vector3 = Vector3()


class Odometry(WireModel):
    """Robot -> service on ``{prefix}/robots/{id}/odom``: pose in ``frame_id``, forward speed
    ``v`` [m/s], yaw rate ``omega`` [rad/s], ``stamp`` [s] of the measurement."""

    seq: int = Field(default=0, ge=0)
    stamp: Finite
    frame_id: str = Field(default="map", max_length=64)
    pose: Pose2D
    v: Finite = 0.0
    omega: Finite = 0.0


class SensedObstacle(WireModel):
    """A circular obstacle seen by the robot: centre ``x``, ``y`` [m], ``radius`` [m] (0 for a
    point, e.g. one range return) and its velocity ``vx``, ``vy`` [m/s] when known."""

    x: Finite
    y: Finite
    radius: NonNegative = 0.0
    vx: Finite = 0.0
    vy: Finite = 0.0


class SensedObstacles(WireModel):
    """Robot -> service on ``{prefix}/robots/{id}/obstacles``: everything the sensor sees now
    (an empty list means nothing in range), in ``frame_id``."""

    seq: int = Field(default=0, ge=0)
    stamp: Finite
    frame_id: str = Field(default="map", max_length=64)
    obstacles: list[SensedObstacle] = Field(default_factory=list, max_length=10_000)
