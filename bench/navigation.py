"""Navigation benchmark: ``python -m bench navigation``.

Generated scenes in the paper's style (:func:`service.core.scenes.generate_scene`: 25 x 25 cells
with 30 % obstacles, 30 x 30 with 35 %, 35 x 35 with 38 %, start and goal in opposite corners,
seeds of this benchmark's own) with 1, 3 and 6 unknown obstacles of radius 0.35 m placed on the
improved A* path (:func:`~service.core.scenes.place_unknown_obstacles`), driven offline by the
fusion navigator in the paper configuration (:data:`service.offline.PAPER_PLANNER`, ``PAPER_DWA``).

Per configuration (scene class x obstacle count, ``SEEDS`` scenes each): arrival rate among the
reachable scenes (the known-obstacle optimum is finite: :func:`service.offline.known_optimum`,
exact A* + key points + Floyd with the obstacles on the map), travelled length / that optimum
(median, max, over the arrivals), simulated travel time (median), re-plans and recoveries
(mean), the smallest clearance, collisions. Targets: 100 % arrival where reachable, 0 collisions,
ratio median <= 1.10 and max <= 1.5, and max <= 1.2 against the 3 m sensing oracle
(:func:`service.offline.sensing_oracle`: the length an ideal robot travels that re-plans the
shortest way each time its 3 m sensor first sees an obstacle); each is printed met or NOT MET
(:mod:`bench.targets`; the exit status is 1 when one is missed). ``BENCH_NAVIGATION_SEED``
draws other scenes of the same classes.

Then the mover scenarios (:mod:`bench.navigation_movers`: crossings, pacers, random walkers, a
head-on mover in a corridor, with and without velocities in the report) with their own rows and
targets; ``python -m bench.navigation --movers`` runs those alone (``--seeds N``: N runs a
row instead of 3), ``--static`` the generated scenes alone, ``--trace SCENARIO MODE SEED``
prints every step of one mover run (e.g. ``--trace crossing scan 1``; MODE ``scan``,
``velocities`` or ``no-tracking``) and its events.
"""

from __future__ import annotations

import math
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass

from bench import navigation_movers as movers
from bench.targets import Targets
from service.core import PlanningError, plan
from service.core.scenes import SceneSpec, generate_scene, place_unknown_obstacles
from service.offline import (
    PAPER_PLANNER,
    Outcome,
    RunOptions,
    known_optimum,
    run_simulation,
    sensing_oracle,
)
from service.sim import SensorOptions

CLASSES = ((25, 0.30), (30, 0.35), (35, 0.38))
COUNTS = (1, 3, 6)
SEEDS = 7
OBSTACLE_RADIUS = 0.35  # [m]
WORKERS = 2  # processes (the machines have two cores)
BASE_SEED = int(os.environ.get("BENCH_NAVIGATION_SEED", "7100"))
"""This benchmark's own scene seeds (the paper bench uses 1, 2, 3); ``BENCH_NAVIGATION_SEED``
draws another set of scenes of the same classes."""
SENSE_RANGE = SensorOptions().max_range  # [m] the simulated sensor's and the oracle's


@dataclass(frozen=True)
class Result:
    size: int
    fraction: float
    count: int
    seed: int
    optimum: float
    oracle: float  # [m] travelled by the ideal robot with the same 3 m sensor
    outcome: Outcome
    wall: float

    @property
    def reachable(self) -> bool:
        return math.isfinite(self.optimum)

    @property
    def ratio(self) -> float:
        return self.outcome.travelled_length / self.optimum

    @property
    def oracle_ratio(self) -> float:
        return self.outcome.travelled_length / self.oracle


def run_scene(size: int, fraction: float, count: int, seed: int) -> Result | None:
    """One scene and run; ``None`` when no such scene can be generated from ``seed`` or the
    obstacles cannot be placed on it."""
    spec = SceneSpec(number=size, interior=size, fraction=fraction, seed=BASE_SEED + seed)
    try:
        scene = generate_scene(spec, robot_radius=PAPER_PLANNER.robot_radius,
                               safety_margin=PAPER_PLANNER.safety_margin, max_attempts=200)
        path = plan(scene.grid, scene.start[:2], scene.goal, **asdict(PAPER_PLANNER)).smoothed
        obstacles = place_unknown_obstacles(scene.grid, path, count, seed=1000 * seed + count,
                                            radius=OBSTACLE_RADIUS,
                                            robot_radius=PAPER_PLANNER.robot_radius,
                                            safety_margin=PAPER_PLANNER.safety_margin)
    except PlanningError:
        return None
    optimum = known_optimum(scene.grid, scene.start[:2], scene.goal, obstacles)
    oracle = sensing_oracle(scene.grid, scene.start[:2], scene.goal, obstacles)
    t0 = time.perf_counter()
    outcome = run_simulation(scene.grid, scene.start, scene.goal, obstacles,
                             options=RunOptions(max_time=600.0, seed=seed))
    return Result(size, fraction, count, seed, optimum, oracle, outcome, time.perf_counter() - t0)


def _row(name: str, results: list[Result]) -> tuple[str, dict]:
    reachable = [r for r in results if r.reachable]
    arrived = [r for r in reachable if r.outcome.success]
    ratios = [r.ratio for r in arrived]
    figures = {
        "arrival": len(arrived) / len(reachable) if reachable else 1.0,
        "collisions": sum(r.outcome.collisions for r in results),
        "median": statistics.median(ratios) if ratios else math.nan,
        "max": max(ratios) if ratios else math.nan,
        "oracle max": max((r.oracle_ratio for r in arrived), default=math.nan),
    }
    times = [r.outcome.travel_time for r in arrived]
    line = (f"{name:14}{len(results):>4}{len(reachable):>6}{len(arrived):>5}"
            f"{100 * figures['arrival']:>8.0f}%{figures['median']:>8.3f}{figures['max']:>7.3f}"
            f"{figures['oracle max']:>8.3f}"
            f"{statistics.median(times) if times else math.nan:>8.1f}"
            f"{statistics.mean(r.outcome.replans for r in results):>7.2f}"
            f"{statistics.mean(r.outcome.recoveries for r in results):>7.2f}"
            f"{min(r.outcome.min_clearance for r in results):>8.3f}{figures['collisions']:>5}"
            f"{statistics.mean(r.wall for r in results):>7.1f}")
    return line, figures


def _configuration(size: int, fraction: float, count: int) -> list[Result]:
    """``SEEDS`` runs of one configuration (seeds that give no scene are skipped)."""
    results: list[Result] = []
    seed = 0
    while len(results) < SEEDS and seed < 4 * SEEDS:
        result = run_scene(size, fraction, count, seed)
        seed += 1
        if result is not None:
            results.append(result)
            o = result.outcome
            print(f"  {size}/{round(100 * fraction)}% k={count} seed {result.seed}: "
                  f"{'arrived' if o.success else o.reason}, ratio "
                  f"{result.ratio:.3f}, {result.wall:.1f} s", flush=True)
    return results


def main(argv: list[str] | None = None) -> int:
    argv = argv or []
    if "--trace" in argv:  # --trace SCENARIO MODE SEED (MODE: scan, velocities, no-tracking)
        scenario, mode, seed = argv[argv.index("--trace") + 1:argv.index("--trace") + 4]
        print("\n".join(movers.trace(scenario, mode.replace("-", " "), int(seed))), flush=True)
        return 0
    only_movers, only_static = "--movers" in argv, "--static" in argv
    configurations = [(size, fraction, count) for size, fraction in CLASSES for count in COUNTS]
    if only_movers:
        configurations = []
    with ProcessPoolExecutor(max_workers=WORKERS) as pool:
        runs = pool.map(_configuration, *zip(*configurations, strict=True)) \
            if configurations else []
        seeds = int(argv[argv.index("--seeds") + 1]) if "--seeds" in argv else movers.SEEDS
        mover_runs = [] if only_static else list(pool.map(movers.run_job, movers.jobs(seeds)))
        alone = {} if only_static else dict(zip(
            movers.SCENARIOS, pool.map(movers.alone, movers.SCENARIOS), strict=True))
        results = [r for group in runs for r in group]
    targets = Targets()
    mover_lines = [] if only_static else movers.report(mover_runs, alone, targets)
    if only_movers:
        print("\n".join(mover_lines), flush=True)
        targets.print()
        return targets.exit_code()
    lines = ["Fusion navigator on generated paper-style scenes (unknown obstacles of radius "
             f"{OBSTACLE_RADIUS} m on the global path; ratio = travelled / known-obstacle "
             "optimum)",
             f"{'configuration':14}{'n':>4}{'reach':>6}{'arr':>5}{'arrival':>9}{'median':>8}"
             f"{'max':>7}{'/oracle':>8}{'time s':>8}{'replan':>7}{'recov':>7}{'clear m':>8}"
             f"{'coll':>5}{'wall s':>7}"]
    for size, fraction in CLASSES:
        for count in COUNTS:
            group = [r for r in results if (r.size, r.count) == (size, count)]
            lines.append(_row(f"{size}/{round(100 * fraction)}% k={count}", group)[0])
    line, overall = _row("all", results)
    lines += [line, ""]
    targets.check("arrival among reachable scenes", 100 * overall["arrival"], ">=", 100, "%")
    targets.check("collisions", overall["collisions"], "<=", 0)
    targets.check("travelled / known-obstacle optimum, median", overall["median"], "<=", 1.10)
    targets.check("travelled / known-obstacle optimum, max", overall["max"], "<=", 1.5)
    targets.check(f"travelled / {SENSE_RANGE:g} m sensing oracle, max", overall["oracle max"],
                  "<=", 1.2)
    failures = [r for r in results if r.reachable and not r.outcome.success]
    for r in failures:
        lines.append(f"  failed: {r.size}/{round(100 * r.fraction)}% k={r.count} seed {r.seed}: "
                     f"{r.outcome.reason}: {r.outcome.message}")
    worst = sorted((r for r in results if r.reachable and r.outcome.success),
                   key=lambda r: -r.ratio)[:3]
    for r in worst:
        lines.append(f"  longest: {r.size}/{round(100 * r.fraction)}% k={r.count} seed {r.seed}: "
                     f"{r.outcome.travelled_length:.2f} m / optimum {r.optimum:.2f} m = "
                     f"{r.ratio:.3f} (oracle {r.oracle:.2f} m: {r.oracle_ratio:.3f}), "
                     f"{r.outcome.recoveries} recoveries, {r.outcome.replans} re-plans")
    print("\n".join([*lines, "", *mover_lines]), flush=True)
    targets.print()
    return targets.exit_code()


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
