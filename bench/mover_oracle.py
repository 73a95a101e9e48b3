"""How fast physics lets a robot through the mover scenes: ``python -m bench.mover_oracle``.

The oracle (:func:`oracle_time`) is the earliest time a robot with the bench robot's limits can
stand (speed at most ``stop_speed``) within the goal tolerance when it KNOWS the movers' true
future (the simulator's own :class:`~service.sim.Mover` trajectories of the same seed) and may
wait anywhere. It is a LOWER bound on any navigator's time, because its robot is a relaxation of
the simulated one:

* holonomic: the heading is free (no turning time, no 72 deg/s yaw limit, reverse as fast as
  forward); only the speed ``|v| <= max_speed`` and how fast it changes (grows at most at
  ``max_accel``, shrinks at most at ``max_decel``) are those of the robot. Every trajectory of the
  simulated unicycle is one of this robot's, so its earliest arrival is never later. (A unicycle
  oracle would be tighter but is a search over heading and turn rate too; what it adds, turning
  before a side step, shows here as our loss.)
* contact only: a position is blocked only where the footprint surely overlaps a mover's disc or
  a wall (no safety margin by default), checked at the search's time steps only. The bench also
  runs it with the navigator's own berths (:func:`rules_options`: ``safety_margin`` to the
  walls, ``mover_margin + safety_margin`` to the movers): no longer a bound on physics, but
  what the navigator's rules leave possible.

Search: reachable sets per (cell, speed level), time step by time step (a space-time search
with waiting, breadth first over time): from each reachable cell at a speed level the robot
reaches every cell within the farthest distance it can drive in one step from that level to the
next (the speed profile ``min(max_speed, s + a t, s' + b (step - t))``), minus the cells blocked
at the new time. Discretisation, each on the permissive side: speed levels are rounded up (a
level stands for every speed up to it), one step's reach is the smallest disc of cell offsets
whose convex hull contains the true disc (so repeated steps in open space cover the true
reachable disc: ``tests/test_mover_oracle.py``), blocked cells are those whose whole square
overlaps (the footprint shrunk by half a cell diagonal), the goal region is grown by half a cell
diagonal, and the time returned is the last step at which the goal was not yet reached (up to
one step early). Defaults (1.25 cm cells, 0.2 s steps): a step's farthest offset overshoots the
true reach by 6 % at full speed (in a few directions; exact along the axes), 4-14 % at the
other speeds but the slowest, where a step is a cell or two; so the bound is loose by a few per
cent where the robot detours. Without movers it gives 20.0 s for the scenes' 10 m (exactly 20.16
s for this robot: 1 s up to speed, 0.4 s braking to ``stop_speed`` at the tolerance).

The bench runs every tracked mover run of ``bench navigation --movers`` (``--seeds N``, default
9) and, for each run slower than 1.3x its scene without movers, prints the solo time (our
navigator without movers), the oracle's time with movers and ours, and the ratios ours/solo (the
issue's figure), oracle/solo (what physics allows) and ours/oracle (our loss); then per scene the
largest oracle/solo over its seeds, and the targets: ours <= 1.3x solo, and ours <= 1.3x solo
wherever the oracle allows it (oracle/solo <= 1.3).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull

from bench import navigation_movers as scenes
from bench.targets import Targets
from service.core import GridMap
from service.offline import sim_options_for
from service.sim import Mover

WORKERS = 2  # processes (the machines have two cores)
LIMIT = 1.3  # the time target: x the scene without movers
REACH_TOLERANCE = 1e-6
"""[cells] how far a step's hull may fall short of its true disc (float rounding of
``step / cell`` and of the reach's integral; 1e-6 of a 2.5 cm cell is 25 nm)."""


@dataclass(frozen=True)
class OracleRobot:
    """The limits the oracle's robot shares with the simulated one: footprint ``radius`` [m],
    ``max_speed`` [m/s], ``max_accel`` / ``max_decel`` [m/s^2] (how fast the speed may grow /
    shrink), ``goal_tolerance`` [m] and ``stop_speed`` [m/s]: arrived at this speed or less (the
    navigator succeeds once its command is zero: its speed is then at most one control period's
    braking)."""

    radius: float
    max_speed: float
    max_accel: float
    max_decel: float
    goal_tolerance: float
    stop_speed: float


@dataclass(frozen=True)
class OracleOptions:
    """The search's resolution: ``cell`` [m] (must divide the map's cell), ``step`` [s]; the
    ``wall_margin`` and ``mover_margin`` [m] added to the footprint near walls and movers (0:
    contact only, the lower bound); ``max_time`` [s]: ``inf`` when the goal is not reached by
    then."""

    cell: float = 0.0125
    step: float = 0.2
    wall_margin: float = 0.0
    mover_margin: float = 0.0
    max_time: float = 150.0


def rules_options() -> OracleOptions:
    """The oracle with the bench navigator's berths (module docstring)."""
    run = scenes.RUN
    return OracleOptions(wall_margin=run.dwa.safety_margin,
                         mover_margin=run.nav.mover_margin + run.dwa.safety_margin)


def bench_robot() -> OracleRobot:
    """The robot of the mover scenes (:data:`bench.navigation_movers.RUN`)."""
    run = scenes.RUN
    sim = sim_options_for(run.dwa, run.nav)
    return OracleRobot(sim.radius, sim.max_speed, sim.max_accel, sim.max_decel,
                       run.nav.xy_goal_tolerance, run.dwa.max_decel * run.dwa.dt)


def speed_levels(robot: OracleRobot, step: float) -> np.ndarray:
    """The speed levels [m/s]: 0, one step's acceleration, twice... up to ``max_speed``."""
    rise = robot.max_accel * step
    n = math.ceil(robot.max_speed / rise - 1e-9)
    return np.minimum(rise * np.arange(n + 1), robot.max_speed)


def step_reach(s0: float, s1: float, robot: OracleRobot, step: float) -> float:
    """The farthest [m] the robot drives in ``step`` [s] from speed ``s0`` to ``s1`` [m/s]: the
    integral of ``min(max_speed, s0 + a t, s1 + b (step - t))`` (trapezoids of 4000 samples:
    below the exact integral by less than 1e-9 m, see :data:`REACH_TOLERANCE`)."""
    t = np.linspace(0.0, step, 4001)
    v = np.minimum(np.minimum(robot.max_speed, s0 + robot.max_accel * t),
                   s1 + robot.max_decel * (step - t))
    h = t[1] - t[0]
    return float(np.sum(0.5 * (v[1:] + v[:-1])) * h)


@cache
def reach_radius(cells: float) -> float:
    """The smallest radius [cells] of a disc of integer offsets whose convex hull contains the
    disc of radius ``cells`` (0 for 0): repeated steps then cover the true reachable disc."""
    if cells <= 1e-12:
        return 0.0
    span = math.ceil(cells) + 2
    grid = np.arange(-span, span + 1)
    norms = np.hypot(*np.meshgrid(grid, grid)).ravel()
    points = np.column_stack([np.repeat(grid, len(grid)), np.tile(grid, len(grid))])
    for radius in np.unique(norms[norms >= cells - 1e-12]):
        inside = points[norms <= radius + 1e-12]
        if len(inside) >= 4:
            hull = ConvexHull(inside)
            if float(np.min(-hull.equations[:, 2])) >= cells - REACH_TOLERANCE:
                return float(radius)
    raise AssertionError("unreachable: the square of side 2 span covers the disc")


def _dilate(src: np.ndarray, radius: float, out: np.ndarray) -> None:
    """``out |= src`` shifted by every integer offset of norm <= ``radius`` [cells], row by row:
    each row of the disc is one horizontal run of the horizontally dilated ``src``."""
    r = int(math.floor(radius + 1e-9))
    rows: list[np.ndarray] = [src]
    for w in range(1, r + 1):
        prev = rows[-1]
        row = prev.copy()
        row[:, w:] |= src[:, :-w]
        row[:, :-w] |= src[:, w:]
        rows.append(row)
    height = src.shape[0]
    for dy in range(-r, r + 1):
        w = int(math.floor(math.sqrt(max(radius * radius - dy * dy, 0.0)) + 1e-9))
        if dy >= 0:
            out[dy:] |= rows[w][:height - dy]
        else:
            out[:dy] |= rows[w][-dy:]


def _static_blocked(grid: GridMap, robot: OracleRobot, options: OracleOptions) -> np.ndarray:
    """Fine cells whose whole square overlaps a wall (the map's squares and its boundary)."""
    factor = round(grid.resolution / options.cell)
    if factor < 1 or abs(factor * options.cell - grid.resolution) > 1e-9:
        raise ValueError(f"the oracle's cell {options.cell} m must divide the map's "
                         f"{grid.resolution} m")
    fine = np.pad(np.kron(grid.occupied, np.ones((factor, factor), bool)), 1,
                  constant_values=True)
    distance = ndimage.distance_transform_edt(~fine) * options.cell
    half = options.cell / math.sqrt(2.0)
    return np.asarray((distance + half < robot.radius + options.wall_margin)[1:-1, 1:-1])


def oracle_time(grid: GridMap, start: tuple[float, float], goal: tuple[float, float],
                movers: Sequence[Mover], robot: OracleRobot,
                options: OracleOptions | None = None) -> float:
    """The oracle's arrival time [s] from rest at ``start`` (module docstring); ``inf`` when
    the goal is not reached within ``options.max_time``."""
    o = options or OracleOptions()
    h, half = o.cell, o.cell / math.sqrt(2.0)
    blocked_walls = _static_blocked(grid, robot, o)
    height, width = blocked_walls.shape
    xs = grid.origin[0] + (np.arange(width) + 0.5) * h
    ys = grid.origin[1] + (np.arange(height) + 0.5) * h
    goal_region = ((xs[None, :] - goal[0]) ** 2 + (ys[:, None] - goal[1]) ** 2
                   <= (robot.goal_tolerance + half) ** 2)
    levels = speed_levels(robot, o.step)
    stopped = levels <= robot.stop_speed + 1e-9
    moves = [(i, j, reach_radius(step_reach(levels[i], levels[j], robot, o.step) / h))
             for i in range(len(levels)) for j in range(len(levels))
             if j <= i + 1 and levels[j] >= levels[i] - robot.max_decel * o.step - 1e-9]
    reach = np.zeros((len(levels), height, width), bool)
    reach[0, int((start[1] - grid.origin[1]) // h), int((start[0] - grid.origin[0]) // h)] = True
    for k in range(1, int(o.max_time / o.step) + 1):
        free = ~(blocked_walls | _movers_blocked(movers, k * o.step, xs, ys, robot, o))
        new = np.zeros_like(reach)
        for i, j, radius in moves:
            if reach[i].any():
                _dilate(reach[i], radius, new[j])
        reach = new & free
        if (reach[stopped].any(axis=0) & goal_region).any():
            return (k - 1) * o.step
        if not reach.any():
            return math.inf
    return math.inf


def _movers_blocked(movers: Sequence[Mover], t: float, xs: np.ndarray, ys: np.ndarray,
                    robot: OracleRobot, options: OracleOptions) -> np.ndarray:
    """Fine cells whose whole square overlaps a mover's disc at ``t`` [s]."""
    blocked = np.zeros((len(ys), len(xs)), bool)
    for m in movers:
        (cx, cy), _ = (a[0] for a in m.at(np.array([t])))
        reach = m.radius + robot.radius + options.mover_margin - options.cell / math.sqrt(2.0)
        if reach <= 0:
            continue
        cols = (xs >= cx - reach) & (xs <= cx + reach)
        rows = (ys >= cy - reach) & (ys <= cy + reach)
        if cols.any() and rows.any():
            sub = (xs[cols][None, :] - cx) ** 2 + (ys[rows][:, None] - cy) ** 2 < reach ** 2
            blocked[np.ix_(rows, cols)] |= sub
    return blocked


def scene_time(job: tuple[str, int, bool]) -> float:
    """The oracle's time [s] in one mover scene (scenario, seed, whether with the navigator's
    berths; ``seed`` -1: without movers)."""
    scenario, seed, rules = job
    movers = [] if seed < 0 else scenes.scene_movers(scenario, seed)
    return oracle_time(scenes.scene_grid(scenario), scenes.START[:2], scenes.GOAL, movers,
                       bench_robot(), rules_options() if rules else None)


@dataclass(frozen=True)
class Row:
    """One tracked run against the oracle: times [s] of our navigator alone (``solo``), of the
    oracle with the movers (contact only; ``rules``: with the navigator's berths) and of ours
    with them."""

    scenario: str
    mode: str
    seed: int
    solo: float
    oracle: float
    rules: float
    ours: float
    arrived: bool
    collisions: int

    @property
    def ours_solo(self) -> float:
        return self.ours / self.solo

    @property
    def oracle_solo(self) -> float:
        return self.oracle / self.solo

    @property
    def rules_solo(self) -> float:
        return self.rules / self.solo

    @property
    def ours_oracle(self) -> float:
        return self.ours / self.oracle


def report(rows: list[Row], oracle_alone: dict[str, float], targets: Targets,
           limit: float = LIMIT) -> list[str]:
    """The slow runs' lines (slowest first), each scene's largest oracle/solo, the targets."""
    lines = [f"Mover scenes against the oracle (holonomic, perfect knowledge of the movers, "
             f"contact only: a lower bound); runs above {limit}x solo, slowest first",
             f"{'scenario':10}{'report':12}{'seed':>5}{'solo s':>8}{'oracle s':>9}{'ours s':>8}"
             f"{'ours/solo':>10}{'oracle/solo':>12}{'ours/oracle':>12}{'rules/solo':>11}"]
    for r in sorted((r for r in rows if r.arrived and r.ours_solo > limit),
                    key=lambda r: -r.ours_solo):
        lines.append(f"{r.scenario:10}{r.mode:12}{r.seed:>5}{r.solo:>8.1f}{r.oracle:>9.1f}"
                     f"{r.ours:>8.1f}{r.ours_solo:>10.3f}{r.oracle_solo:>12.3f}"
                     f"{r.ours_oracle:>12.3f}{r.rules_solo:>11.3f}")
    lines.append(f"{'scenario':10}{'oracle alone s':>15}{'solo s':>8}{'oracle/solo max':>16}"
                 f"{'seed':>5}{'ours/oracle max':>16}{'rules/solo max':>15}")
    for scenario in dict.fromkeys(r.scenario for r in rows):
        group = [r for r in rows if r.scenario == scenario]
        worst = max(group, key=lambda r: r.oracle_solo)
        lines.append(f"{scenario:10}{oracle_alone.get(scenario, math.nan):>15.1f}"
                     f"{worst.solo:>8.1f}{worst.oracle_solo:>16.3f}{worst.seed:>5}"
                     f"{max(r.ours_oracle for r in group if r.arrived):>16.3f}"
                     f"{max(r.rules_solo for r in group):>15.3f}")
    arrived = [r for r in rows if r.arrived]
    targets.check("mover scenes: collisions", sum(r.collisions for r in rows), "<=", 0)
    targets.check("mover scenes: ours / solo, max", max(r.ours_solo for r in arrived), "<=",
                  limit, "x")
    allowed = [r for r in arrived if r.oracle_solo <= limit]
    targets.check(f"mover scenes where the oracle allows {limit}x: runs above {limit}x solo",
                  sum(r.ours_solo > limit for r in allowed), "<=", 0)
    return lines


def main(argv: list[str] | None = None) -> int:
    argv = argv or []
    seeds = int(argv[argv.index("--seeds") + 1]) if "--seeds" in argv else 9
    jobs = [job for job in scenes.jobs(seeds) if job[1] != "no tracking"]
    scenes_ = list(dict.fromkeys((s, seed, rules) for s, _, seed in jobs
                                 for rules in (False, True)))
    with ProcessPoolExecutor(max_workers=WORKERS) as pool:
        runs = list(pool.map(scenes.run_job, jobs))
        solo = dict(zip(scenes.SCENARIOS, pool.map(scenes.alone, scenes.SCENARIOS), strict=True))
        oracle = dict(zip(scenes_, pool.map(scene_time, scenes_), strict=True))
        alone = dict(zip(scenes.SCENARIOS, pool.map(
            scene_time, [(s, -1, False) for s in scenes.SCENARIOS]), strict=True))
    rows = [Row(r.scenario, r.mode, r.seed, solo[r.scenario], oracle[r.scenario, r.seed, False],
                oracle[r.scenario, r.seed, True], r.outcome.travel_time, r.outcome.success,
                r.outcome.collisions) for r in runs]
    targets = Targets()
    print("\n".join(report(rows, alone, targets)), flush=True)
    targets.print()
    return targets.exit_code()


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
