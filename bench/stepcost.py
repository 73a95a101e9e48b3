"""Where the control loop's CPU goes per robot-step: ``python -m bench.stepcost``.

A scenario of :mod:`bench.simfleet` (``--scenario``): the spread (``ROBOTS`` robots on the
warehouse, each its own start and goal, reporting the robots within 5 m as moving circles every
other period) or the pile-up (``bench zenoh``'s: every robot from scene 2's start to its goal,
reporting what its range sensor sees of the map, the walls' returns, every period), driven in
process and in simulated time: a real :class:`~service.control.ControlPlane` on a loopback Zenoh
session with ``drive_loop=False``, every robot :func:`bench.simfleet.simulated`'s differential
drive executing its latest command for a period; each period the robots' odometry and obstacle
reports are stored as the registry would on receipt (decoded there: counted apart, the Zenoh
callbacks' Python in the service), one :meth:`ControlLoop.step_once` runs, then the re-plans it
handed to the planning pool (run here, between passes, and counted apart); with ``--phases
P`` the odometry comes in ``P`` groups spread over the period (robot ``i`` in group ``i % P``,
as robots whose clocks are not synchronised), a pass after each. Every navigation
starts before the first period, or ``--stagger`` of them per period (as ``bench zenoh``'s main
thread starts them one by one while the loop drives the first). After ``--warmup`` periods
(``WARMUP``; the pile-up's crowd forms in the first: 0 measures it) it measures ``TICKS``
periods and prints the control loop thread's CPU time (``time.thread_time``, which a shared
machine disturbs less than wall time) per robot-step, split into the parts of a step (each part
timed around its method; indented parts are inside the one above them, with their calls per
robot-step; the DWA command's part is the kernel call of :mod:`service.core.dwa.step` with the
Python around it). ``--off``: fleet awareness off. ``--watched``: another
process (a replica, or a fleet dashboard: ``python -m bench.stepcost watch``) subscribes to
every robot's status and route ahead, so that they are encoded and sent (without it, no one
hears them and the channel skips them: :mod:`service.control.session`).

No Zenoh I/O threads, no robot process: this is the loop's own cost, not the service's total
(``bench zenoh spread`` measures that, by thread).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import gc
import math
import signal
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

import numpy as np

from bench import processes
from bench.simfleet import (
    ROBOT_RADIUS,
    SCENARIOS,
    SENSE_RANGE,
    Mission,
    pileup,
    simulated,
    spread_missions,
    warehouse,
)
from link.codec import encode
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from schemas.robot import Odometry, Pose2D, SensedObstacle, SensedObstacles
from service.control import ControlOptions, ControlPlane
from service.control.fleet import FleetTraffic, FleetView
from service.control.loop import ControlLoop, PassStats
from service.control.session import CommandChannel, NavigationSession
from service.control.simtime import ManualClock, ManualPool
from service.core import GridMap, Twist
from service.core.dwa.controller import DWAController
from service.core.nav.memory import ObstacleMemory
from service.core.nav.navigator import FusionNavigator
from service.core.tracking import Tracker
from service.sim import RangeSensor

ROBOTS = 50
PERIOD = 0.1  # [s]
WARMUP = 20
TICKS = 100
PARTS: tuple[tuple[type, str, str], ...] = (
    (NavigationSession, "step", "session step (all)"),
    (FusionNavigator, "step", "  navigator step"),
    (DWAController, "compute_command", "    DWA command"),
    (DWAController, "_step", "      rollouts, Va, critics, pick (one kernel)"),
    (FusionNavigator, "_sense", "    movers / tracking (_sense)"),
    (ObstacleMemory, "unknown", "      map filter, rays (memory.unknown)"),
    (ObstacleMemory, "_clear_seen_through", "        returns seen through"),
    (Tracker, "update", "      tracker update"),
    (ObstacleMemory, "remember", "      memory update (remember)"),
    (FusionNavigator, "_keep_aside", "    aside, yield speed (_keep_aside)"),
    (FusionNavigator, "_check_returns", "    blocked path check (_check_returns)"),
    (FusionNavigator, "_guard", "    collision guard"),
    (NavigationSession, "_sensed", "  its obstacle report (converted once)"),
    (NavigationSession, "_traffic", "  fleet view of the robot"),
    (FleetView, "outside", "  sensed returns on fleet robots dropped"),
    (NavigationSession, "_command", "  command (clip, JSON, put)"),
    (CommandChannel, "send", "    command: JSON, put"),
    (NavigationSession, "settle", "session settle (after the pass's commands)"),
    (NavigationSession, "_status", "  status: model"),
    (CommandChannel, "publish_status", "  status: JSON, put"),
    (CommandChannel, "publish_route", "  route: model, JSON, put"),
    (FleetTraffic, "refresh", "fleet views + traffic rule (per map)"),
    (FleetTraffic, "prepare", "  of it ahead, after the steps (per map)"),
)
COUNTED: tuple[tuple[type, str, str, str], ...] = (
    (FusionNavigator, "_evade", "    evasion (navigator._evade)", "evasions"),
    (FusionNavigator, "replan", "    re-plan asked (navigator.replan)", "re-plans asked"),
)
"""Parts timed and counted: owner, method, label, the count's name."""
JOBS = "pool jobs"
DECODING = "decoding on receipt (callbacks' Python, no pass)"
"""The registry's storing of each period's odometry and obstacle reports (decoded there)."""


def timed(spent: dict[str, float], owner: type, name: str, label: str,
          calls: str | None = None) -> Callable[[], None]:
    """Wrap ``owner.name`` to add its thread CPU time to ``spent[label]`` (and one per call to
    ``spent[calls]``, when given); returns the undo."""
    original = getattr(owner, name)

    @functools.wraps(original)
    def call(*args: Any, **kwargs: Any) -> Any:
        t0 = time.thread_time()
        try:
            return original(*args, **kwargs)
        finally:
            spent[label] += time.thread_time() - t0
            if calls is not None:
                spent[calls] += 1

    setattr(owner, name, call)
    return lambda: setattr(owner, name, original)


Sense = Callable[[dict[str, list[float]], int], dict[str, list[SensedObstacle]]]
"""The obstacle reports of a period: robot poses ``[x, y, theta, v, omega]`` and the period's
number -> the robots that report this period and what each reports."""


@contextlib.contextmanager
def collections(spent: dict[str, float], passing: list[bool]) -> Any:
    """While open, the garbage collections into ``spent``: their count and thread CPU [s],
    apart for those that ran while ``passing[0]`` (inside a control loop pass: :func:`passing`)
    and between."""
    started = [0.0]

    def on(phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            started[0] = time.thread_time()
            return
        where = "in passes" if passing[0] else "between passes"
        spent[f"gc {where}"] += 1
        spent[f"gc {where} cpu"] += time.thread_time() - started[0]

    gc.callbacks.append(on)
    try:
        yield
    finally:
        gc.callbacks.remove(on)


def passing(loop: ControlLoop, flag: list[bool]) -> None:
    """``flag[0]`` true while ``loop`` is inside a pass (its ``_pass``, within
    :meth:`~ControlLoop.step_once`'s bookkeeping)."""
    real = loop._pass

    def inside() -> PassStats:
        flag[0] = True
        try:
            return real()
        finally:
            flag[0] = False

    loop._pass = inside  # type: ignore[method-assign]


def spread_sensing(poses: dict[str, list[float]], tick: int) -> dict[str, list[SensedObstacle]]:
    """The spread's robots report the others within ``SENSE_RANGE`` as moving circles, each
    robot every other period (staggered)."""
    ids = list(poses)
    xy = np.array([p[:2] for p in poses.values()])
    d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    np.fill_diagonal(d, math.inf)
    return {rid: [SensedObstacle(x=p[0], y=p[1], radius=ROBOT_RADIUS, vx=p[3] * math.cos(p[2]),
                                 vy=p[3] * math.sin(p[2]))
                  for p in (poses[ids[j]] for j in np.flatnonzero(d[i] <= SENSE_RANGE))]
            for i, rid in enumerate(ids) if (tick + i) % 2 == 0}


def scan_sensing(grid: GridMap) -> Sense:
    """The pile-up's robots report what their range sensor sees of ``grid`` (the map's walls:
    the robots are not in the sensor's world, as in :func:`~bench.simfleet.drive_robots`),
    every robot every period."""
    sensor = RangeSensor()

    def sense(poses: dict[str, list[float]], tick: int) -> dict[str, list[SensedObstacle]]:
        return {rid: [SensedObstacle(x=o.x, y=o.y, radius=o.radius)
                      for o in sensor.scan(grid, (p[0], p[1], p[2])).obstacles()]
                for rid, p in poses.items()}
    return sense


def scenario(name: str, robots: int) -> tuple[GridMap, list[Mission], str | None, Sense]:
    """``name``'s map, missions, map id and sensing (module docstring)."""
    if name == "pileup":
        grid, missions = pileup(robots)
        return grid, missions, None, scan_sensing(grid)
    return warehouse(), spread_missions(robots), "warehouse", spread_sensing


def run(robots: int = ROBOTS, aware: bool = True, ticks: int = TICKS,
        watched: bool = False, name: str = "spread", warmup: int = WARMUP,
        stagger: int = 0, phases: int = 1) -> None:
    clock, pool = ManualClock(), ManualPool()
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    plane = ControlPlane(ZenohSettings(listen=endpoint),
                         options=ControlOptions(control_rate=1 / PERIOD,
                                                fleet_awareness=aware),
                         clock=clock, drive_loop=False, plans=pool)
    grid, missions, map_id, sense = scenario(name, robots)
    sims = dict(zip((f"b{i}" for i in range(robots)), simulated(grid, [m[0] for m in missions]),
                    strict=True))
    poses = {rid: [*m[0], 0.0, 0.0] for rid, m in zip(sims, missions, strict=True)}

    def report(tick: int, group: int = 0, groups: int = 1) -> None:
        reports = sense(poses, tick)
        payloads = []
        for rid, (x, y, theta, v, w) in list(poses.items())[group::groups]:
            rec = plane.registry.record(rid)
            assert rec is not None
            payloads.append((rec, "odom", encode(Odometry(stamp=time.time(), pose=Pose2D(
                x=x, y=y, theta=theta), v=v, omega=w, footprint=ROBOT_RADIUS))))
            if rid in reports:
                payloads.append((rec, "obstacles", encode(SensedObstacles(
                    stamp=time.time(), obstacles=reports[rid]))))
        t0 = time.thread_time()
        for rec, name, payload in payloads:
            rec.store(name, payload, clock.now)
        spent[DECODING] += time.thread_time() - t0

    waiting = list(enumerate(poses))

    def start(n: int) -> None:
        for i, rid in waiting[:n]:
            plane.navigate(rid, grid, missions[i][1], map_id=map_id)
        del waiting[:n]

    def period(tick: int) -> int:
        if waiting:
            start(stagger)
        for rid, sim in sims.items():
            last = plane.channel(rid).last
            command = Twist(last.linear.x, last.angular.z) if last is not None else Twist()
            s = sim.step(command, PERIOD).state
            poses[rid][:] = s.x, s.y, s.theta, s.v, s.omega
        stepped = 0
        for group in range(phases):  # robot i's odometry at (i % phases) / phases periods
            clock.now += PERIOD / phases
            report(tick, group, phases)
            t0 = time.thread_time()
            stepped += plane.loop.step_once().stepped
            spent["control loop pass (all)"] += time.thread_time() - t0
        t0 = time.thread_time()
        spent[JOBS] += pool.run_all()
        spent["re-plans (the pool's jobs)"] += time.thread_time() - t0
        return stepped

    spent: dict[str, float] = defaultdict(float)
    inside = [False]
    passing(plane.loop, inside)
    undo = [timed(spent, *part, calls=f"{part[2]} calls") for part in PARTS]
    undo += [timed(spent, *part, calls=calls) for *part, calls in COUNTED]
    try:
        with plane, contextlib.ExitStack() as stack, collections(spent, inside):
            if watched:
                watcher = processes.start_ready(["-m", "bench.stepcost", "watch", "--connect",
                                                 endpoint], "the watcher")
                stack.callback(processes.stop, watcher)
                time.sleep(0.5)  # its subscriptions reach the plane's session
            report(0)
            t0 = time.thread_time()
            start(stagger or robots)
            started = time.thread_time() - t0
            for k in range(warmup):
                period(k)
            spent.clear()
            plane.loop.measure = True
            costs0 = dataclasses.replace(plane.loop.costs)
            steps = sum(period(k) for k in range(ticks))
            costs = plane.loop.costs
            sessions = plane.loop.sessions()
    finally:
        for restore in undo:
            restore()
    print(f"{name}, {robots} robots, fleet awareness {'on' if aware else 'off'}, status and "
          f"routes {'heard by another session' if watched else 'heard by no one'}, {ticks} "
          f"periods in simulated time after {warmup}: control loop thread CPU per robot-step "
          f"(the {robots} navigations started in {1e3 * started:.1f} ms)")
    print(f"{'part':50}{'ms':>8}{'calls/step':>12}")
    for label in ("control loop pass (all)", *(p[2] for p in PARTS), *(p[2] for p in COUNTED),
                  "re-plans (the pool's jobs)", DECODING):
        calls = spent.get(f"{label} calls")
        print(f"{label:50}{1e3 * spent[label] / max(1, steps):>8.3f}"
              + ("" if calls is None else f"{calls / max(1, steps):>12.2f}"))
    print("per 100 robot-steps: " + ", ".join(
        f"{calls} {100 * spent[calls] / max(1, steps):.1f}" for *_, calls in COUNTED)
        + f", {JOBS} {100 * spent[JOBS] / max(1, steps):.1f}; at the end "
        + ", ".join(f"{n} {mode}" for mode, n in sorted(modes(sessions).items())))
    fleet, ahead, view, step, publish, settle = (
        1e3 * (getattr(costs, k) - getattr(costs0, k)) / ticks
        for k in ("fleet", "ahead", "view", "navigate", "publish", "settle"))
    steps_ms = view + step + publish
    odometry = "in one burst" if phases == 1 else f"in {phases} groups, a pass each"
    print(f"per tick (every robot's odometry {odometry}), thread CPU [ms]: fleet gathered in "
          f"the pass before the first step {fleet:.3f}, the {robots} steps {steps_ms:.3f} "
          f"(views {view:.3f}, navigators {step:.3f}, commands {publish:.3f}): the last "
          f"robot's odometry -> command {(fleet + steps_ms) / phases:.3f} (per pass); then "
          f"the statuses, routes and records {settle:.3f}, the fleet gathered ahead "
          f"{ahead:.3f}")
    print("garbage collections per tick: " + ", ".join(
        f"{where} {spent[f'gc {where}'] / ticks:.2f} ({1e3 * spent[f'gc {where} cpu'] / ticks:.3f}"
        " ms)" for where in ("in passes", "between passes")))


def modes(sessions: list[NavigationSession]) -> dict[str, int]:
    """How many of ``sessions`` are in each navigation state (``paused`` split by reason)."""
    out: dict[str, int] = defaultdict(int)
    for s in sessions:
        st = s.navigator.status
        out[f"{st.state}" + (f" ({st.reason})" if st.reason else "")] += 1
    return out


def watch(connect: str) -> None:
    """The watcher: subscribe to every robot's status and route ahead (and read each) until
    SIGTERM."""
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    keys = KeySpace()
    with open_session(ZenohSettings(connect=connect)) as session:
        for key in (keys.status("*"), keys.route("*")):
            session.declare_subscriber(key, lambda sample: sample.payload.to_bytes())
        while not session.info.peers_zid():
            time.sleep(0.01)
        print("ready", flush=True)
        stop.wait()


if __name__ == "__main__":
    cli = argparse.ArgumentParser(prog="python -m bench.stepcost")
    cli.add_argument("--robots", type=int, default=ROBOTS)
    cli.add_argument("--scenario", choices=SCENARIOS, default="spread",
                     help="pileup: bench.zenoh's (scene 2, one start and goal, range scans)")
    cli.add_argument("--ticks", type=int, default=TICKS)
    cli.add_argument("--warmup", type=int, default=WARMUP, help="periods before the measured")
    cli.add_argument("--stagger", type=int, default=0,
                     help="navigations started per period (0: all before the first)")
    cli.add_argument("--phases", type=int, default=1,
                     help="the odometry in this many groups over the period (robot i in group "
                          "i %% phases, a pass after each; 1: every robot at once)")
    cli.add_argument("--off", action="store_true", help="fleet awareness off")
    cli.add_argument("--watched", action="store_true",
                     help="another process subscribes to the statuses and routes")
    cli.add_argument("mode", nargs="?", choices=("watch",), help="run the watcher")
    cli.add_argument("--connect", help="the watcher's endpoint")
    args = cli.parse_args()
    if args.mode == "watch":
        watch(args.connect)
    else:
        run(args.robots, not args.off, args.ticks, args.watched, args.scenario, args.warmup,
            args.stagger, args.phases)
