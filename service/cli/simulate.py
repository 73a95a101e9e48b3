"""``fusionnav simulate``: planner + fusion navigator + simulated robot in one process.

Simulated time, no transport, no sleeping. Prints the outcome (reached / failed with a reason,
travel time, travelled length, minimum clearance, replans, recoveries, collisions), or with
``--json`` a :class:`schemas.simulation.SimulationReport`: the robot API's documents (the final
navigation status, the plan, the path, the trajectory, the commands) in simulated time;
``--png`` draws the run.
Exit codes: 0 when the robot reached the goal, 1 when the run failed, 2 on bad input (one line
on stderr naming the field).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .kernels import load_kernels
from .plan import point, report_error

if TYPE_CHECKING:
    from service.core import Obstacle


def pose(text: str) -> tuple[float, float, float]:
    """argparse type for ``X,Y,THETA`` ([m], [m], [rad])."""
    try:
        x, y, theta = (float(p) for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,THETA (m, m, rad), got {text!r}") from None
    if not all(math.isfinite(v) for v in (x, y, theta)):
        raise argparse.ArgumentTypeError(f"X,Y,THETA must be finite, got {text!r}")
    return x, y, theta


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "simulate", help="simulate planner + DWA navigator + robot on a map file",
        description="Drive a simulated differential-drive robot on MAPFILE from --start to --goal "
                    "with the improved A* + DWA fusion navigator (world metres; write negative "
                    "values as --start=-1,2,0).")
    parser.add_argument("mapfile", metavar="MAPFILE")
    parser.add_argument("--start", type=pose, required=True, metavar="X,Y,THETA",
                        help="start pose [m, m, rad]")
    parser.add_argument("--goal", type=point, required=True, metavar="X,Y", help="goal [m]")
    parser.add_argument("--goal-yaw", type=float, default=None, metavar="RAD",
                        help="rotate in place to this yaw [rad] at the goal (default: any "
                             "heading)")
    parser.add_argument("--obstacles", metavar="FILE", default=None,
                        help='JSON list of obstacles unknown to the planner: [{"x":..,"y":..,'
                             '"radius":..[,"vx":..,"vy":..]}, ...] (m, m/s), e.g. '
                             'examples/obstacles.json (default: none)')
    parser.add_argument("--robot-radius", type=float, default=None, metavar="R",
                        help="robot radius [m] (default 0.2)")
    parser.add_argument("--resolution", type=float, default=None, metavar="R",
                        help="map resolution [m/cell]; overrides the file's (default: the "
                             "file's; images and .map: 1.0)")
    parser.add_argument("--max-time", type=float, default=600.0, metavar="S",
                        help="simulated time limit [s] (default 600)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sim's noise")
    add_dropout_argument(parser, "simulated time since the start")
    parser.add_argument("--json", action="store_true",
                        help="print the run as JSON in the robot API's schemas (navigation "
                             "status, plan, path, trajectory, commands; simulated time)")
    parser.add_argument("--png", metavar="OUT.png", default=None,
                        help="draw the run into a PNG (default: no picture)")
    parser.set_defaults(handler=run)


def add_dropout_argument(parser: argparse.ArgumentParser, clock: str) -> None:
    """The repeatable ``--sensor-dropout START:DURATION`` option (``clock``: what START counts)."""
    parser.add_argument("--sensor-dropout", action="append", default=[], metavar="START:DURATION",
                        help=f"no obstacle reports for DURATION s from START s ({clock}); "
                             f"repeatable")


def dropouts(texts: list[str]) -> tuple:
    """The parsed ``--sensor-dropout`` values; raises :class:`InputError`."""
    from service.core import InvalidOptions
    from service.sim import Dropout

    try:
        return tuple(Dropout.parse(text) for text in texts)
    except InvalidOptions as exc:
        raise InputError("sensor-dropout", exc.message) from None


class InputError(ValueError):
    """A bad command-line input: ``field`` and a message."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


def load_obstacles(path: str) -> list[Obstacle]:
    """Parse the ``--obstacles`` file; raises :class:`InputError` naming the entry at fault."""
    from service.core import Obstacle

    try:
        doc = json.loads(Path(path).read_text())
    except OSError as exc:
        raise InputError("obstacles", f"cannot read {path}: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError("obstacles", f"{path} is not valid JSON: {exc}") from None
    if not isinstance(doc, list):
        raise InputError("obstacles", f"{path} must hold a JSON list of obstacles")
    out = []
    for i, item in enumerate(doc):
        where = f"obstacles[{i}]"
        if not isinstance(item, dict):
            raise InputError(where, "must be an object with x, y, radius [, vx, vy]")
        unknown = sorted(set(item) - {"x", "y", "radius", "vx", "vy"})
        if unknown:
            raise InputError(f"{where}.{unknown[0]}", "unknown key")
        values = {}
        for key in ("x", "y", "radius", "vx", "vy"):
            value = item.get(key, 0.0 if key in ("vx", "vy") else None)
            if value is None:
                raise InputError(f"{where}.{key}", "is required")
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise InputError(f"{where}.{key}", f"must be a finite number, got {value!r}")
            values[key] = float(value)
        if values["radius"] < 0:
            raise InputError(f"{where}.radius", f"must be >= 0 m, got {values['radius']}")
        out.append(Obstacle(**values))
    return out


def summary(outcome) -> str:
    """The human-readable report of a run."""
    verdict = "reached the goal" if outcome.success else \
        f"FAILED [{outcome.reason}]: {outcome.message}"
    lines = [
        f"outcome           {verdict}",
        f"travel time       {outcome.travel_time:.1f} s (simulated)",
        f"travelled length  {outcome.travelled_length:.2f} m",
        f"min clearance     {outcome.min_clearance:.3f} m",
        f"replans           {outcome.replans}",
        f"recoveries        {outcome.recoveries}",
        f"collisions        {outcome.collisions}",
        f"interventions     guard {outcome.interventions.guard}, rotation shim "
        f"{outcome.interventions.rotations}, held on stale sensing "
        f"{outcome.interventions.sensor_stale_seconds:.1f} s",
    ]
    if outcome.plan is not None:
        p = outcome.plan
        lines.append(f"global plan       {p.planner}: {p.smoothed_stats.length:.2f} m, "
                     f"{len(p.key_points)} key points, {len(p.smoothed)} after Floyd, "
                     f"{1e3 * p.planning_time:.1f} ms")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from service.core import PlanningError, load_map
    from service.offline import RunOptions, run_simulation

    prog = "fusionnav simulate"
    try:
        obstacles = load_obstacles(args.obstacles) if args.obstacles else []
        for name in ("robot_radius", "max_time"):
            value = getattr(args, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise InputError(name.replace("_", "-"), f"must be > 0, got {value}")
        grid = load_map(args.mapfile, resolution=args.resolution)
        options = RunOptions(max_time=args.max_time, seed=args.seed,
                             sensor_dropouts=dropouts(args.sensor_dropout))
        if args.robot_radius is not None:
            options = options.with_robot_radius(args.robot_radius)
        kernels = load_kernels({"robot_radius": options.planner.robot_radius,
                                "safety_margin": options.planner.safety_margin}, prog)
        outcome = run_simulation(grid, args.start, args.goal, obstacles, goal_yaw=args.goal_yaw,
                                 options=options)
    except InputError as exc:
        print(f"{prog}: error [VALIDATION_ERROR] {exc.field}: {exc}", file=sys.stderr)
        return 2
    except PlanningError as exc:
        return report_error(prog, exc)
    if args.png:
        try:
            from service.plotting.navigation import plot_run

            plot_run(grid, outcome, args.png)
        except ImportError as exc:
            print(f"{prog}: --png needs matplotlib (pip install 'fusionnav[viz]'): {exc}",
                  file=sys.stderr)
            return 2
        except OSError as exc:
            print(f"{prog}: error [VALIDATION_ERROR] png: cannot write {args.png}: {exc}",
                  file=sys.stderr)
            return 2
    if args.json:
        from service.offline_report import simulation_report

        report = simulation_report(outcome, args.goal, args.goal_yaw, options.nav.waypoints)
        print(report.model_dump_json())
    else:
        print(summary(outcome))
        print(f"kernels           {kernels.describe()} (not part of the planning time)")
    return 0 if outcome.success else 1
