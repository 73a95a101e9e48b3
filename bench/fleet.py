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
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, replace

import httpx
import numpy as np
import zenoh

from bench.targets import Targets
from client.http import PlannerClient
from client.robot_link import RobotLink
from client.sim import DiffDriveSim, RangeSensor
from client.transport.config import ZenohSettings, free_tcp_port, open_session
from client.transport.keys import KeySpace
from schemas.robot import SensedObstacle
from service.core import Twist
from service.core.dwa import DWAOptions
from service.core.navigator import NavigatorOptions
from service.core.scenes import make_scene
from service.offline import sim_options_for

RATE = 10.0  # [Hz] control rate and odometry rate
FLEETS = (25, 50, 100)
REPLICAS = (1, 2)
WINDOW = 15.0  # [s] measured driving per run
WARMUP = 3.0  # [s] driving before the window opens
HOST_CORES = 8
HEADROOM = 0.7
KEYS = KeySpace()


# ---------------------------------------------------------------------------- robot process
def run_robots(count: int, prefix: str, connect: str) -> None:
    """``count`` simulated robots ``{prefix}0..`` in one loop at ``RATE``; on SIGTERM prints
    the odometry -> command delays [s] and the commands received in the window (opened by
    SIGUSR1) as JSON."""
    scene = make_scene(2)
    options = sim_options_for(DWAOptions(), NavigatorOptions())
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

    with open_session(ZenohSettings(mode="client", connect=connect, listen="")) as session:
        session.declare_subscriber(KEYS.cmd_vel("*"), on_command)
        robots = []
        for i in range(count):
            link = RobotLink(session, f"{prefix}{i}").__enter__()
            sim = DiffDriveSim(scene.grid, scene.start, (),
                               replace(options, seed=i, linear_noise_std=0.01))
            robots.append((link, sim, RangeSensor()))
        print("ready", flush=True)
        period, deadline = 1.0 / RATE, time.monotonic()
        while not stop.wait(max(0.0, deadline - time.monotonic())):
            deadline += period
            for link, sim, sensor in robots:
                cmd = link.command()
                s = sim.step(Twist(cmd.linear_x, cmd.angular_z), period).state
                scan = sensor.scan(sim.grid, (s.x, s.y, s.theta))
                link.publish_obstacles([SensedObstacle(x=o.x, y=o.y, radius=o.radius)
                                        for o in scan.obstacles()])
                sent_at[link.robot_id] = time.monotonic()
                link.publish_odometry(s.x, s.y, s.theta, s.v, s.omega)
            deadline = max(deadline, time.monotonic() - period)
        for link, _, _ in robots:
            link.close()
    print(json.dumps({"delays": delays, "commands": counted[0]}), flush=True)


# ---------------------------------------------------------------------------- service side
def _start(args: list[str], env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})})


def _stop(proc: subprocess.Popen[str]) -> str:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        out, _ = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out or ""


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of ``pid`` [s]."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _wait(predicate, timeout: float, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out waiting for {what}")
        time.sleep(0.1)


@dataclass
class Run:
    replicas: int
    robots: int
    periods: int
    missed: int
    p50_ms: float
    p99_ms: float
    cpu_ms: float  # service CPU per robot-step [ms]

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
            self.procs.append(_start(
                ["-m", "service.cli", "serve", "--port", str(port), "--store", "postgres",
                 "--database-url", database_url, "--replica-id", f"bench-{i}",
                 "--zenoh-mode", "client", "--zenoh-connect", router, "--zenoh-listen", "",
                 "--workers", "1", "--log-level", "warning"]))
        self.http = [httpx.Client(base_url=url, timeout=60) for url in self.urls]
        for client, proc in zip(self.http, self.procs, strict=True):
            _wait(lambda c=client, p=proc: _ready(c, p), 180, "a replica to be ready")

    def cpu(self) -> float:
        return sum(_cpu_seconds(p.pid) for p in self.procs)

    def close(self) -> None:
        for client in self.http:
            client.close()
        for proc in self.procs:
            _stop(proc)


def _ready(client: httpx.Client, proc: subprocess.Popen[str]) -> bool:
    if proc.poll() is not None:
        raise RuntimeError(f"a replica exited:\n{proc.communicate()[0]}")
    try:
        return client.get("/readyz").status_code == 200
    except httpx.TransportError:
        return False


def measure(replicas: Replicas, router: str, count: int, map_id: str) -> Run:
    """One run: ``count`` robots driving scene 2, goals posted to the replicas in turn."""
    scene = make_scene(2)
    prefix = f"f{count}x{len(replicas.procs)}-"
    robots = _start(["-m", "bench.fleet", "robots", "--count", str(count), "--prefix", prefix,
                     "--connect", router])
    try:
        assert robots.stdout is not None
        if robots.stdout.readline().strip() != "ready":
            raise RuntimeError("the robot process did not start")
        ids = [f"{prefix}{i}" for i in range(count)]
        for rid in ids:
            _wait(lambda rid=rid: all(c.get(f"/v1/robots/{rid}").status_code == 200
                                      for c in replicas.http), 60, f"odometry of {rid}")
        for i, rid in enumerate(ids):
            response = replicas.http[i % len(replicas.http)].post(
                f"/v1/robots/{rid}/navigate",
                json={"map_id": map_id, "goal": {"x": scene.goal[0], "y": scene.goal[1]}})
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
        out = _stop(robots)
    result = json.loads(out.strip().splitlines()[-1])
    delays = np.asarray(result["delays"]) * 1e3
    missed = sum(after[r]["missed_periods"] - before[r]["missed_periods"] for r in ids)
    periods = round(sum(after[r]["elapsed"] - before[r]["elapsed"] for r in ids) * RATE)
    p50, p99 = ((float(np.percentile(delays, 50)), float(np.percentile(delays, 99)))
                if delays.size else (math.nan, math.nan))
    return Run(len(replicas.procs), count, periods, missed, p50, p99,
               1e3 * cpu / max(1, result["commands"]))


def _status(replicas: Replicas, robot_id: str) -> dict:
    nav = replicas.http[0].get(f"/v1/robots/{robot_id}").json().get("navigation") or {}
    if nav.get("state") not in ("planning", "following", "recovering"):
        raise RuntimeError(f"robot {robot_id} is not driving: {nav}")
    return nav


def main() -> int:
    from tests.pgcluster import PgCluster  # the tests' throwaway cluster

    print(f"scene 2, {RATE:g} Hz, router + replicas + one robot process on loopback, "
          f"{WINDOW:g} s windows; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} "
          f"CPUs", flush=True)
    cluster = PgCluster().start()
    runs: list[Run] = []
    try:
        for count in REPLICAS:
            router = f"tcp/127.0.0.1:{free_tcp_port()}"
            router_proc = _start(["-m", "service.cli", "router", "--listen", router])
            replicas = Replicas(count, cluster.new_database(f"bench{count}"), router)
            try:
                with PlannerClient(replicas.urls[0]) as client:
                    map_id = client.upload_map(make_scene(2).grid, name="scene2").id
                for robots in FLEETS:
                    runs.append(measure(replicas, router, robots, map_id))
                    print(f"  {count} replica(s), {robots} robots done", flush=True)
            finally:
                replicas.close()
                _stop(router_proc)
    finally:
        cluster.stop()
    return report(runs)


def report(runs: list[Run]) -> int:
    print(f"{'replicas':>8}{'robots':>8}{'periods':>9}{'missed':>8}{'share':>8}"
          f"{'p50 [ms]':>10}{'p99 [ms]':>10}{'CPU/step [ms]':>15}{'robots/8-core':>15}"
          f"{'p99 vs 1 replica':>18}")
    single = {r.robots: r for r in runs if r.replicas == 1}
    for r in runs:
        peer = single.get(r.robots)
        ratio = f"{r.p99_ms / peer.p99_ms:.2f}x" if peer is not None and peer.p99_ms else ""
        print(f"{r.replicas:>8}{r.robots:>8}{r.periods:>9}{r.missed:>8}{r.missed_share:>7.2f}%"
              f"{r.p50_ms:>10.2f}{r.p99_ms:>10.2f}{r.cpu_ms:>15.3f}{r.per_host:>15.0f}"
              f"{ratio:>18}")
    targets = Targets()
    key = next((r for r in runs if (r.replicas, r.robots) == (2, 50)), None)
    targets.check("missed control periods, 50 robots over 2 replicas",
                  key.missed_share if key else None, "<", 0.5, "%")
    targets.check("odometry -> command p99, 50 robots over 2 replicas",
                  key.p99_ms if key else None, "<=", 20, "ms")
    targets.check("projected robots per 8-core host (2 replicas, 50 robots)",
                  key.per_host if key else None, ">=", 200)
    targets.print()
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return targets.exit_code()


if __name__ == "__main__":
    cli = argparse.ArgumentParser(prog="python -m bench.fleet")
    sub = cli.add_subparsers(dest="command")
    robots_cli = sub.add_parser("robots", help="the robot side (started by the benchmark)")
    robots_cli.add_argument("--count", type=int, required=True)
    robots_cli.add_argument("--prefix", required=True)
    robots_cli.add_argument("--connect", required=True)
    args = cli.parse_args()
    if args.command == "robots":
        run_robots(args.count, args.prefix, args.connect)
    else:
        sys.exit(main())
