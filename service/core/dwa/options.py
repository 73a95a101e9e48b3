"""Options of the Dynamic Window Approach controller (frozen, SI units)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import InvalidOptions
from ..options import check_numbers
from ..types import Twist

# Upper bounds: what any wheeled mobile robot does (a fast AMR drives 2-3 m/s), and what one
# control period affords. schemas.robot.ControllerOptions states the same bounds on the wire.
MAX_SPEED = 5.0  # [m/s], also the bound of -min_speed
MAX_YAW_RATE = 10.0  # [rad/s]
MAX_ACCEL = 20.0  # [m/s^2]
MAX_YAW_ACCEL = 50.0  # [rad/s^2]
MAX_PREDICT_TIME = 10.0  # [s]
MAX_LENGTH = 10.0  # radius, margin, caps, switching radius [m]
MAX_WEIGHT = 1000.0

_POSITIVE = {"max_speed": MAX_SPEED, "max_yaw_rate": MAX_YAW_RATE, "max_accel": MAX_ACCEL,
             "max_decel": MAX_ACCEL, "max_yaw_accel": MAX_YAW_ACCEL,
             "max_yaw_decel": MAX_YAW_ACCEL, "dt": 1.0, "predict_time": MAX_PREDICT_TIME,
             "sim_step": 1.0, "clearance_cap": MAX_LENGTH, "path_distance_cap": MAX_LENGTH,
             "goal_decel": MAX_ACCEL, "lookup_resolution": 1.0}
_NON_NEGATIVE = {"robot_radius": MAX_LENGTH, "safety_margin": MAX_LENGTH,
                 "switching_radius": MAX_LENGTH, "heading_weight": MAX_WEIGHT,
                 "clearance_weight": MAX_WEIGHT, "velocity_weight": MAX_WEIGHT,
                 "path_weight": MAX_WEIGHT}


@dataclass(frozen=True)
class DWAOptions:
    """Every limit and weight of :class:`~service.core.dwa.DWAController`.

    Robot limits ``Vm`` (paper 3.2; defaults from the paper's experiments):
        max_speed: ``v_max`` [m/s]. min_speed: ``v_min`` [m/s], ``<= 0`` (negative allows reverse).
        max_yaw_rate: ``|omega|`` limit [rad/s] (paper: 72 deg/s).
    Dynamic window ``Vd``:
        max_accel / max_decel: linear acceleration / braking deceleration [m/s^2] (``v_a``,
            ``v_b``); max_yaw_accel / max_yaw_decel: angular ones [rad/s^2] (``omega_a``,
            ``omega_b``). "Decel" means reducing ``|v|`` (``|omega|``), "accel" increasing it.
        dt: control period [s]; the window is what is reachable within one ``dt``.
    Rollout:
        predict_time: prediction horizon [s]; sim_step: rollout step [s] (points at
            ``sim_step, 2 sim_step, ..., predict_time``); v_samples x w_samples velocity pairs.
    Geometry:
        robot_radius: circular footprint radius [m]; a rollout point nearer than this to an
            obstacle is a collision (defines ``dist`` of ``Va``).
        safety_margin: extra distance [m]: clearance below ``robot_radius + safety_margin``
            scores zero, and clear sight to a key point needs that much room.
    Critics (``E = alpha PHead + beta Dist + gamma Vel + delta PathAlign``, paper 3.3):
        heading_weight (alpha), clearance_weight (beta), velocity_weight (gamma), path_weight.
        clearance_cap: clearance beyond ``robot_radius + safety_margin + clearance_cap`` [m]
            scores the same. path_distance_cap: distance [m] from the tracked segment at which
            path alignment scores zero.
    Key points:
        switching_radius: the current key point is passed when the robot is this close [m].
        goal_decel: on the last key point ``v <= sqrt(2 goal_decel d_goal)`` [m/s^2].
    Static map lookup:
        lookup_resolution: the map is supersampled to cells of at most this size [m] for the
            conservative distance lookup (pessimistic by at most 1.62 fine cells).
    """

    max_speed: float = 0.5
    min_speed: float = 0.0
    max_yaw_rate: float = math.radians(72.0)
    max_accel: float = 0.5
    max_decel: float = 1.0
    max_yaw_accel: float = 2.0
    max_yaw_decel: float = 3.0
    dt: float = 0.1
    predict_time: float = 3.0
    sim_step: float = 0.1
    v_samples: int = 20
    w_samples: int = 20
    robot_radius: float = 0.2
    safety_margin: float = 0.05
    heading_weight: float = 0.2
    clearance_weight: float = 1.0
    velocity_weight: float = 1.0
    path_weight: float = 0.1
    clearance_cap: float = 0.3
    path_distance_cap: float = 0.5
    switching_radius: float = 0.4
    goal_decel: float = 0.5
    lookup_resolution: float = 0.025

    def __post_init__(self) -> None:
        check_numbers(self, positive=_POSITIVE, non_negative=_NON_NEGATIVE,
                      counts={"v_samples": 1000, "w_samples": 1000})
        speed = self.min_speed
        if isinstance(speed, bool) or not isinstance(speed, (int, float)) \
                or not math.isfinite(speed) or speed < -MAX_SPEED:
            raise InvalidOptions(f"min_speed must be a finite number >= {-MAX_SPEED:g}, got "
                                 f"{speed!r}", field="min_speed", value=speed)
        if self.min_speed > 0:
            raise InvalidOptions(f"min_speed must be <= 0 so that the robot can stop, got "
                                 f"{self.min_speed!r}", field="min_speed", value=self.min_speed)
        if self.sim_step > self.predict_time:
            raise InvalidOptions(f"sim_step ({self.sim_step} s) must not exceed predict_time "
                                 f"({self.predict_time} s)", field="sim_step", value=self.sim_step)
        if self.horizon_steps > 1000:
            raise InvalidOptions("predict_time / sim_step must be at most 1000 steps",
                                 field="sim_step", value=self.sim_step)
        if self.heading_weight + self.clearance_weight + self.velocity_weight \
                + self.path_weight <= 0:
            raise InvalidOptions("at least one critic weight must be > 0",
                                 field="heading_weight", value=self.heading_weight)

    @property
    def horizon_steps(self) -> int:
        """Number of rollout points ``T = round(predict_time / sim_step)``."""
        return max(1, round(self.predict_time / self.sim_step))

    @property
    def n_samples(self) -> int:
        return self.v_samples * self.w_samples

    @property
    def rollout_points(self) -> int:
        """Points one control step rolls out and scores: ``n_samples x horizon_steps``
        (default 20 x 20 x 30 = 12,000, about 0.6 ms per robot-step)."""
        return self.n_samples * self.horizon_steps


def clip_command(command: Twist, options: DWAOptions, max_reverse: float = 0.0) -> Twist:
    """``command`` inside the robot's declared limits: ``linear_x`` in ``[min(min_speed,
    -max_reverse), max_speed]`` (``max_reverse`` [m/s]: how fast the navigator may back up
    beyond DWA's own ``min_speed``, a recovery's or an escape's), ``|angular_z| <=
    max_yaw_rate``, a non-finite component 0. The last check before a command leaves the
    service, whatever produced it."""
    v, w = command.linear_x, command.angular_z
    low = min(options.min_speed, -max_reverse)
    v = min(max(v, low), options.max_speed) if math.isfinite(v) else 0.0
    w = min(max(w, -options.max_yaw_rate), options.max_yaw_rate) if math.isfinite(w) else 0.0
    if v == command.linear_x and w == command.angular_z:
        return command
    return Twist(v, w)
