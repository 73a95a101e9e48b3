"""Recorded equivalence of the coordination's decisions: the yield rule's and the timed
reservations' decisions on 40 random scenes (bench maps, robots navigating, standing and idle
in each other's way, several updates apart in time) and on the 50-robot scene of
``bench.fleet_traffic.coordination_cost`` are those main (ff0a6a1) took before the step-aside
search became a kernel (``tests/data/coordination_decisions.json``; ``python -m
tests.test_coordination_recorded`` writes it from the tree it runs in)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
from scipy import ndimage

from bench.fleet_traffic import (
    RADIUS,
    coordination_scene,
    corridor_map,
    intersection,
    main_region,
    one_lane_aisle,
    open_map,
    room_map,
    warehouse_map,
)
from service.core import GridMap
from service.core.aside_kernels import nearest_aside
from service.core.reservation_kernels import clear_of
from service.core.timed_traffic import TimedTrafficScheduler
from service.core.traffic import Agent, Decision, TrafficScheduler

RECORD = Path(__file__).parent / "data" / "coordination_decisions.json"
SCENES = 40
UPDATES = (0.0, 3.0, 6.0, 9.5, 13.0)  # [s] far enough apart for the asides and deadlocks
STEP = 0.25  # [m] a moving robot's advance between two updates


def _maps() -> list[GridMap]:
    return [open_map(), room_map(), corridor_map(), intersection()[0], one_lane_aisle()[0],
            warehouse_map()]


def _scene(grid: GridMap, seed: int) -> list[Agent]:
    """Robots at random free places of ``grid``: most navigating on a straight route to a
    random free goal (some standing still on it), the others idle."""
    rng = np.random.default_rng(seed)
    cy, cx = np.nonzero(main_region(grid, 0.3))
    free = grid.cells_to_world(np.column_stack([cx, cy]))
    n = int(rng.integers(6, 25))
    picks = free[rng.choice(len(free), size=2 * n, replace=False)]
    agents = []
    for i in range(n):
        (x, y), (gx, gy) = picks[i], picks[n + i]
        theta = math.atan2(gy - y, gx - x)
        if rng.random() < 0.7:
            v = float(rng.choice([0.0, 0.3, 0.5]))
            agents.append(Agent(f"r{i}", float(x), float(y), theta, v, RADIUS,
                                np.array([[gx, gy]]), 0.5, math.hypot(gx - x, gy - y)))
        else:
            agents.append(Agent(f"r{i}", float(x), float(y), theta, 0.0, RADIUS))
    return agents


def _advanced(agents: list[Agent]) -> list[Agent]:
    """The moving robots ``STEP`` further along their heading."""
    out = []
    for a in agents:
        if a.navigating and a.v > 0.0:
            x, y = a.x + STEP * math.cos(a.theta), a.y + STEP * math.sin(a.theta)
            a = Agent(a.robot_id, x, y, a.theta, a.v, a.radius, a.path, a.speed,
                      max(a.distance_remaining - STEP, 0.0))
        out.append(a)
    return out


def _row(d: Decision) -> list[object]:
    return [d.yield_to, d.hold_at, d.kind, list(d.replan_around),
            None if d.step_aside is None else list(d.step_aside), d.release]


def decisions() -> list[dict[str, object]]:
    """Per scene and update, each method's decisions (robot id -> fields)."""
    maps = _maps()
    scenes = [(maps[k % len(maps)], _scene(maps[k % len(maps)], k)) for k in range(SCENES)]
    scenes.append(coordination_scene(50))
    out: list[dict[str, object]] = []
    for k, (grid, agents) in enumerate(scenes):
        yielding = TrafficScheduler(grid.clearance_at)
        timed = TimedTrafficScheduler(grid.clearance_at)
        for now in UPDATES:
            out.append({"scene": k, "now": now,
                        "yield": {r: _row(d) for r, d in
                                  sorted(yielding.update(agents, now).items())},
                        "timed": {r: _row(d) for r, d in
                                  sorted(timed.update(agents, now).items())}})
            agents = _advanced(agents)
    return out


def test_decisions_are_the_recorded_ones() -> None:
    recorded = json.loads(RECORD.read_text())
    mine = json.loads(json.dumps(decisions()))  # the same float and tuple encoding
    assert len(mine) == len(recorded)
    for got, want in zip(mine, recorded, strict=True):
        assert got == want, (got["scene"], got["now"])


def test_the_record_covers_asides_and_waits() -> None:
    """The scenes exercise what the kernels compute: steps aside, holds, deadlocks broken."""
    recorded = json.loads(RECORD.read_text())
    rows = [d for entry in recorded for d in entry["timed"].values()]
    assert sum(d[4] is not None for d in rows) >= 20
    assert sum(d[0] is not None and d[4] is None for d in rows) >= 20
    assert any(d[3] for entry in recorded for d in entry["yield"].values())


def test_aside_kernel_is_the_labelled_search() -> None:
    """On random grids (walls, robots' discs, route samples), the kernel's spot is the one of
    the search it replaced: the component of the centre by ``ndimage.label``, every point
    within the gap of a sample cleared (``clear_of``), the nearest point left."""
    rng = np.random.default_rng(3)
    for trial in range(300):
        n = int(rng.integers(3, 41))
        axis = np.arange(-n, n + 1) * 0.1
        x, y = rng.uniform(-5.0, 5.0, 2)
        px, py = x + axis, y + axis
        gx, gy = np.meshgrid(px, py)
        passable = ndimage.binary_opening(rng.random(gx.shape) > 0.3 * rng.random())
        roomy = passable & (rng.random(gx.shape) > 0.5 * rng.random())
        k = int(rng.integers(0, 200)) if trial % 2 else 0
        samples = np.column_stack([rng.uniform(x - 0.15 * n, x + 0.15 * n, k),
                                   rng.uniform(y - 0.15 * n, y + 0.15 * n, k)])
        gap = float(rng.uniform(0.1, 1.2))
        d = np.hypot(gx.ravel() - x, gy.ravel() - y)
        labels, _ = ndimage.label(passable)
        want = -1
        if labels[n, n]:
            ok = (labels == labels[n, n]) & roomy
            clear_of(px, py, samples, np.full(len(samples), gap), ok)
            if ok.any():
                want = int(np.argmin(np.where(ok.ravel(), d, np.inf)))
        assert nearest_aside(px, py, passable, roomy, d, samples, gap) == want, trial


if __name__ == "__main__":
    RECORD.write_text(json.dumps(decisions(), indent=0) + "\n")
    print(f"wrote {RECORD}", file=sys.stderr)
