"""Upload a map and drive a robot to three goals in turn, printing its progress.

Needs the service and a robot on its Zenoh link, e.g. the simulated one:

    fusionnav serve                                                  # HTTP :8080, Zenoh :7447
    fusionnav sim --robot-id r1 --map maps/scene2.yaml --start 30.5,1.5,2.356 \\
        --obstacles examples/obstacles.json
    python examples/drive_three_goals.py                             # scene 2's three corners

Each goal is one navigation (``PlannerClient.navigate``); ``PlannerClient.wait`` follows its
status until it ends and calls back with every new status, printed here at most once a second
and on each change of state. A goal that fails (say ``NO_VALID_PATH``) ends the tour with exit
status 1; one the service refuses (a ``ProblemError`` such as ``GOAL_OCCUPIED``) with 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from client.errors import ProblemError
from client.http import PlannerClient
from schemas.robot import NavigationStatus

ROOT = Path(__file__).resolve().parent.parent
TOUR = ((1.5, 30.5), (30.5, 30.5), (30.5, 1.5))  # scene 2: three corners, back to the start


def point(text: str) -> tuple[float, float]:
    x, y = (float(v) for v in text.split(","))
    return x, y


class Progress:
    """Prints a status on a change of state, or when ``every`` s passed since the last line."""

    def __init__(self, label: str, every: float = 1.0) -> None:
        self.label, self.every = label, every
        self.state: str | None = None
        self.printed = -float("inf")

    def __call__(self, status: NavigationStatus) -> None:
        now = time.monotonic()
        if status.state == self.state and now - self.printed < self.every:
            return
        self.state, self.printed = status.state, now
        remaining = ("?" if status.distance_remaining is None
                     else f"{status.distance_remaining:.1f}")
        print(f"  {self.label}: {status.state:10} {remaining:>6} m to go, "
              f"{status.travelled:5.1f} m in {status.elapsed:5.1f} s"
              + (f" ({status.reason})" if status.reason else ""), flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--url", default="http://127.0.0.1:8080", help="the service")
    parser.add_argument("--map", type=Path, default=ROOT / "maps" / "scene2.yaml",
                        help="map file to upload (the robot's map)")
    parser.add_argument("--robot-id", default="r1")
    parser.add_argument("--goal", type=point, action="append", metavar="X,Y",
                        help="a goal [m]; repeat for more (default: scene 2's tour "
                             f"{' -> '.join(f'{x:g},{y:g}' for x, y in TOUR)})")
    parser.add_argument("--timeout", type=float, default=300.0, help="per goal [s]")
    args = parser.parse_args(argv)

    goals = args.goal or list(TOUR)
    with PlannerClient(args.url) as client:
        info = client.upload_map_file(args.map)  # the same file gives the same id: no duplicate
        print(f"map {info.id} ({info.width}x{info.height} cells of {info.resolution:g} m)")
        for k, goal in enumerate(goals, 1):
            label = f"goal {k}/{len(goals)} ({goal[0]:g}, {goal[1]:g})"
            try:
                started = client.navigate(args.robot_id, goal, map_id=info.id)
            except ProblemError as exc:
                print(f"{label}: refused [{exc.code}] {exc}", file=sys.stderr)
                return 2
            print(f"{label}: planned {started.plan.smoothed_length:.1f} m "
                  f"({len(started.path)} waypoints)", flush=True)
            final = client.wait(args.robot_id, args.timeout, on_status=Progress(label))
            print(f"{label}: {final.state} after {final.travelled:.1f} m in "
                  f"{final.elapsed:.1f} s" + (f" ({final.reason})" if final.reason else ""),
                  flush=True)
            if final.state != "succeeded":
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
