"""Commands the navigator makes itself, always inside the dynamic window of the current
velocities under the controller's acceleration limits."""

from __future__ import annotations

import math

from ..dwa import DWAOptions
from ..dwa.window import reachable
from ..types import RobotState, Twist


def ramp(state: RobotState, v: float, omega: float, o: DWAOptions) -> Twist:
    """``(v, omega)`` clipped into the dynamic window of the current velocities (``min(max(x,
    lo), hi)``: ``np.clip``'s answer for finite bounds, signed zeros and a NaN ``x`` included,
    without its ~5 us per scalar call)."""
    v_lo, v_hi = reachable(state.v, o.max_accel, o.max_decel, o.dt)
    w_lo, w_hi = reachable(state.omega, o.max_yaw_accel, o.max_yaw_decel, o.dt)
    return Twist(float(min(max(v, v_lo), v_hi)), float(min(max(omega, w_lo), w_hi)))


def brake(state: RobotState, o: DWAOptions) -> Twist:
    """The hardest braking towards standstill the window allows."""
    return ramp(state, 0.0, 0.0, o)


def turn_rate(err: float, yaw_rate: float, o: DWAOptions) -> float:
    """Rotation speed towards a heading error ``err`` [rad] (at most ``yaw_rate`` [rad/s]) that
    can still stop on it."""
    rate = min(yaw_rate, o.max_yaw_rate, math.sqrt(2.0 * o.max_yaw_decel * abs(err)),
               abs(err) / o.dt)
    return math.copysign(rate, err)


def wrap(angle: float) -> float:
    """``angle`` [rad] in ``[-pi, pi]``."""
    return math.remainder(angle, math.tau)
