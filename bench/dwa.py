"""DWA control-step benchmarks: ``python -m bench dwa``.

1. One control step of :class:`DWAController` with the default sampling (20 x 20 samples, 3 s
   horizon) on a 500 x 500 map (0.05 m cells, random rectangles) along a planned path, 20 sensed
   obstacles (the 20 nearest of 200 circles, some moving), >= 200 closed-loop steps; plus a
   worst case where all 20 obstacles are within reach of the horizon. Target: median <= 1 ms.
2. Against PythonRobotics' ``dwa_control`` on its own default scenario (its obstacle list, start,
   goal, circle robot, config) at the same samples per step: the peer drives its own closed loop
   and both controllers are timed on the very same states, each call repeated ``REPEATS`` times
   and the best kept (both sides alike, against the noise of a shared machine). The peer is not
   a package: it is imported from ``$PYTHONROBOTICS_DIR/PathPlanning/DynamicWindowApproach`` and
   skipped with a note when absent. Target: >= 50x faster.

Times are wall clock (``perf_counter``) and, in brackets, CPU time of this process
(``process_time``), which is less disturbed when the machine is shared. The targets (on wall
clock) are printed after the table (:mod:`bench.targets`); the exit status is 1 when one is not
met, and the peer's target is "skipped" when PythonRobotics is absent.
"""

from __future__ import annotations

import importlib
import math
import os
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType

import numpy as np

from bench.targets import Targets
from service.core import GridMap, Obstacle, RobotState, plan
from service.core.dwa import DWAController, DWAOptions

PEER_ENV = "PYTHONROBOTICS_DIR"
PEER_SUBDIR = Path("PathPlanning") / "DynamicWindowApproach"
PEER_STEPS = 80
REPEATS = 3
STEP_TARGET_MS, SPEEDUP_TARGET = 1.0, 50.0


class Timer:
    """Collects per-call wall and CPU times [ms]."""

    def __init__(self) -> None:
        self.wall: list[float] = []
        self.cpu: list[float] = []

    def __call__(self, fn: Callable[[], object], repeats: int = 1) -> object:
        """Call ``fn`` ``repeats`` times; record the best wall and CPU time; return its result."""
        walls, cpus = [], []
        for _ in range(repeats):
            w0, c0 = time.perf_counter(), time.process_time()
            out = fn()
            cpus.append((time.process_time() - c0) * 1e3)
            walls.append((time.perf_counter() - w0) * 1e3)
        self.wall.append(min(walls))
        self.cpu.append(min(cpus))
        return out

    def median(self) -> tuple[float, float]:
        return float(np.median(self.wall)), float(np.median(self.cpu))

    def p90(self) -> float:
        return float(np.percentile(self.wall, 90))


def unicycle(x: float, y: float, th: float, v: float, w: float, dt: float) -> tuple[float, ...]:
    """Exact arc of a constant ``(v, w)`` for ``dt``."""
    half = 0.5 * w * dt
    chord = v * dt * float(np.sinc(half / np.pi))
    return x + chord * math.cos(th + half), y + chord * math.sin(th + half), th + w * dt


# ------------------------------------------------------------------ 1. large map
def large_map(seed: int = 7) -> GridMap:
    rng = np.random.default_rng(seed)
    data = np.zeros((500, 500), np.int8)
    for _ in range(60):
        x, y = rng.integers(0, 480, 2)
        w, h = rng.integers(5, 40, 2)
        data[y:y + h, x:x + w] = 100
    data[:40, :40] = 0  # start and goal corners free
    data[-40:, -40:] = 0
    return GridMap(data, 0.05)


def world_obstacles(grid: GridMap, n: int, seed: int = 3) -> list[Obstacle]:
    """``n`` circles on free cells away from the start corner; every third one moving."""
    rng = np.random.default_rng(seed)
    free = np.argwhere(grid.clearance > 0.3)
    out: list[Obstacle] = []
    while len(out) < n:
        cy, cx = free[rng.integers(len(free))]
        x, y = grid.cell_to_world(cx, cy)
        if math.hypot(x - 1.0, y - 1.0) < 2.0:
            continue
        vx, vy = (rng.uniform(-0.3, 0.3, 2) if len(out) % 3 == 0 else (0.0, 0.0))
        out.append(Obstacle(x, y, float(rng.uniform(0.05, 0.25)), float(vx), float(vy)))
    return out


def sensed(world: list[Obstacle], t: float, x: float, y: float, k: int = 20) -> list[Obstacle]:
    """The ``k`` obstacles nearest to ``(x, y)`` at time ``t``, moved to that time."""
    now = [Obstacle(o.x + o.vx * t, o.y + o.vy * t, o.radius, o.vx, o.vy) for o in world]
    d = [math.hypot(o.x - x, o.y - y) for o in now]
    return [now[i] for i in np.argsort(d)[:k]]


def bench_large_map(targets: Targets, steps: int = 300) -> list[tuple[str, ...]]:
    grid = large_map()
    options = DWAOptions()
    path = plan(grid, (1.0, 1.0), (24.0, 24.0), robot_radius=options.robot_radius,
                safety_margin=options.safety_margin).smoothed
    world = world_obstacles(grid, 200)
    ctl = DWAController(grid, options)
    ctl.new_path(path)
    x, y, th, v, w, t = 1.0, 1.0, math.atan2(path[1, 1] - 1.0, path[1, 0] - 1.0), 0.0, 0.0, 0.0
    loop, admissible = Timer(), []
    for _ in range(steps):
        obstacles = sensed(world, t, x, y)
        state = RobotState(x, y, th, v, w, t)
        cmd = loop(lambda s=state, o=obstacles: ctl.compute_command(s, o))
        v, w = cmd.linear_x, cmd.angular_z
        admissible.append(ctl.last.n_admissible)
        x, y, th = unicycle(x, y, th, v, w, options.dt)
        t += options.dt
    # worst case: the same state, all 20 obstacles within the horizon's reach and moving
    rng = np.random.default_rng(5)
    state = RobotState(1.0, 1.0, 0.7, 0.3, 0.1)
    ctl.new_path(path)
    near = [Obstacle(1.0 + float(r * math.cos(a)), 1.0 + float(r * math.sin(a)), 0.1,
                     float(vx), float(vy))
            for r, a, vx, vy in zip(rng.uniform(0.8, 2.0, 20), rng.uniform(0, 2 * np.pi, 20),
                                    rng.uniform(-0.3, 0.3, 20), rng.uniform(-0.3, 0.3, 20),
                                    strict=True)]
    worst = Timer()
    for _ in range(steps):
        worst(lambda: ctl.compute_command(state, near))
    n = options.n_samples
    rows = [("closed loop, 20 nearest of 200", n, steps, loop,
             f"admissible median {int(np.median(admissible))}"),
            ("worst case, 20 within reach", n, steps, worst, "")]
    for name, _, _, tm, _ in rows:
        targets.check(f"median control step, {name}", tm.median()[0], "<=",
                      STEP_TARGET_MS, "ms")
    return [(name, str(samples), str(k), *fmt_ms(tm), f"<= {STEP_TARGET_MS:g} ms", note)
            for name, samples, k, tm, note in rows]


def fmt_ms(timer: Timer) -> tuple[str, str]:
    wall, cpu = timer.median()
    return f"{wall:.3f} [{cpu:.3f}]", f"{timer.p90():.3f}"


# ------------------------------------------------------------------ 2. PythonRobotics
def load_peer() -> ModuleType | None:
    root = os.environ.get(PEER_ENV)
    folder = Path(root) / PEER_SUBDIR if root else None
    if folder is None or not (folder / "dynamic_window_approach.py").is_file():
        return None
    import matplotlib

    matplotlib.use("Agg")
    sys.path.insert(0, str(folder))
    try:
        module = importlib.import_module("dynamic_window_approach")
    finally:
        sys.path.remove(str(folder))
    module.show_animation = False
    return module


def peer_counts(peer: ModuleType, state: np.ndarray) -> tuple[int, int]:
    """The peer's own number of ``v`` and ``omega`` samples at ``state``."""
    cfg = peer.config
    dw = peer.calc_dynamic_window(state, cfg)
    return (len(np.arange(dw[0], dw[1], cfg.v_resolution)),
            len(np.arange(dw[2], dw[3], cfg.yaw_rate_resolution)))


def peer_options(peer: ModuleType, v_samples: int, w_samples: int) -> DWAOptions:
    """The peer's config as :class:`DWAOptions` (same limits, horizon, step and robot)."""
    cfg = peer.config
    return DWAOptions(
        max_speed=cfg.max_speed, min_speed=cfg.min_speed, max_yaw_rate=cfg.max_yaw_rate,
        max_accel=cfg.max_accel, max_decel=cfg.max_accel, max_yaw_accel=cfg.max_delta_yaw_rate,
        max_yaw_decel=cfg.max_delta_yaw_rate, dt=cfg.dt, predict_time=cfg.predict_time,
        sim_step=cfg.dt, v_samples=v_samples, w_samples=w_samples, robot_radius=cfg.robot_radius,
        safety_margin=0.0, goal_decel=100.0, lookup_resolution=0.1)


def peer_states(peer: ModuleType, goal: np.ndarray, steps: int,
                timer: Timer) -> Iterator[np.ndarray]:
    """The peer's own closed loop (its ``main`` without plotting), timing ``dwa_control``."""
    cfg = peer.config
    cfg.robot_type = peer.RobotType.circle
    x = np.array([0.0, 0.0, math.pi / 8.0, 0.0, 0.0])
    for _ in range(steps):
        yield x.copy()
        u, _ = timer(lambda s=x: peer.dwa_control(s.copy(), cfg, goal, cfg.ob), REPEATS)
        x = peer.motion(x, u, cfg.dt)
        if math.hypot(x[0] - goal[0], x[1] - goal[1]) <= cfg.robot_radius:
            return


def bench_peer(peer: ModuleType, targets: Targets) -> tuple[list[tuple[str, ...]], str]:
    goal = np.array([10.0, 10.0])
    obstacles = [Obstacle(float(ox), float(oy)) for ox, oy in peer.config.ob]
    # an empty map much larger than the scenario: only the peer's point obstacles matter
    grid = GridMap(np.zeros((400, 400), np.int8), 0.1, (-15.0, -15.0, 0.0))
    theirs, ours = Timer(), Timer()
    controllers: dict[tuple[int, int], DWAController] = {}
    counts = []
    for s in peer_states(peer, goal, PEER_STEPS, theirs):
        nv, nw = peer_counts(peer, s)
        counts.append(nv * nw)
        ctl = controllers.get((nv, nw))
        if ctl is None:
            ctl = controllers[(nv, nw)] = DWAController(grid, peer_options(peer, nv, nw))
            ctl.new_path(goal[None])
        state = RobotState(*(float(c) for c in s))
        ours(lambda c=ctl, st=state: c.compute_command(st, obstacles), REPEATS)
    samples = f"{np.mean(counts):.0f} (mean)"
    n = len(theirs.wall)
    ratio_wall = theirs.median()[0] / ours.median()[0]
    ratio_cpu = theirs.median()[1] / ours.median()[1]
    best = f"best of {REPEATS}"
    targets.check("DWAController vs PythonRobotics dwa_control, same states", ratio_wall, ">=",
                  SPEEDUP_TARGET, "x")
    rows = [("PythonRobotics dwa_control", samples, str(n), *fmt_ms(theirs), "peer", best),
            ("fusionnav DWAController", samples, str(n), *fmt_ms(ours),
             f">= {SPEEDUP_TARGET:g}x",
             f"{best}; {ratio_wall:.0f}x faster [{ratio_cpu:.0f}x CPU]")]
    return rows, closed_loop_on_peer_scenario(peer, goal, obstacles, grid)


def closed_loop_on_peer_scenario(peer: ModuleType, goal: np.ndarray,
                                 obstacles: list[Obstacle], grid: GridMap) -> str:
    """Our controller (its default 20 x 20 sampling, the peer's limits) drives the peer's
    scenario to the goal: steps and closest approach to an obstacle centre."""
    cfg = peer.config
    ctl = DWAController(grid, peer_options(peer, 20, 20))
    ctl.new_path(goal[None])
    x, y, th, v, w = 0.0, 0.0, math.pi / 8.0, 0.0, 0.0
    closest = math.inf
    for k in range(1000):
        cmd = ctl.compute_command(RobotState(x, y, th, v, w), obstacles)
        v, w = cmd.linear_x, cmd.angular_z
        x, y, th = unicycle(x, y, th, v, w, cfg.dt)
        closest = min(closest, min(math.hypot(x - o.x, y - o.y) for o in obstacles))
        if math.hypot(x - goal[0], y - goal[1]) <= cfg.robot_radius:
            return (f"our 20x20 controller on the peer's scenario: goal reached in {k + 1} steps, "
                    f"closest obstacle centre {closest:.2f} m (robot radius {cfg.robot_radius} m)")
    return "our 20x20 controller on the peer's scenario: goal NOT reached in 1000 steps"


# ------------------------------------------------------------------ table
HEADER = ("case", "samples/step", "steps", "median ms [cpu]", "p90 ms", "target", "note")


def print_table(rows: list[tuple[str, ...]]) -> None:
    table = [HEADER, *rows]
    widths = [max(len(r[i]) for r in table) for i in range(len(HEADER))]
    for i, row in enumerate(table):
        print("  ".join(cell.ljust(width) for cell, width in zip(row, widths, strict=True)))
        if i == 0:
            print("  ".join("-" * width for width in widths))


def main() -> int:
    """Print the table and the targets; 1 when a target is missed."""
    targets = Targets()
    rows = bench_large_map(targets)
    peer = load_peer()
    note = (f"PythonRobotics skipped: set {PEER_ENV} to a checkout containing "
            f"{PEER_SUBDIR}/dynamic_window_approach.py")
    if peer is not None:
        peer_rows, note = bench_peer(peer, targets)
        rows += peer_rows
    else:
        targets.check("DWAController vs PythonRobotics dwa_control, same states", None, ">=",
                      SPEEDUP_TARGET, "x")
    print("DWA control step (500x500 map at 0.05 m; default 20x20 samples, 3 s horizon)")
    print_table(rows)
    print(note)
    return targets.report()


if __name__ == "__main__":
    sys.exit(main())
