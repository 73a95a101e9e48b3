"""Plain value types of the core (no transport, no validation framework).

Frames follow REP-103: x forward, y left, yaw counter-clockwise [rad]; all units SI.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Twist:
    """Velocity command: ``linear_x`` [m/s] forward, ``angular_z`` [rad/s] counter-clockwise."""

    linear_x: float = 0.0
    angular_z: float = 0.0


@dataclass(frozen=True, slots=True)
class RobotState:
    """Pose ``x, y`` [m], ``theta`` [rad] in the map frame, velocities ``v`` [m/s], ``omega``
    [rad/s], and ``stamp`` [s] (monotonic or sim time)."""

    x: float
    y: float
    theta: float
    v: float = 0.0
    omega: float = 0.0
    stamp: float = 0.0


@dataclass(frozen=True, slots=True)
class Obstacle:
    """A sensed circular obstacle: centre ``x, y`` [m], ``radius`` [m] (0 for a point) and an
    optional constant velocity ``vx, vy`` [m/s]."""

    x: float
    y: float
    radius: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
