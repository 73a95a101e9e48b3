"""Fleet capacity of replicated fusionnav: ``python -m bench fleet``.

Real processes on this host: a Zenoh router, 1 or 2 ``fusionnav serve`` replicas on one
PostgreSQL database (a throwaway cluster, as the tests make), and ``FLEETS`` simulated robots in
one robot process (``python -m bench.fleet robots``) publishing odometry and sensed obstacles at
10 Hz on scene 2. The goals are posted to the replicas in turn; the replicas share the robots
(fewest robots first). For ``WINDOW`` seconds of driving it measures

* missed control periods (the sessions' own count: a period with no command), as a share of
  the periods driven;
* odometry -> command at the robot: from publishing an odometry to receiving the next command
  (both Zenoh hops, the replica's wake-up and the navigator step), p50 and p99;
* service CPU per robot-step: the replicas' CPU time (user + system, ``/proc``) over the window
  divided by the commands the robots received, and from it the robots one 8-core host could
  run at 10 Hz with 30 % headroom (``0.7 * 8 cores / (CPU per step * 10 Hz)``).

The peer is the same fleet on one replica: the 2-replica rows' ratios say what the second
process buys on this 2-core machine, where robots, replicas and router share the cores.

Besides that pile-up (every robot from scene 2's start), the spread scenario of
:mod:`bench.simfleet` (a warehouse with shelf aisles, each robot its own start and goal,
robots reporting the others within 5 m as moving circles) runs ``SPREAD`` robots on 1 and 2
replicas (``--scenario pileup`` or ``spread`` runs only one). Last, the fleet view + traffic rule
of one control tick for 50, 100 and 200 robots on one map, in process (:mod:`bench.fleet_tick`;
``python -m bench.fleet tick`` runs only that). ``python -m bench.fleet service`` measures the
same work as the service does it (:func:`service_fleet`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import zenoh

from bench import fleet_tick, processes
from bench.simfleet import RATE, SCENARIOS, drive_robots, robots_parser, spread_missions, warehouse
from bench.targets import Targets
from client.http import PlannerClient
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from service.core.scenes import make_scene

FLEETS = (25, 50, 100)
SPREAD = (50, 100)
REPLICAS = (1, 2)
WINDOW = 15.0  # [s] measured driving per run
WARMUP = 3.0  # [s] driving before the window opens
HOST_CORES = 8
HEADROOM = 0.7
KEYS = KeySpace()
LOGS = Path(tempfile.gettempdir()) / "fusionnav-bench-fleet"  # the services' logs
DRIVING = ("planning", "following", "recovering")
SCAN_EVERY = 2  # ticks between two obstacle reports of a robot (5 Hz)
HEADER = (f"{'scenario':>9}{'replicas':>8}{'robots':>8}{'periods':>9}{'missed':>8}{'share':>8}"
          f"{'p50 [ms]':>10}{'p99 [ms]':>10}{'CPU/step [ms]':>15}{'robots/8-core':>15}{'lost':>6}"
          f"{'p99 vs 1 replica':>18}")


# ---------------------------------------------------------------------------- robot process
def run_robots(count: int, prefix: str, connect: str, scenario: str = "pileup") -> None:
    """``count`` simulated robots ``{prefix}0..`` in one loop at ``RATE``; on SIGTERM prints
    the odometry -> command delays [s] and the commands received in the window (opened by
    SIGUSR1) as JSON."""
    stop, window = threading.Event(), threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGUSR1, lambda *_: window.set())
    sent_at: dict[str, float] = {}
    delays: list[float] = []
    counted = [0]

    def on_command(sample: zenoh.Sample) -> None:
        now = time.monotonic()
        rid = KEYS.robot_id_of(str(sample.key_expr))
        odom = sent_at.pop(rid, None) if rid is not None else None
        if window.is_set():
            counted[0] += 1
            if odom is not None:
                delays.append(now - odom)

    def on_odometry(robot_id: str) -> None:
        sent_at[robot_id] = time.monotonic()

    with open_session(ZenohSettings(mode="client", connect=connect, listen="")) as session:
        session.declare_subscriber(KEYS.cmd_vel("*"), on_command)
        drive_robots(session, [f"{prefix}{i}" for i in range(count)], stop, scenario=scenario,
                     scan_every=SCAN_EVERY, on_odometry=on_odometry)
    print(json.dumps({"delays": delays, "commands": counted[0]}), flush=True)


# ---------------------------------------------------------------------------- service side
def _wait(predicate, timeout: float, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out waiting for {what}")
        time.sleep(0.1)


@dataclass
class Run:
    scenario: str
    replicas: int
    robots: int
    periods: int
    missed: int
    p50_ms: float
    p99_ms: float
    cpu_ms: float  # service CPU per robot-step [ms]
    lost: int  # navigations that ended in the window (ROBOT_LOST: the robot process fell
    # behind); their periods are not counted

    @property
    def missed_share(self) -> float:
        return 100.0 * self.missed / max(1, self.periods)

    @property
    def per_host(self) -> float:
        return HEADROOM * HOST_CORES * 1e3 / (self.cpu_ms * RATE)


class Replicas:
    """``count`` replicas on ``database_url`` behind the router ``router``."""

    def __init__(self, count: int, database_url: str, router: str) -> None:
        self.urls: list[str] = []
        self.procs: list[subprocess.Popen[str]] = []
        for i in range(count):
            port = free_tcp_port()
            self.urls.append(f"http://127.0.0.1:{port}")
            self.procs.append(processes.start(
                ["-m", "service.cli", "serve", "--port", str(port), "--store", "postgres",
                 "--database-url", database_url, "--replica-id", f"bench-{i}",
                 "--zenoh-mode", "client", "--zenoh-connect", router, "--zenoh-listen", "",
                 "--workers", "1", "--log-level", "warning"], LOGS / f"replica-{count}-{i}.log"))
        self.http = [httpx.Client(base_url=url, timeout=60) for url in self.urls]
        for client, proc in zip(self.http, self.procs, strict=True):
            _wait(lambda c=client, p=proc: _ready(c, p), 180, "a replica to be ready")

    def cpu(self) -> float:
        return sum(processes.cpu_seconds(p.pid) for p in self.procs)

    def close(self) -> None:
        for client in self.http:
            client.close()
        for proc in self.procs:
            processes.stop(proc)


def _ready(client: httpx.Client, proc: subprocess.Popen[str]) -> bool:
    if proc.poll() is not None:
        raise RuntimeError(f"a replica exited (its log is in {LOGS})")
    try:
        return client.get("/readyz").status_code == 200
    except httpx.TransportError:
        return False


def measure(replicas: Replicas, router: str, count: int, map_id: str,
            scenario: str = "pileup") -> Run:
    """One run: ``count`` robots of ``scenario`` (scene 2 or the warehouse on ``map_id``),
    goals posted to the replicas in turn."""
    goals = ([g for _, g in spread_missions(count)] if scenario == "spread"
             else [make_scene(2).goal] * count)
    prefix = f"{scenario[0]}{count}x{len(replicas.procs)}-"
    robots = processes.start_ready(["-m", "bench.fleet", "robots", "--count", str(count),
                                    "--prefix", prefix, "--connect", router, "--scenario",
                                    scenario], "the robot process")
    try:
        ids = [f"{prefix}{i}" for i in range(count)]
        for rid in ids:
            _wait(lambda rid=rid: all(c.get(f"/v1/robots/{rid}").status_code == 200
                                      for c in replicas.http), 60, f"odometry of {rid}")
        for i, rid in enumerate(ids):
            for _ in range(20):  # a loaded robot process may be late with its odometry: 409
                response = replicas.http[i % len(replicas.http)].post(
                    f"/v1/robots/{rid}/navigate",
                    json={"map_id": map_id, "goal": {"x": goals[i][0], "y": goals[i][1]}})
                if response.status_code != 409:
                    break
                time.sleep(0.2)
            if response.status_code != 202:
                raise RuntimeError(f"navigate {rid}: {response.status_code} {response.text}")
        time.sleep(WARMUP)
        before = {rid: _status(replicas, rid) for rid in ids}
        cpu0 = replicas.cpu()
        robots.send_signal(signal.SIGUSR1)
        time.sleep(WINDOW)
        cpu = replicas.cpu() - cpu0
        after = {rid: _status(replicas, rid) for rid in ids}
        for rid in ids:
            replicas.http[0].post(f"/v1/robots/{rid}/cancel")
    finally:
        out = processes.stop(robots)
    result = processes.last_json(out)
    delays = np.asarray(result["delays"]) * 1e3
    driving = [r for r in ids if after[r].get("state") in DRIVING]  # the others: lost
    for r in driving:  # a session restarted by a takeover counts from its start
        if after[r]["elapsed"] < before[r]["elapsed"]:
            before[r] = {"missed_periods": 0, "elapsed": 0.0}
    missed = sum(after[r]["missed_periods"] - before[r]["missed_periods"] for r in driving)
    periods = round(sum(after[r]["elapsed"] - before[r]["elapsed"] for r in driving) * RATE)
    lost = len(ids) - len(driving)
    p50, p99 = ((float(np.percentile(delays, 50)), float(np.percentile(delays, 99)))
                if delays.size else (math.nan, math.nan))
    return Run(scenario, len(replicas.procs), count, periods, missed, p50, p99,
               1e3 * cpu / max(1, result["commands"]), lost)


def _status(replicas: Replicas, robot_id: str) -> dict:
    """The robot's navigation status (``missed_periods``, ``elapsed`` [s], ``state``)."""
    return replicas.http[0].get(f"/v1/robots/{robot_id}").json().get("navigation") or {}


def main(scenarios: tuple[str, ...] = SCENARIOS) -> int:
    from tests.pgcluster import PgCluster  # the tests' throwaway cluster

    print(f"{', '.join(scenarios)}, {RATE:g} Hz, router + replicas + one robot process on "
          f"loopback, "
          f"{WINDOW:g} s windows; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} "
          f"CPUs", flush=True)
    print(HEADER, flush=True)
    LOGS.mkdir(exist_ok=True)
    cluster = PgCluster().start()
    runs: list[Run] = []
    try:
        for count in REPLICAS:
            router = f"tcp/127.0.0.1:{free_tcp_port()}"
            router_proc = processes.start(["-m", "service.cli", "router", "--listen", router],
                                 LOGS / f"router-{count}.log")
            replicas = Replicas(count, cluster.new_database(f"bench{count}"), router)
            try:
                with PlannerClient(replicas.urls[0]) as client:
                    maps = {"pileup": client.upload_map(make_scene(2).grid, name="scene2").id,
                            "spread": client.upload_map(warehouse(), name="warehouse").id}
                for scenario in scenarios:
                    for robots in FLEETS if scenario == "pileup" else SPREAD:
                        runs.append(measure(replicas, router, robots, maps[scenario], scenario))
                        print(row(runs[-1], None), flush=True)
            finally:
                replicas.close()
                processes.stop(router_proc)
    finally:
        cluster.stop()
    return report(runs)


def kernel_time() -> tuple[float, float]:
    """Medians over the steps of the paper's scene 2 (3 unknown obstacles) of the time spent
    inside numba kernels per navigator step and of the whole step [ms] (every Python -> numba
    call timed; medians, so load spikes and the first step's plan do not count)."""
    from numba.core.registry import CPUDispatcher

    from service.core.nav import navigator
    from service.offline import paper_run

    inside = [0.0]
    samples: list[tuple[float, float]] = []
    patched: list[tuple[object, str, object]] = []

    def timed(fn):  # type: ignore[no-untyped-def]
        def call(*args, **kwargs):  # type: ignore[no-untyped-def]
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                inside[0] += time.perf_counter() - t0
        return call

    for name, module in list(sys.modules.items()):
        if name.startswith("service.core") and module is not None:
            for attr, value in list(vars(module).items()):
                if isinstance(value, CPUDispatcher):
                    patched.append((module, attr, value))
                    setattr(module, attr, timed(value))
    step = navigator.FusionNavigator.step

    def sampled_step(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        inside[0] = 0.0
        t0 = time.perf_counter()
        try:
            return step(self, *args, **kwargs)
        finally:
            samples.append((inside[0], time.perf_counter() - t0))

    navigator.FusionNavigator.step = sampled_step  # type: ignore[assignment, method-assign]
    try:
        paper_run(2, 3)
    finally:
        navigator.FusionNavigator.step = step  # type: ignore[assignment, method-assign]
        for module, attr, value in patched:
            setattr(module, attr, value)
    kernels, steps = np.median(np.asarray(samples) * 1e3, axis=0)
    return float(kernels), float(steps)


def nogil_note(cpu_ms: float) -> None:
    """What numba ``nogil`` kernels would buy one process (Amdahl over ``cpu_ms``, the
    service's CPU per robot-step)."""
    kernels_ms, step_ms = kernel_time()
    share = min(1.0, kernels_ms / cpu_ms)
    speedup = 1.0 / ((1.0 - share) + share / HOST_CORES)
    print(f"numba nogil: the kernels are {kernels_ms:.3f} ms of a {step_ms:.3f} ms navigator "
          f"step and {100 * share:.0f} % of the service's {cpu_ms:.3f} ms CPU per robot-step "
          f"(the rest is Python: decoding, the session, pydantic encoding, Zenoh). Released "
          f"from the GIL, and with re-plans beside the control loop overlapping it, one process on "
          f"{HOST_CORES} cores could do at most {speedup:.2f}x the robot-steps (Amdahl); "
          f"replicas, being processes, scale with the cores without that limit.")


SERVICE_PARTS = (("FleetTraffic", "_agents", "gathering the agents (refresh)"),
                 ("MapFleet", "of", "the map's arrays and tree (refresh)"),
                 ("FleetTraffic", "_update", "traffic rule (beside the loop)"),
                 ("FleetTraffic", "view", "every robot's view"),
                 ("FleetView", "outside", "every robot's sensed returns vs the fleet"))
"""The parts of the service's fleet work :func:`service_fleet` times (class in
:mod:`service.control.fleet`, method, label)."""


def service_fleet(counts: Sequence[int], ticks: int) -> int:
    """The fleet views + traffic rule as the control plane does them, per control period:
    :mod:`bench.stepcost`'s in-process, simulated-time spread run (its own table printed too),
    with the thread CPU of each part of :data:`SERVICE_PARTS` summed over the measured periods
    (after ``stepcost.WARMUP``), per period and per robot-step."""
    rows = [(count, *_service_run(count, ticks)) for count in counts]
    print(f"\nfleet work of the service, thread CPU [ms] per control period (per robot-step), "
          f"{ticks} periods:")
    print(f"{'part':44}" + "".join(f"{f'{c} robots':>22}" for c, _, _ in rows))
    for label in [*rows[0][1], "all"]:
        cells = [(sum(sp.values()) if label == "all" else sp[label], n) for _, sp, n in rows]
        print(f"{label:44}" + "".join(f"{1e3 * v / ticks:>11.2f} ({1e3 * v / n:.4f})"
                                      for v, n in cells))
    print("\none robot's fleet view [us, wall], by the path of its neighbours:")
    paths = {count: view_paths(count) for count in counts}
    print(f"{'path':44}" + "".join(f"{f'{c} robots':>22}" for c in counts))
    for label in paths[counts[0]]:
        print(f"{label:44}" + "".join(f"{paths[c][label]:>22.1f}" for c in counts))
    targets = Targets()
    for count, sp, _ in rows:
        if count == 200:
            targets.check("fleet view + traffic rule per period, 200 robots",
                          1e3 * sum(sp.values()) / ticks, "<=", 5, "ms")
    targets.print()
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return targets.exit_code()


def view_paths(count: int, calls: int = 20) -> dict[str, float]:
    """Wall time [us] of one robot's fleet view (``FleetTraffic.view``, the map refreshed
    before) among ``count`` robots at the spread scenario's starts, median of ``calls`` passes
    over every robot, by the path its neighbours take: standing where the refresh saw it,
    moved 0.1 m since (its odometry came in after the refresh: the slack path), and moved
    beyond ``SLACK`` (a query of the k-d tree: the path every moved robot took before)."""
    from link.codec import encode
    from link.keys import KeySpace
    from schemas.robot import Odometry, Pose2D
    from service.control.fleet import SLACK, FleetTraffic
    from service.control.registry import RobotRegistry

    grid, missions = warehouse(), spread_missions(count)
    registry = RobotRegistry(KeySpace(), clock=lambda: 100.0)
    for i, ((x, y, theta), _) in enumerate(missions):
        rec = registry.record(f"b{i}")
        assert rec is not None
        rec.store("odom", encode(Odometry(stamp=time.time(), pose=Pose2D(x=x, y=y, theta=theta),
                                          v=0.5, footprint=0.2, map_id="warehouse")), 100.0)
    traffic = FleetTraffic(registry, dict, lambda rid: None, clock=lambda: 100.0)
    fleet = traffic.refresh("warehouse", grid).fleet
    out = {}
    for label, moved in (("where the refresh saw it", 0.0), ("moved 0.1 m since", 0.1),
                         (f"moved beyond {SLACK:g} m (the tree)", 2 * SLACK)):
        at = {rid: (x + moved, y) for rid, (x, y) in zip(fleet.ids, fleet.xy.tolist(), strict=True)}
        times = []
        for _ in range(calls):
            t0 = time.perf_counter()
            for rid, where in at.items():
                traffic.view(rid, map_id="warehouse", grid=grid, at=where, reach=1.5,
                             horizon=2.0)
            times.append((time.perf_counter() - t0) / len(at))
        out[label] = 1e6 * float(np.median(times))
    return out


def _service_run(count: int, ticks: int) -> tuple[dict[str, float], int]:
    """One :func:`service_fleet` run of ``count`` robots: thread CPU [s] by part, robot-steps."""
    from bench import stepcost
    from service.control import fleet
    from service.control.loop import ControlLoop, PassStats

    spent = dict.fromkeys((p[2] for p in SERVICE_PARTS), 0.0)
    undo = [stepcost.timed(spent, getattr(fleet, owner), name, label)
            for owner, name, label in SERVICE_PARTS]
    passes, steps, step_once = [0], [0], ControlLoop.step_once

    def counted(loop: ControlLoop) -> PassStats:
        passes[0] += 1
        if passes[0] == stepcost.WARMUP + 1:
            spent.update(dict.fromkeys(spent, 0.0))
        stats = step_once(loop)
        steps[0] += stats.stepped if passes[0] > stepcost.WARMUP else 0
        return stats

    ControlLoop.step_once = counted  # type: ignore[assignment, method-assign]
    try:
        stepcost.run(count, True, ticks)
    finally:
        ControlLoop.step_once = step_once  # type: ignore[assignment, method-assign]
        for restore in undo:
            restore()
    return spent, max(1, steps[0])


def row(run: Run, single: Run | None) -> str:
    """``run``'s line of the table; ``single``: the same fleet on one replica (the peer)."""
    ratio = f"{run.p99_ms / single.p99_ms:.2f}x" if single is not None and single.p99_ms else ""
    return (f"{run.scenario:>9}{run.replicas:>8}{run.robots:>8}{run.periods:>9}{run.missed:>8}"
            f"{run.missed_share:>7.2f}%{run.p50_ms:>10.2f}{run.p99_ms:>10.2f}{run.cpu_ms:>15.3f}"
            f"{run.per_host:>15.0f}{run.lost:>6}{ratio:>18}")


def report(runs: list[Run]) -> int:
    print("\nsummary:")
    print(HEADER)
    single = {(r.scenario, r.robots): r for r in runs if r.replicas == 1}
    for r in runs:
        print(row(r, single.get((r.scenario, r.robots))))
    targets = Targets()
    key = next((r for r in runs if (r.scenario, r.replicas, r.robots) == ("pileup", 2, 50)),
               None)
    targets.check("missed control periods, 50 robots over 2 replicas",
                  key.missed_share if key else None, "<", 0.5, "%")
    targets.check("odometry -> command p99, 50 robots over 2 replicas",
                  key.p99_ms if key else None, "<=", 20, "ms")
    targets.check("projected robots per 8-core host (2 replicas, 50 robots)",
                  key.per_host if key else None, ">=", 200)
    spread = {(r.replicas, r.robots): r for r in runs if r.scenario == "spread"}
    one, two = spread.get((1, 50)), spread.get((2, 100))
    targets.check("spread, 50 robots on 1 replica: missed control periods",
                  one.missed_share if one else None, "<", 0.5, "%")
    targets.check("spread, 50 robots on 1 replica: odometry -> command p99",
                  one.p99_ms if one else None, "<=", 20, "ms")
    targets.check("spread, 50 robots on 1 replica: service CPU per robot-step",
                  one.cpu_ms if one else None, "<=", 0.5, "ms")
    targets.check("spread, 100 robots over 2 replicas: missed control periods",
                  two.missed_share if two else None, "<", 1, "%")
    targets.print()
    if key is not None:
        nogil_note(key.cpu_ms)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return max(targets.exit_code(), fleet_tick.main())


if __name__ == "__main__":
    cli = argparse.ArgumentParser(prog="python -m bench.fleet")
    sub = cli.add_subparsers(dest="command")
    robots_parser(sub, "robots").add_argument("--prefix", required=True)
    sub.add_parser("tick", help="only the fleet view + traffic rule per tick, in process "
                                "(bench.fleet_tick)")
    service = sub.add_parser("service", help="the service's fleet views + traffic rule per "
                                             "period, in process, in simulated time")
    service.add_argument("--robots", type=int, nargs="+", default=[50, 100])
    service.add_argument("--ticks", type=int, default=60)
    cli.add_argument("--scenario", choices=SCENARIOS, help="only this scenario")
    args = cli.parse_args()
    if args.command == "robots":
        run_robots(args.count, args.prefix, args.connect, args.scenario)
    elif args.command == "tick":
        sys.exit(fleet_tick.main())
    elif args.command == "service":
        sys.exit(service_fleet(args.robots, args.ticks))
    else:
        sys.exit(main((args.scenario,) if args.scenario else SCENARIOS))
