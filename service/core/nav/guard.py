"""The collision guard, a safety layer after the controller (like Nav2's collision monitor).

The controller's command is executed for one period (or ``hold`` [s]: a robot whose next
command comes late keeps executing this one until it comes, or its watchdog stops it) and then
the robot brakes at the deceleration limits; when that motion would bring the footprint nearer
than ``robot_radius + margin`` (or than it is now, if nearer already) to a sensed obstacle, the
command must be replaced by the hardest braking the window allows (keeping its turn rate). It
covers the sensed obstacles only, whose returns move as the robot approaches (the controller's
static map bound is exact enough); a circle with a velocity (a moving track) is checked where it
will be at each point's time.

The motion and the clearances are one numba kernel (:func:`_stops_clear`: a step runs it once,
and the numpy version's two dozen array calls on arrays of a few points cost more than the
arithmetic); it evaluates the same expressions in the same order as that version
(``tests/test_guard.py`` holds them to it).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..dwa import DWAOptions
from ..types import RobotState, Twist


def stops_clear(state: RobotState, command: Twist, obstacles: np.ndarray, o: DWAOptions,
                margin: float, hold: float | None = None) -> bool:
    """Whether ``command`` for one period (``hold`` [s], at least one period: for that long),
    then braking, keeps the footprint clear of the obstacle circles ``(N, 3)`` (x, y, radius
    [m]) or ``(N, 5)`` (and vx, vy [m/s]) as the module docstring says."""
    if len(obstacles) == 0 or (command.linear_x == 0.0 and state.v == 0.0):
        return True
    h = 0.5 * o.dt
    held = 2 if hold is None else max(2, math.ceil(hold / h - 1e-9))
    return bool(_stops_clear(state.x, state.y, state.theta, state.v, state.omega,
                             command.linear_x, command.angular_z,
                             np.ascontiguousarray(obstacles, dtype=np.float64), h,
                             o.max_decel, o.max_yaw_decel, o.robot_radius + margin, held))


@njit(cache=True)
def _stops_clear(x0: float, y0: float, theta0: float, v0: float, w0: float, vc: float,
                 wc: float, obstacles: np.ndarray, h: float, decel: float, yaw_decel: float,
                 need: float, held: int) -> bool:
    """:func:`stops_clear` from the robot's pose and velocities, the command ``(vc, wc)``, the
    circles, the half period ``h`` [s], the deceleration limits, ``robot_radius + margin`` and
    the command's ``held`` half periods (at least 2): the motion at points ``h`` apart (two
    half periods at the mean of the old and the commanded velocities, ``held - 2`` at the
    commanded ones, then braking by ``decel h`` per point until standing), each point's
    clearance to the circles (moved by their velocity to its time)."""
    brakes = math.ceil(abs(vc) / (decel * h) - 1e-9)
    n = held + brakes  # motions; n + 1 points
    moving = obstacles.shape[1] >= 5
    x, y, theta = x0, y0, theta0
    sx = sy = st = 0.0  # the sums of the motions so far (the numpy version's cumsums)
    least = math.inf  # the points' least clearance after the first
    first = math.inf
    for i in range(n + 1):
        t = h * i
        c = math.inf
        for j in range(obstacles.shape[0]):
            ox, oy = obstacles[j, 0], obstacles[j, 1]
            if moving:
                ox, oy = ox + obstacles[j, 3] * t, oy + obstacles[j, 4] * t
            c = min(c, math.hypot(x - ox, y - oy) - obstacles[j, 2])
        if i == 0:
            first = c
        else:
            least = min(least, c)
        if i == n:
            break
        if i < 2:
            va, wa = 0.5 * (v0 + vc), 0.5 * (w0 + wc)
        elif i < held:
            va, wa = vc, wc
        else:
            k = i - held + 1
            va = np.sign(vc) * max(abs(vc) - decel * h * k, 0.0)
            wa = np.sign(wc) * max(abs(wc) - yaw_decel * h * k, 0.0)
        half = 0.5 * wa * h
        u = np.pi * (half / np.pi) if half != 0.0 else np.pi * 1e-20
        chord = va * h * (math.sin(u) / u)
        sx += chord * math.cos(theta + half)
        sy += chord * math.sin(theta + half)
        st += wa * h
        x, y, theta = x0 + sx, y0 + sy, theta0 + st
    return least >= min(need, first) - 1e-9
