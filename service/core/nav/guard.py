"""The collision guard, a safety layer after the controller (like Nav2's collision monitor).

The controller's command is executed for one period and then the robot brakes at the
deceleration limits; when that motion would bring the footprint nearer than ``robot_radius +
margin`` (or than it is now, if nearer already) to a sensed obstacle, the command must be
replaced by the hardest braking the window allows (keeping its turn rate). It covers the sensed
obstacles only, whose returns move as the robot approaches (the controller's static map bound is
exact enough); a circle with a velocity (a moving track) is checked where it will be at each
point's time.
"""

from __future__ import annotations

import math

import numpy as np

from ..dwa import DWAOptions
from ..types import RobotState, Twist


def stops_clear(state: RobotState, command: Twist, obstacles: np.ndarray, o: DWAOptions,
                margin: float) -> bool:
    """Whether ``command`` for one period, then braking, keeps the footprint clear of the
    obstacle circles ``(N, 3)`` (x, y, radius [m]) or ``(N, 5)`` (and vx, vy [m/s]) as the
    module docstring says."""
    if len(obstacles) == 0 or (command.linear_x == 0.0 and state.v == 0.0):
        return True
    h = 0.5 * o.dt
    vc, wc = command.linear_x, command.angular_z
    k = np.arange(1, math.ceil(abs(vc) / (o.max_decel * h) - 1e-9) + 1)
    va = np.concatenate([[0.5 * (state.v + vc)] * 2,
                         np.sign(vc) * np.maximum(abs(vc) - o.max_decel * h * k, 0.0)])
    wa = np.concatenate([[0.5 * (state.omega + wc)] * 2,
                         np.sign(wc) * np.maximum(abs(wc) - o.max_yaw_decel * h * k, 0.0)])
    theta = state.theta + np.concatenate([[0.0], np.cumsum(wa[:-1] * h)])
    half = 0.5 * wa * h
    chord = va * h * np.sinc(half / np.pi)
    x = state.x + np.concatenate([[0.0], np.cumsum(chord * np.cos(theta + half))])
    y = state.y + np.concatenate([[0.0], np.cumsum(chord * np.sin(theta + half))])
    ox, oy = obstacles[None, :, 0], obstacles[None, :, 1]
    if obstacles.shape[1] >= 5:
        t = h * np.arange(len(x))[:, None]
        ox, oy = ox + obstacles[None, :, 3] * t, oy + obstacles[None, :, 4] * t
    clearance = (np.hypot(x[:, None] - ox, y[:, None] - oy) - obstacles[:, 2]).min(axis=1)
    limit = min(o.robot_radius + margin, float(clearance[0]))
    return float(clearance[1:].min()) >= limit - 1e-9
