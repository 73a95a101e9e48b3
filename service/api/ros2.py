"""The service's ROS 2 robots (``FUSIONNAV_ROS2_ROBOTS``, docs/ros2.md) on its control plane,
and their refused messages on ``/metrics``."""

from __future__ import annotations

from service.control import ControlPlane
from service.ros2.bridge import Ros2Bridge
from service.settings import Settings

from .metrics import Metrics


def ros2_bridge(settings: Settings, plane: ControlPlane) -> Ros2Bridge | None:
    """The bridge of ``settings``' ROS 2 robots, open on ``plane``'s session (``None``: no
    ROS 2 robot is configured)."""
    robots = settings.ros2_robot_set()
    if not robots.robots:
        return None
    assert plane.session is not None, "the control plane is not open"
    bridge = Ros2Bridge(robots, plane.registry, plane.keys, plane.service_id,
                        liveliness_timeout=settings.ros2_liveliness_timeout, clock=plane.clock)
    return bridge.open(plane.session)


def register_ros2_metrics(metrics: Metrics, bridge: Ros2Bridge) -> None:
    metrics.family("fusionnav_ros2_rejected_total", "counter",
                   "ROS 2 messages not used, by robot, topic and reason (decode, frame, "
                   "no_localisation, stamp_old, stamp_ahead, out_of_order, no_pose_at_stamp, "
                   "tf_loop, all_nan).",
                   lambda: {(("robot", r), ("topic", t), ("reason", why)): n
                            for (r, t, why), n in bridge.snapshot().items()})
