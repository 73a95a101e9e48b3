"""``make demo`` (v1): classic A* against the paper's improved A* on shipped MovingAI maps.

For each map the longest problem of its ``.scen`` file is planned with both planners; the table
compares lengths (raw, key points, Floyd-smoothed; raw against the scenario's optimal length),
turns, expansions and times, and ``out/demo_plan.png`` shows both plans on the first map. The
JIT compile is paid once by a warm-up plan and reported separately.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from service.core import PLANNERS, GridMap, PlanResult, load_map, plan
from service.core.mapfiles import Scenario, read_scen

MOVINGAI = Path(__file__).resolve().parents[1] / "tests" / "data" / "movingai"
DEFAULT_MAPS = ("den312d.map", "Boston_0_256.map", "64room_005.map")
HEADER = (f"{'map':18}{'planner':16}{'raw [m]':>9}{'/opt':>7}{'key':>5}{'key [m]':>9}"
          f"{'smooth [m]':>11}{'turns':>6}{'expanded':>10}{'search [ms]':>12}{'post [ms]':>10}"
          f"{'fallback':>9}")


def warm_up() -> float:
    """Plan once around a wall on a tiny grid with each planner (search, key points and Floyd
    all run); returns the seconds it took (the JIT compile or cache load)."""
    t0 = time.perf_counter()
    data = np.zeros((6, 6), dtype=np.int8)
    data[1:6, 2] = 100
    tiny = GridMap(data)
    for name in PLANNERS:
        plan(tiny, (0.5, 5.5), (5.5, 5.5), planner=name)
    return time.perf_counter() - t0


def longest_scenario(map_path: Path) -> Scenario:
    return max(read_scen(map_path.with_name(map_path.name + ".scen")),
               key=lambda s: s.optimal_length)


def row(map_name: str, result: PlanResult, optimal: float) -> str:
    s = result.smoothed_stats
    return (f"{map_name:18}{result.planner:16}{result.length:9.2f}{result.length / optimal:7.3f}"
            f"{len(result.key_points):5d}{result.key_points_stats.length:9.2f}{s.length:11.2f}"
            f"{s.turns:6d}{result.expanded:10d}{1e3 * result.search_time:12.2f}"
            f"{1e3 * result.postprocess_time:10.2f}{'yes' if result.fallback else 'no':>9}")


def run(maps: Sequence[Path], out_dir: Path) -> Path:
    print(f"JIT warm-up (once): {warm_up():.2f} s")
    print(HEADER)
    pictures: list[tuple[GridMap, list[PlanResult], str]] = []
    for map_path in maps:
        grid = load_map(map_path)
        scen = longest_scenario(map_path)
        start, goal = grid.cell_to_world(*scen.start_cell), grid.cell_to_world(*scen.goal_cell)
        results = [plan(grid, start, goal, planner=name) for name in PLANNERS]
        for result in results:
            print(row(map_path.stem, result, scen.optimal_length))
        astar, improved = results
        print(f"{'':18}improved A* expands {improved.expanded / astar.expanded:.2f}x the nodes of "
              f"A* in {improved.search_time / astar.search_time:.2f}x its search time; A* raw "
              f"length - optimal = {astar.length - scen.optimal_length:+.1e} m")
        pictures.append((grid, results, f"{map_path.name}: ({start[0]:g}, {start[1]:g}) -> "
                         f"({goal[0]:g}, {goal[1]:g}), optimal {scen.optimal_length:.2f} m"))
    from service.plotting import plot_comparison

    grid, results, title = pictures[0]
    out = plot_comparison(grid, results, out_dir / "demo_plan.png", title=title)
    print(f"wrote {out}")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m service.demo", description=__doc__)
    parser.add_argument("maps", nargs="*", type=Path,
                        default=[MOVINGAI / name for name in DEFAULT_MAPS],
                        help="MovingAI .map files with a .map.scen next to them")
    parser.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    args = parser.parse_args(argv)
    run(args.maps, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
