"""The paper's experiments reproduced (section 5): ``python -m bench paper``.

For each scene (1-3, :mod:`service.core.scenes`) and 1, 3 and 6 unknown obstacles (seed 0, placed
on the improved A* path), the simulated robot runs twice with the same DWA and sensor:

* fusion: improved A* key points shortened by Floyd, followed by DWA (the paper's method);
* baseline: classic 8-connected A*, every cell of its path a waypoint (A* + DWA without key
  points, the paper's comparison).

Printed: the paper's Table 1 (path length, with the known-obstacle optimum of the same scene
and obstacles: how much of a length is the placement and how much the navigator) and Table 2
(time) next to ours, every run's details,
and the fusion/baseline ratios. Our "length" is the distance the robot travelled (odometer) and
our "time" the simulated travel time from the start until the robot stopped at the goal, at the
paper's limits (v <= 0.5 m/s, |omega| <= 72 deg/s). The paper's times (400-860 s for 35-49 m) do
not match any such travel time and the paper does not say what they measure; they are printed
for reference only. Wall-clock compute times are printed separately.

Figures in ``out/paper/``: ``scene{n}_paths.png`` (classic A*, key-point A*, Floyd, fusion with
one obstacle: the paper's Figures 2-10), ``scene{n}_fusion_k{k}.png`` (each run, e.g. the
paper's Figures 1-6, 2-6, 3-6 with 6 obstacles) and ``scene{n}_velocity.png`` (linear and angular
velocity of fusion and baseline with 3 obstacles: Figure 11).
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from service.core import plan
from service.core.nav.options import NavigatorOptions
from service.offline import (
    PAPER_PLANNER,
    PaperRun,
    command_violations,
    known_optimum,
    paper_run,
)

OUT = Path(__file__).resolve().parent.parent / "out" / "paper"
SCENES = (1, 2, 3)
COUNTS = (1, 3, 6)
PAPER_LENGTH = {1: (34.67, 42.45, 49.10), 3: (34.67, 42.43, 49.01), 6: (34.69, 42.40, 48.98)}
PAPER_TIME = {1: (420.0, 392.8, 809.9), 3: (432.9, 396.5, 858.8), 6: (413.4, 424.5, 831.6)}
BASELINE = NavigatorOptions(planner="astar", waypoints="path")


def _table(title: str, ours: dict, paper: dict, unit: str,
           optimum: dict | None = None) -> list[str]:
    """Rows RANDOM k, per scene our figure (``fail`` when the run failed), the paper's and,
    with ``optimum``, the known-obstacle optimum of the same scene and obstacles."""
    extra = f"{'optimum':>9}" if optimum is not None else ""
    lines = [title, f"{'':10}" + "".join(f"{f'scene {s} ours':>16}{'paper':>9}{extra}"
                                         for s in SCENES)]
    for k in COUNTS:
        cells = []
        for i, s in enumerate(SCENES):
            run = ours[(s, k)]
            mine = f"{run:.2f}" if run is not None else "fail"
            best = f"{optimum[(s, k)]:>9.2f}" if optimum is not None else ""
            cells.append(f"{mine:>16}{paper[k][i]:>9.2f}{best}")
        lines.append(f"{f'RANDOM {k}':10}" + "".join(cells))
    lines.append(f"({unit})")
    return lines


def _run_row(name: str, run: PaperRun, wall: float) -> str:
    o, p = run.outcome, run.outcome.plan
    window = "ok" if not command_violations(o) else "VIOLATED"
    if p is None:
        keys = "-"
    elif name == "baseline":
        keys = f"{len(p.path)} c"  # follows every cell
    else:
        keys = f"{len(p.key_points)}->{len(p.smoothed)}"
    plan_ms = f"{1e3 * o.planning_time:.2f}" if p is not None else "-"
    return (f"{name:9}{run.scene.spec.number:>3}{len(run.obstacles):>3}  "
            f"{'yes' if o.success else 'NO ' + str(o.reason):>9}{o.collisions:>5}"
            f"{o.min_clearance:>8.3f}{o.travelled_length:>8.2f}{o.travel_time:>8.1f}"
            f"{plan_ms:>9}{keys:>8}{o.replans:>4}{o.recoveries:>4}{window:>7}{wall:>7.1f}")


def _figures(runs: dict, baselines: dict) -> list[Path]:
    from service.plotting.navigation import plot_paper_paths, plot_run, plot_velocities

    written = []
    for s in SCENES:
        first = runs[(s, 1)]
        grid, scene = first.scene.grid, first.scene
        opts = asdict(PAPER_PLANNER)
        classic = plan(grid, scene.start[:2], scene.goal, planner="astar", **opts)
        improved = plan(grid, scene.start[:2], scene.goal, planner="improved_astar", **opts)
        discs = np.array([(o.x, o.y, o.radius) for o in first.obstacles])
        written.append(plot_paper_paths(grid, [
            ("classic A* (8 directions)", classic.path, "raw"),
            (f"key-point A* ({len(improved.key_points)} key points)", improved.key_points, "key"),
            (f"Floyd ({len(improved.smoothed)} points)", improved.smoothed, "smooth"),
            ("fusion: robot with 1 unknown obstacle", first.outcome.trajectory[:, 1:3],
             "trajectory"),
        ], OUT / f"scene{s}_paths.png", title=f"Scene {s}", obstacles=discs))
        for k in COUNTS:
            written.append(plot_run(grid, runs[(s, k)].outcome, OUT / f"scene{s}_fusion_k{k}.png"))
        written.append(plot_velocities(
            {"fusion (improved A* + Floyd + DWA)": runs[(s, 3)].outcome,
             "baseline (A* + DWA)": baselines[(s, 3)].outcome},
            OUT / f"scene{s}_velocity.png", title=f"Scene {s}, 3 unknown obstacles"))
    return written


def main() -> None:
    runs: dict[tuple[int, int], PaperRun] = {}
    baselines: dict[tuple[int, int], PaperRun] = {}
    walls: dict[tuple[str, int, int], float] = {}
    for s in SCENES:
        for k in COUNTS:
            for name, store, nav in (("fusion", runs, None), ("baseline", baselines, BASELINE)):
                t0 = time.perf_counter()
                store[(s, k)] = paper_run(s, k, 0, nav=nav)
                walls[(name, s, k)] = time.perf_counter() - t0

    length = {key: r.outcome.travelled_length if r.outcome.success else None
              for key, r in runs.items()}
    travel = {key: r.outcome.travel_time if r.outcome.success else None
              for key, r in runs.items()}
    optimum = {key: known_optimum(r.scene.grid, r.scene.start[:2], r.scene.goal, r.obstacles)
               for key, r in runs.items()}
    lines = _table("Table 1: path length, ours = distance the robot travelled", length,
                   PAPER_LENGTH, "m; optimum: the shortest safe path had the unknown obstacles "
                   "been on the map (service.offline.known_optimum)", optimum)
    lines += [""] + _table("Table 2: time, ours = simulated travel time to the goal", travel,
                           PAPER_TIME, "s; the paper does not say what its times measure")
    lines += ["", "Global plans (improved A*): raw / key points / Floyd length [m]"]
    for s in SCENES:
        p = runs[(s, 1)].outcome.plan
        lines.append(f"  scene {s}: {p.path_stats.length:.2f} / {p.key_points_stats.length:.2f} / "
                     f"{p.smoothed_stats.length:.2f}  ({len(p.path)} cells, "
                     f"{len(p.key_points)} key points, {len(p.smoothed)} after Floyd; "
                     f"scene seed {runs[(s, 1)].scene.seed})")
    lines += ["", "Runs (seed 0): success, collisions, min clearance [m], travelled [m], "
              "travel time [s], global planning [ms], key points before->after Floyd (baseline: "
              "cells followed), replans, recoveries, commands in window, wall [s]",
              f"{'run':9}{'sc':>3}{'k':>3}  {'success':>9}{'coll':>5}{'clear':>8}{'length':>8}"
              f"{'time':>8}{'plan ms':>9}{'keys':>8}{'rp':>4}{'rc':>4}{'window':>7}{'wall':>7}"]
    for s in SCENES:
        for k in COUNTS:
            lines.append(_run_row("fusion", runs[(s, k)], walls[("fusion", s, k)]))
            lines.append(_run_row("baseline", baselines[(s, k)], walls[("baseline", s, k)]))
    lines += ["", "Fusion vs baseline (classic A* + the same DWA without key points): "
              "ratios fusion / baseline",
              f"{'':10}{'length':>10}{'time':>10}{'waypoints':>12}{'turning [rad]':>15}"]
    for s in SCENES:
        for k in COUNTS:
            f, b = runs[(s, k)].outcome, baselines[(s, k)].outcome
            if not (f.success and b.success):
                lines.append(f"s{s} k{k}    (a run failed: fusion {f.reason}, baseline {b.reason})")
                continue
            turn_f = float(np.abs(np.diff(np.unwrap(f.trajectory[:, 3]))).sum())
            turn_b = float(np.abs(np.diff(np.unwrap(b.trajectory[:, 3]))).sum())
            lines.append(f"s{s} k{k}    {f.travelled_length / b.travelled_length:>10.3f}"
                         f"{f.travel_time / b.travel_time:>10.3f}"
                         f"{len(f.plan.smoothed):>5} /{len(b.plan.path):>5}"
                         f"{turn_f:>8.1f} /{turn_b:>5.1f}")
    ok = sum(r.outcome.success for r in runs.values())
    coll = sum(r.outcome.collisions for r in [*runs.values(), *baselines.values()])
    lines += ["", f"fusion reached the goal in {ok}/{len(runs)} configurations; collisions in "
                  f"all {len(runs) + len(baselines)} runs: {coll}"]
    try:
        figures = _figures(runs, baselines)
        lines.append(f"figures: {len(figures)} PNGs in {OUT}")
    except ImportError as exc:
        lines.append(f"figures skipped (matplotlib missing: {exc})")
    print("\n".join(lines), flush=True)


if __name__ == "__main__":
    main()
