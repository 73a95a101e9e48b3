"""The navigator's numba loops give the array versions' choices: :func:`aside`'s mover in the
way and its offset (:func:`service.core.nav.movers._aside_frame`: the products along and across
the segment as plain sums, not numpy's fused ones, so the offset may differ in its last bits)
and the memory's seen-through rays (:func:`service.core.nav.memory._passed`), on random scenes
against the array versions below."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.core import GridMap, RobotState
from service.core.dwa import DWAOptions
from service.core.nav import movers
from service.core.nav.memory import ObstacleMemory
from service.core.nav.movers import aside

DWA = DWAOptions(robot_radius=0.25)


def aside_reference(state: RobotState, anchor: np.ndarray, goal: np.ndarray, found: np.ndarray,
                    grid: GridMap, o: DWAOptions, side: float = -1.0,
                    moving: np.ndarray | None = None) -> float:
    """:func:`aside` as arrays over the movers, one clearance check per offset tried."""
    d = goal - anchor
    length = float(np.hypot(*d))
    if len(found) == 0 or length < 1e-9:
        return 0.0
    u = d / length
    rel = found[:, :2] - np.array([state.x, state.y])
    along = rel @ u
    n = np.array([-u[1], u[0]])
    lateral = (found[:, :2] - anchor) @ n
    closing, sideways = -(found[:, 3:5] @ u), found[:, 3:5] @ n
    drift = np.abs(sideways)
    need = found[:, 2] + o.robot_radius + 2.0 * o.safety_margin
    robot = float((np.array([state.x, state.y]) - anchor) @ n)
    head_on = (closing >= movers.HEAD_ON_SPEED) & (drift < closing)
    known = np.ones(len(found), dtype=bool) if moving is None else moving
    shadowed = known & (-closing >= movers.FOLLOW_SPEED) & (drift >= movers.DRIFT_SPEED)
    crossing = known & (drift >= movers.DRIFT_SPEED) & ~head_on & ~shadowed \
        & (np.abs(closing) < drift)
    meet = np.clip(along / np.maximum(o.max_speed + closing, 1e-9), 0.0, movers.MEET_TIME)
    line = np.where(head_on | crossing, lateral + sideways * meet, lateral)
    near = np.abs(line - robot) < need
    front = line + np.sign(sideways) * need - robot
    crossing &= (near | (np.abs(line) < need)) & (np.abs(front) <= movers.CROSS_SHIFT * need)
    ahead = ((along > 0.0) & (along < movers.HEAD_ON_REACH)
             & (((head_on | shadowed) & near) | crossing))
    if not ahead.any():
        return 0.0
    j = int(np.flatnonzero(ahead)[np.argmin(along[ahead])])
    if crossing[j]:
        side = math.copysign(1.0, float(sideways[j]))
    elif drift[j] >= max(movers.DRIFT_SPEED, movers.HEAD_ON_DRIFT * closing[j]):
        side = -math.copysign(1.0, float(sideways[j]))
    here = np.array([state.x, state.y]) - robot * n
    probes = np.array([here, here + 0.5 * along[j] * u])
    for way in (side, -side):
        for beside in need[j] * movers.ASIDE_FRACTIONS:
            offset = line[j] + way * beside
            if grid.clearance_at(probes + offset * n).min() >= o.robot_radius + o.safety_margin:
                return float(offset)
    return 0.0


def room() -> GridMap:
    cells = np.zeros((120, 160), np.int8)
    cells[:, [0, -1]] = cells[[0, -1], :] = 100
    cells[55:65, 40:120] = 100  # a shelf
    return GridMap(cells, 0.05)


@pytest.mark.parametrize("seed", range(4))
def test_aside_is_the_array_version(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid, shifted = room(), 0
    for _ in range(300):
        state = RobotState(float(rng.uniform(0.5, 7.5)), float(rng.uniform(0.5, 2.5)),
                           float(rng.uniform(-math.pi, math.pi)), 0.3, 0.0)
        anchor = np.array([state.x - 0.5, state.y + rng.uniform(-0.3, 0.3)])
        goal = anchor + rng.uniform(-4.0, 4.0, 2)
        k = int(rng.integers(0, 6))
        found = np.column_stack([np.array([state.x, state.y]) + rng.uniform(-4.0, 4.0, (k, 2)),
                                 rng.uniform(0.2, 0.5, k), rng.uniform(-1.0, 1.0, (k, 2))])
        moving = rng.random(k) < 0.7 if rng.random() < 0.5 else None
        side = float(rng.choice([-1.0, 1.0]))
        got = aside(state, anchor, goal, found, grid, DWA, side, moving)
        assert got == pytest.approx(aside_reference(state, anchor, goal, found, grid, DWA, side,
                                                    moving), rel=0.0, abs=1e-12)
        shifted += got != 0.0
    assert shifted > 20  # the scenes shift the path often enough to compare the choice


@pytest.mark.parametrize("seed", range(3))
def test_the_seen_through_rays_are_the_array_version(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = room()
    forgot = 0
    for _ in range(100):
        memory = ObstacleMemory(grid, grid, None, 0.3)
        state = RobotState(float(rng.uniform(1.0, 7.0)), float(rng.uniform(0.5, 2.5)), 0.0)
        remembered = np.array([state.x, state.y]) + rng.uniform(-3.0, 3.0, (20, 2))
        memory.remember(remembered, np.full(20, 0.1), 0.0)
        returns = np.array([state.x, state.y]) + rng.uniform(-4.0, 4.0, (10, 2))
        keys = list(memory.cells)
        mem = memory.circles()[:, :2]
        ray = returns - (state.x, state.y)
        length = np.hypot(ray[:, 0], ray[:, 1])
        rel = mem - (state.x, state.y)
        along = (rel @ ray.T) / np.maximum(length, 1e-12)
        across = np.abs(rel[:, :1] * ray[:, 1] - rel[:, 1:] * ray[:, 0]) / np.maximum(length,
                                                                                      1e-12)
        passed = ((across < 0.5 * grid.resolution) & (along > 0)
                  & (along < length - grid.resolution)).any(axis=1)
        memory._clear_seen_through(state, returns, 1.0)
        assert list(memory.cells) == [k for k, p in zip(keys, passed, strict=True) if not p]
        assert memory.circles().shape == (len(memory.cells), 3)
        forgot += int(passed.sum())
    assert forgot > 20
