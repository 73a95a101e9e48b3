"""The robot side of the Zenoh benchmarks (:mod:`bench.fleet`, :mod:`bench.zenoh`): simulated
robots on the paper's scene 2, one :class:`~client.robot_link.RobotLink` each on one session,
stepped together in one loop."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import zenoh

from client.robot_link import RobotLink
from schemas.robot import SensedObstacle
from service.core import Twist
from service.core.dwa import DWAOptions
from service.core.nav.options import NavigatorOptions
from service.core.scenes import make_scene
from service.offline import sim_options_for
from service.sim import DiffDriveSim, RangeSensor

RATE = 10.0
"""[Hz] the robots' step and odometry rate (the service's control rate)."""


def drive_robots(session: zenoh.Session, ids: Sequence[str], stop: threading.Event, *,
                 seed: int = 0, scan_every: int = 1,
                 on_odometry: Callable[[str], object] | None = None) -> None:
    """Robots ``ids`` at scene 2's start (odometry noise 0.01, seeds ``seed + index``) until
    ``stop`` is set: every tick at :data:`RATE` each applies its latest command, publishes what
    its range sensor sees every ``scan_every`` ticks (staggered by robot) and its odometry;
    ``on_odometry(robot_id)`` runs just before each odometry is published. Prints ``ready``
    once every link is up."""
    scene = make_scene(2)
    options = sim_options_for(DWAOptions(), NavigatorOptions())
    with contextlib.ExitStack() as links:
        robots = [(links.enter_context(RobotLink(session, rid)),
                   DiffDriveSim(scene.grid, scene.start, (),
                                replace(options, seed=seed + i, linear_noise_std=0.01)),
                   RangeSensor()) for i, rid in enumerate(ids)]
        print("ready", flush=True)
        period, deadline, tick = 1.0 / RATE, time.monotonic(), 0
        while not stop.wait(max(0.0, deadline - time.monotonic())):
            deadline += period
            tick += 1
            for i, (link, sim, sensor) in enumerate(robots):
                cmd = link.command()
                s = sim.step(Twist(cmd.linear_x, cmd.angular_z), period).state
                if (tick + i) % scan_every == 0:
                    scan = sensor.scan(sim.grid, (s.x, s.y, s.theta))
                    link.publish_obstacles([SensedObstacle(x=o.x, y=o.y, radius=o.radius)
                                            for o in scan.obstacles()])
                if on_odometry is not None:
                    on_odometry(link.robot_id)
                link.publish_odometry(s.x, s.y, s.theta, s.v, s.omega)
            deadline = max(deadline, time.monotonic() - period)
