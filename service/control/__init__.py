"""Robot control over Zenoh: the registry of robots heard of, one navigation session per robot
stepping the fusion navigator at the control rate, and the plane that owns them."""

from .errors import ControlError, NavigationRejected, NoOdometry, RobotNotFound
from .plane import ControlOptions, ControlPlane
from .session import ROBOT_LOST, NavigationSession

__all__ = [
    "ROBOT_LOST",
    "ControlError",
    "ControlOptions",
    "ControlPlane",
    "NavigationRejected",
    "NavigationSession",
    "NoOdometry",
    "RobotNotFound",
]
