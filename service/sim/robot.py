"""A simulated differential-drive robot with a circular footprint.

* Motion: the unicycle ``x' = v cos(theta)``, ``y' = v sin(theta)``, ``theta' = omega``, integrated
  exactly (each integration step is a circular arc, not an Euler step) with the velocities held
  constant over each ``sim_dt`` step, a finer step than the control period.
* Velocities track the command under the acceleration limits: ``|v|`` grows at most at
  ``max_accel`` and shrinks at most at ``max_decel`` (likewise ``omega``), and are clipped to the
  hardware limits. Optional Gaussian actuation noise on the executed velocities and a command
  latency (a command acts ``latency`` seconds after it was sent), from a seeded RNG.
* Collisions of the footprint with the true occupied cell squares, the map boundary, the
  (possibly moving) circular obstacles and the movers (:mod:`.movers`, which go their own way
  whether the robot stands or not) are checked after every integration step; on contact the
  robot is stopped at its last free pose and stays stopped, and :attr:`DiffDriveSim.collision` says
  when, where and with what.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum, auto

import numpy as np

from service.core import GridMap, Obstacle, RobotState, Twist
from service.core.options import Checked

from .geometry import circle_distance, obstacle_arrays, obstacles_at, square_distance
from .movers import Mover, mover_distance


@dataclass(frozen=True)
class SimOptions(Checked):
    """Simulated robot.

    radius: footprint radius [m].
    max_speed: forward speed limit [m/s]; max_reverse_speed: backward speed limit [m/s] (>= 0).
    max_yaw_rate: [rad/s].
    max_accel / max_decel: largest rate at which ``|v|`` may grow / shrink [m/s^2].
    max_yaw_accel / max_yaw_decel: the same for ``|omega|`` [rad/s^2].
    sim_dt: integration step [s].
    linear_noise_std [m/s], angular_noise_std [rad/s]: Gaussian noise added to the executed
        velocities at every integration step (wheel slip); the reported ``v``/``omega`` stay the
        noise-free motor velocities.
    latency: delay between a command and its effect [s].
    clearance_reach: clearances are exact up to this distance [m] from the footprint (capped).
    seed: seed of the noise RNG.
    """

    POSITIVE = ("max_accel", "max_decel", "max_yaw_accel", "max_yaw_decel", "sim_dt",
                "clearance_reach")
    NON_NEGATIVE = ("radius", "max_speed", "max_reverse_speed", "max_yaw_rate",
                    "linear_noise_std", "angular_noise_std", "latency")

    radius: float = 0.25
    max_speed: float = 0.5
    max_reverse_speed: float = 0.2
    max_yaw_rate: float = math.radians(72.0)
    max_accel: float = 1.0
    max_decel: float = 1.0
    max_yaw_accel: float = math.radians(180.0)
    max_yaw_decel: float = math.radians(180.0)
    sim_dt: float = 0.01
    linear_noise_std: float = 0.0
    angular_noise_std: float = 0.0
    latency: float = 0.0
    clearance_reach: float = 0.5
    seed: int = 0


class Contact(StrEnum):
    """What the footprint touched: the ``map`` (an occupied cell square or the map boundary), an
    ``obstacle`` of the sim's, a ``robot`` of the step's ``peers`` or one of the ``movers``."""

    MAP = auto()
    OBSTACLE = auto()
    ROBOT = auto()
    MOVER = auto()


@dataclass(frozen=True)
class Collision:
    """Contact of the footprint with an obstacle at sim time ``t`` [s]: robot centre ``x, y`` [m]
    at its last free pose, contact ``point`` [m], ``what`` it touched and its ``index`` (into
    the sim's obstacles, the step's ``peers`` or the movers; -1 for the map)."""

    t: float
    x: float
    y: float
    point: tuple[float, float]
    what: Contact
    index: int = -1


@dataclass(frozen=True)
class SimStep:
    """Result of :meth:`DiffDriveSim.step`: the new ``state``, the smallest footprint
    ``clearance`` [m] to any obstacle over the step's poses, and the ``collision``, if any."""

    state: RobotState
    clearance: float
    collision: Collision | None


def approach_profile(current: float, target: float, accel: float, decel: float,
                     t: np.ndarray) -> np.ndarray:
    """The velocity at times ``t`` [s] (>= 0) moving from ``current`` toward ``target`` as fast as
    allowed: ``|v|`` grows at most at ``accel`` and shrinks at most at ``decel`` (through zero
    at ``decel`` first when the sign flips)."""
    t = np.asarray(t, dtype=float)
    if current * target < 0 or (target == 0.0 and current != 0.0):
        stop_time = abs(current) / decel
        braking = current - math.copysign(decel, current) * t
        reach = accel * np.maximum(t - stop_time, 0.0)
        return np.where(t < stop_time, braking, np.clip(target, -reach, reach))
    rate = accel if abs(target) >= abs(current) else decel
    return current + np.clip(target - current, -rate * t, rate * t)


def arc_displacement(v: np.ndarray, omega: np.ndarray, theta: np.ndarray,
                     dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact displacement ``(dx, dy)`` of the unicycle moving at constant ``v``, ``omega`` for
    ``dt`` from heading ``theta``: the chord ``v dt sinc(omega dt / 2)`` along the mean heading."""
    half = 0.5 * omega * dt
    chord = v * dt * np.sinc(half / np.pi)
    return chord * np.cos(theta + half), chord * np.sin(theta + half)


class DiffDriveSim:
    """The simulated robot in a world of ``grid`` plus true circular ``obstacles`` (unknown to the
    planner) and ``movers``. Time starts at 0; :meth:`step` advances it. ``odometer``: distance
    travelled [m] (arc length); ``clearance``: footprint clearance [m] of the last step
    (smallest over its poses)."""

    def __init__(self, grid: GridMap, start: tuple[float, float, float],
                 obstacles: Sequence[Obstacle] = (), options: SimOptions | None = None,
                 movers: Sequence[Mover] = ()) -> None:
        self.grid = grid
        self.options = options or SimOptions()
        self.obstacles = list(obstacles)
        self.movers = list(movers)
        self._obs = obstacle_arrays(self.obstacles)
        self._rng = np.random.default_rng(self.options.seed)
        x, y, theta = (float(v) for v in start)
        self.time = 0.0
        self._pose = np.array([x, y, theta])
        self._vel = np.zeros(2)
        self._queue: deque[tuple[float, Twist]] = deque()
        self._active = Twist()
        self.collision: Collision | None = None
        self.odometer = 0.0
        clearance, _, self.collision = self._check(self._pose[None, :2], np.zeros(1))
        self.clearance = float(clearance[0])

    @property
    def state(self) -> RobotState:
        x, y, theta = self._pose
        return RobotState(float(x), float(y), float(theta), float(self._vel[0]),
                          float(self._vel[1]), self.time)

    def obstacles_now(self) -> list[Obstacle]:
        """The true obstacles and movers at the current time (moved along their velocities)."""
        return [*(Obstacle(float(x), float(y), float(r), o.vx, o.vy)
                  for (x, y, r), o in zip(obstacles_at(self._obs, self.time), self.obstacles,
                                          strict=True)),
                *(m.obstacle(self.time) for m in self.movers)]

    def step(self, command: Twist, duration: float,
             peers: Sequence[Obstacle] = ()) -> SimStep:
        """Send ``command`` now and advance the world by ``duration`` [s]; ``peers``: the other
        robots' footprints now, moving at their constant velocities over the step (contact with
        one is a collision with ``what=Contact.ROBOT`` and ``index`` into ``peers``)."""
        opts = self.options
        self._queue.append((self.time + opts.latency, command))
        n = max(1, math.ceil(duration / opts.sim_dt - 1e-9))
        h = duration / n
        if self.collision is not None:
            self.time += duration
            return SimStep(self.state, self.clearance, self.collision)
        vel = self._velocities(n, h)
        executed = vel
        if opts.linear_noise_std > 0 or opts.angular_noise_std > 0:
            executed = vel + self._rng.normal(size=(n, 2)) * (opts.linear_noise_std,
                                                              opts.angular_noise_std)
        theta_start = self._pose[2] + np.concatenate([[0.0], np.cumsum(executed[:-1, 1] * h)])
        dx, dy = arc_displacement(executed[:, 0], executed[:, 1], theta_start, h)
        poses = np.column_stack([self._pose[0] + np.cumsum(dx), self._pose[1] + np.cumsum(dy),
                                 theta_start + executed[:, 1] * h])
        times = self.time + h * np.arange(1, n + 1)
        clearance, k, hit = self._check(poses[:, :2], times, peers)
        moved = np.abs(executed[:, 0]) * h
        if hit is None:
            self._pose, self._vel = poses[-1], vel[-1]
            self.odometer += float(moved.sum())
        else:
            self.odometer += float(moved[:k].sum())
            if k > 0:
                self._pose = poses[k - 1]
            self._vel = np.zeros(2)
            self.collision = Collision(hit.t, float(self._pose[0]), float(self._pose[1]),
                                       hit.point, hit.what, hit.index)
            clearance = clearance[:k + 1]
        self._pose[2] = math.remainder(self._pose[2], math.tau)
        self.time += duration
        self.clearance = float(np.min(clearance))
        return SimStep(self.state, self.clearance, self.collision)

    def _velocities(self, n: int, h: float) -> np.ndarray:
        """Motor velocities ``(n, 2)`` at the ends of the next ``n`` steps of ``h`` [s], each run
        of steps under one (latency-delayed) command in closed form."""
        opts = self.options
        starts = self.time + h * np.arange(n)
        vel = np.empty((n, 2))
        v, w = self._vel
        k = 0
        while k < n:
            while self._queue and self._queue[0][0] <= starts[k] + 1e-9:
                self._active = self._queue.popleft()[1]
            end = n if not self._queue else max(k + 1, int(np.searchsorted(
                starts, self._queue[0][0] - 1e-9)))
            t = h * np.arange(1, end - k + 1)
            target_v = min(max(self._active.linear_x, -opts.max_reverse_speed), opts.max_speed)
            target_w = min(max(self._active.angular_z, -opts.max_yaw_rate), opts.max_yaw_rate)
            vel[k:end, 0] = approach_profile(v, target_v, opts.max_accel, opts.max_decel, t)
            vel[k:end, 1] = approach_profile(w, target_w, opts.max_yaw_accel, opts.max_yaw_decel,
                                             t)
            v, w = vel[end - 1]
            k = end
        return vel

    def _check(self, points: np.ndarray, times: np.ndarray,
               peers: Sequence[Obstacle] = ()) -> tuple[np.ndarray, int, Collision | None]:
        """Footprint clearance at each point/time, and the index and description of the first
        collision among them (``-1, None`` when there is none)."""
        r = self.options.radius
        wall_d, wall_p = square_distance(self.grid, points, r + self.options.clearance_reach)
        obs = self._obs
        if peers:  # moving from their positions now: shift them back to time 0
            moving = obstacle_arrays(peers)
            moving[:, :2] -= moving[:, 3:5] * self.time
            obs = np.vstack([obs, moving])
        circle_d, circle_i = circle_distance(points, obs, times)
        mover_d, mover_i = mover_distance(points, times, self.movers)
        clearance = np.minimum(np.minimum(wall_d, circle_d), mover_d) - r
        bad = np.nonzero(clearance <= 0.0)[0]
        if bad.size == 0:
            return clearance, -1, None
        k = int(bad[0])
        t = float(times[k])
        if wall_d[k] <= min(circle_d[k], mover_d[k]):
            return clearance, k, Collision(t, float(points[k, 0]), float(points[k, 1]),
                                           (float(wall_p[k, 0]), float(wall_p[k, 1])), Contact.MAP)
        if mover_d[k] < circle_d[k]:
            i = int(mover_i[k])
            m = self.movers[i]
            centre = m.at(np.array([t]))[0][0]
            u = points[k] - centre
            contact = centre + u / max(float(np.hypot(*u)), 1e-12) * m.radius
            return clearance, k, Collision(t, float(points[k, 0]), float(points[k, 1]),
                                           (float(contact[0]), float(contact[1])), Contact.MOVER, i)
        i = int(circle_i[k])
        c = obstacles_at(obs, t)[i]
        u = points[k] - c[:2]
        contact = c[:2] + u / max(float(np.hypot(*u)), 1e-12) * c[2]
        n = len(self.obstacles)
        what, index = (Contact.OBSTACLE, i) if i < n else (Contact.ROBOT, i - n)
        return clearance, k, Collision(t, float(points[k, 0]), float(points[k, 1]),
                                       (float(contact[0]), float(contact[1])), what, index)
