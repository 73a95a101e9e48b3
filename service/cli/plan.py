"""``fusionnav plan``: plan on a map file and print the result or draw it (``--png``).

``--json`` prints exactly the :class:`schemas.PlanResponse` body of ``POST /v1/plan`` (``map_id``
null: a map file is not a stored map). The times it reports are the planning times; loading the
numba kernels (from numba's on-disk cache, or compiling them on the very first run) happens
before and is reported apart (:mod:`service.cli.kernels`).
Exit codes: 0 on success, 2 on a planning or map error (one line on stderr naming the field).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING

from .kernels import KernelLoad, load_kernels

if TYPE_CHECKING:
    from service.core import GridMap, PlanningError, PlanResult


def point(text: str) -> tuple[float, float]:
    """argparse type for ``X,Y`` [m]."""
    parts = text.split(",")
    try:
        x, y = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"X,Y must be finite, got {text!r}")
    return x, y


def report_error(prog: str, exc: PlanningError) -> int:
    """Print a core error as one line naming its code and field; the exit code for bad input."""
    where = f" {exc.field}:" if exc.field else ""
    print(f"{prog}: error [{exc.code}]{where} {exc.message}", file=sys.stderr)
    return 2


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "plan", help="plan a path on a map file and print or draw it",
        description="Plan on MAPFILE (.yaml/.yml map_server, .png/.pgm, .map MovingAI) from "
                    "--start to --goal (world metres; write negative values as --start=-1,2). "
                    "--json prints the PlanResponse document of POST /v1/plan (lengths in m, "
                    "angles in rad, times in ms).")
    parser.add_argument("mapfile", metavar="MAPFILE")
    parser.add_argument("--start", type=point, required=True, metavar="X,Y", help="start [m]")
    parser.add_argument("--goal", type=point, required=True, metavar="X,Y", help="goal [m]")
    parser.add_argument("--planner", choices=("jps", "improved_astar", "astar"), default="jps",
                        help="global planner")
    parser.add_argument("--robot-radius", type=float, default=0.0, metavar="R",
                        help="robot radius [m]")
    parser.add_argument("--safety-margin", type=float, default=0.0, metavar="M",
                        help="extra clearance [m]")
    parser.add_argument("--resolution", type=float, default=None, metavar="R",
                        help="map resolution [m/cell]; overrides the file's (default: the "
                             "file's; images and .map: 1.0)")
    parser.add_argument("--direction-mode", type=int, choices=(8, 5, 3), default=5,
                        help="improved A* search directions")
    parser.add_argument("--json", action="store_true",
                        help="print the PlanResponse JSON of POST /v1/plan")
    parser.add_argument("--png", metavar="OUT.png", default=None,
                        help="also draw the map and the paths into this PNG (default: no "
                             "picture)")
    parser.set_defaults(handler=run)


def summary(grid: GridMap, result: PlanResult, args: argparse.Namespace,
            kernels: KernelLoad) -> str:
    """The human-readable report: the three polylines (turning angles converted to degrees),
    the planning times and, apart, the time the planner kernels took to load."""
    directions = args.direction_mode if result.planner == "improved_astar" else 8
    lines = [
        f"map       {args.mapfile}: {grid.width}x{grid.height} cells, {grid.resolution:g} m/cell, "
        f"origin ({grid.origin[0]:g}, {grid.origin[1]:g})",
        f"planner   {result.planner} ({directions} directions), inflation "
        f"{args.robot_radius + args.safety_margin:g} m",
        f"{'':12}{'length [m]':>11}{'points':>8}{'turns':>7}{'turning [deg]':>15}"
        f"{'min clearance [m]':>19}",
    ]
    for name, points, s in (("raw path", result.path, result.path_stats),
                            ("key points", result.key_points, result.key_points_stats),
                            ("smoothed", result.smoothed, result.smoothed_stats)):
        lines.append(f"{name:12}{s.length:11.3f}{len(points):8d}{s.turns:7d}"
                     f"{math.degrees(s.turning_angle):15.1f}{s.min_clearance:19.3f}")
    lines.append("follow    the smoothed path (raw_length is the search path's, smoothed_length "
                 "the one to follow)")
    lines.append(f"expanded  {result.expanded} nodes; planning {1e3 * result.planning_time:.1f} ms "
                 f"= search {1e3 * result.search_time:.1f} ms + key points + Floyd "
                 f"{1e3 * result.postprocess_time:.1f} ms; "
                 f"fallback {'yes' if result.fallback else 'no'}")
    lines.append(f"kernels   {kernels.describe()} (not part of the planning time)")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from service.core import PlanningError, load_map, plan

    options = {"planner": args.planner, "robot_radius": args.robot_radius,
               "safety_margin": args.safety_margin, "direction_mode": args.direction_mode}
    try:
        grid = load_map(args.mapfile, resolution=args.resolution)
        kernels = load_kernels(options)
        result = plan(grid, args.start, args.goal, **options)
    except PlanningError as exc:
        return report_error("fusionnav plan", exc)
    if args.png:
        try:
            from service.plotting import plot_plan
        except ImportError as exc:
            print(f"fusionnav plan: --png needs matplotlib (pip install 'fusionnav[viz]'): {exc}",
                  file=sys.stderr)
            return 2
        try:
            plot_plan(grid, result, args.png, title=f"{args.mapfile} ({result.planner})",
                      inflation_radius=args.robot_radius + args.safety_margin)
        except OSError as exc:
            print(f"fusionnav plan: error: --png: cannot write {args.png}: {exc}",
                  file=sys.stderr)
            return 2
    if args.json:
        from pydantic_core import to_json

        from service.convert import plan_response_body

        print(to_json(plan_response_body(result, None, (args.robot_radius,
                                                        args.safety_margin))).decode())
    else:
        print(summary(grid, result, args, kernels))
        if args.png:
            print(f"picture   {args.png}")
    return 0
