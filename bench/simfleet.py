"""The robot side of the Zenoh benchmarks (:mod:`bench.fleet`, :mod:`bench.zenoh`): simulated
robots, one :class:`~client.robot_link.RobotLink` each on one session, stepped together in one
loop, in one of two scenarios:

* ``pileup``: every robot from the paper's scene 2 start to its goal, reporting what its range
  sensor sees (a crowd no real fleet would have);
* ``spread``: a 30 m x 20 m warehouse with shelf rows (:func:`warehouse`), each robot with its
  own start and goal across the aisles (:func:`spread_missions`), reporting the other robots
  within ``SENSE_RANGE`` as moving circles (what a LiDAR with a tracker would see; the shelves
  are on the map).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np
import zenoh

from client.robot_link import RobotLink
from schemas.robot import SensedObstacle
from service.core import GridMap, RobotState, Twist
from service.core.dwa import DWAOptions
from service.core.nav.options import NavigatorOptions
from service.core.scenes import make_scene
from service.offline import sim_options_for
from service.sim import DiffDriveSim, RangeSensor

RATE = 10.0
"""[Hz] the robots' step and odometry rate (the service's control rate)."""


SCENARIOS = ("pileup", "spread")
SENSE_RANGE = 5.0
"""[m] the spread robots report the other robots this near."""
ROBOT_RADIUS = 0.2  # [m] DWAOptions' default footprint


def warehouse() -> GridMap:
    """30 m x 20 m at 0.1 m: outer walls, five double rows of shelves (1 m deep, 2 m aisles
    between them) in two blocks, with cross aisles at both ends and in the middle."""
    data = np.zeros((200, 300), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    for y0 in (30, 60, 90, 120, 150):
        for x0, x1 in ((40, 130), (170, 260)):
            data[y0:y0 + 10, x0:x1] = 100
    return GridMap(data, 0.1)


Mission = tuple[tuple[float, float, float], tuple[float, float]]
"""A robot's start pose ``(x, y, theta)`` and goal ``(x, y)`` [m, rad]."""


def pileup(count: int) -> tuple[GridMap, list[Mission]]:
    """The pile-up: paper scene 2's map, and ``count`` robots all from its start to its goal."""
    scene = make_scene(2)
    return scene.grid, [(scene.start, scene.goal)] * count


def spread_missions(count: int, seed: int = 0) -> list[Mission]:
    """``count`` (start pose, goal) pairs on :func:`warehouse`: starts and goals on a lattice
    along the aisles' centre lines (0.8 m apart), each robot's goal in another aisle or block
    (it crosses the others' ways), drawn with ``seed``."""
    lattice = [(x, y) for y in (1.5, 5.0, 8.0, 11.0, 14.0, 17.5)
               for x in np.arange(1.2, 29.0, 0.8)]
    rng = np.random.default_rng(seed)
    if count > len(lattice):
        raise ValueError(f"at most {len(lattice)} robots fit the warehouse lattice")
    starts = rng.permutation(len(lattice))[:count]
    goals = rng.permutation(len(lattice))
    out, taken = [], set()
    for k in starts:
        sx, sy = lattice[k]
        goal = next(g for g in goals if g not in taken and g not in starts
                    and math.dist(lattice[g], (sx, sy)) > 8.0)
        taken.add(goal)
        gx, gy = lattice[goal]
        out.append(((float(sx), float(sy), float(rng.uniform(-math.pi, math.pi))),
                    (float(gx), float(gy))))
    return out


def simulated(grid: GridMap, starts: Sequence[tuple[float, float, float]], seed: int = 0
              ) -> list[DiffDriveSim]:
    """The benchmarks' robots at ``starts`` on ``grid``: differential drives with the
    controller's default limits, odometry noise 0.01, seeds ``seed + index``."""
    options = sim_options_for(DWAOptions(), NavigatorOptions())
    return [DiffDriveSim(grid, start, (), replace(options, seed=seed + i, linear_noise_std=0.01))
            for i, start in enumerate(starts)]


def drive_robots(session: zenoh.Session, ids: Sequence[str], stop: threading.Event, *,
                 seed: int = 0, scan_every: int = 1, scenario: str = "pileup",
                 on_odometry: Callable[[str], object] | None = None,
                 on_stamp: Callable[[str, float], object] | None = None,
                 phases: int = 1) -> dict[str, float]:
    """Robots ``ids`` in ``scenario`` (module docstring; :func:`simulated`) until ``stop`` is set:
    every tick at :data:`RATE` each applies its latest command, publishes what it senses every
    ``scan_every`` ticks (staggered by robot) and its odometry; ``on_odometry(robot_id)`` and
    ``on_stamp(robot_id, stamp)`` (``stamp``: the odometry's, which the service's command
    answering it carries as ``odom_stamp``) run just before each odometry is published.
    ``phases``: the robots take their turn in that many groups spread evenly over the period
    (robot ``i`` in group ``i % phases``), as robots whose clocks are not synchronised would
    (default 1: every robot at once, one burst per period). Prints ``ready`` once every link is
    up. Returns the ``contacts`` (ticks with two robots overlapping, counted per pair, at the
    end of each tick), the smallest gap between two robots [m] (``min_gap``) and the longest
    time between two ticks' starts [s] (``tick_gap``: the robots' own lateness; a gap over the
    service's odometry timeout loses robots there whatever the service does)."""
    if scenario == "spread":
        grid, starts = warehouse(), [m[0] for m in spread_missions(len(ids), seed)]
    else:
        grid, missions = pileup(len(ids))
        starts = [m[0] for m in missions]
    contacts, min_gap, tick_gap, began = 0, math.inf, 0.0, math.nan
    with contextlib.ExitStack() as links:
        robots = [(links.enter_context(RobotLink(session, rid, footprint=ROBOT_RADIUS)), sim,
                   RangeSensor()) for rid, sim in zip(ids, simulated(grid, starts, seed),
                                                      strict=True)]
        states = [sim.state for _, sim, _ in robots]
        print("ready", flush=True)
        period, deadline, tick = 1.0 / RATE, time.monotonic(), 0
        while not stop.wait(max(0.0, deadline - time.monotonic())):
            start = deadline
            deadline += period
            tick += 1
            now = time.monotonic()
            if tick > 1:
                tick_gap = max(tick_gap, now - began)
            began = now
            for group in range(phases):
                if group and stop.wait(max(0.0, start + group * period / phases
                                           - time.monotonic())):
                    break
                turn = range(group, len(robots), phases)
                for i in turn:
                    link, sim, _ = robots[i]
                    cmd = link.command()
                    states[i] = sim.step(Twist(cmd.linear_x, cmd.angular_z), period).state
                d = _gaps(states) if scenario == "spread" else None
                for i in turn:
                    link, sim, sensor = robots[i]
                    s = states[i]
                    if (tick + i) % scan_every == 0:
                        if d is not None:
                            near = np.flatnonzero(d[i] <= SENSE_RANGE)
                            link.publish_obstacles([SensedObstacle(
                                x=states[j].x, y=states[j].y, radius=ROBOT_RADIUS,
                                vx=states[j].v * math.cos(states[j].theta),
                                vy=states[j].v * math.sin(states[j].theta)) for j in near])
                        else:
                            scan = sensor.scan(sim.grid, (s.x, s.y, s.theta))
                            link.publish_obstacles([SensedObstacle(x=o.x, y=o.y,
                                                                   radius=o.radius)
                                                    for o in scan.obstacles()])
                    stamp = time.time()
                    if on_odometry is not None:
                        on_odometry(link.robot_id)
                    if on_stamp is not None:
                        on_stamp(link.robot_id, stamp)
                    link.publish_odometry(s.x, s.y, s.theta, s.v, s.omega, stamp)
            if d is not None:  # the last group's gaps: every robot has stepped this tick
                contacts += int((d < 2 * ROBOT_RADIUS).sum()) // 2
                min_gap = min(min_gap, float(d.min()) - 2 * ROBOT_RADIUS)
            deadline = max(deadline, time.monotonic() - period)
    return {"contacts": contacts, "min_gap": min_gap, "tick_gap": tick_gap}


def _gaps(states: Sequence[RobotState]) -> np.ndarray:
    """The centre distances ``(N, N)`` [m] between the robots at ``states`` (``inf`` on the
    diagonal)."""
    xy = np.array([(s.x, s.y) for s in states]).reshape(-1, 2)
    d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    np.fill_diagonal(d, math.inf)
    return d


def robots_parser(sub: argparse._SubParsersAction, name: str) -> argparse.ArgumentParser:
    """The sub-command ``name`` of a benchmark's command line that runs its robot side (started
    by the benchmark): ``--count``, ``--connect`` and ``--scenario`` (:data:`SCENARIOS`)."""
    robots = sub.add_parser(name, help="the robot side (started by the benchmark)")
    robots.add_argument("--count", type=int, required=True)
    robots.add_argument("--connect", required=True)
    robots.add_argument("--scenario", choices=SCENARIOS, default="pileup")
    return robots
