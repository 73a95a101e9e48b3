"""The fleet view + traffic rule of one control tick, in process: ``python -m bench.fleet tick``.

``COUNTS`` robots of the spread scenario (:mod:`bench.simfleet`: the warehouse map, each robot
its own start and goal, its route planned by the navigator; beyond 100 robots the same
missions the other way too, :func:`missions`) on one map. One tick is what the
control loop does for the map (:meth:`service.control.fleet.FleetTraffic.refresh` and the
views): the agents as arrays with their k-d tree (:class:`~service.control.fleet.MapFleet`),
each robot's neighbours within its controller's reach over the horizon, and one update of the
traffic rule over all of them (in the service the rule runs at most every ``SHARE`` times its
cost, so this is the worst case: the rule at every tick). ``TICKS`` configurations: every
robot a further ``ADVANCE`` metres along its route. Median of the ticks, with the rule's
clearance lookups as one numba loop per call (what the service uses,
:class:`~service.core.dwa.costmap.PointClearance`) and, the peer in the same run, as the numpy
:meth:`~service.core.grid.GridMap.clearance_at`.
Targets: <= 5 ms per tick at 200 robots, and (the coordination cost of the fleet-traffic issue)
at 50. The tick's CPU time is printed beside its wall time: on this shared machine the wall time
includes the waits for a core. So is the rule's CPU time outside its numba kernels (``KERNELS``,
which release the GIL): the Python and numpy around them, for which the rule's update beside the
control loop holds the GIL.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import cast

import numpy as np

from bench.simfleet import spread_missions, warehouse
from bench.stepcost import timed
from bench.targets import Targets
from service.control.fleet import MapFleet
from service.core import GridMap, RobotState
from service.core import traffic_kernels as kernels
from service.core.dwa import DWAOptions, costmap
from service.core.dwa.costmap import PointClearance
from service.core.nav.navigator import FusionNavigator
from service.core.traffic import Agent, TrafficOptions, TrafficScheduler, route_of

COUNTS = (50, 100, 200)
TICKS = 10
ADVANCE = 0.3  # [m] along its route per configuration
TARGET_MS = 5.0
TARGETS = {50: "fleet view + traffic rule per tick, 50 robots on one map (issue 20's "
               "coordination)",
           200: "fleet view + traffic rule per tick, 200 robots on one map"}
PERIOD = 0.1  # [s]
LATTICE = 100  # missions of bench.simfleet that fit its lattice with distinct starts, goals
KERNELS = ((kernels, ("resample", "unknown", "narrow_flags", "through", "boxes", "overlapping",
                      "conflicts", "holds", "obstructions")), (costmap, ("grid_clearance",)))
"""The nogil kernels the rule's update calls (none of them called from another kernel: the
bench wraps them in Python to time them)."""


def missions(count: int) -> list[tuple[tuple[float, float, float], tuple[float, float]]]:
    """``count`` missions: those of :func:`~bench.simfleet.spread_missions` (at most
    ``LATTICE`` of them fit the warehouse's lattice with distinct starts and goals), beyond
    that the same missions the other way (from a goal, on a lattice point of its own, to the
    start: head-on against the first ones)."""
    first = spread_missions(min(count, LATTICE))
    back = [((goal[0], goal[1], 0.0), (start[0], start[1])) for start, goal in first]
    return (first + back)[:count]


def routes(grid: GridMap, count: int) -> list[tuple[np.ndarray, float]]:
    """The planned route (waypoints, from the start) and the nominal speed of ``count`` robots."""
    out = []
    for start, goal in missions(count):
        nav = FusionNavigator(grid, goal, dwa_options=DWAOptions(robot_radius=0.2))
        nav.step(RobotState(*start, 0.0, 0.0, 0.0), [], 0.0, None)
        path, speed, _ = route_of(nav)
        out.append((np.vstack([start[:2], path]) if path is not None else
                    np.array([start[:2]]), speed))
    return out


def agents_at(planned: list[tuple[np.ndarray, float]], s: float) -> list[Agent]:
    """Every robot ``s`` [m] along its route (its goal when shorter), moving at 0.4 m/s."""
    agents = []
    for i, (line, speed) in enumerate(planned):
        seg = np.diff(line, axis=0)
        length = np.hypot(*seg.T) if len(seg) else np.zeros(0)
        ends = np.cumsum(length)
        k = int(np.searchsorted(ends, s)) if len(ends) else 0
        if k >= len(seg):
            x, y, ahead, theta = line[-1, 0], line[-1, 1], None, 0.0
        else:
            into = s - (ends[k] - length[k])
            x, y = line[k] + seg[k] / max(length[k], 1e-9) * into
            ahead, theta = line[k + 1:], float(np.arctan2(seg[k, 1], seg[k, 0]))
        rest = 0.0 if ahead is None else float(np.hypot(*np.diff(
            np.vstack([[x, y], ahead]), axis=0).T).sum())
        agents.append(Agent(f"r{i}", float(x), float(y), theta, 0.4, 0.2, ahead, speed, rest))
    return agents


def tick_ms(configs: list[list[Agent]], clearance: Callable[[np.ndarray], np.ndarray],
            reach: float, horizon: float) -> tuple[float, float, float, float]:
    """Median [ms] over ``configs`` of the view (arrays, tree, every robot's neighbours) and of
    one traffic update with ``clearance``, wall time; the median CPU time of the whole
    tick (this thread's: on a loaded machine, less of the other processes' share in it); and
    the median CPU time of the update outside ``KERNELS`` (the time it holds the GIL)."""
    scheduler = TrafficScheduler(clearance, TrafficOptions())
    views, rules, cpus, held = [], [], [], []
    spent = {"kernels": 0.0}
    undo = [timed(spent, cast(type, module), name, "kernels")
            for module, names in KERNELS for name in names]
    try:
        for k, agents in enumerate(configs):
            c0, t0 = time.thread_time(), time.perf_counter()
            fleet = MapFleet.of({a.robot_id: a for a in agents})
            for a in agents:
                fleet.others(a.robot_id, (a.x, a.y), reach, horizon)
            t1, c1, k1 = time.perf_counter(), time.thread_time(), spent["kernels"]
            scheduler.update(agents, k * PERIOD)
            t2, c2 = time.perf_counter(), time.thread_time()
            views.append(t1 - t0)
            rules.append(t2 - t1)
            cpus.append(c2 - c0)
            held.append(c2 - c1 - (spent["kernels"] - k1))
    finally:
        for restore in undo:
            restore()
    return (1e3 * float(np.median(views)), 1e3 * float(np.median(rules)),
            1e3 * float(np.median(cpus)), 1e3 * float(np.median(held)))


def main() -> int:
    grid = warehouse()
    o = DWAOptions(robot_radius=0.2)
    reach = o.max_speed * o.predict_time + o.robot_radius + o.safety_margin + o.clearance_cap
    print(f"fleet view + traffic rule per tick, spread scenario on one map, median of {TICKS} "
          f"configurations; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"{'robots':>7}{'view [ms]':>11}{'rule [ms]':>11}{'tick [ms]':>11}"
          f"{'tick CPU [ms]':>15}{'rule GIL CPU [ms]':>19}{'rule, numpy clearance [ms]':>28}"
          f"{'tick, numpy [ms]':>18}", flush=True)
    targets = Targets()
    fast = PointClearance(grid)
    for n in COUNTS:
        planned = routes(grid, n)
        configs = [agents_at(planned, k * ADVANCE) for k in range(TICKS)]
        tick_ms(configs[:1], fast, reach, o.predict_time)  # compile and warm the caches
        view, rule, cpu, held = tick_ms(configs, fast, reach, o.predict_time)
        _, peer, _, _ = tick_ms(configs, grid.clearance_at, reach, o.predict_time)
        print(f"{n:>7}{view:>11.2f}{rule:>11.2f}{view + rule:>11.2f}{cpu:>15.2f}{held:>19.2f}"
              f"{peer:>28.2f}{view + peer:>18.2f}", flush=True)
        if n in TARGETS:
            targets.check(TARGETS[n], view + rule, "<=", TARGET_MS, "ms")
    targets.print()
    return targets.exit_code()


if __name__ == "__main__":
    raise SystemExit(main())
