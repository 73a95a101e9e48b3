"""Fleet awareness end to end, in separate processes on loopback: ``fusionnav serve`` and
``fusionnav sim`` robots that sense each other, in the scenarios of issue 13 (those of
``bench.fleet_traffic``): two robots head-on in a 2 m x 10 m corridor, one robot standing in
the corridor, 4 robots swapping the diagonal corners of the paper's scene 2, 8 robots crossing
an open 20 m x 20 m map to the opposite side of a circle.

An independent Zenoh watcher (:class:`FleetWatch`) records every robot's odometry and the
navigation statuses; from its record, not from what the service or the sims report, the tests
assert that every robot with a goal arrives, that no two footprints ever overlap, that no robot
touches a wall and that no deadlock lasts beyond the traffic rule's timeout (plus
:data:`DEADLOCK_GRACE`).

A deadlock, as the watcher sees it: a robot on its way stands still and none of the robots it
waits for (transitively) moves. It waits for the robot its status says it yields to (the
service's ``YIELDING`` message names it) or, when standing still without yielding, for the robots
within :data:`NEAR` of its footprint (what can block it). So a robot holding while the winner of
its conflict drives past is not deadlocked, however long the queue at a crossing; robots
standing still waiting on each other (a cycle), on an idle or arrived robot, or on nothing at
all are. The plain longest standstill of each robot is printed with the outcome, for reference.

The sims form a full mesh (each listens on its own port and connects to the ones started
before it, to the service and to the watcher): Zenoh peers do not forward each other's samples,
and a sim senses the others (and collides with them) through their odometry.
"""

from __future__ import annotations

import math
import re
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

import numpy as np
import pytest
from scipy import ndimage

from bench.fleet_traffic import circle_crossing, corridor_map, swap_corners
from link.codec import CodecError, decode
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from schemas.base import WireModel
from schemas.robot import NavigationStatus, Odometry
from service.core import GridMap
from service.core.mapfiles import save_map
from service.core.traffic import TrafficOptions

from .livekit import wait_for
from .test_e2e_navigation import GOAL_TOLERANCE, SPEED, Fleet, Proc, Service, heard

pytestmark = pytest.mark.timeout(300)

Pose = tuple[float, float, float]
Mission = tuple[Pose, tuple[float, float] | None]
"""A robot's start pose [m, m, rad] and its goal [m] (``None``: it stands, no navigation)."""

STILL_SPEED = 0.02  # [m/s] slower than this, and turning slower than STILL_TURN, is standing
STILL_TURN = 0.1  # [rad/s] a robot turning in place (the rotation shim) is not waiting
NEAR = 1.0  # [m] a still robot not yielding waits for the robots this close to its footprint
STEP = 0.1  # [s] the time step of the deadlock analysis (the service's control period)
DEADLOCK_GRACE = 4.0
"""[s] how much longer than ``TrafficOptions().deadlock_timeout`` a deadlock may last as the
watcher sees it. The service counts a robot's wait from its own odometry, which it reads once per
control period and which is up to a period old (with 8 robots on this loaded 2-core machine a
fifth of the periods were missed); once the timeout has passed, the robot chosen re-plans (up to
about 1 s of planning under load) and its first command must reach the sim (one more period)
before it moves, which ends the deadlock for every robot waiting on it. A deadlock lasting this much
longer than the timeout is one the rule failed to break."""
ARRIVED = GOAL_TOLERANCE + 0.05  # [m] nearer than this to its goal, a robot has arrived
RUN_TIMEOUT = 200.0  # [s] for every navigation of a scenario to end
FINAL = ("succeeded", "failed", "cancelled")


@dataclass
class Track:
    """One robot's odometry as the watcher received it: rows of stamp [s], x, y [m], v [m/s],
    omega [rad/s]; ``radius`` [m] its footprint."""

    rows: list[tuple[float, float, float, float, float]] = field(default_factory=list)
    radius: float = 0.2

    def array(self) -> np.ndarray:
        """The rows sorted by stamp, ``(k, 5)``."""
        return np.array(sorted(self.rows), dtype=float).reshape(-1, 5)


M = TypeVar("M", bound=WireModel)


def _decoded(sample, model: type[M]) -> tuple[str, M | None]:
    """The robot id of ``sample``'s key and its payload as ``model`` (``None``: undecodable)."""
    rid = KeySpace().robot_id_of(str(sample.key_expr))
    try:
        return rid, decode(sample.payload.to_bytes(), model)
    except CodecError:
        return rid, None


class FleetWatch:
    """An independent observer: subscribes to every robot's odometry and navigation status and
    answers, after the run, how close two footprints came, how close a footprint came to a wall,
    how long a robot stood still on its way and how long it was deadlocked.

    It listens on its own loopback endpoint, which the robots connect to besides the service's,
    and connects to the service's to hear the statuses (peers do not forward each other's
    samples). Poses of two robots are compared at the same stamps (the other's pose interpolated
    between its two samples around the stamp), so publication jitter and the robots' different
    start times do not matter."""

    def __init__(self, service: Service) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        self.session = open_session(ZenohSettings(listen=self.endpoint, connect=service.zenoh))
        self.tracks: dict[str, Track] = {}
        self.events: dict[str, dict[tuple[float, str], str]] = {}
        self.yields: dict[str, list[tuple[float, str]]] = {}  # status stamp, yielding to
        self._lock = threading.Lock()
        keys = KeySpace()
        self._subs = [self.session.declare_subscriber(keys.odom("*"), self._on_odom),
                      self.session.declare_subscriber(keys.status("*"), self._on_status)]

    def _on_odom(self, sample) -> None:
        rid, odom = _decoded(sample, Odometry)
        if odom is None:
            return
        with self._lock:
            track = self.tracks.setdefault(rid, Track())
            track.rows.append((odom.stamp, odom.pose.x, odom.pose.y, odom.v, odom.omega))
            if odom.footprint is not None:
                track.radius = odom.footprint

    def _on_status(self, sample) -> None:
        rid, status = _decoded(sample, NavigationStatus)
        if status is None:
            return
        waits_for = ""
        if status.state == "paused" and status.reason == "YIELDING":
            found = re.search(r"yielding to (\S+)", status.message or "")
            waits_for = found.group(1) if found else ""
        with self._lock:
            seen = self.events.setdefault(rid, {})
            for event in status.events:
                seen[(event.stamp, event.kind)] = event.message
            self.yields.setdefault(rid, []).append((status.stamp, waits_for))

    def snapshot(self) -> dict[str, tuple[np.ndarray, float]]:
        """Every robot's sorted odometry rows and its footprint radius."""
        with self._lock:
            return {rid: (t.array(), t.radius) for rid, t in self.tracks.items()}

    def min_gap(self) -> tuple[float, str]:
        """The smallest gap [m] between two footprints at the same stamp, and where it was."""
        tracks = self.snapshot()
        best, where = math.inf, "no two robots at the same time"
        ids = sorted(tracks)
        for i, a in enumerate(ids):
            for b in ids[i + 1:]:
                (ta, ra), (tb, rb) = tracks[a], tracks[b]
                if len(ta) < 2 or len(tb) < 2:
                    continue
                both = (ta[:, 0] >= tb[0, 0]) & (ta[:, 0] <= tb[-1, 0])
                t = ta[both, 0]
                if not len(t):
                    continue
                bx, by = np.interp(t, tb[:, 0], tb[:, 1]), np.interp(t, tb[:, 0], tb[:, 2])
                gaps = np.hypot(ta[both, 1] - bx, ta[both, 2] - by) - ra - rb
                k = int(np.argmin(gaps))
                if gaps[k] < best:
                    best = float(gaps[k])
                    where = (f"{a} at ({ta[both][k, 1]:.2f}, {ta[both][k, 2]:.2f}) and {b} at "
                             f"({bx[k]:.2f}, {by[k]:.2f}), stamp {t[k]:.2f}")
        return best, where

    def wall_clearance(self, grid: GridMap) -> dict[str, float]:
        """Per robot, the smallest distance [m] between its footprint and an occupied cell."""
        return {rid: float(np.min(wall_distance(grid, rows[:, 1:3]) - radius))
                for rid, (rows, radius) in self.snapshot().items() if len(rows)}

    def longest_still(self, rid: str, since: float, goal: tuple[float, float]) -> float:
        """The longest time [s] ``rid`` stood still (slower than :data:`STILL_SPEED` and turning
        slower than :data:`STILL_TURN`) between the stamp ``since`` (its goal was sent) and its
        arrival within :data:`ARRIVED` of ``goal`` (the end of the record if it never did)."""
        rows = self.snapshot()[rid][0]
        rows = rows[rows[:, 0] >= since]
        at_goal = np.hypot(rows[:, 1] - goal[0], rows[:, 2] - goal[1]) < ARRIVED
        if at_goal.any():
            rows = rows[:int(np.argmax(at_goal)) + 1]
        still = (np.abs(rows[:, 3]) < STILL_SPEED) & (np.abs(rows[:, 4]) < STILL_TURN)
        longest, began = 0.0, None
        for stamp, is_still in zip(rows[:, 0], still, strict=True):
            if is_still and began is None:
                began = stamp
            elif not is_still and began is not None:
                longest, began = max(longest, stamp - began), None
        if began is not None:
            longest = max(longest, float(rows[-1, 0]) - began)
        return float(longest)

    def longest_deadlocks(self, sent: dict[str, float],
                          goals: dict[str, tuple[float, float]]) -> dict[str, float]:
        """:func:`deadlock_times` of what the watcher heard."""
        with self._lock:
            yields = {rid: sorted(rows) for rid, rows in self.yields.items()}
        return deadlock_times(self.snapshot(), yields, sent, goals)

    def kinds(self, rid: str) -> list[str]:
        """The kinds of ``rid``'s navigation events heard, in order."""
        with self._lock:
            return [kind for _, kind in sorted(self.events.get(rid, {}))]

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self.session.close()


def deadlock_times(tracks: dict[str, tuple[np.ndarray, float]],
                   yields: dict[str, list[tuple[float, str]]], sent: dict[str, float],
                   goals: dict[str, tuple[float, float]]) -> dict[str, float]:
    """Per robot of ``goals`` (sent at the stamps ``sent``), the longest time [s] it was
    deadlocked (module docstring) between its goal being sent and its arrival, on a grid of
    :data:`STEP` from the first goal sent to the last odometry. ``tracks``: each robot's sorted
    odometry rows (:meth:`Track.array`) and footprint radius; ``yields``: each robot's sorted
    status stamps and the robot it was yielding to then (``""``: none)."""
    ids = sorted(tracks)
    ts = np.arange(min(sent.values()), max(rows[-1, 0] for rows, _ in tracks.values()), STEP)
    pos = {r: np.column_stack([np.interp(ts, rows[:, 0], rows[:, k]) for k in (1, 2)])
           for r, (rows, _) in tracks.items()}
    still = {r: (np.abs(np.interp(ts, rows[:, 0], rows[:, 3])) < STILL_SPEED)
             & (np.abs(np.interp(ts, rows[:, 0], rows[:, 4])) < STILL_TURN)
             for r, (rows, _) in tracks.items()}
    on_way = {}
    for r, goal in goals.items():
        at_goal = np.hypot(*(pos[r] - goal).T) < ARRIVED
        on_way[r] = (ts >= sent[r]) & ~np.maximum.accumulate(at_goal)
    yielding = {r: _latest(yields.get(r, []), ts) for r in goals}
    stuck = {r: np.zeros(len(ts), dtype=bool) for r in goals}
    for k in range(len(ts)):
        waits: dict[str, list[str]] = {}
        for r in goals:
            if not (on_way[r][k] and still[r][k]):
                continue
            target = yielding[r][k]
            waits[r] = [target] if target in tracks else [
                o for o in ids if o != r and np.hypot(*(pos[o][k] - pos[r][k]))
                - tracks[o][1] - tracks[r][1] < NEAR]
        progressing = {r for r in ids if not still[r][k]}
        grew = True
        while grew:  # the robots from which a moving one can be reached
            more = {r for r, targets in waits.items() if progressing & set(targets)}
            grew = bool(more - progressing)
            progressing |= more
        for r in waits:
            stuck[r][k] = r not in progressing
    return {r: _longest_run(flags) * STEP for r, flags in stuck.items()}


def _latest(rows: list[tuple[float, str]], ts: np.ndarray) -> list[str]:
    """The value of the latest of ``rows`` (stamp, value; sorted) at or before each of ``ts``
    (``""`` before the first)."""
    stamps = np.array([stamp for stamp, _ in rows])
    at = np.searchsorted(stamps, ts, side="right") - 1
    return [rows[i][1] if i >= 0 else "" for i in at]


def _longest_run(flags: np.ndarray) -> int:
    """The length of the longest run of ``True`` in ``flags``."""
    longest = run = 0
    for flag in flags:
        run = run + 1 if flag else 0
        longest = max(longest, run)
    return longest


def wall_distance(grid: GridMap, points: np.ndarray) -> np.ndarray:
    """Exact distance [m] from each point ``(k, 2)`` to the nearest occupied cell square (its
    own computation, independent of the sim's collision test and of the map's clearance
    fields): a point in free space is nearest to a square on the surface of the obstacles."""
    occ = grid.occupied
    surface = occ & ~ndimage.binary_erosion(occ, border_value=1)
    cy, cx = np.nonzero(surface)
    centres = grid.cells_to_world(np.column_stack([cx, cy]))
    half = 0.5 * grid.resolution
    out = np.empty(len(points))
    for lo in range(0, len(points), 256):
        p = points[lo:lo + 256]
        dx = np.maximum(np.abs(p[:, None, 0] - centres[None, :, 0]) - half, 0.0)
        dy = np.maximum(np.abs(p[:, None, 1] - centres[None, :, 1]) - half, 0.0)
        out[lo:lo + 256] = np.hypot(dx, dy).min(axis=1)
    return out


def world(service: Service, grid: GridMap, name: str,
          tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path, GridMap]:
    """``grid`` uploaded (its map id) and saved as YAML + PGM for the sims."""
    path = tmp_path_factory.mktemp("maps") / f"{name}.yaml"
    save_map(grid, path)
    return service.client.upload_map(grid, name=name).id, path, grid


@pytest.fixture(scope="module")
def corridor(service: Service, tmp_path_factory: pytest.TempPathFactory
             ) -> tuple[str, Path, GridMap]:
    """16 m x 6 m at 0.1 m: open ends joined by a 2 m wide, 10 m long corridor along y = 3."""
    return world(service, corridor_map(), "corridor", tmp_path_factory)


@pytest.fixture
def watcher(service: Service) -> Iterator[FleetWatch]:
    watch = FleetWatch(service)
    try:
        yield watch
    finally:
        watch.close()


def bench_missions(robots) -> dict[str, Mission]:
    """The robots of a ``bench.fleet_traffic`` scenario as missions."""
    return {r.robot_id: (r.start, r.goal) for r in robots}


def heard_by(service: Service, fleet: Fleet, watcher: FleetWatch, robot_id: str) -> None:
    """Wait until the watcher, then the service, has heard the robot's odometry: a failure says
    which link is missing (the sim publishes nothing, or the service's session does not hear
    what the watcher does) with the sim's output and what the service knows of the robot."""
    sim = fleet.robots[robot_id]

    def known() -> str:
        return (f"the service's record: {service.robot(robot_id) or 'none'}\n"
                f"the sim's output:\n{sim.output()}\nthe service's output:\n"
                f"{service.proc.output()[-4000:]}")

    wait_for(lambda: robot_id in watcher.snapshot(), 30,
             f"the watcher to hear odometry of {robot_id}", sim.output)
    wait_for(lambda: heard(service, robot_id), 30,
             f"the service to hear odometry of {robot_id} (the watcher hears it)", known)


def drive(service: Service, fleet: Fleet, watcher: FleetWatch, map_id: str,
          missions: dict[str, Mission]) -> tuple[dict[str, NavigationStatus], dict[str, float]]:
    """Start every robot (at once, in a full mesh), then send the ones with a goal there and
    wait until each navigation has ended (or a sim reports a collision: then the robots it hit
    stand for good); the final statuses and the wall-clock time each goal was sent."""
    ports = {rid: f"tcp/127.0.0.1:{free_tcp_port()}" for rid in missions}
    earlier: list[str] = []
    for rid, (start, _) in missions.items():
        fleet.launch(rid, start, ",".join([service.zenoh, watcher.endpoint, *earlier]),
                     listen=ports[rid])
        earlier.append(ports[rid])
    for rid in missions:
        fleet.ready(rid)
    for rid in missions:
        heard_by(service, fleet, watcher, rid)
    goals = {rid: goal for rid, (_, goal) in missions.items() if goal is not None}
    sent = {}
    for rid, goal in goals.items():
        sent[rid] = time.time()
        service.client.navigate(rid, goal, map_id=map_id, controller={"max_speed": SPEED})
    finals: dict[str, NavigationStatus] = {}
    deadline = time.monotonic() + RUN_TIMEOUT
    while len(finals) < len(goals) and time.monotonic() < deadline:
        time.sleep(0.5)
        for robot in service.client.list_robots():
            nav = robot.navigation
            if robot.robot_id in goals and nav is not None and nav.state in FINAL:
                finals[robot.robot_id] = nav
        if any("COLLISION" in line for proc in fleet.robots.values() for line in proc.lines):
            time.sleep(1.0)  # the other party's report
            break
    for robot in service.client.list_robots():
        if robot.robot_id in goals and robot.robot_id not in finals and robot.navigation:
            finals[robot.robot_id] = robot.navigation
    return finals, sent


@dataclass
class Outcome:
    """What one scenario did: the final navigation statuses, and from the watcher the smallest
    gap between two footprints (and where), each robot's smallest clearance to a wall, and for
    each robot with a goal the longest time it stood still on its way and the longest time it
    was deadlocked (module docstring); ``sims``: each sim's output."""

    finals: dict[str, NavigationStatus]
    gap: float
    where: str
    walls: dict[str, float]
    still: dict[str, float]
    deadlocked: dict[str, float]
    events: dict[str, list[str]]
    sims: dict[str, str]

    def __str__(self) -> str:
        lines = []
        for rid, nav in sorted(self.finals.items()):
            kinds = self.events.get(rid, [])
            lines.append(f"{rid}: {nav.state}{f' {nav.reason}' if nav.reason else ''}, still "
                         f"{self.still.get(rid, math.nan):.1f} s, deadlocked "
                         f"{self.deadlocked.get(rid, math.nan):.1f} s, wall "
                         f"{self.walls.get(rid, math.nan):.3f} m, travelled "
                         f"{nav.travelled:.1f} m in {nav.elapsed:.1f} s, "
                         f"{nav.missed_periods} control periods missed; events "
                         + ", ".join(f"{k} x{kinds.count(k)}" for k in sorted(set(kinds))))
        lines.append(f"min gap {self.gap:.3f} m: {self.where}")
        lines += [line for out in self.sims.values() for line in out.splitlines()
                  if "COLLISION" in line or "stopped at" in line]
        return "\n".join(lines)


def run_fleet(service: Service, fleet: Fleet, watcher: FleetWatch, map_id: str,
              grid: GridMap, missions: dict[str, Mission]) -> Outcome:
    """Drive ``missions``; what the watcher saw."""
    try:
        finals, sent = drive(service, fleet, watcher, map_id, missions)
        time.sleep(0.3)  # the last odometry reaches the watcher
    finally:
        fleet.close()
    gap, where = watcher.min_gap()
    goals = {rid: goal for rid, (_, goal) in missions.items() if goal is not None}
    still = {rid: watcher.longest_still(rid, sent[rid], goal) for rid, goal in goals.items()}
    outcome = Outcome(finals, gap, where, watcher.wall_clearance(grid), still,
                      watcher.longest_deadlocks(sent, goals),
                      {rid: watcher.kinds(rid) for rid in finals},
                      {rid: proc.output() for rid, proc in fleet.robots.items()})
    print(outcome)
    return outcome


def check_fleet(service: Service, fleet: Fleet, watcher: FleetWatch, map_id: str,
                grid: GridMap, missions: dict[str, Mission]) -> Outcome:
    """Drive ``missions`` and assert, from the watcher, what issue 13 asks."""
    out = run_fleet(service, fleet, watcher, map_id, grid, missions)
    goals = {rid for rid, (_, goal) in missions.items() if goal is not None}
    assert {rid: str(out.finals[rid].state) if rid in out.finals else None for rid in goals} \
        == dict.fromkeys(goals, "succeeded"), out
    assert 0.0 < out.gap < math.inf, f"footprints overlap by {-out.gap:.3f} m\n{out}"
    assert set(out.walls) == set(missions), out  # the watcher heard every robot
    assert min(out.walls.values()) > 0.0, out
    assert max(out.deadlocked.values()) < TrafficOptions().deadlock_timeout + DEADLOCK_GRACE, \
        out
    for output in out.sims.values():
        # the sims agree: no contact. A sim prints COLLISION the moment it touches; its final
        # line ("stopped at ..., collision none") is missing when it had to be killed on close
        assert "COLLISION" not in output, output
        final = [line for line in output.splitlines() if "stopped at" in line]
        assert not final or "collision none" in final[-1], output
    return out


def test_head_on_in_a_corridor_both_arrive_and_never_touch(service, corridor, watcher,
                                                           tmp_path) -> None:
    map_id, path, grid = corridor
    check_fleet(service, Fleet(path, tmp_path), watcher, map_id, grid,
                {"a": ((1.0, 3.0, 0.0), (15.0, 3.0)), "b": ((15.0, 3.0, math.pi), (1.0, 3.0))})


def test_a_robot_standing_in_the_corridor_is_passed(service, corridor, watcher,
                                                    tmp_path) -> None:
    map_id, path, grid = corridor
    check_fleet(service, Fleet(path, tmp_path), watcher, map_id, grid,
                {"idle": ((8.0, 2.6, 0.0), None), "a": ((1.0, 3.0, 0.0), (15.0, 3.0))})
    listed = {r.robot_id: r.map_id for r in service.client.list_robots()}
    assert listed["a"] == map_id  # the map of its navigation


def test_four_robots_swap_the_diagonal_corners_of_scene_2(service, watcher, tmp_path,
                                                          tmp_path_factory) -> None:
    grid, robots = swap_corners()
    map_id, path, grid = world(service, grid, "scene2", tmp_path_factory)
    check_fleet(service, Fleet(path, tmp_path), watcher, map_id, grid, bench_missions(robots))


def test_eight_robots_cross_an_open_map_to_the_opposite_side(service, watcher, tmp_path,
                                                             tmp_path_factory) -> None:
    grid, robots = circle_crossing(8)
    map_id, path, grid = world(service, grid, "open20", tmp_path_factory)
    check_fleet(service, Fleet(path, tmp_path), watcher, map_id, grid, bench_missions(robots))


def standing(x: float, y: float, v: float = 0.0, seconds: float = 20.0) -> tuple[np.ndarray, float]:
    """A synthetic odometry track for :func:`deadlock_times`: at ``(x, y)`` moving at ``v``
    (along x) for ``seconds`` at 20 Hz, radius 0.2 m."""
    t = np.arange(0.0, seconds, 0.05)
    return np.column_stack([t, x + v * t, np.full_like(t, y), np.full_like(t, v),
                            np.zeros_like(t)]), 0.2


def test_the_deadlock_measure_tells_waiting_on_a_mover_from_waiting_on_each_other() -> None:
    far = (50.0, 50.0)
    tracks = {"a": standing(0.0, 0.0), "b": standing(1.0, 0.0), "c": standing(5.0, 5.0, 0.5),
              "d": standing(10.0, 0.0), "e": standing(20.0, 0.0), "f": standing(20.8, 0.0)}
    yields = {"a": [(0.0, "b")], "b": [(0.0, "a")],  # a cycle of two standing robots
              "d": [(0.0, "c")],  # holding for a robot driving past
              "f": [(0.0, "c")]}  # e stands next to f, which waits for a mover: e is not stuck
    goals = dict.fromkeys(tracks, far)
    times = deadlock_times(tracks, yields, dict.fromkeys(tracks, 0.0), goals)
    assert times["a"] == times["b"] == pytest.approx(19.9, abs=0.15)
    assert times["c"] == times["d"] == times["e"] == times["f"] == 0.0
    alone = deadlock_times({"g": standing(0.0, 0.0)}, {}, {"g": 0.0}, {"g": far})
    assert alone["g"] == pytest.approx(19.9, abs=0.15)  # standing for nothing at all
    arrived = deadlock_times({"h": standing(0.0, 0.0)}, {}, {"h": 0.0}, {"h": (0.1, 0.0)})
    assert arrived["h"] == 0.0  # at its goal


@pytest.mark.parametrize(("mode", "sensed"), [("client", True), ("peer", False)])
def test_sims_behind_a_router_sense_each_other_only_in_client_mode(mode: str, sensed: bool,
                                                                   tmp_path: Path) -> None:
    """Two robots placed 0.3 m apart (their 0.2 m footprints overlap) behind a real
    ``fusionnav router``: in client mode each one hears the other's odometry through the router
    and reports the contact; two peer-mode sessions are not routed to each other (Zenoh 1.x),
    which is why the compose file runs its sims with ``--mode client``."""
    router_at = f"tcp/127.0.0.1:{free_tcp_port()}"
    map_file = tmp_path / "open.yaml"
    save_map(GridMap(np.zeros((50, 50), dtype=np.int8), 0.1), map_file)
    fleet = Fleet(map_file, tmp_path)
    router = Proc(["router", "--listen", router_at])
    try:
        for rid, x in (("a", 2.0), ("b", 2.3)):
            fleet.launch(rid, (x, 2.5, 0.0), router_at, extra=("--mode", mode))
        for rid in ("a", "b"):
            fleet.ready(rid)
        def reported() -> list[bool]:
            return [any("robot" in line for line in p.lines) for p in fleet.robots.values()]

        if sensed:
            wait_for(lambda: all(reported()), 20, "both robots to report the contact")
        else:
            time.sleep(3.0)  # ample for odometry at 20 Hz to arrive, had it been routed
            assert not any(reported())
    finally:
        fleet.close()
        router.kill(signal.SIGTERM)
    if sensed:
        assert all("collision robot" in proc.output() for proc in fleet.robots.values())
