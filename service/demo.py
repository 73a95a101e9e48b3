"""``make demo``: a goal posted over HTTP makes a simulated robot drive, over Zenoh.

On a fresh clone it starts the service (``fusionnav serve``: peer mode on loopback, SQLite store
in a temporary directory) and a simulated robot (``fusionnav sim``) as separate processes,
uploads the paper's scene 2 map, places 3 obstacles on the global path that only the robot
knows of, posts the goal, shows the distance remaining while the robot drives, prints the
outcome (reached, path length, travel time, minimum clearance, replans) and writes
``out/demo_navigation.png`` (map, global path, key points, trajectory, obstacles) and
``out/demo_navigation.mcap`` (the session as the service recorded it: open it in Foxglove).
Watch it live in the browser at the viewer URL it prints (``/viewer``); at arrival it stops the
robot and prints the outcome and the files, then the service stays up for ``--hold`` seconds
(``FUSIONNAV_DEMO_HOLD``, default 60; 0: exit at once) so the run can be looked at in the viewer,
or until Ctrl-C. Ctrl-C stops everything cleanly. About 1.5 minutes
plus the hold.

With MovingAI ``.map`` files as arguments it runs the planning comparison instead (v1): classic
A* against the paper's improved A* on the longest problem of each map's ``.scen`` file, a table
and ``out/demo_plan.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from schemas import PlanResponse
from schemas.robot import NavigationStatus, RobotDetail
from service.core import PLANNERS, GridMap, Obstacle, PlanResult, load_map, plan
from service.core.mapfiles import Scenario, read_scen
from service.core.scenes import make_scene

if TYPE_CHECKING:
    import httpx

# ------------------------------------------------------------- planning comparison (v1)
HEADER = (f"{'map':18}{'planner':16}{'raw [m]':>9}{'/opt':>7}{'key':>5}{'key [m]':>9}"
          f"{'smooth [m]':>11}{'turns':>6}{'expanded':>10}{'search [ms]':>12}{'post [ms]':>10}"
          f"{'fallback':>9}")


def warm_up() -> float:
    """:func:`service.warmup.warm_up` (the JIT compile or cache load); the seconds it took."""
    from service.warmup import warm_up as warm_kernels

    t0 = time.perf_counter()
    warm_kernels()
    return time.perf_counter() - t0


def longest_scenario(map_path: Path) -> Scenario:
    return max(read_scen(map_path.with_name(map_path.name + ".scen")),
               key=lambda s: s.optimal_length)


def row(map_name: str, result: PlanResult, optimal: float) -> str:
    s = result.smoothed_stats
    return (f"{map_name:18}{result.planner:16}{result.length:9.2f}{result.length / optimal:7.3f}"
            f"{len(result.key_points):5d}{result.key_points_stats.length:9.2f}{s.length:11.2f}"
            f"{s.turns:6d}{result.expanded:10d}{1e3 * result.search_time:12.2f}"
            f"{1e3 * result.postprocess_time:10.2f}{'yes' if result.fallback else 'no':>9}")


def run(maps: Sequence[Path], out_dir: Path) -> Path:
    print(f"JIT warm-up (once): {warm_up():.2f} s")
    print(HEADER)
    pictures: list[tuple[GridMap, list[PlanResult], str]] = []
    for map_path in maps:
        grid = load_map(map_path)
        scen = longest_scenario(map_path)
        start, goal = grid.cell_to_world(*scen.start_cell), grid.cell_to_world(*scen.goal_cell)
        results = [plan(grid, start, goal, planner=name) for name in PLANNERS]
        for result in results:
            print(row(map_path.stem, result, scen.optimal_length))
        astar, improved = results[:2]
        print(f"{'':18}improved A* expands {improved.expanded / astar.expanded:.2f}x the nodes of "
              f"A* in {improved.search_time / astar.search_time:.2f}x its search time; A* raw "
              f"length - optimal = {astar.length - scen.optimal_length:+.1e} m")
        pictures.append((grid, results, f"{map_path.name}: ({start[0]:g}, {start[1]:g}) -> "
                         f"({goal[0]:g}, {goal[1]:g}), optimal {scen.optimal_length:.2f} m"))
    from service.plotting import plot_comparison

    grid, results, title = pictures[0]
    out = plot_comparison(grid, results, out_dir / "demo_plan.png", title=title)
    print(f"wrote {out}")
    return out



# ------------------------------------------------------------------------ live navigation
ROBOT = "demo"
SPEED = 1.0  # [m/s] robot and controller; the paper's 0.5 m/s doubles the demo's length


class Children:
    """The demo's child processes (their output to log files); :meth:`stop` ends them."""

    def __init__(self, logs: Path) -> None:
        self.logs = logs
        self.procs: dict[str, subprocess.Popen[bytes]] = {}

    def start(self, name: str, *args: str,
              env: dict[str, str] | None = None) -> subprocess.Popen[bytes]:
        with open(self.logs / f"{name}.log", "wb") as log:  # the child keeps its own copy
            proc = subprocess.Popen([sys.executable, "-m", "service.cli", *args], stdout=log,
                                    stderr=subprocess.STDOUT, start_new_session=True,
                                    env={**os.environ, **(env or {})})
        self.procs[name] = proc
        return proc

    def log(self, name: str) -> str:
        return (self.logs / f"{name}.log").read_text(errors="replace")

    def check(self) -> None:
        for name, proc in self.procs.items():
            if proc.poll() is not None:
                raise RuntimeError(f"{name} exited with {proc.returncode}:\n{self.log(name)}")

    def stop(self, *names: str) -> None:
        """SIGTERM each of ``names`` (default: all, robot first), then SIGKILL what is still
        there after 10 s; stopped children are forgotten (:meth:`check` ignores them)."""
        procs = [(n, self.procs[n]) for n in names] if names else \
            list(reversed(self.procs.items()))
        for _, proc in procs:
            if proc.poll() is None:
                proc.terminate()
        for name, proc in procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            del self.procs[name]


T = TypeVar("T")


def wait_until(predicate: Callable[[], T], timeout: float, what: str,
               children: Children) -> T:
    deadline = time.monotonic() + timeout
    while not (value := predicate()):
        children.check()
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(0.1)
    return value


def progress(nav: NavigationStatus, total: float, tty: bool) -> str:
    """One line: a bar of the distance covered, the distance remaining, time and state."""
    remaining = nav.distance_remaining
    done = 0.0 if remaining is None or total <= 0 else min(max(1 - remaining / total, 0.0), 1.0)
    width = 30
    bar = "#" * round(done * width) + "-" * (width - round(done * width))
    left = "?" if remaining is None else f"{remaining:5.1f} m"
    return (f"{chr(13) if tty else ''}[{bar}] {100 * done:3.0f}%  {left} to go  "
            f"t={nav.elapsed:5.1f} s  {nav.state:<10}")


def save_recording(http: httpx.Client, out: Path, children: Children) -> Path | None:
    """Download the robot's latest complete recording to ``out`` (``None`` when there is
    none within 10 s)."""
    def complete() -> list[dict]:
        body = http.get(f"/v1/robots/{ROBOT}/recordings").json()
        return [r for r in body["recordings"] if r["complete"]]

    try:
        found = wait_until(complete, 10, "the recording", children)
    except RuntimeError:
        return None
    name = found[-1]["name"]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(http.get(f"/v1/robots/{ROBOT}/recordings/{name}").content)
    return out


def hold(seconds: float, url: str, children: Children) -> None:
    """Keep the service (and the robot) up for ``seconds`` so the run can be watched."""
    if seconds <= 0:
        return
    print(f"the service stays up for {seconds:g} s: {url}/viewer (Ctrl-C to stop now)",
          flush=True)
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        children.check()
        time.sleep(0.25)


def navigation_demo(out_dir: Path, seed: int, hold_seconds: float = 0.0) -> int:
    import httpx

    from client.errors import NotFound, ProblemError, ServiceUnreachable
    from client.http import PlannerClient, auth_headers
    from link.config import free_tcp_port
    from service.core.mapfiles import save_map
    from service.core.scenes import place_unknown_obstacles
    from service.plotting.session import plot_session
    from service.tokens import append_token

    scene = make_scene(2)
    tty = sys.stdout.isatty()
    with tempfile.TemporaryDirectory(prefix="fusionnav-demo-") as tmp:
        work = Path(tmp)
        map_file = save_map(scene.grid, work / "scene2.yaml")[0]
        port, zenoh_ep = free_tcp_port(), f"tcp/127.0.0.1:{free_tcp_port()}"
        url = f"http://127.0.0.1:{port}"
        children = Children(work)
        try:
            token_file = work / "tokens"
            token = append_token(token_file, "demo", ["all"])  # auth on, as in production
            print(f"starting the service on {url} (zenoh {zenoh_ep}, store in {work}, "
                  f"API token file {token_file})")
            children.start("service", "serve", "--port", str(port), "--data-dir",
                           str(work / "data"), "--zenoh-listen", zenoh_ep,
                           "--no-zenoh-multicast", "--log-level", "warning",
                           env={"FUSIONNAV_API_TOKENS_FILE": str(token_file),
                                "FUSIONNAV_RECORD_DIR": str(work / "recordings")})
            http = httpx.Client(base_url=url, timeout=60, headers=auth_headers(token))
            client = PlannerClient(url, http=http, token=token)  # http: the recordings

            def ready() -> bool:
                try:
                    return client.ready().ready
                except ServiceUnreachable:
                    return False

            wait_until(ready, 120, "the service", children)
            print(f"viewer: {url}/viewer#token={token}  (API docs: {url}/docs)", flush=True)
            info = client.upload_map_file(map_file, name="paper scene 2")
            print(f"uploaded scene 2: {info.width}x{info.height} cells of {info.resolution} m, "
                  f"id {info.id}")
            radius, margin = 0.2, 0.05
            planned = client.plan(scene.start[:2], scene.goal, map_id=info.id,
                                  robot_radius=radius, safety_margin=margin)
            path = np.array([(p.x, p.y) for p in planned.smoothed])
            obstacles = place_unknown_obstacles(scene.grid, path, 3, seed=seed)
            obstacle_file = work / "obstacles.json"
            obstacle_file.write_text(json.dumps([{"x": o.x, "y": o.y, "radius": o.radius}
                                                 for o in obstacles]))
            print("3 obstacles on the global path, known to the robot only: " + ", ".join(
                f"({o.x:.1f}, {o.y:.1f}) r={o.radius:g} m" for o in obstacles))
            x, y, theta = scene.start
            children.start("robot", "sim", "--robot-id", ROBOT, "--map", str(map_file),
                           "--start", f"{x},{y},{theta}", "--obstacles", str(obstacle_file),
                           "--max-speed", str(SPEED), "--radius", str(radius),
                           "--connect", zenoh_ep)

            def heard() -> bool:
                try:
                    return client.get_robot(ROBOT).odometry is not None
                except NotFound:
                    return False

            wait_until(heard, 60, "the robot's odometry", children)
            try:
                started = client.navigate(
                    ROBOT, scene.goal, map_id=info.id,
                    options={"robot_radius": radius, "safety_margin": margin},
                    controller={"max_speed": SPEED, "robot_radius": radius,
                                "safety_margin": margin})
            except ProblemError as exc:
                print(f"navigate refused: {exc}")
                return 1
            total = started.status.distance_remaining or 1.0
            print(f"goal ({scene.goal[0]}, {scene.goal[1]}) posted: {len(started.path)} "
                  f"waypoints, {total:.1f} m to go")
            last_line = 0.0

            def show(nav: NavigationStatus) -> None:
                nonlocal last_line
                children.check()
                if tty or time.monotonic() - last_line > 5:
                    print(progress(nav, total, tty), end="" if tty else "\n", flush=True)
                    last_line = time.monotonic()

            final = client.wait(ROBOT, timeout=600, on_status=show, poll_interval=0.25)
            print(progress(final, total, tty))
            detail = client.get_robot(ROBOT)
            recording = save_recording(http, out_dir / "demo_navigation.mcap", children)
            children.stop("robot")  # its log's last line counts the collisions
            report(detail, planned, obstacles, children.log("robot"))  # at arrival
            out = plot_session(
                scene.grid, global_path=path,
                key_points=np.array([(p.x, p.y) for p in planned.key_points]),
                followed=np.array([(p.x, p.y) for p in detail.path]),
                trajectory=np.array([(p.x, p.y) for p in detail.trajectory]),
                obstacles=np.array([(o.x, o.y, o.radius) for o in obstacles]),
                path=out_dir / "demo_navigation.png",
                title=f"paper scene 2 over Zenoh: {final.state}")
            print(f"wrote {out}")
            print(f"wrote {recording}" if recording else "no recording was written", flush=True)
            hold(hold_seconds, url, children)
        except KeyboardInterrupt:
            print("\ninterrupted: stopping the robot and the service")
            return 130
        finally:
            children.stop()
        return 0 if final.state == "succeeded" else 1


def report(detail: RobotDetail, planned: PlanResponse, obstacles: Sequence[Obstacle],
           robot_log: str) -> None:
    """Print the outcome of the run."""
    nav = detail.navigation
    assert nav is not None
    verdict = "reached the goal" if nav.state == "succeeded" else (
        f"{nav.state}: {nav.reason} {nav.message or ''}")
    stopped = [line for line in robot_log.splitlines() if "stopped at" in line]
    collision = stopped[-1].rsplit("collision ", 1)[-1] if stopped else "unknown"
    speed = nav.travelled / nav.elapsed if nav.elapsed > 0 else 0.0
    clearance = nav.min_clearance
    print(f"outcome:        {verdict}")
    print(f"global path:    {planned.smoothed_length:.2f} m ({len(planned.key_points)} key "
          f"points, planned in {planned.planning_time_ms:.1f} ms)")
    print(f"travelled:      {nav.travelled:.2f} m in {nav.elapsed:.1f} s "
          f"(mean {speed:.2f} m/s)")
    print(f"min clearance:  {'-' if clearance is None else f'{clearance:.3f} m'} "
          f"(footprint to map and sensed obstacles); collisions: {collision}")
    print(f"replans:        {nav.replans}, recoveries: {nav.recoveries}, missed control "
          f"periods: {nav.missed_periods} of {len(detail.trajectory)}")
    print(f"unknown obstacles: {len(obstacles)}", flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m service.demo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("maps", nargs="*", type=Path,
                        help="MovingAI .map files with a .map.scen next to them: run the "
                             "planning comparison instead")
    parser.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    parser.add_argument("--seed", type=int, default=2, help="seed of the unknown obstacles")
    parser.add_argument("--hold", type=float,
                        default=float(os.environ.get("FUSIONNAV_DEMO_HOLD", "60")),
                        help="seconds the service stays up after the run, for the viewer "
                             "(FUSIONNAV_DEMO_HOLD, default 60; 0: exit at once)")
    args = parser.parse_args(argv)
    if args.maps:
        run(args.maps, args.out)
        return 0
    return navigation_demo(args.out, args.seed, args.hold)


if __name__ == "__main__":
    raise SystemExit(main())
