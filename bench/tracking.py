"""Tracking benchmark: ``python -m bench tracking``.

The obstacle tracker (:mod:`service.core.tracking`) on the reports of a simulated 400-beam LiDAR (8
m range, no range noise: with noise the map filter below keeps the walls' returns) driving at 0.4
m/s through a 12 x 12 m hall whose walls are not filtered out (every beam returns: 400 returns per
report, the worst case; the navigator drops the map's own returns first), with four pillars and six
movers (three crossing at 0.3-0.5 m/s, two pacers, one random walker), at 10 Hz for 30 s of
simulated time.

Rows: time per report of every return (median, p90; wall clock and this process's CPU time, the
machine may be shared); then, on the returns the map does not have (the navigator's filter,
:class:`~service.core.nav.memory.ObstacleMemory`, which drops the walls' returns) as the navigator
feeds them: the movers' velocity error at the reports where a mover has kept its velocity for the
last second and its track is at least 1 s old (median, p90, max over movers and reports: each
mover's nearest track seen in that report), and the longest time a track away from every mover (a
pillar) was classified moving in a row. Targets: median <= 1 ms per report of 400 returns; velocity
error <= 0.1 m/s (p90); no static obstacle moving for more than 0.5 s.
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from bench.targets import Targets
from service.core import GridMap, Obstacle, RobotState
from service.core.nav.memory import ObstacleMemory
from service.core.tracking import Tracker
from service.sim import RangeSensor, SensorOptions, pacer, random_walker, through

DT, DURATION = 0.1, 30.0  # [s]
HALL, CELL = 12.0, 0.05  # [m]
BEAMS = 400


def _hall() -> GridMap:
    n = round(HALL / CELL)
    data = np.zeros((n, n), np.int8)
    data[:2], data[-2:], data[:, :2], data[:, -2:] = 100, 100, 100, 100
    return GridMap(data, CELL)


def _movers() -> list:
    until = DURATION + 1.0
    return [through([(3.0, 1.0), (3.0, 11.0)], 0.3, 0.25),
            through([(6.0, 11.0), (6.0, 1.0)], 0.4, 0.25, start=2.0),
            through([(9.0, 1.0), (9.0, 11.0)], 0.5, 0.3, start=4.0),
            pacer((1.5, 8.0), (10.5, 8.0), 0.4, 0.25, until),
            pacer((2.0, 3.5), (7.0, 3.5), 0.35, 0.2, until),
            random_walker((1.5, 1.5), (10.5, 10.5), 0.4, 0.25, until, seed=5)]


def _returns(obstacles: list[Obstacle]) -> np.ndarray:
    return np.array([(o.x, o.y, o.radius, o.vx, o.vy) for o in obstacles]).reshape(-1, 5)


def _constant(mover, t: float) -> bool:
    """Whether ``mover`` has kept one velocity over the last second before ``t``."""
    v = mover.at(np.array([t - 1.0, t - 0.5, t]))[1]
    return bool(np.all(np.abs(v - v[-1]) < 1e-9))


def main() -> int:
    grid = _hall()
    pillars = [Obstacle(4.5, 6.0, 0.3), Obstacle(7.5, 6.0, 0.3), Obstacle(2.0, 10.0, 0.4),
               Obstacle(10.0, 2.0, 0.4)]
    movers = _movers()
    sensor = RangeSensor(SensorOptions(n_beams=BEAMS, max_range=8.0, range_noise_std=0.0))
    memory = ObstacleMemory(grid, grid, None, 0.0)  # the navigator's filter of the map's returns
    every, unknown = Tracker(), Tracker()
    Tracker().update(np.array([(0, 0, 0.01, 0, 0), (0.01, 0, 0.01, 0, 0)]), 0.0)  # compiles
    wall, cpu, errors, sizes = [], [], [], []
    moving_since: dict[int, float] = {}
    born: dict[int, float] = {}  # when each track was first seen
    longest = 0.0
    for k in range(round(DURATION / DT)):
        t = k * DT
        pose = (1.0 + 0.4 * t / 3.0, 6.0 + 2.0 * math.sin(0.2 * t), 0.3 * t)
        now = [m.obstacle(t) for m in movers]
        scan = sensor.scan(grid, pose, [*pillars, *now])
        returns = _returns(scan.obstacles())
        sizes.append(len(returns))
        w0, c0 = time.perf_counter(), time.process_time()
        every.update(returns, t)
        cpu.append((time.process_time() - c0) * 1e3)
        wall.append((time.perf_counter() - w0) * 1e3)
        state = RobotState(pose[0], pose[1], pose[2], 0.4, 0.3, t)
        tracks = unknown.update(_returns(memory.sense(state, scan.obstacles(), t)), t)
        truth = np.array([(o.x, o.y) for o in now])
        for track in tracks.id:
            born.setdefault(int(track), t)
        for j, o in enumerate(now):
            d = np.hypot(*(tracks.position - truth[j]).T)
            if not len(d) or d.min() > 0.3 + o.radius:
                continue
            i = int(np.argmin(d))
            if t - born[int(tracks.id[i])] >= 1.0 and _constant(movers[j], t) \
                    and tracks.seen[i] == t:
                errors.append(float(np.hypot(tracks.velocity[i, 0] - o.vx,
                                             tracks.velocity[i, 1] - o.vy)))
        for i, track in enumerate(tracks.id):
            near_mover = np.min(np.hypot(*(truth - tracks.position[i]).T)) < 0.8
            if tracks.moving[i] and not near_mover:
                longest = max(longest, t - moving_since.setdefault(int(track), t) + DT)
            else:
                moving_since.pop(int(track), None)
    med, p90 = statistics.median(wall), float(np.percentile(wall, 90))
    e_med, e_p90 = statistics.median(errors), float(np.percentile(errors, 90))
    print(f"Obstacle tracker: {len(wall)} reports of {min(sizes)}-{max(sizes)} returns "
          f"(6 movers, 4 pillars, walls), simulated 400-beam LiDAR at 10 Hz")
    print(f"{'row':50}{'median':>10}{'p90':>10}{'max':>10}")
    print(f"{'time per report, every return [ms]':50}{med:>10.3f}{p90:>10.3f}{max(wall):>10.3f}")
    print(f"{'  CPU time of this process [ms]':50}{statistics.median(cpu):>10.3f}"
          f"{float(np.percentile(cpu, 90)):>10.3f}{max(cpu):>10.3f}")
    print(f"{'mover velocity error, 1 s at constant speed [m/s]':50}{e_med:>10.3f}{e_p90:>10.3f}"
          f"{max(errors):>10.3f}")
    print(f"{'longest static track moving (map filtered) [s]':50}{longest:>10.2f}")
    targets = Targets()
    targets.check("tracking time per report of 400 returns, median", med, "<=", 1.0, "ms")
    targets.check("mover velocity error after 1 s at constant speed, p90", e_p90, "<=", 0.1,
                  "m/s")
    targets.check("longest time a static obstacle is moving", longest, "<=", 0.5, "s")
    targets.print()
    return targets.exit_code()


if __name__ == "__main__":
    raise SystemExit(main())
