"""The messages of the robot link: per key, its payload model, who publishes it, how often and
with which Zenoh QoS. docs/robots.md is checked against this table (tests/test_robot_guide.py)
and ``GET /v1/schemas/{name}`` serves each model's JSON Schema."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from schemas.base import WireModel
from schemas.robot import NavigationStatus, Odometry, RouteAhead, SensedObstacles, VelocityCommand

Publisher = Literal["robot", "service"]


@dataclass(frozen=True)
class LinkMessage:
    """``topic`` of ``{prefix}/robots/{id}/{topic}``, its ``model``, the side that publishes it
    and who subscribes, its ``rate``, ``qos`` and what the robot must do with it."""

    topic: str
    model: type[WireModel]
    publisher: Publisher
    subscriber: str
    rate: str
    qos: str
    robot: str

    @property
    def name(self) -> str:
        """The schema's name (``GET /v1/schemas/{name}``)."""
        return self.model.__name__

    def json_schema(self) -> dict[str, Any]:
        """The model's JSON Schema: what the service accepts for a robot's message
        (``validation`` mode), what it sends for its own (``serialization``)."""
        mode: Literal["validation", "serialization"] = (
            "validation" if self.publisher == "robot" else "serialization")
        return self.model.model_json_schema(mode=mode)


ROBOT_STREAM_QOS = "reliable, default priority"
"""The QoS of what a robot publishes for the service to use."""
STATUS_RATE = ("while navigating: on every change, else every 0.5 s "
               "(`ControlOptions.status_interval`)")
"""The rate of a driven navigation's status."""
ROUTE_RATE = ("while navigating, when another service subscribes: on every change of the path "
              "or key point, else every 0.2 s (0.4 x the odometry timeout)")
"""The rate of a driven navigation's route ahead."""

MESSAGES: tuple[LinkMessage, ...] = (
    LinkMessage("odom", Odometry, "robot", "service",
                "10-50 Hz (at least the control rate, 10 Hz)", ROBOT_STREAM_QOS,
                "publish (required)"),
    LinkMessage("obstacles", SensedObstacles, "robot", "service",
                "10-20 Hz (faster than the sensor timeout, 0.5 s)", ROBOT_STREAM_QOS,
                "publish (required unless the navigation says sensing: none)"),
    LinkMessage("cmd_vel", VelocityCommand, "service", "robot", "the control rate (10 Hz)",
                "express, real-time priority, congestion control drop",
                "subscribe and apply (required), with a watchdog"),
    LinkMessage("status", NavigationStatus, "service", "anyone", STATUS_RATE, "express",
                "optional: subscribe to follow the navigation"),
    LinkMessage("route", RouteAhead, "service", "other services", ROUTE_RATE, "express",
                "ignore (between service replicas)"),
)
"""Every robot topic of :data:`link.keys.TOPICS`, in the order of docs/robots.md."""

SCHEMAS: dict[str, LinkMessage] = {m.name: m for m in MESSAGES}
"""Schema name -> message."""
