"""The DWA step against the commands the controller chose before its step was fused into a few
kernel calls on preallocated buffers (main 50e08da, recorded in ``tests/data/dwa_recorded.npz``
by :func:`record`): on the same inputs, the same command, admissible samples, critic scores and
minimal clearance, bit for bit (the scores within
:data:`SCORE_TOLERANCE`). The inputs: closed-loop drives (one controller reused, so its
buffers carry over from step to step) through a map with walls, sensed circles still and
moving, with the band relieved, kept aside, reversing allowed, and on the last key point; and
single steps from random states, some beside a wall (the near-wall refinement)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from service.core import GridMap, Obstacle, RobotState
from service.core.dwa import DWAController, DWAOptions
from service.core.dwa.critics import default_critics

DATA = Path(__file__).parent / "data" / "dwa_recorded.npz"
SCORE_TOLERANCE = 1e-13
"""How far a critic score [0..1] may be from the recorded one (about 450 ulps of 1.0: the
machines seen differ by 1-2 ulps; any choice turns on far larger gaps)."""
FIELDS = ("command", "n_admissible", "admissible", "scores", "min_clearance", "key_index")


def walls() -> GridMap:
    data = np.zeros((120, 160), np.int8)
    data[30:90, 50:56] = 100
    data[0:50, 100:106] = 100
    data[70:120, 120:124] = 100
    return GridMap(data, 0.05)


def options_of(case: int) -> DWAOptions:
    return DWAOptions(min_speed=-0.2) if case % 3 == 2 else DWAOptions()


def drives() -> Iterator[tuple[int, DWAController, RobotState, list[Obstacle]]]:
    """Closed-loop drives: (case, controller, state, obstacles) per step, the robot moved by each
    command before the next one is asked."""
    grid = walls()
    path = np.array([[0.6, 0.6], [2.2, 5.2], [4.3, 4.6], [5.6, 1.2], [7.6, 3.0]])
    for case in range(6):
        rng = np.random.default_rng(100 + case)
        o = options_of(case)
        ctl = DWAController(grid, o)
        ctl.new_path(path)
        circles = np.column_stack((rng.uniform(0.5, 7.5, 8), rng.uniform(0.5, 5.5, 8),
                                   rng.uniform(0.05, 0.25, 8),
                                   rng.uniform(-0.3, 0.3, (8, 2)) * (rng.random((8, 1)) < 0.5)))
        x, y, th, v, w = 0.6, 0.6, 1.2, 0.0, 0.0
        for step in range(90):
            t = step * o.dt
            if case == 1 and step % 20 == 0:
                ctl.relieve_band()
            if case == 4:
                ctl.keep_aside(0.3 if step < 45 else 0.0)
            obstacles = [Obstacle(cx + vx * t, cy + vy * t, r, vx, vy)
                         for cx, cy, r, vx, vy in circles
                         if math.hypot(cx + vx * t - x, cy + vy * t - y) < 3.0]
            state = RobotState(x, y, th, v, w)
            yield case, ctl, state, obstacles
            assert ctl.last is not None
            v, w = ctl.last.command
            half = 0.5 * w * o.dt
            chord = v * o.dt * (math.sin(half) / half if half else 1.0)
            x, y, th = (x + chord * math.cos(th + half), y + chord * math.sin(th + half),
                        th + w * o.dt)


def singles() -> Iterator[tuple[int, DWAController, RobotState, list[Obstacle]]]:
    """Single steps of fresh controllers from random states, a third of them 0.2-0.3 m from a
    wall's face (the near-wall refinement), some on the last key point."""
    grid = walls()
    rng = np.random.default_rng(7)
    for case in range(300):
        o = options_of(case)
        if case % 3 == 0:  # beside the wall x in [2.5, 2.8], y in [1.5, 4.5]
            x, y = 2.5 - rng.uniform(0.2, 0.3), rng.uniform(1.6, 4.4)
        else:
            x, y = rng.uniform(0.3, 7.7), rng.uniform(0.3, 5.7)
        state = RobotState(x, y, rng.uniform(-np.pi, np.pi), rng.uniform(o.min_speed, o.max_speed),
                           rng.uniform(-1.0, 1.0))
        goal = rng.uniform((0.5, 0.5), (7.5, 5.5))
        path = np.array([goal]) if case % 4 == 1 else np.array([[x, y], goal, [7.6, 5.6]])
        m = int(rng.integers(0, 10))
        obstacles = [Obstacle(x + dx, y + dy, r, vx, vy) for dx, dy, r, vx, vy in zip(
            *rng.uniform(-2.0, 2.0, (2, m)), rng.uniform(0.0, 0.3, m),
            *(rng.uniform(-0.4, 0.4, (2, m)) * (rng.random(m) < 0.5)), strict=True)]
        ctl = DWAController(grid, o)
        ctl.new_path(path)
        if case % 5 == 3:
            ctl.relieve_band()
        yield case, ctl, state, obstacles


def outcomes(steps: Iterator[tuple[int, DWAController, RobotState, list[Obstacle]]]
             ) -> dict[str, np.ndarray]:
    rows: dict[str, list[object]] = {name: [] for name in FIELDS}
    for _, ctl, state, obstacles in steps:
        ctl.compute_command(state, obstacles)
        last = ctl.last
        assert last is not None
        rows["command"].append(last.command)
        rows["n_admissible"].append(last.n_admissible)
        rows["admissible"].append(last.admissible.copy())
        rows["scores"].append([last.scores.get(c.name, np.nan)
                               for c in default_critics(ctl.options)])
        rows["min_clearance"].append(last.min_clearance)
        rows["key_index"].append(last.key_index)
    return {name: np.array(values) for name, values in rows.items()}


def record() -> None:
    """Write ``DATA`` with this tree's controller (run once, on the code before the change)."""
    np.savez_compressed(DATA, **{f"{kind}_{name}": value
                                 for kind, steps in (("drive", drives()), ("single", singles()))
                                 for name, value in outcomes(steps).items()})


@pytest.mark.parametrize("kind", ["drive", "single"])
def test_the_step_chooses_the_recorded_commands(kind: str) -> None:
    recorded = np.load(DATA)
    got = outcomes(drives() if kind == "drive" else singles())
    for name in FIELDS:
        want = recorded[f"{kind}_{name}"]
        if name == "scores":  # numpy picks its sin / cos / arctan2 loops by the CPU's SIMD
            # features: the last bit of a critic's score may differ between machines
            assert np.allclose(got[name], want, rtol=0, atol=SCORE_TOLERANCE, equal_nan=True), name
        else:
            assert np.array_equal(got[name], want, equal_nan=True), name
    assert (got["n_admissible"] < 400).sum() > 30  # obstacles and walls mattered
