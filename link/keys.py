"""The fusionnav key space: the one place that spells Zenoh key expressions.

Per robot ``{id}`` under ``{prefix}`` (default ``fusionnav``):

============================================  ================  ===============================
key                                           direction         payload (``schemas.robot``)
============================================  ================  ===============================
``{prefix}/robots/{id}/cmd_vel``              service -> robot  ``VelocityCommand``
``{prefix}/robots/{id}/odom``                 robot -> service  ``Odometry``
``{prefix}/robots/{id}/obstacles``            robot -> service  ``SensedObstacles``
``{prefix}/robots/{id}/status``               service -> any    ``NavigationStatus``
``{prefix}/robots/{id}/route``                service -> svcs   ``RouteAhead``
============================================  ================  ===============================

Liveliness tokens (a separate Zenoh namespace, no payload): ``{prefix}/robots/{id}`` while the
robot's link is up, ``{prefix}/services/{service_id}`` while a controlling service runs. Optional
ROS 2 bridge key: ``{namespace}/cmd_vel`` (``geometry_msgs/msg/Twist`` as CDR), the key
``zenoh-bridge-ros2dds`` maps the ROS topic ``/cmd_vel`` of a bridge namespace to.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

CHUNK = re.compile(r"^[A-Za-z0-9_-]+$")
PREFIX = re.compile(r"^[A-Za-z0-9_-]+(/[A-Za-z0-9_-]+)*$")
TOPICS = ("cmd_vel", "odom", "obstacles", "status", "route")
MAX_ID_LENGTH = 64
"""Longest robot id the service accepts (``schemas.robot.RobotId``)."""


def check_chunk(value: str, what: str) -> str:
    """``value`` unchanged if it is one safe key chunk (letters, digits, ``_``, ``-``)."""
    if not CHUNK.match(value):
        raise ValueError(f"{what} must be letters, digits, '_' or '-', got {value!r}")
    return value


@dataclass(frozen=True)
class KeySpace:
    """Key expressions under ``prefix`` (one or more ``/``-separated safe chunks)."""

    prefix: str = "fusionnav"

    def __post_init__(self) -> None:
        if not PREFIX.match(self.prefix):
            raise ValueError(f"zenoh prefix must be '/'-separated chunks of letters, digits, "
                             f"'_' or '-', got {self.prefix!r}")

    def robot_topic(self, robot_id: str, topic: str) -> str:
        """``{prefix}/robots/{robot_id}/{topic}``; ``robot_id="*"`` matches every robot."""
        if topic not in TOPICS:
            raise ValueError(f"unknown robot topic {topic!r}; choose from {TOPICS}")
        if robot_id != "*":
            check_chunk(robot_id, "robot id")
        return f"{self.prefix}/robots/{robot_id}/{topic}"

    def cmd_vel(self, robot_id: str) -> str:
        return self.robot_topic(robot_id, "cmd_vel")

    def odom(self, robot_id: str) -> str:
        return self.robot_topic(robot_id, "odom")

    def obstacles(self, robot_id: str) -> str:
        return self.robot_topic(robot_id, "obstacles")

    def status(self, robot_id: str) -> str:
        return self.robot_topic(robot_id, "status")

    def route(self, robot_id: str) -> str:
        """The route ahead of a robot, published by the replica driving it for the others'
        traffic rule (``schemas.robot.RouteAhead``)."""
        return self.robot_topic(robot_id, "route")

    def robot_alive(self, robot_id: str) -> str:
        """Liveliness token of a robot; ``"*"`` matches every robot."""
        rid = robot_id if robot_id == "*" else check_chunk(robot_id, "robot id")
        return f"{self.prefix}/robots/{rid}"

    def service_alive(self, service_id: str) -> str:
        """Liveliness token of a controlling service; ``"*"`` matches every service."""
        sid = service_id if service_id == "*" else check_chunk(service_id, "service id")
        return f"{self.prefix}/services/{sid}"

    def lease_alive(self, robot_id: str, service_id: str) -> str:
        """Liveliness ``{prefix}/leases/{robot_id}/{service_id}``: declared by the replica that
        holds the robot's controller lease (``"*"`` for every robot or service)."""
        return f"{self.prefix}/leases/{robot_id}/{service_id}"

    def robot_id_of(self, key: str) -> str | None:
        """The robot id in a robot topic key or robot liveliness key, else ``None`` (also for
        an id that is not one safe chunk of at most ``MAX_ID_LENGTH`` characters)."""
        head = f"{self.prefix}/robots/"
        if not key.startswith(head):
            return None
        rid = key[len(head):].split("/", 1)[0]
        return rid if len(rid) <= MAX_ID_LENGTH and CHUNK.match(rid) else None

    def service_id_of(self, key: str) -> str | None:
        """The service id of a service liveliness key, else ``None``."""
        head = f"{self.prefix}/services/"
        sid = key[len(head):] if key.startswith(head) else ""
        return sid if CHUNK.match(sid) else None


ROBOT_ID_FIELD = "{robot_id}"


def ros2_robot_namespace(template: str, robot_id: str) -> str:
    """The ROS 2 namespace of robot ``robot_id``: ``template`` with ``{robot_id}`` replaced
    (``"{robot_id}"`` -> ``r1``, ``"fleet/{robot_id}"`` -> ``fleet/r1``). Raises ``ValueError``
    when ``template`` lacks ``{robot_id}``: one namespace for every robot would send every
    robot's commands to one key."""
    if ROBOT_ID_FIELD not in template:
        raise ValueError(f"the ROS 2 namespace must contain {ROBOT_ID_FIELD} (one namespace per "
                         f"robot, e.g. '{ROBOT_ID_FIELD}' or 'fleet/{ROBOT_ID_FIELD}'), got "
                         f"{template!r}")
    return template.replace(ROBOT_ID_FIELD, robot_id)


def ros2_cmd_vel(namespace: str = "") -> str:
    """``{namespace}/cmd_vel`` (``cmd_vel`` without a namespace), leading/trailing ``/`` ignored."""
    ns = namespace.strip("/")
    if ns and not PREFIX.match(ns):
        raise ValueError(f"ROS namespace must be '/'-separated chunks, got {namespace!r}")
    return f"{ns}/cmd_vel" if ns else "cmd_vel"
