"""Fleet traffic benchmark: several robots on one map, in simulated time, seeing and yielding to
each other (``service.offline_fleet``): ``python -m bench fleet-traffic [--quick] [--method
yield|timed|both] [--only TEXT] [--trace] [--lanes [DETOUR]]`` (``--only``: the scenarios whose
name contains TEXT; ``--trace``: after each row, every deadlock broken and what its robots
waited for; ``--lanes``: the timed method with one-way lanes, :mod:`service.core.lanes`).

Scenarios: 4 robots swapping the diagonal corners of the paper's scene 2; N = 8 / 16 / 32
robots crossing an open 20 m x 20 m map to the opposite side of a circle; two robots head-on in
a 2 m wide, 10 m long corridor; one robot standing still in the middle of another's path; a
one-lane aisle (1 m wide, 6 m long) with 3 robots from each end; a four-way intersection of 2 m
corridors with 3 robots in each of 4 streams; a warehouse (shelf rows with 1.2 m aisles, a
3.6 m cross aisle at each end) with 16 and 32 robots on random pick tasks (from the cross
aisles to a pick face in an aisle, then to a drop spot in a cross aisle); random goals for
N = 2, 4, 8, 16 robots on an open and on a room map (seeded). Each robot is also driven alone
on the same map (its solo time). ``--method``: the coordination, the pairwise yield rule
(``yield``, the service's default, :mod:`service.core.traffic`) or timed reservations along
routes (``timed``, :mod:`service.core.timed_traffic`), or both as peers in one run.

Reported per scenario: arrival rate, robot-robot contacts and the smallest gap between two
footprints, the makespan and the mean travel time against the solo one, the time spent
yielding, the longest any robot stood still on its way (``wait``), the deadlocks broken and the
coordination's wall time per control period (mean and max). A MAPF peer row (``pymapf``)
solves the warehouse instance with 16 robots on a 1.2 m grid
(one cell per aisle width, unit moves at 0.5 m/s: 2.4 s per step) and compares its sum of
costs with the fleet's sum of travel times to the pick faces (continuous robots that accelerate
and turn against a discrete solver: a reference, not a like-for-like race). The peer is
``pymapf``'s prioritized planning with space-time A*: its LaCAM and PIBT return no solution for
this instance within their 10 s limit (one-cell aisles). A last row times
the coordination alone for 50 robots on one map (a 50-robot circle a third of the way in),
with the robots standing and with each moving robot advanced by its speed x the period between
updates (the target's figure).

Targets (issue 20): 100 % arrival, 0 contacts, 0 deadlocks and no wait above 15 s in every
scenario; mean travel time / solo <= 1.20x for the 8-robot circle, <= 1.30x for 16, <= 1.45x
for 32, <= 1.15x for 16 random goals (worst map), <= 1.30x for the 32-robot warehouse, <= 1.05x
for the corner swap and the head-on corridor; coordination <= 5 ms per period for 50 robots moving.
Each is checked for every method run. In simulated time no period can be missed; ``bench
fleet`` and ``bench zenoh`` measure the periods missed by the real service.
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
from service.core.timed_traffic import TimedTrafficOptions, TimedTrafficScheduler
from service.core.traffic import Agent, TrafficScheduler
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


def one_lane_aisle(per_side: int = 3) -> tuple[GridMap, list[FleetRobot]]:
    """16 m x 8 m: two halls joined by a 1 m wide, 6 m long aisle along y = 4 (x in [5, 11]);
    ``per_side`` robots (at most 3) in each hall bound for the other one."""
    data = walled(16.0, 8.0)
    data[:35, 50:110] = 100
    data[45:, 50:110] = 100
    west = [(1.5, 4.0), (1.5, 2.5), (1.5, 5.5)][:per_side]
    east = [(14.5, 4.0), (14.5, 2.5), (14.5, 5.5)][:per_side]
    pairs = [(w, (e[0] - 1.0, e[1])) for w, e in zip(west, east, strict=True)] + \
        [(e, (w[0] + 1.0, w[1])) for w, e in zip(west, east, strict=True)]
    return GridMap(data, 0.1), robots_between(pairs)


def intersection(per_stream: int = 3) -> tuple[GridMap, list[FleetRobot]]:
    """20 m x 20 m: two 2 m corridors crossing at the centre; four streams of ``per_stream``
    robots, each crossing straight to the far end of its corridor."""
    data = np.full((200, 200), 100, dtype=np.int8)
    data[90:110, 1:199] = 0
    data[1:199, 90:110] = 0
    pairs = []
    for k in range(per_stream):
        d = 1.0 + 1.2 * k  # along the arm, from its end
        lane = 9.5 if k % 2 == 0 else 10.5
        pairs += [((d, lane), (19.0 - k * 1.2, lane)), ((20.0 - d, 20.0 - lane),
                                                        (1.0 + k * 1.2, 20.0 - lane)),
                  ((20.0 - lane, d), (20.0 - lane, 19.0 - k * 1.2)),
                  ((lane, 20.0 - d), (lane, 1.0 + k * 1.2))]
    return GridMap(data, 0.1), robots_between(pairs)


CELL = 1.2  # [m] the warehouse's module: an aisle's width, a shelf's depth
ROWS, COLS = 13, 20  # even rows are aisles, odd rows shelves in columns 3..16


def warehouse_cells() -> np.ndarray:
    """The warehouse as cells of ``CELL``: 1 = shelf."""
    cells = np.zeros((ROWS, COLS), dtype=np.int8)
    cells[1::2, 3:17] = 1
    return cells


def warehouse_map() -> GridMap:
    """Shelf rows (1.2 m deep) with 1.2 m aisles between them, a 3.6 m cross aisle at each end,
    a wall around: 24.2 m x 15.8 m."""
    k = round(CELL / 0.1)
    data = np.kron(warehouse_cells(), np.ones((k, k), dtype=np.int8)) * 100
    data = np.pad(data, 1, constant_values=100)
    return GridMap(data.astype(np.int8), 0.1)


def cell_centre(row: int, col: int) -> tuple[float, float]:
    return 0.1 + CELL * (col + 0.5), 0.1 + CELL * (row + 0.5)


def warehouse_picks(n: int, seed: int, drop: bool = True
                    ) -> tuple[GridMap, list[FleetRobot], list[tuple[tuple[int, int], ...]]]:
    """``n`` robots on random pick tasks: from a cross-aisle cell to a pick face (an aisle cell
    between shelves, one robot per cell), then (``drop``) to a free cross-aisle cell; also each
    one's (start, pick) cells for the MAPF peer."""
    rng = np.random.default_rng(seed)
    cross = [(r, c) for r in range(0, ROWS) for c in (0, 1, 2, 17, 18, 19)]
    faces = [(r, c) for r in range(0, ROWS, 2) for c in range(3, 17)]
    spots = [cross[i] for i in rng.permutation(len(cross))[:2 * n]]
    picks = [faces[i] for i in rng.permutation(len(faces))[:n]]
    robots, cells = [], []
    for i in range(n):
        s, p, d = spots[i], picks[i], spots[n + i]
        start, pick = cell_centre(*s), cell_centre(*p)
        via = (pick,) if drop else ()
        goal = cell_centre(*d) if drop else pick
        robots.append(FleetRobot(f"r{i}", (*start, heading(start, pick)), goal, via))
        cells.append((s, p))
    return warehouse_map(), robots, cells


@dataclass
class Row:
    name: str
    method: str
    n: int
    outcome: FleetOutcome
    solo: dict[str, float]

    @property
    def wait(self) -> float:
        """The longest any navigating robot stood still on its way [s]."""
        return max(self.outcome.robots[r].longest_wait for r in self.navigating)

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


HEADER = (f"{'scenario':34}{'method':>7}{'N':>4}{'arrived':>9}{'contacts':>9}{'min gap m':>10}"
          f"{'makespan s':>11}{'time/solo':>10}{'yield s':>9}{'wait s':>8}{'deadlocks':>10}"
          f"{'coord ms':>14}{'wall s':>8}")


def run(name: str, grid: GridMap, robots: list[FleetRobot], methods: Sequence[str],
        only: str = "", trace: bool = False, timed: TimedTrafficOptions | None = None
        ) -> list[Row]:
    """``robots`` on ``grid`` with each of ``methods``, against one solo run each; none when
    ``name`` does not contain ``only``; ``trace``: every deadlock broken, as :func:`traced`
    prints it, after the row; ``timed``: the options of the timed method."""
    if only not in name:
        return []
    solo = solo_times(grid, robots)
    rows = []
    for method in methods:
        t0 = time.perf_counter()
        outcome = run_fleet(grid, robots, options=OPTIONS, max_time=MAX_TIME,
                            timed=(timed or TimedTrafficOptions()) if method == "timed" else None,
                            keep_timings=trace)
        row = Row(name, method, len(robots), outcome, solo)
        coord = np.array(outcome.coordination) * 1e3
        print(f"{name:34}{method:>7}{row.n:>4}{100 * row.arrival:>8.0f}%{outcome.contacts:>9}"
              f"{outcome.min_separation:>10.3f}{outcome.time:>11.1f}{row.time_ratio:>10.2f}"
              f"{row.yield_time:>9.1f}{row.wait:>8.1f}{outcome.deadlocks:>10}"
              f"{np.mean(coord):>7.1f}/{np.max(coord):<6.0f}{time.perf_counter() - t0:>8.0f}",
              flush=True)
        rows.append(row)
        if trace:
            print("\n".join(traced(outcome)), flush=True)
    return rows


def traced(outcome: FleetOutcome) -> list[str]:
    """Every deadlock of ``outcome`` broken (``--trace``): when, the robot that re-planned and
    the robots around it, each with where it stood and, in the timed plan of that period,
    what it waited for (``waits for X at sample k``, ``no safe timing, X in the way``,
    ``drives``; ``-``: no route, it stands)."""
    plans = dict(outcome.timings)
    lines = []
    for t, rid, around in outcome.breaks:
        timings = plans.get(t, {})
        lines.append(f"  deadlock at {t:.1f} s: {rid} re-plans around {', '.join(around)}")
        for member in (rid, *around):
            track = outcome.trajectories[member]
            x, y = track[np.searchsorted(track[:, 0], t - 1e-9), 1:]
            timing = timings.get(member)
            what = ("-" if timing is None
                    else f"no safe timing, {timing.blocker} in the way" if not timing.feasible
                    else "drives" if timing.wait is None
                    else f"waits for {timing.blocker} at sample {timing.wait}")
            lines.append(f"    {member:>5} at ({x:5.2f}, {y:5.2f}): {what}")
    return lines


def mapf_peer(methods: Sequence[str]) -> tuple[float, dict[str, float]]:
    """The warehouse instance with 16 robots, start to pick face only, solved by ``pymapf``'s
    prioritized planning (its LaCAM and PIBT return no solution for it within their 10 s
    limit: one-cell aisles) on the cell grid (sum of costs [s] at ``CELL`` / 0.5 m/s per
    step) and driven by the fleet with each method (sum of travel times [s]); NaN when
    ``pymapf`` is missing or a robot did not arrive."""
    try:
        import pymapf
    except ImportError:
        print("MAPF peer: pymapf is not installed (pip install -e '.[bench]')")
        return math.nan, {m: math.nan for m in methods}
    grid, robots, cells = warehouse_picks(16, seed=3, drop=False)
    problem = pymapf.MAPFProblem(pymapf.GridMap(warehouse_cells().tolist()), [
        pymapf.Agent(r.robot_id, s, p) for r, (s, p) in zip(robots, cells, strict=True)])
    t0 = time.perf_counter()
    solution = pymapf.solve(problem, "prioritized")
    solve_ms = (time.perf_counter() - t0) * 1e3
    step = CELL / 0.5
    peer = float(solution.sum_of_costs) * step
    ours = {}
    for row in run("warehouse, to the pick faces (peer)", grid, robots, methods):
        ok = row.arrival == 1.0
        ours[row.method] = sum(row.outcome.robots[r].travel_time for r in row.navigating) \
            if ok else math.nan
    print(f"{'MAPF peer: pymapf, 1.2 m grid':34}{'PP':>7}{16:>4}{'100':>8}%"
          f"{'-':>9}{'-':>10}{solution.makespan * step:>11.1f}{'':>10}{'':>9}{'':>8}{'-':>10}"
          f"{solve_ms:>7.0f} solve", flush=True)
    for method, total in ours.items():
        print(f"  sum of costs: fleet ({method}) {total:.1f} s, pymapf PP {peer:.1f} s "
              f"({peer / step:.0f} steps of {step:.1f} s): ratio {total / peer:.2f}x")
    return peer, ours


def coordination_scene(n: int = 50) -> tuple[GridMap, list[Agent]]:
    """``n`` robots of a circle crossing a third of the way in (every robot navigating, all
    near each other), as the coordination sees them."""
    grid, robots = circle_crossing(n)
    agents = []
    for r in robots:
        assert r.goal is not None
        (sx, sy, theta), (gx, gy) = r.start, r.goal
        x, y = sx + (gx - sx) / 3.0, sy + (gy - sy) / 3.0
        agents.append(Agent(r.robot_id, x, y, theta, 0.5, RADIUS, np.array([[gx, gy]]), 0.5,
                            math.hypot(gx - x, gy - y)))
    return grid, agents


PERIOD = 0.1
"""[s] the control period of :func:`coordination_cost`'s updates."""


def advanced(agents: Sequence[Agent], dt: float) -> list[Agent]:
    """``agents`` one control period ``dt`` [s] on: each moving robot (navigating, ``v > 0``)
    ``v dt`` further towards its next waypoint (at most to it), its distance remaining less."""
    out = []
    for a in agents:
        if a.navigating and a.v > 0.0:
            assert a.path is not None
            (gx, gy), step = a.path[0], a.v * dt
            d = math.hypot(gx - a.x, gy - a.y)
            f = min(step / d, 1.0) if d > 0.0 else 0.0
            a = Agent(a.robot_id, a.x + (gx - a.x) * f, a.y + (gy - a.y) * f, a.theta, a.v,
                      a.radius, a.path, a.speed, max(a.distance_remaining - step, 0.0))
        out.append(a)
    return out


def coordination_cost(n: int = 50, repeat: int = 10) -> dict[str, dict[str, float]]:
    """Median wall time [ms] of one coordination update for the ``n`` robots of
    :func:`coordination_scene`, per method, ``static`` (the same agents at every update: the
    plan's reuse of unchanged routes applies) and ``moving`` (each moving robot advanced by
    its speed x ``PERIOD`` between updates, as in a control tick: the target's figure)."""
    grid, start = coordination_scene(n)
    out: dict[str, dict[str, float]] = {}
    for method, make in (("yield", TrafficScheduler), ("timed", TimedTrafficScheduler)):
        out[method] = {}
        for scene in ("static", "moving"):
            scheduler, agents, times = make(grid.clearance_at), start, []
            for k in range(repeat):
                t0 = time.perf_counter()
                scheduler.update(agents, PERIOD * k)
                times.append(time.perf_counter() - t0)
                if scene == "moving":
                    agents = advanced(agents, PERIOD)
            out[method][scene] = float(np.median(times)) * 1e3
    print(f"coordination for {n} robots on one map (median of {repeat} updates, static / "
          f"moving {PERIOD * 1e3:.0f} ms apart): " +
          ", ".join(f"{m} {ms['static']:.1f} / {ms['moving']:.1f} ms" for m, ms in out.items()),
          flush=True)
    return out


def main(argv: Sequence[str] = ()) -> int:
    """Print the table and the targets; 1 when a target is missed."""
    cli = argparse.ArgumentParser(prog="python -m bench fleet-traffic")
    cli.add_argument("--quick", action="store_true",
                     help="the named scenarios with N <= 8 only (default: everything)")
    cli.add_argument("--method", choices=("yield", "timed", "both"), default="both",
                     help="the coordination to run (default: both, as peers)")
    cli.add_argument("--only", default="",
                     help="run the scenarios whose name contains this only")
    cli.add_argument("--trace", action="store_true",
                     help="print every deadlock broken: who waits for whom (the timed plan)")
    cli.add_argument("--lanes", type=float, nargs="?", const=math.inf, default=None,
                     metavar="DETOUR", help="timed: one-way lanes (service.core.lanes), kept "
                     "where they lengthen a path by at most DETOUR m (default: always)")
    args = cli.parse_args(list(argv))
    timed = TimedTrafficOptions() if args.lanes is None else \
        TimedTrafficOptions(lanes=True, lane_detour=args.lanes)
    only = args.only
    methods = ("yield", "timed") if args.method == "both" else (args.method,)
    print(f"fleet traffic in simulated time; robot radius {RADIUS} m, 0.5 m/s; load average "
          f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs", flush=True)
    print(HEADER)
    how = (methods, only, args.trace, timed)
    rows = [*run("scene 2, swap corners", *swap_corners(), *how),
            *run("corridor 2 m, head-on", *corridor_head_on(), *how),
            *run("open, one robot standing", *standing_in_the_way(), *how),
            *run("one-lane aisle 1 m, both ends", *one_lane_aisle(), *how),
            *run("four-way intersection, 4 streams", *intersection(), *how)]
    for n in (8,) if args.quick else (8, 16, 32):
        rows += run(f"open 20 m, circle crossing {n}", *circle_crossing(n), *how)
    for n in () if args.quick else (16, 32):
        grid, robots, _ = warehouse_picks(n, seed=n)
        rows += run(f"warehouse, pick tasks {n}", grid, robots, *how)
    sizes = (2, 4, 8) if args.quick else (2, 4, 8, 16)
    for kind, make in (("open", open_map), ("rooms", room_map)):
        grid = make()
        for n in sizes:
            rows += run(f"{kind} 20 m, random goals {n}", grid, random_goals(grid, n, seed=7 + n),
                        *how)
    if not args.quick and only in "warehouse, to the pick faces (peer)":
        mapf_peer(methods)
    cost = coordination_cost()
    targets = Targets()
    for method in methods:
        mine = [r for r in rows if r.method == method]
        targets.check(f"{method}: arrival, every scenario",
                      100 * min(r.arrival for r in mine) if mine else None, ">=", 100, "%")
        targets.check(f"{method}: robot-robot contacts, every scenario",
                      sum(r.outcome.contacts for r in mine), "<=", 0)
        targets.check(f"{method}: deadlocks, every scenario",
                      sum(r.outcome.deadlocks for r in mine), "<=", 0)
        targets.check(f"{method}: longest wait, every scenario",
                      max((r.wait for r in mine), default=None), "<=", 15, "s")
        for label, limit in (("circle crossing 8", 1.20), ("circle crossing 16", 1.30),
                             ("circle crossing 32", 1.45), ("warehouse, pick tasks 32", 1.30),
                             ("swap corners", 1.05), ("corridor 2 m, head-on", 1.05)):
            found = [r.time_ratio for r in mine if r.name.endswith(label)]
            targets.check(f"{method}: mean travel time / solo, {label}",
                          found[0] if found else None, "<=", limit, "x")
        sixteen = [r.time_ratio for r in mine if r.name.endswith("random goals 16")]
        targets.check(f"{method}: mean travel time / solo, 16 random goals (worst map)",
                      max(sixteen) if sixteen else None, "<=", 1.15, "x")
        targets.check(f"{method}: coordination per period, 50 robots moving",
                      cost[method]["moving"], "<=", 5, "ms")
    targets.print()
    return targets.exit_code()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
