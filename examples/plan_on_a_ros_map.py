"""Plan on a ROS map_server map and draw it.

    python examples/plan_on_a_ros_map.py                       # maps/scene2.yaml, out/plan.png
    python examples/plan_on_a_ros_map.py --map my_map.yaml --start 1,1 --goal 8,5 --out plan.png

Loads the YAML + PGM pair (``nav_msgs/OccupancyGrid`` semantics: occupied from
``occupied_thresh``, unknown counts as blocked), plans with the improved A* and the classic A*
for a robot of ``--robot-radius`` and writes both plans side by side into one PNG. No service
is needed: this is the pure core (``service.core``).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from service.cli.kernels import load_kernels
from service.core import PLANNERS, PlanningError, load_map, plan
from service.plotting import plot_comparison

ROOT = Path(__file__).resolve().parent.parent


def point(text: str) -> tuple[float, float]:
    x, y = (float(v) for v in text.split(","))
    return x, y


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--map", type=Path, default=ROOT / "maps" / "scene2.yaml",
                        help="map_server YAML (its image beside it)")
    parser.add_argument("--start", type=point, default=(30.5, 1.5), help="start X,Y [m]")
    parser.add_argument("--goal", type=point, default=(1.5, 30.5), help="goal X,Y [m]")
    parser.add_argument("--robot-radius", type=float, default=0.2, help="[m]")
    parser.add_argument("--out", type=Path, default=Path("out") / "plan.png", help="PNG to write")
    args = parser.parse_args(argv)

    grid = load_map(args.map)
    print(f"{args.map.name}: {grid.width}x{grid.height} cells of {grid.resolution:g} m")
    for planner in PLANNERS:  # numba's kernels, loaded apart so the times below are planning only
        print(f"kernels of {planner}: "
              f"{load_kernels({'planner': planner, 'robot_radius': args.robot_radius}).describe()}")
    results = []
    for planner in PLANNERS:  # "improved_astar" (the paper's) and "astar" (the exact reference)
        try:
            result = plan(grid, args.start, args.goal, planner=planner,
                          robot_radius=args.robot_radius)
        except PlanningError as exc:  # START_OCCUPIED, NO_VALID_PATH, ... naming the field
            print(f"{planner}: [{exc.code}] {exc.field}: {exc.message}", file=sys.stderr)
            return 2
        results.append(result)
        print(f"{planner:15} follow {result.smoothed_length:6.2f} m through "
              f"{len(result.smoothed)} points (raw search path {result.raw_length:6.2f} m, "
              f"{result.expanded} nodes expanded, turning "
              f"{math.degrees(result.smoothed_stats.turning_angle):.0f} deg) in "
              f"{result.planning_time * 1e3:.1f} ms")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    plot_comparison(grid, results, args.out, title=args.map.name,
                    inflation_radius=args.robot_radius)
    print(f"picture: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
