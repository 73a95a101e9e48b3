"""The collision guard's kernel against the numpy version it replaced (the same expressions
in the same order: the same answer for every command, moving and standing circles)."""

from __future__ import annotations

import math

import numpy as np

from service.core.dwa import DWAOptions
from service.core.nav.guard import stops_clear
from service.core.types import RobotState, Twist

DWA = DWAOptions()


def reference(state: RobotState, command: Twist, obstacles: np.ndarray, o: DWAOptions,
              margin: float, hold: float | None = None) -> bool:
    """The guard as numpy arrays (the version before the kernel; ``hold``: the command's
    half periods at the commanded velocities after the first two, as the kernel has them)."""
    if len(obstacles) == 0 or (command.linear_x == 0.0 and state.v == 0.0):
        return True
    h = 0.5 * o.dt
    vc, wc = command.linear_x, command.angular_z
    held = 0 if hold is None else max(0, math.ceil(hold / h - 1e-9) - 2)
    k = np.arange(1, math.ceil(abs(vc) / (o.max_decel * h) - 1e-9) + 1)
    va = np.concatenate([[0.5 * (state.v + vc)] * 2, [vc] * held,
                         np.sign(vc) * np.maximum(abs(vc) - o.max_decel * h * k, 0.0)])
    wa = np.concatenate([[0.5 * (state.omega + wc)] * 2, [wc] * held,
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


def test_the_kernel_answers_as_the_numpy_version() -> None:
    rng = np.random.default_rng(7)
    answers = []
    for _ in range(3000):
        state = RobotState(*rng.uniform(-1, 1, 2), rng.uniform(-math.pi, math.pi),
                           rng.choice([0.0, *rng.uniform(-0.2, DWA.max_speed, 3)]),
                           rng.uniform(-1, 1))
        command = Twist(rng.choice([0.0, *rng.uniform(-0.2, DWA.max_speed, 3)]),
                        rng.choice([0.0, *rng.uniform(-1, 1, 3)]))
        n = int(rng.integers(0, 6))
        circles = np.column_stack([rng.uniform(-1.5, 1.5, (n, 2)), rng.uniform(0.05, 0.4, n),
                                   rng.uniform(-0.8, 0.8, (n, 2))])
        hold = rng.choice([None, DWA.dt, rng.uniform(0.0, 0.6)])
        for obstacles in (circles, circles[:, :3]):
            got = stops_clear(state, command, obstacles, DWA, 0.05, hold)
            assert got == reference(state, command, obstacles, DWA, 0.05, hold)
            answers.append(got)
    assert 0.2 < np.mean(answers) < 0.95  # both answers were exercised


def test_a_command_held_longer_stops_clear_less_often() -> None:
    state = RobotState(0.0, 0.0, 0.0, 0.5, 0.0)
    ahead = np.array([[0.7, 0.0, 0.2]])  # 0.3 m of room: 0.18 m to stop, 0.38 m held 0.5 s
    command = Twist(0.5, 0.0)
    assert stops_clear(state, command, ahead, DWA, 0.02)
    assert stops_clear(state, command, ahead, DWA, 0.02, DWA.dt)  # one period: the default
    assert not stops_clear(state, command, ahead, DWA, 0.02, 0.5)  # the watchdog's 0.5 s
