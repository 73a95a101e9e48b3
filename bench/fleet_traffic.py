"""Fleet traffic benchmark: several robots on one map, in simulated time, seeing and yielding to
each other (``service.offline_fleet``): ``python -m bench fleet-traffic [--quick]``.

Scenarios: 4 robots swapping the diagonal corners of the paper's scene 2; 8 robots crossing an
open 20 m x 20 m map to the opposite side of a circle; two robots head-on in a 2 m wide, 10 m
long corridor; one robot standing still in the middle of another's path; and random goals for
N = 2, 4, 8, 16 robots on an open and on a room map (seeded). Each robot is also driven alone
on the same map (its solo time). Reported per scenario: arrival rate, robot-robot contacts and
the smallest gap between two footprints, the mean travel time against the solo one, the time
spent yielding, the longest any robot stood still on its way (``wait``) and the deadlocks
broken.

Targets: 100 % arrival, 0 contacts, mean travel time at most 1.3x the solo time for N = 8 (the
random 8-robot runs, and the 8-robot crossing, checked apart). In simulated time no period can
be missed; ``over budget`` is the share of control periods whose service work (the traffic rule
and every navigator's step) took longer than the period of wall time, which one replica
driving these robots in real time would miss. ``bench fleet`` and ``bench zenoh`` measure the
periods missed by the real service.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from bench.targets import Targets
from service.core import GridMap
from service.core.dwa import DWAOptions
from service.core.options import PlannerOptions
from service.core.scenes import make_scene
from service.offline import RunOptions
from service.offline_fleet import FleetOutcome, FleetRobot, run_fleet

RADIUS = 0.2  # [m] every robot's footprint
OPTIONS = RunOptions(planner=PlannerOptions(robot_radius=RADIUS, safety_margin=0.1),
                     dwa=DWAOptions(robot_radius=RADIUS, max_speed=0.5))
MAX_TIME = 400.0  # [s] simulated


def walled(width: float, height: float, res: float = 0.1) -> np.ndarray:
    data = np.zeros((round(height / res), round(width / res)), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    return data


def open_map() -> GridMap:
    return GridMap(walled(20.0, 20.0), 0.1)


def room_map() -> GridMap:
    """20 m x 20 m, four rooms: walls across the middle with two 1.6 m doors each."""
    data = walled(20.0, 20.0)
    data[98:102, :] = 100
    data[:, 98:102] = 100
    for lo in (40, 150):
        data[98:102, lo:lo + 16] = 0
        data[lo:lo + 16, 98:102] = 0
    return GridMap(data, 0.1)


def corridor_map() -> GridMap:
    """16 m x 6 m: open ends joined by a 2 m wide, 10 m long corridor along y = 3."""
    data = walled(16.0, 6.0)
    data[:20, 30:130] = 100
    data[40:, 30:130] = 100
    return GridMap(data, 0.1)


def main_region(grid: GridMap, clearance: float = 0.5) -> np.ndarray:
    """The cells of the largest 4-connected region with at least ``clearance`` [m]: a robot
    there can reach every other cell of it."""
    labels, n = ndimage.label(grid.exact_clearance >= clearance)
    if n == 0:
        return labels > 0
    return labels == 1 + int(np.argmax(np.bincount(labels.ravel())[1:]))


def free_near(grid: GridMap, x: float, y: float, clearance: float = 0.5) -> tuple[float, float]:
    """The cell centre of :func:`main_region` nearest to ``(x, y)`` (the corners of the paper's
    scene 2 can lie in pockets walled off from the rest)."""
    ok = main_region(grid, clearance)
    cy, cx = np.nonzero(ok)
    centres = grid.cells_to_world(np.column_stack([cx, cy]))
    best = int(np.argmin(np.hypot(centres[:, 0] - x, centres[:, 1] - y)))
    return float(centres[best, 0]), float(centres[best, 1])


def heading(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


def robots_between(pairs: Sequence[tuple[tuple[float, float], tuple[float, float]]]
                   ) -> list[FleetRobot]:
    return [FleetRobot(f"r{i}", (s[0], s[1], heading(s, g)), g)
            for i, (s, g) in enumerate(pairs)]


def swap_corners() -> tuple[GridMap, list[FleetRobot]]:
    grid = make_scene(2, robot_radius=RADIUS, safety_margin=0.1).grid
    c = [free_near(grid, x, y) for x, y in ((1.5, 1.5), (30.5, 30.5), (30.5, 1.5), (1.5, 30.5))]
    return grid, robots_between([(c[0], c[1]), (c[1], c[0]), (c[2], c[3]), (c[3], c[2])])


def circle_crossing(n: int = 8) -> tuple[GridMap, list[FleetRobot]]:
    pts = [(10 + 8 * math.cos(2 * math.pi * k / n), 10 + 8 * math.sin(2 * math.pi * k / n))
           for k in range(n)]
    return open_map(), robots_between([(p, pts[(k + n // 2) % n]) for k, p in enumerate(pts)])


def corridor_head_on() -> tuple[GridMap, list[FleetRobot]]:
    return corridor_map(), robots_between([((1.0, 3.0), (15.0, 3.0)), ((15.0, 3.0), (1.0, 3.0))])


def standing_in_the_way() -> tuple[GridMap, list[FleetRobot]]:
    return open_map(), [FleetRobot("r0", (2.0, 10.0, 0.0), (18.0, 10.0)),
                        FleetRobot("idle", (10.0, 10.0, 0.0))]


def random_goals(grid: GridMap, n: int, seed: int) -> list[FleetRobot]:
    """``n`` robots with random free starts and goals, at least 1 m apart from each other and
    their goals at least 6 m from their starts."""
    rng = np.random.default_rng(seed)
    ok = main_region(grid)
    cy, cx = np.nonzero(ok)
    free = grid.cells_to_world(np.column_stack([cx, cy]))
    starts: list[np.ndarray] = []
    goals: list[np.ndarray] = []
    while len(starts) < n:
        s, g = free[rng.integers(len(free))], free[rng.integers(len(free))]
        if np.hypot(*(g - s)) < 6.0:
            continue
        if any(np.hypot(*(s - o)) < 1.0 for o in starts) or \
                any(np.hypot(*(g - o)) < 1.0 for o in goals):
            continue
        starts.append(s)
        goals.append(g)
    return robots_between([((float(s[0]), float(s[1])), (float(g[0]), float(g[1])))
                           for s, g in zip(starts, goals, strict=True)])


@dataclass
class Row:
    name: str
    n: int
    outcome: FleetOutcome
    solo: dict[str, float]

    @property
    def navigating(self) -> list[str]:
        return [rid for rid in self.outcome.robots if rid in self.solo]

    @property
    def arrival(self) -> float:
        ids = self.navigating
        return sum(self.outcome.robots[r].state == "succeeded" for r in ids) / len(ids)

    @property
    def time_ratio(self) -> float:
        ids = [r for r in self.navigating if self.outcome.robots[r].state == "succeeded"]
        if not ids:
            return math.nan
        return float(np.mean([self.outcome.robots[r].travel_time for r in ids])
                     / np.mean([self.solo[r] for r in ids]))

    @property
    def yield_time(self) -> float:
        return sum(self.outcome.robots[r].yield_time for r in self.navigating)


def solo_times(grid: GridMap, robots: Sequence[FleetRobot]) -> dict[str, float]:
    """Each navigating robot driven alone on ``grid``: its travel time [s] (inf: no arrival)."""
    out = {}
    for r in robots:
        if r.goal is None:
            continue
        res = run_fleet(grid, [r], options=OPTIONS, max_time=MAX_TIME).robots[r.robot_id]
        out[r.robot_id] = res.travel_time if res.state == "succeeded" else math.inf
    return out


def run(name: str, grid: GridMap, robots: list[FleetRobot]) -> Row:
    t0 = time.perf_counter()
    outcome = run_fleet(grid, robots, options=OPTIONS, max_time=MAX_TIME)
    row = Row(name, len(robots), outcome, solo_times(grid, robots))
    over = 100 * outcome.over_budget / max(outcome.periods, 1)
    wait = max(outcome.robots[r].longest_wait for r in row.navigating)
    print(f"{name:28}{row.n:>4}{100 * row.arrival:>9.0f}%{outcome.contacts:>9}"
          f"{outcome.min_separation:>10.3f}{row.time_ratio:>11.2f}{row.yield_time:>10.1f}"
          f"{wait:>10.1f}{outcome.deadlocks:>10}{over:>11.2f}%{time.perf_counter() - t0:>8.0f}",
          flush=True)
    return row


def main(argv: Sequence[str] = ()) -> int:
    """Print the table and the targets; 1 when a target is missed."""
    cli = argparse.ArgumentParser(prog="python -m bench fleet-traffic")
    cli.add_argument("--quick", action="store_true",
                     help="the named scenarios and N <= 8 only (default: everything)")
    args = cli.parse_args(list(argv))
    print(f"fleet traffic in simulated time; robot radius {RADIUS} m, 0.5 m/s; load average "
          f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs", flush=True)
    print(f"{'scenario':28}{'N':>4}{'arrived':>10}{'contacts':>9}{'min gap m':>10}"
          f"{'time/solo':>11}{'yield s':>10}{'wait s':>10}{'deadlocks':>10}{'over budget':>12}"
          f"{'wall s':>8}")
    rows = [run("scene 2, swap corners", *swap_corners()),
            run("open 20 m, circle crossing", *circle_crossing(8)),
            run("corridor 2 m, head-on", *corridor_head_on()),
            run("open, one robot standing", *standing_in_the_way())]
    sizes = (2, 4, 8) if args.quick else (2, 4, 8, 16)
    for kind, make in (("open", open_map), ("rooms", room_map)):
        grid = make()
        rows += [run(f"{kind} 20 m, random goals", grid, random_goals(grid, n, seed=7 + n))
                 for n in sizes]
    targets = Targets()
    targets.check("arrival, every scenario", 100 * min(r.arrival for r in rows), ">=", 100, "%")
    targets.check("robot-robot contacts, every scenario",
                  sum(r.outcome.contacts for r in rows), "<=", 0)
    eight = [r.time_ratio for r in rows if r.n == 8 and "random" in r.name]
    targets.check("mean travel time / solo, N = 8 random goals (worst map)", max(eight), "<=",
                  1.3, "x")
    targets.check("mean travel time / solo, N = 8 circle crossing", rows[1].time_ratio, "<=",
                  1.3, "x")
    targets.print()
    return targets.exit_code()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
