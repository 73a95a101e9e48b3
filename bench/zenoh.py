"""Zenoh robot-link benchmark: the service's control plane in this process, simulated robots in a
separate process (``python -m bench.zenoh fleet``), peer to peer on loopback.

1. Command latency, service publish -> robot receive, at 10 Hz with one robot driving scene 2
   (wall-clock stamps, same host); target p99 <= 2 ms. Peer: a bare Zenoh ``put`` -> callback
   of the same JSON size at the same rate between the same two sessions.
2. Odometry in -> command out inside the service (receive callback to command published, the
   navigator step included), with 1 and with ``FLEETS`` robots; target p99 <= 5 ms at 1 robot.
3. Robots per service process at 10 Hz: ``FLEETS`` simulated robots navigating at once (all in
   one robot process, so the two processes share the host's cores); target: 50 robots with
   under 1 % of control periods missed (a period is missed when no command went out in it).
4. The live feed's cost: 10 robots with ``VIEWERS`` viewers on ``GET /v1/live`` (uvicorn in the
   service process, as in ``fusionnav serve``; the viewers, HTTP clients reading and parsing
   every frame, in a process of their own as browsers would be); target: under 0.5 % of control
   periods missed. ``python -m bench.zenoh viewers --count 10 --viewers 3`` runs only this,
   with and without viewers.

5. The spread scenario (:mod:`bench.simfleet`): ``SPREAD`` robots on a warehouse map with shelf
   aisles, each with its own start and goal, reporting the robots within 5 m as moving circles;
   with fleet awareness on and (the peer) off in the same run: missed periods, odometry ->
   command at the robot p50/p99, service CPU per robot-step (this process's CPU time over the
   commands sent), the fleet view + traffic rule time per control period, arrivals and
   contacts. Targets at 50 robots: < 0.5 % missed and p99 <= 20 ms (on and off), CPU <= 0.5 ms
   per robot-step. At 50 robots and more a third row, labelled ``10 phases``, has fleet
   awareness on and the robots' odometry at ``PHASES`` phases spread over the period (robot
   ``i`` at ``(i % PHASES) / PHASES`` periods: independent robots, whose clocks are not
   synchronised; a phase per robot, 50 sleeps a tick in the one robot process, gave about one
   pass a second, the robots apparently lost, on a host at load 20-27) instead of the fleet
   process's one burst: where the burst row's p99 is the wait of the last robot of a burst
   for the 49 stepped before it, this row shows what a robot waits when the loop steps each
   robot soon after its own odometry (:mod:`service.control.loop`). The targets are checked
   on the burst rows and, the p99, on that row too. ``python -m bench.zenoh spread`` runs only this.

6. The spread scenario through ``fusionnav serve --control-workers W`` (:mod:`service.workers`):
   the real service as processes (the HTTP front and W worker processes on a SQLite store in a
   temporary directory), every robot navigated through the front's HTTP API, ``WORKER_ROBOTS``
   robots x ``WORKER_COUNTS`` workers (0: ``serve`` drives them itself): control periods missed
   (heard on Zenoh: the periods each robot drove in the measured window, its final status's
   ``elapsed`` for one that ended in it, less the commands it was sent), odometry -> command at
   the robot p50/p99, service CPU per robot-step (the front's and the
   workers' CPU time over the steps of the window, and the front's share of it: it routes every
   message between the robots and the workers), the robots driven (a navigation whose takeover
   failed is left out of the figures), lost (failed ``ROBOT_LOST``: odometry older than 0.5 s)
   and arrived. Targets: 100 robots over 2 workers < 1 %
   missed, 50 robots in one process (0 workers) < 0.5 %. ``python -m bench.zenoh workers``
   runs only this (``--quick``: the target rows, 15 s).

The targets are printed after the tables (:mod:`bench.targets`); the exit status is 1 when one
is not met.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import zenoh

from bench import processes, stepcost
from bench.simfleet import RATE, drive_robots, robots_parser, spread_missions, warehouse
from bench.targets import Targets
from link.codec import JSON, decode, encode
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from schemas.robot import NavigationStatus, Vector3, VelocityCommand
from service.control import ControlOptions, ControlPlane, NavigationSession, NoOdometry
from service.control.fleet import FleetTraffic, FleetView
from service.control.loop import LoopCosts
from service.core import GridMap
from service.core.scenes import make_scene

if TYPE_CHECKING:
    import httpx

PHASES = 10
"""The out-of-phase row's phases (50 robots: 5 every 10 ms)."""
FLEETS = (10, 25, 50)
SPREAD = (1, 10, 50, 100)
SPREAD_SECONDS = 30.0
LATENCY_SECONDS = 30.0
FLEET_SECONDS = 15.0
VIEWERS = 3
WORKER_ROBOTS = (1, 10, 50, 100)
WORKER_COUNTS = (0, 1, 2)
WORKER_SECONDS = 30.0
FINAL = ("succeeded", "failed", "cancelled")
RAW_KEY = "bench/raw"
KEYS = KeySpace()


# ---------------------------------------------------------------------------- robot process
def run_fleet(count: int, connect: str, seed: int, scenario: str = "pileup",
              phases: int = 1) -> None:
    """The robot side: ``count`` simulated robots ``b0..`` of ``scenario`` on one session,
    stepped in one loop at ``RATE``; records the one-way delay of every command and raw message
    and each odometry -> command delay (``odom``: from just before an odometry is published to
    the first command that answers it, the one whose ``odom_stamp`` is that odometry's stamp);
    ``next``, for comparison, the delay to the next command after an odometry whatever it
    answers (a late service's command answers an older odometry); prints the delays and the
    robots' contacts as JSON on SIGTERM. ``phases``: :func:`~bench.simfleet.drive_robots`'s."""
    delays: dict[str, list[float]] = {"cmd": [], "raw": [], "odom": [], "next": []}
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    sent: dict[str, dict[float, float]] = {}  # robot -> odometry stamp -> monotonic send time
    latest: dict[str, float] = {}  # robot -> send time of its latest odometry not yet followed
    lock = threading.Lock()

    def on_stamp(robot_id: str, stamp: float) -> None:
        now = time.monotonic()
        with lock:
            stamps = sent.setdefault(robot_id, {})
            stamps[stamp] = latest[robot_id] = now
            if len(stamps) > 64:  # never answered (the robot was not navigating)
                del stamps[next(iter(stamps))]

    def on_command(sample: zenoh.Sample) -> None:
        received, now = time.time(), time.monotonic()
        cmd = decode(sample.payload.to_bytes(), VelocityCommand)
        delays["cmd"].append(received - cmd.stamp)
        rid = KEYS.robot_id_of(str(sample.key_expr))
        if rid is None:
            return
        with lock:
            odom = latest.pop(rid, None)
            if odom is not None:
                delays["next"].append(now - odom)
            stamps = sent.get(rid, {})
            answered = stamps.pop(cmd.odom_stamp, None) if cmd.odom_stamp is not None else None
            for older in [s for s in stamps if cmd.odom_stamp is not None and s < cmd.odom_stamp]:
                del stamps[older]  # skipped: the service stepped on a newer one
        if answered is not None:
            delays["odom"].append(now - answered)

    def on_raw(sample: zenoh.Sample) -> None:
        received = time.time()
        delays["raw"].append(received - json.loads(sample.payload.to_bytes())["stamp"])

    with open_session(ZenohSettings(connect=connect)) as session:
        session.declare_subscriber(KEYS.cmd_vel("*"), on_command)
        session.declare_subscriber(RAW_KEY, on_raw)
        stats = drive_robots(session, [f"b{i}" for i in range(count)], stop, seed=seed,
                             scenario=scenario, on_stamp=on_stamp, phases=phases)
    print(json.dumps({**delays, **stats}), flush=True)


# ---------------------------------------------------------------------------- service side
def start_fleet(count: int, endpoint: str, scenario: str = "pileup",
                phases: int = 1) -> subprocess.Popen[str]:
    return processes.start_ready(["-m", "bench.zenoh", "fleet", "--count", str(count),
                                  "--connect", endpoint, "--scenario", scenario,
                                  "--phases", str(phases)], "the robot fleet")


def stop_fleet(proc: subprocess.Popen[str]) -> dict:
    return processes.last_json(processes.stop(proc))


def run_viewers(url: str, count: int) -> None:
    """The viewer side: ``count`` HTTP clients reading and parsing every frame of ``url``
    (``/v1/live``) in threads; prints the frames each got as JSON on SIGTERM."""
    import httpx

    frames = [0] * count
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    def watch(i: int) -> None:
        while not stop.is_set():
            try:
                with httpx.stream("GET", url, timeout=10) as response:
                    if response.status_code != 200:  # a bug, not a hiccup: no retry storm
                        print(f"viewer {i}: HTTP {response.status_code}", file=sys.stderr)
                        return
                    for line in response.iter_lines():
                        if line.startswith("data:"):
                            json.loads(line[5:])
                            frames[i] += 1
                        if stop.is_set():
                            return
            except httpx.TransportError:
                time.sleep(0.1)

    for i in range(count):
        threading.Thread(target=watch, args=(i,), daemon=True).start()
    print("ready", flush=True)
    stop.wait()
    print(json.dumps(frames), flush=True)


@contextlib.contextmanager
def viewers(plane: ControlPlane, count: int) -> Iterator[Callable[[], list[float]]]:
    """The live feed over ``plane`` served by uvicorn at ``/v1/live`` in this process, with
    ``count`` viewers reading it from another process; yields a function that stops the
    viewers and returns the frames per second each got."""
    if count == 0:
        yield list
        return
    import uvicorn
    from fastapi import FastAPI

    from service.api.auth import Authenticator
    from service.api.routes.viewer import live_router
    from service.control.feed import LiveFeed

    feed = LiveFeed(plane).start()
    app = FastAPI()
    app.include_router(live_router)
    app.state.feed, app.state.auth = feed, Authenticator(None)  # open, as on loopback
    port = free_tcp_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port,
                                           log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    proc = processes.start_ready(["-m", "bench.zenoh", "watch", "--count", str(count), "--url",
                                  f"http://127.0.0.1:{port}/v1/live"], "the viewers")
    started = time.monotonic()

    def finish() -> list[float]:
        out = processes.stop(proc, timeout=30)
        seconds = time.monotonic() - started
        return [n / seconds for n in processes.last_json(out)]

    try:
        yield finish
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        server.should_exit = True
        feed.stop()
        thread.join(10)


def drive(count: int, seconds: float, raw: bool,
          viewer_count: int = 0) -> tuple[dict, list, list[float]]:
    """Navigate ``count`` robots on scene 2 for ``seconds`` (with ``viewer_count`` viewers on
    the live feed); returns the robot side's delays, the sessions and the frames per second
    each viewer got."""
    scene = make_scene(2)
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with ControlPlane(ZenohSettings(listen=endpoint)) as plane, \
            viewers(plane, viewer_count) as finish:
        fleet = start_fleet(count, endpoint)
        try:
            _await_odometry(plane, count)
            sessions = [_navigate(plane, f"b{i}", scene.grid, scene.goal, None)
                        for i in range(count)]
            _publish_raw(plane.session, seconds) if raw else time.sleep(seconds)
            frames = finish()
            for i in range(count):
                plane.cancel(f"b{i}")
        finally:
            delays = stop_fleet(fleet)
    return delays, sessions, frames


def _await_odometry(plane: ControlPlane, count: int, timeout: float = 60.0) -> None:
    """Wait until the odometry of robots ``b0 .. b{count-1}`` has reached ``plane``."""
    deadline = time.monotonic() + timeout
    while not all((rec := plane.registry.get(f"b{i}")) is not None and rec.odometry()
                  for i in range(count)):
        if time.monotonic() > deadline:
            raise RuntimeError("the robots' odometry did not arrive")
        time.sleep(0.05)


def thread_cpu() -> dict[str, float]:
    """CPU time [s] of this process's threads so far, by group: the control loop, the re-plans
    (``replan`` pool), the Zenoh subscriber callbacks (``callbacks``: zenoh-python runs each
    subscriber's Python callback on a Python thread of its own, ``Thread-N (pyo3-closure)``;
    the registry's decoding and storing of the robots' messages), the other Python threads
    (the coordinator, the main thread) and the rest: Zenoh's own threads (its I/O, ``zenoh``).
    Linux ``/proc``, clock-tick resolution."""
    names = {t.native_id: t.name for t in threading.enumerate()}
    tick = os.sysconf("SC_CLK_TCK")
    out = {"loop": 0.0, "replan": 0.0, "callbacks": 0.0, "python": 0.0, "zenoh": 0.0}
    for stat in Path("/proc/self/task").glob("*/stat"):
        with contextlib.suppress(OSError, IndexError, ValueError):
            fields = stat.read_text().rsplit(")", 1)[1].split()
            name = names.get(int(stat.parent.name))
            group = ("zenoh" if name is None else "loop" if name == "control-loop"
                     else "replan" if name.startswith("replan")
                     else "callbacks" if name.endswith("(pyo3-closure)") else "python")
            out[group] += (int(fields[11]) + int(fields[12])) / tick
    return out


@contextlib.contextmanager
def timed_views() -> Iterator[dict[str, float]]:
    """While open, ``{"cpu": thread CPU s, "calls": calls}`` of every robot's fleet view:
    ``FleetTraffic.view`` and the sensed returns it filters (``FleetView.outside``), the
    per-robot part of the fleet work that ``fleet ms/tick`` (the maps' gathering and rule) does
    not hold."""
    spent = {"cpu": 0.0, "calls": 0.0}
    undo = [stepcost.timed(spent, FleetTraffic, "view", "cpu", calls="calls"),
            stepcost.timed(spent, FleetView, "outside", "cpu")]
    try:
        yield spent
    finally:
        for restore in undo:
            restore()


def drive_spread(count: int, seconds: float, fleet_awareness: bool, phases: int = 1) -> dict:
    """``count`` robots of the spread scenario for ``seconds`` after they all started (their
    odometry in ``phases`` groups over the period: :func:`~bench.simfleet.drive_robots`); the
    figures of :func:`spread_table`'s row."""
    grid, missions = warehouse(), spread_missions(count)
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    options = ControlOptions(fleet_awareness=fleet_awareness)
    with ControlPlane(ZenohSettings(listen=endpoint), options=options) as plane, \
            timed_views() as views:
        fleet = start_fleet(count, endpoint, "spread", phases)
        try:
            _await_odometry(plane, count)
            sessions = [_navigate(plane, f"b{i}", grid, goal)
                        for i, (_, goal) in enumerate(missions)]
            channels = [plane.channel(f"b{i}") for i in range(count)]
            seq0, cpu0, threads0 = sum(c.seq for c in channels), time.process_time(), thread_cpu()
            fleet0 = plane.fleet.view_time + plane.fleet.traffic_time
            missed0 = sum(s.missed for s in sessions)
            passes0, busy0, views0 = plane.loop.passes, plane.loop.busy, dict(views)
            plane.loop.costs.wait_max = 0.0  # the largest of the measured window
            plane.loop.measure = True
            costs0 = dataclasses.replace(plane.loop.costs)
            started = time.monotonic()
            time.sleep(seconds)
            elapsed = time.monotonic() - started
            steps = sum(c.seq for c in channels) - seq0
            cpu = time.process_time() - cpu0
            threads = {k: v - threads0.get(k, 0.0) for k, v in thread_cpu().items()}
            fleet_s = plane.fleet.view_time + plane.fleet.traffic_time - fleet0
            miss = sum(s.missed for s in sessions) - missed0
            view_s, view_calls = (views[k] - views0[k] for k in ("cpu", "calls"))
            passes = max(1, plane.loop.passes - passes0)
            wall, busy = (1e3 * (b - b0) / passes
                          for b, b0 in zip(plane.loop.busy, busy0, strict=True))
            costs = loop_costs(plane.loop.costs, costs0, elapsed * RATE)
            arrived = sum(s.status.state == "succeeded" for s in sessions)
            reaction = pct([d for s in sessions for d in s.reaction])
            for i in range(count):
                plane.cancel(f"b{i}")
        finally:
            out = stop_fleet(fleet)
    periods = max(1, round(elapsed * RATE) * count)
    return {"robots": count, "aware": fleet_awareness, "phases": phases, "periods": periods,
            "missed": miss,
            "odom": pct(out["odom"]), "cpu_ms": 1e3 * cpu / max(1, steps),
            "threads_ms": {k: 1e3 * v / max(1, steps) for k, v in threads.items()},
            "fleet_ms": 1e3 * fleet_s / (elapsed * RATE), "arrived": arrived,
            "views": (1e3 * view_s / (elapsed * RATE), 1e6 * view_s / max(1.0, view_calls)),
            "pass_ms": (wall, busy, passes / elapsed), "reaction": reaction,
            "cmd": pct(out["cmd"]), "next": pct(out["next"]), "costs": costs,
            "contacts": out["contacts"]}


def loop_costs(now: LoopCosts, then: LoopCosts, ticks: float) -> dict[str, float]:
    """The control loop's costs between ``then`` and ``now`` over ``ticks`` control periods
    [ms]: per reaction, the mean and largest wait from the odometry's arrival to its step's
    start; per step, the thread CPU of the view, the navigator, the command and (after the
    pass's commands) the status and route; per tick, the
    thread CPU of the maps' refreshes in the passes (before the steps) and of those gathered
    ahead (after them), and the gatherings ahead per tick."""
    d = {f.name: getattr(now, f.name) - getattr(then, f.name)
         for f in dataclasses.fields(LoopCosts)}
    steps, reactions = max(1.0, d["steps"]), max(1.0, d["reactions"])
    return {"wait": 1e3 * d["wait"] / reactions, "wait_max": 1e3 * now.wait_max,
            "view": 1e3 * d["view"] / steps, "navigate": 1e3 * d["navigate"] / steps,
            "publish": 1e3 * d["publish"] / steps, "settle": 1e3 * d["settle"] / steps,
            "fleet": 1e3 * d["fleet"] / ticks,
            "ahead": 1e3 * d["ahead"] / ticks, "gathered_ahead": d["gathered_ahead"] / ticks}


def _navigate(plane: ControlPlane, robot_id: str, grid: GridMap,
              goal: tuple[float, float], map_id: str | None = "warehouse") -> NavigationSession:
    """Start the robot's navigation on ``map_id``, waiting out a robot process that fell
    behind while the others were planned (its odometry too old for a moment: ``NoOdometry``)."""
    for _ in range(50):
        try:
            return plane.navigate(robot_id, grid, goal, map_id=map_id)
        except NoOdometry:
            time.sleep(0.1)
    return plane.navigate(robot_id, grid, goal, map_id=map_id)


PERIODS_HEADER = (f"{'periods':>9}{'missed':>8}{'share':>8}{'odom->cmd p50':>15}"
                  f"{'p99 [ms]':>10}{'CPU/step ms':>13}")
"""The columns of a row of a robot run that :func:`periods_cells` fills."""


def periods_cells(r: dict) -> str:
    """A robot run's periods, missed ones, their share, odometry -> command p50 and p99 [ms]
    and service CPU per robot-step [ms], under :data:`PERIODS_HEADER`."""
    return (f"{r['periods']:>9}{r['missed']:>8}{100 * r['missed'] / r['periods']:>7.2f}%"
            f"{r['odom'][0]:>15.2f}{r['odom'][1]:>10.2f}{r['cpu_ms']:>13.3f}")


def spread_table(counts: Sequence[int] = SPREAD, seconds: float = SPREAD_SECONDS) -> list[dict]:
    """Print the spread rows, fleet awareness on for every count and off (the peer) for the
    counts of 50 and more; returns the rows."""
    print(f"spread: warehouse 30 m x 20 m with shelf aisles, own start and goal per robot, the "
          f"robots within 5 m reported as moving circles; {seconds:g} s from the start")
    print("  (odometry 'burst': every robot of the fleet process at once, as it steps them; "
          f"'{PHASES} phases': the robots at {PHASES} phases of the period, as robots whose "
          "clocks are not synchronised)")
    print(f"{'robots':>7}{'fleet':>7}{'odometry':>10}{PERIODS_HEADER}{'fleet ms/tick':>15}"
          f"{'arrived':>9}{'contacts':>10}", flush=True)
    rows = []
    for n in counts:
        runs = [(True, 1), (False, 1), (True, PHASES)] if n >= 50 else [(True, 1)]
        for aware, phases in runs:
            r = drive_spread(n, seconds, aware, phases)
            rows.append(r)
            odometry = "burst" if phases == 1 else f"{phases} phases"
            print(f"{n:>7}{'on' if aware else 'off':>7}{odometry:>10}{periods_cells(r)}"
                  f"{r['fleet_ms']:>15.3f}{r['arrived']:>9}{r['contacts']:>10}", flush=True)
            print("        CPU per robot-step by thread [ms]: " + ", ".join(
                f"{k} {v:.3f}" for k, v in r["threads_ms"].items()), flush=True)
            print("        control loop pass: wall {:.2f} ms, thread CPU {:.2f} ms, {:.1f} passes/s"
                  .format(*r["pass_ms"]), flush=True)
            if aware:
                print("        every robot's fleet view: thread CPU {:.2f} ms per period, "
                      "{:.1f} us per view".format(*r["views"]), flush=True)
            print("        odometry in -> command out: arrival -> step start {wait:.2f} ms "
                  "(largest {wait_max:.1f}), then thread CPU per step: view {view:.3f} + "
                  "navigator {navigate:.3f} + command {publish:.3f} ms, after the pass's "
                  "commands status and route {settle:.3f} ms; per tick, thread CPU of "
                  "the fleet gathered in the passes {fleet:.2f} ms, ahead {ahead:.2f} ms "
                  "({gathered_ahead:.2f} gatherings ahead)".format(**r["costs"]), flush=True)
            print("        p50 / p99 [ms]: odometry in -> command out in the service "
                  "{:.1f} / {:.1f}, command publish -> robot receive {:.1f} / {:.1f}, odometry "
                  "-> next command at the robot (whatever it answers) {:.1f} / {:.1f}"
                  .format(*r["reaction"], *r["cmd"], *r["next"]), flush=True)
    return rows


def spread_targets(targets: Targets, rows: list[dict]) -> None:
    """The spread scenario's targets (module docstring) on ``rows``."""
    def row(n: int, aware: bool) -> dict | None:
        return next((r for r in rows
                     if (r["robots"], r["aware"], r["phases"]) == (n, aware, 1)), None)

    for aware in (True, False):
        r = row(50, aware)
        state = "on" if aware else "off"
        targets.check(f"spread, 50 robots, fleet awareness {state}: periods missed",
                      100 * r["missed"] / r["periods"] if r else None, "<", 0.5, "%")
        targets.check(f"spread, 50 robots, fleet awareness {state}: odometry -> command p99",
                      r["odom"][1] if r else None, "<=", 20, "ms")
    r = next((r for r in rows if (r["robots"], r["aware"]) == (50, True) and r["phases"] > 1),
             None)
    targets.check(f"spread, 50 robots, fleet awareness on, odometry at {PHASES} phases: "
                  "odometry -> command p99", r["odom"][1] if r else None, "<=", 20, "ms")
    r = row(50, True)
    targets.check("spread, 50 robots: service CPU per robot-step", r["cpu_ms"] if r else None,
                  "<=", 0.5, "ms")
    r = row(100, True)
    targets.check("spread, 100 robots: fleet view + traffic rule per tick",
                  r["fleet_ms"] if r else None, "<=", 5, "ms")


# ---------------------------------------------------------------------------- control workers
class StatusWatch:
    """The latest navigation status and the number of commands of every robot, heard on
    Zenoh as a viewer would."""

    def __init__(self, session: zenoh.Session) -> None:
        self.latest: dict[str, NavigationStatus] = {}
        self.commands: dict[str, int] = {}
        self._subs = [session.declare_subscriber(KEYS.status("*"), self._on_status),
                      session.declare_subscriber(KEYS.cmd_vel("*"), self._on_command)]

    def _on_status(self, sample: zenoh.Sample) -> None:
        rid = KEYS.robot_id_of(str(sample.key_expr))
        if rid is not None:
            self.latest[rid] = decode(sample.payload.to_bytes(), NavigationStatus)

    def _on_command(self, sample: zenoh.Sample) -> None:
        rid = KEYS.robot_id_of(str(sample.key_expr))
        if rid is not None:
            self.commands[rid] = self.commands.get(rid, 0) + 1

    def snapshot(self) -> tuple[dict[str, NavigationStatus], dict[str, int]]:
        return dict(self.latest), dict(self.commands)


def tree_cpu(pid: int) -> float:
    """CPU time [s] of process ``pid`` and its children (the front and its workers)."""
    children = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, IndexError, ValueError):
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                children.append(int(stat.parent.name))
    return processes.cpu_seconds(pid) + sum(tree_cpu(c) for c in children)


def _wait(check: Callable[[], object], timeout: float, what: str | None) -> None:
    """Wait until ``check()``; after ``timeout`` [s] raise naming ``what``, or with ``what``
    ``None`` return."""
    deadline = time.monotonic() + timeout
    while not check():
        if time.monotonic() > deadline:
            if what is None:
                return
            raise RuntimeError(f"timed out waiting for {what}")
        time.sleep(0.1)


def drive_workers(count: int, workers: int, seconds: float) -> dict:
    """``count`` robots of the spread scenario driven by ``fusionnav serve --control-workers
    workers`` for ``seconds`` after every robot's navigation started; the figures of
    :func:`workers_table`'s row."""
    import httpx

    from client.http import PlannerClient
    from service.store.sqlite import SqliteMapStore
    from service.workers import worker_ids

    endpoint, port = f"tcp/127.0.0.1:{free_tcp_port()}", free_tcp_port()
    url = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory() as data:
        serve = processes.start(["-m", "service.cli", "serve", "--port", str(port), "--data-dir",
                                 data, "--control-workers", str(workers), "--replica-id",
                                 "bench", "--zenoh-listen", endpoint, "--no-zenoh-multicast",
                                 "--log-level", "warning"], log=Path(data) / "serve.log")
        store = SqliteMapStore(Path(data) / "maps.sqlite3")
        try:
            http = httpx.Client(base_url=url, timeout=60)
            _wait(lambda: _ready(http), 120, "the service")
            store.open()
            _wait(lambda: set(worker_ids("bench", workers)) <= set(store.replica_loads()),
                  120, "the control workers")
            with PlannerClient(url) as client:
                map_id = client.upload_map(warehouse(), name="warehouse").id
            with open_session(ZenohSettings(mode="client", connect=endpoint)) as session:
                watch = StatusWatch(session)
                fleet = start_fleet(count, endpoint, "spread")
                try:
                    row = _measure_workers(http, watch, serve.pid, map_id, count, seconds)
                finally:
                    out = stop_fleet(fleet)
        finally:
            store.close()
            processes.stop(serve)
    return {**row, "robots": count, "workers": workers, "odom": pct(out["odom"]),
            "contacts": out["contacts"], "tick_gap": out["tick_gap"]}


def _ready(http: httpx.Client) -> bool:
    import httpx

    try:
        return http.get("/readyz").status_code == 200
    except httpx.TransportError:
        return False


def _measure_workers(http: httpx.Client, watch: StatusWatch, pid: int, map_id: str,
                     count: int, seconds: float) -> dict:
    """Navigate every robot through the front, wait until each is driven, then measure."""
    ids = [f"b{i}" for i in range(count)]
    _wait(lambda: all(http.get(f"/v1/robots/{rid}").status_code == 200 for rid in ids), 60,
          "the robots' odometry")
    sessions = {}
    for rid, (_, goal) in zip(ids, spread_missions(count), strict=True):
        for _ in range(50):  # a robot process that fell behind for a moment: NO_ODOMETRY
            response = http.post(f"/v1/robots/{rid}/navigate", json={
                "map_id": map_id, "goal": {"x": goal[0], "y": goal[1]}})
            if response.status_code == 202:
                sessions[rid] = response.json()["session_id"]
                break
            time.sleep(0.1)
        else:
            raise RuntimeError(f"navigate {rid}: {response.status_code} {response.text}")
    def driven() -> list[str]:
        return [r for r in ids if r in watch.latest and watch.latest[r].session_id == sessions[r]]

    _wait(lambda: len(driven()) == count, 90, None)  # a takeover may fail (a loaded host)
    ids = driven()
    (before, sent0), cpu0 = watch.snapshot(), tree_cpu(pid)
    front0, started = processes.cpu_seconds(pid), time.monotonic()
    time.sleep(seconds)
    (after, sent), cpu = watch.snapshot(), tree_cpu(pid) - cpu0
    front, window = processes.cpu_seconds(pid) - front0, time.monotonic() - started
    # a period per robot and 1/RATE while it drives (a robot that ended: until it ended)
    periods = sum(RATE * (after[r].elapsed - before[r].elapsed if after[r].state in FINAL
                          else window) for r in ids)
    steps = sum(sent.get(r, 0) - sent0.get(r, 0) for r in ids)
    return {"periods": max(1, round(periods)), "missed": max(0, round(periods) - steps),
            "cpu_ms": 1e3 * cpu / max(1, steps), "front": front / max(cpu, 1e-9),
            "arrived": sum(after[r].state == "succeeded" for r in ids), "driven": len(ids),
            "lost": sum(after[r].reason == "ROBOT_LOST" for r in ids),
            "held": sum(after[r].reason == "ODOM_STALE" for r in ids),
            "ended": Counter(f"{after[r].state} {after[r].reason}" for r in ids
                             if after[r].state in FINAL and after[r].state != "succeeded"),
            "why": sorted(after[r].message or "" for r in ids if after[r].reason == "ROBOT_LOST")}


def workers_table(counts: Sequence[int] = WORKER_ROBOTS,
                  workers: Sequence[int] = WORKER_COUNTS,
                  seconds: float = WORKER_SECONDS) -> list[dict]:
    """Print the rows of the spread scenario through ``fusionnav serve --control-workers``;
    returns them."""
    print(f"control workers: fusionnav serve --control-workers W (SQLite store), the spread "
          f"scenario navigated over HTTP; {seconds:g} s from the start; load average "
          f"{os.getloadavg()[0]:.2f}")
    print(f"{'robots':>7}{'workers':>8}{PERIODS_HEADER}{'of it front':>13}"
          f"{'driven':>8}{'lost':>6}{'arrived':>9}{'contacts':>10}", flush=True)
    rows = []
    for n in counts:
        for w in workers:
            r = drive_workers(n, w, seconds)
            rows.append(r)
            print(f"{n:>7}{w:>8}{periods_cells(r)}{100 * r['front']:>12.0f}%"
                  f"{r['driven']:>8}{r['lost']:>6}{r['arrived']:>9}"
                  f"{r['contacts']:>10}", flush=True)
            print(f"{'':15}the robots' longest tick gap {1e3 * r['tick_gap']:.0f} ms; "
                  f"held (ODOM_STALE) at the end: {r['held']}; ended: "
                  + (", ".join(f"{n} {what}" for what, n in r["ended"].most_common()) or "none")
                  + "".join(f"; {why}" for why in r["why"][:5]), flush=True)
    return rows


def workers_targets(targets: Targets, rows: list[dict]) -> None:
    """The control workers' targets (module docstring) on ``rows``. A row where robots were
    lost (``ROBOT_LOST``: they stop being driven, so their periods leave the count) fails as
    100 % missed: its share of the periods still driven would read as met."""
    for n, w, limit in ((100, 2, 1.0), (50, 0, 0.5)):
        r = next((r for r in rows if (r["robots"], r["workers"]) == (n, w)), None)
        where = f"over {w} control workers" if w else "in one process (no workers)"
        lost = f" ({r['lost']} of {r['driven']} robots lost)" if r and r["lost"] else ""
        share = None if r is None else 100.0 if lost else 100 * r["missed"] / r["periods"]
        targets.check(f"spread via serve, {n} robots {where}: periods missed{lost}", share, "<",
                      limit, "%")


def _publish_raw(session: zenoh.Session | None, seconds: float) -> None:
    """The peer: a bare put of a command-sized JSON payload at ``RATE``."""
    assert session is not None
    pub = session.declare_publisher(RAW_KEY, encoding=JSON, express=True)
    size = len(encode(VelocityCommand(seq=1, stamp=time.time(), source="svc-0123456789ab",
                                      linear=Vector3(x=0.5), angular=Vector3(z=0.1))))
    end, deadline = time.monotonic() + seconds, time.monotonic()
    while deadline < end:
        time.sleep(max(0.0, deadline - time.monotonic()))
        body = json.dumps({"stamp": time.time()}).encode()
        pub.put(body + b" " * max(0, size - len(body)))
        deadline += 1.0 / RATE
    pub.undeclare()


def pct(values: Sequence[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=float) * 1e3
    return (float(np.percentile(a, 50)), float(np.percentile(a, 99))) if a.size else (math.nan,
                                                                                      math.nan)


def missed(sessions: list) -> tuple[int, int]:
    """Missed control periods and all periods of the sessions."""
    miss = sum(s.missed for s in sessions)
    periods = sum(max(1, round(s.status.elapsed * RATE)) for s in sessions)
    return miss, periods


def main() -> int:
    """Print the tables and the targets; 1 when a target is missed."""
    print(f"scene 2, {RATE:g} Hz, peer to peer on loopback; load average "
          f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs", flush=True)
    delays, sessions, _ = drive(1, LATENCY_SECONDS, raw=True)
    cmd, raw = pct(delays["cmd"]), pct(delays["raw"])
    reaction = pct([r for s in sessions for r in s.reaction])
    rows = [
        ("command publish -> robot receive", 1, len(delays["cmd"]), *cmd, "p99 <= 2 ms",
         f"{cmd[1] / raw[1]:.2f}x"),
        ("  peer: bare zenoh put -> callback", 1, len(delays["raw"]), *raw, "", "1.00x"),
        ("odometry in -> command out (service)", 1, sum(len(s.reaction) for s in sessions),
         *reaction, "p99 <= 5 ms", ""),
    ]
    misses = [(1, *missed(sessions), "")]
    for n in FLEETS:
        fleet_delays, fleet_sessions, _ = drive(n, FLEET_SECONDS, raw=False)
        rows += [("command publish -> robot receive", n, len(fleet_delays["cmd"]),
                  *pct(fleet_delays["cmd"]), "", ""),
                 ("odometry in -> command out (service)", n,
                  sum(len(s.reaction) for s in fleet_sessions),
                  *pct([r for s in fleet_sessions for r in s.reaction]), "", "")]
        misses.append((n, *missed(fleet_sessions), "< 1 % at 50" if n == max(FLEETS) else ""))
    print(f"{'measure':40}{'robots':>7}{'samples':>9}{'p50 [ms]':>10}{'p99 [ms]':>10}"
          f"{'target':>14}{'p99/peer':>10}")
    for name, n, samples, p50, p99, target, ratio in rows:
        print(f"{name:40}{n:>7}{samples:>9}{p50:>10.3f}{p99:>10.3f}{target:>14}{ratio:>10}")
    print(f"{'measure':40}{'robots':>7}{'periods':>9}{'missed':>10}{'share':>10}{'target':>14}")
    for n, miss, periods, target in misses:
        print(f"{'control periods missed':40}{n:>7}{periods:>9}{miss:>10}"
              f"{100 * miss / periods:>9.2f}%{target:>14}")
    viewer_share = viewer_table(10, VIEWERS, with_baseline=False)
    spread = spread_table()
    worker_rows = workers_table()
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    targets = Targets()
    targets.check("command publish -> robot receive p99, 1 robot", cmd[1], "<=", 2, "ms")
    targets.check("odometry in -> command out p99, 1 robot", reaction[1], "<=", 5, "ms")
    n, miss, periods, _ = next(m for m in misses if m[0] == max(FLEETS))
    targets.check(f"control periods missed at {n} robots", 100 * miss / periods, "<", 1, "%")
    targets.check(f"control periods missed, 10 robots + {VIEWERS} viewers", viewer_share, "<",
                  0.5, "%")
    spread_targets(targets, spread)
    workers_targets(targets, worker_rows)
    return targets.report()


def viewer_table(count: int, viewer_count: int, with_baseline: bool = True) -> float:
    """Print the control periods missed with ``viewer_count`` viewers on the live feed (and
    without); returns the share missed with them [%]."""
    runs = [0, viewer_count] if with_baseline else [viewer_count]
    print(f"{'measure':40}{'robots':>7}{'viewers':>8}{'periods':>9}{'missed':>8}{'share':>9}"
          f"{'min frames/s':>14}{'target':>10}")
    for v in runs:
        _, sessions, frames = drive(count, FLEET_SECONDS, raw=False, viewer_count=v)
        miss, periods = missed(sessions)
        rate = f"{min(frames):.1f}" if frames else "-"
        share = 100 * miss / periods
        print(f"{'control periods missed, live feed':40}{count:>7}{v:>8}{periods:>9}{miss:>8}"
              f"{share:>8.2f}%{rate:>14}{'< 0.5 %' if v else '':>10}", flush=True)
    return share


if __name__ == "__main__":
    cli = argparse.ArgumentParser(prog="python -m bench.zenoh")
    sub = cli.add_subparsers(dest="command")
    fleet_cli = robots_parser(sub, "fleet")
    fleet_cli.add_argument("--seed", type=int, default=0)
    fleet_cli.add_argument("--phases", type=int, default=1,
                           help="groups of robots spread over the period (default 1: one burst)")
    watch_cli = sub.add_parser("watch", help="the viewer side (started by the benchmark)")
    watch_cli.add_argument("--count", type=int, required=True)
    watch_cli.add_argument("--url", required=True)
    viewers_cli = sub.add_parser("viewers", help="only the live-feed measurement")
    viewers_cli.add_argument("--count", type=int, default=10, help="robots (default 10)")
    viewers_cli.add_argument("--viewers", type=int, default=VIEWERS,
                             help=f"viewers on /v1/live (default {VIEWERS})")
    spread_cli = sub.add_parser("spread", help="only the spread scenario")
    spread_cli.add_argument("--count", type=int, nargs="*", default=list(SPREAD),
                            help="robots per row (default 1 10 50 100)")
    spread_cli.add_argument("--seconds", type=float, default=SPREAD_SECONDS)
    workers_cli = sub.add_parser("workers", help="only the control workers' rows")
    workers_cli.add_argument("--count", type=int, nargs="*", default=None,
                             help="robots per row (default 1 10 50 100)")
    workers_cli.add_argument("--control-workers", type=int, nargs="*", default=None,
                             help="control workers per row (default 0 1 2; 0: serve drives)")
    workers_cli.add_argument("--seconds", type=float, default=None,
                             help=f"measured window (default {WORKER_SECONDS:g} s)")
    workers_cli.add_argument("--quick", action="store_true",
                             help="the target rows only: 50 and 100 robots x 0 and 2 workers, "
                                  "15 s (unless given)")
    args = cli.parse_args()
    if args.command == "fleet":
        run_fleet(args.count, args.connect, args.seed, args.scenario, args.phases)
    elif args.command == "watch":
        run_viewers(args.url, args.count)
    elif args.command == "viewers":
        viewer_table(args.count, args.viewers)
    elif args.command == "spread":
        spread_checks = Targets()
        spread_targets(spread_checks, spread_table(args.count, args.seconds))
        spread_checks.print()
        sys.exit(spread_checks.exit_code())
    elif args.command == "workers":
        worker_checks = Targets()
        workers_targets(worker_checks, workers_table(
            args.count or ((50, 100) if args.quick else WORKER_ROBOTS),
            args.control_workers or ((0, 2) if args.quick else WORKER_COUNTS),
            args.seconds or (15.0 if args.quick else WORKER_SECONDS)))
        worker_checks.print()
        sys.exit(worker_checks.exit_code())
    else:
        sys.exit(main())
