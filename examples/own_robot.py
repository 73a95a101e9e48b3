"""Connect your own robot to fusionnav with RobotLink (the robot's end of the Zenoh link).

Your robot's driver runs one loop at its own rate and, each period:

1. applies ``link.command()``: the latest velocity command while it is fresh, or a zero command
   with a ``stop_reason`` when the watchdog stops the robot (``NO_COMMAND`` yet,
   ``COMMAND_TIMEOUT``: nothing fresh for ``command_timeout`` s, ``CONTROLLER_LOST``: the
   service that drove it is gone);
2. publishes its odometry, ``link.publish_odometry(x, y, theta, v, omega)`` [m, rad, m/s,
   rad/s] in the map frame (REP-103);
3. publishes what its sensors see as circles, ``link.publish_obstacles([...])``.

Here the robot is a unicycle integrated in this file (replace :class:`ToyRobot` by your driver)
and its sensor reports the obstacles of an obstacle file within ``--sensor-range``. The file is a
JSON list of ``SensedObstacle`` (``examples/obstacles.json``): ``x``, ``y``, ``radius`` [m] and
optionally ``vx``, ``vy`` [m/s]; ``fusionnav simulate --obstacles`` and ``fusionnav sim
--obstacles`` read the same format.

    fusionnav serve                                    # Zenoh listens on tcp/127.0.0.1:7447
    python examples/own_robot.py --start 30.5,1.5,2.356 --obstacles examples/obstacles.json
    # then: POST /v1/robots/r1/navigate {"map_id": ..., "goal": {"x": 1.5, "y": 30.5}}
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
import time
from pathlib import Path

from client.robot_link import RobotLink
from link.config import ZenohSettings, open_session
from schemas.robot import SensedObstacle


class ToyRobot:
    """A differential-drive robot that follows its velocity commands exactly (your driver
    would send them to the motors and read the wheel odometry back)."""

    def __init__(self, x: float, y: float, theta: float) -> None:
        self.x, self.y, self.theta = x, y, theta
        self.v = self.omega = 0.0

    def drive(self, v: float, omega: float) -> None:
        self.v, self.omega = v, omega

    def step(self, dt: float) -> None:
        """Move along the arc of the current ``(v, omega)`` for ``dt`` s."""
        half = 0.5 * self.omega * dt
        chord = self.v * dt * (math.sin(half) / half if abs(half) > 1e-9 else 1.0)
        self.x += chord * math.cos(self.theta + half)
        self.y += chord * math.sin(self.theta + half)
        self.theta = math.atan2(math.sin(self.theta + 2 * half), math.cos(self.theta + 2 * half))


def load_obstacles(path: Path | None) -> list[SensedObstacle]:
    """The obstacle file as ``SensedObstacle`` (pydantic names any bad entry)."""
    if path is None:
        return []
    return [SensedObstacle.model_validate(item) for item in json.loads(path.read_text())]


def visible(obstacles: list[SensedObstacle], t: float, x: float, y: float,
            sensor_range: float) -> list[SensedObstacle]:
    """The obstacles, moved to time ``t`` [s], whose centre is within range of ``(x, y)``."""
    now = [o.model_copy(update={"x": o.x + o.vx * t, "y": o.y + o.vy * t}) for o in obstacles]
    return [o for o in now if math.hypot(o.x - x, o.y - y) <= sensor_range]


def point3(text: str) -> tuple[float, float, float]:
    x, y, theta = (float(v) for v in text.split(","))
    return x, y, theta


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--robot-id", default="r1")
    parser.add_argument("--connect", default="tcp/127.0.0.1:7447", help="Zenoh endpoint")
    parser.add_argument("--start", type=point3, default=(30.5, 1.5, 2.356),
                        help="start pose X,Y,THETA [m, m, rad]")
    parser.add_argument("--obstacles", type=Path, default=None, help="obstacle file (JSON)")
    parser.add_argument("--sensor-range", type=float, default=3.0, help="[m]")
    parser.add_argument("--rate", type=float, default=20.0, help="loop rate [Hz]")
    parser.add_argument("--command-timeout", type=float, default=0.5,
                        help="watchdog: stop without a fresh command for this long [s]")
    parser.add_argument("--seconds", type=float, default=math.inf,
                        help="stop after this long [s] (default: until Ctrl-C)")
    args = parser.parse_args(argv)

    obstacles = load_obstacles(args.obstacles)
    robot = ToyRobot(*args.start)
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    period = 1.0 / args.rate
    with open_session(ZenohSettings(connect=args.connect)) as session, \
            RobotLink(session, args.robot_id, command_timeout=args.command_timeout) as link:
        print(f"{args.robot_id}: on the link via {args.connect}, {len(obstacles)} obstacles",
              flush=True)
        started = next_tick = time.monotonic()
        reason: str | None = "starting"
        while not stop.is_set() and time.monotonic() - started < args.seconds:
            command = link.command()  # 1. the watchdog's verdict: drive, or stop and why
            if command.stop_reason != reason:
                reason = command.stop_reason
                print(f"{args.robot_id}: " + (f"stopped ({reason})" if reason else "driving"),
                      flush=True)
            robot.drive(command.linear_x, command.angular_z)
            robot.step(period)
            link.publish_odometry(robot.x, robot.y, robot.theta, robot.v, robot.omega)  # 2.
            t = time.monotonic() - started
            link.publish_obstacles(visible(obstacles, t, robot.x, robot.y,  # 3.
                                           args.sensor_range))
            next_tick += period
            stop.wait(max(0.0, next_tick - time.monotonic()))
        print(f"{args.robot_id}: stopped at ({robot.x:.2f}, {robot.y:.2f}, {robot.theta:.2f}); "
              f"commands accepted {link.counters.accepted}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
