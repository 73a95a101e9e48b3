"""Mover scenarios of ``python -m bench navigation``: obstacles that go their way and do not
avoid the robot.

Scenes (the map holds the walls only; the robot of :data:`service.offline.PAPER_DWA` with
radius 0.2 m drives 10 m from west to east, 90-beam LiDAR of 3 m range):

* crossing: a 12 x 8 m room, three movers cross the straight line at 0.3, 0.4 and 0.5 m/s, each
  timed to reach it about when the robot does (shifted per seed);
* pacers: the same room, three movers pacing back and forth across the line (0.3-0.4 m/s);
* walkers: the same room, three random walkers at 0.4 m/s (seeded);
* corridor: a corridor 2 m wide, a mover coming head-on along its middle at 0.4 m/s.

Each with a plain scan (every return at rest: the tracker estimates the velocities) and with the
movers' velocities in the report, ``SEEDS`` runs each (``--seeds N``: N; seeds past the third
start the movers in between the first three's timings, :func:`_shift`), plus the navigator with
the tracker off on plain scans (the behaviour before it, a peer row). Judged by the simulator's
own geometry: any contact is a collision, the robot moving or standing. Rows: arrival,
collisions, the smallest true clearance, travel time / the same scene without movers (median,
max), and the tracking velocity error (every step, each moving track within 0.5 m of a mover
against that mover's true velocity; median and p90); then every tracked run slower than 1.3x,
slowest first, with the command that traces it (:func:`slow_runs`). Targets: 0 collisions and
100 % arrival in every mover scenario with the tracker, time <= 1.3x the scene without movers.
``python -m bench.mover_oracle`` sets the same runs against what a robot with the same limits
and perfect knowledge of the movers could do (a lower bound, :mod:`bench.mover_oracle`).
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, replace

import numpy as np

from bench.targets import Targets
from service.core import GridMap
from service.core.nav.navigator import FusionNavigator
from service.core.nav.options import NavigatorOptions
from service.offline import Outcome, RunOptions, run_simulation
from service.sim import DiffDriveSim, Mover, SensorOptions, pacer, random_walker, through

SCENARIOS = ("crossing", "pacers", "walkers", "corridor")
SEEDS = 3
CELL = 0.05  # [m]
START, GOAL = (1.0, 4.0, 0.0), (11.0, 4.0)
UNTIL = 200.0  # [s] the movers keep moving this long
RUN = RunOptions(max_time=150.0)


def scene_grid(scenario: str) -> GridMap:
    """The walls of ``scenario`` (module docstring)."""
    data = np.zeros((round(8.0 / CELL), round(12.0 / CELL)), np.int8)
    data[:2], data[-2:], data[:, :2], data[:, -2:] = 100, 100, 100, 100
    if scenario == "corridor":
        data[:round(3.0 / CELL)] = 100
        data[round(5.0 / CELL):] = 100
    return GridMap(data, CELL)


def scene_movers(scenario: str, seed: int) -> list[Mover]:
    """The movers of ``scenario`` in run ``seed`` (the same for every report mode)."""
    shift = _shift(seed)
    if scenario == "crossing":  # the robot reaches x at about 2.2 (x - 1) s
        return [through([(x, 7.5 if k % 2 else 0.5), (x, 0.5 if k % 2 else 7.5)], speed, 0.25,
                        start=max(0.0, 2.2 * (x - 1.0) - 3.5 / speed + shift - 1.5))
                for k, (x, speed) in enumerate(((3.5, 0.3), (6.0, 0.4), (8.5, 0.5)))]
    if scenario == "pacers":
        return [pacer((x, 1.0), (x, 7.0), speed, 0.25, UNTIL, start=0.0)
                if k % 2 == 0 else pacer((x, 7.0), (x, 1.0), speed, 0.25, UNTIL, start=shift)
                for k, (x, speed) in enumerate(((3.5, 0.3), (6.0, 0.4), (8.5, 0.35)))]
    if scenario == "walkers":
        return [random_walker((2.5, 1.0), (9.5, 7.0), 0.4, 0.25, UNTIL, seed=10 * seed + k)
                for k in range(3)]
    return [through([(11.0, 4.0), (0.5, 4.0)], 0.4, 0.25, start=1.0 + shift)]


def _shift(seed: int) -> float:
    """How much later [s] the movers of run ``seed`` start: 0, 1.5, 3 s for seeds 0-2, then the
    same three steps each 0.5 s later for every next three seeds (3-5: 0.5, 2, 3.5 s...), so that
    more seeds fill in between the first three's timings rather than leave the robot's way."""
    return 1.5 * (seed % 3) + 0.5 * (seed // 3)


@dataclass
class Run:
    scenario: str
    mode: str  # "scan", "velocities" or "no tracking"
    seed: int
    outcome: Outcome
    errors: list[float]


def run_job(job: tuple[str, str, int]) -> Run:
    """One run of :func:`jobs` (a picklable entry for a process pool)."""
    return _run(*job)


def _run(scenario: str, mode: str, seed: int, log: list[str] | None = None) -> Run:
    """One run; ``log``: where to add a line per step (:func:`trace`)."""
    nav = NavigatorOptions(tracking=mode != "no tracking")
    options = replace(RUN, nav=nav, seed=seed,
                      sensor=SensorOptions(velocities=mode == "velocities"))
    movers = scene_movers(scenario, seed)
    errors: list[float] = []

    def observe(navigator: FusionNavigator, sim: DiffDriveSim) -> None:
        if log is not None:
            log.append(_step_line(navigator, sim, movers))
        if navigator.movers is None:
            return
        tracks = navigator.movers.tracks
        if not tracks.moving.any():
            return
        truth = [m.obstacle(tracks.t) for m in movers]
        for p, v in zip(tracks.position[tracks.moving], tracks.velocity[tracks.moving],
                        strict=True):
            d = [math.hypot(o.x - p[0], o.y - p[1]) for o in truth]
            j = int(np.argmin(d))
            if d[j] <= 0.5:
                errors.append(math.hypot(v[0] - truth[j].vx, v[1] - truth[j].vy))

    outcome = run_simulation(scene_grid(scenario), START, GOAL, options=options, movers=movers,
                             observe=observe)
    return Run(scenario, mode, seed, outcome, errors)


def trace(scenario: str, mode: str, seed: int) -> list[str]:
    """Every step of one run (``python -m bench.navigation --trace SCENARIO MODE SEED``): the
    robot's pose and velocity, the navigator's state, DWA's admissible samples and the movers'
    true positions, then the run's events and its time ratio, to see where a run loses time."""
    log: list[str] = []
    run = _run(scenario, mode, seed, log)
    outcome = run.outcome
    log += [f"{e.t:7.2f} {e.kind}: {e.message}" for e in outcome.events
            if e.kind != "key_point"]
    log.append(f"{'arrived' if outcome.success else outcome.reason} after "
               f"{outcome.travel_time:.1f} s: {outcome.travel_time / alone(scenario):.3f}x "
               f"the scene without movers")
    return log


def _step_line(navigator: FusionNavigator, sim: DiffDriveSim, movers: list[Mover]) -> str:
    s = sim.state
    last = getattr(navigator.controller, "last", None)
    admissible = "-" if last is None else str(last.n_admissible)
    seen = " ".join(f"({o.x:.2f}, {o.y:.2f})" for o in (m.obstacle(sim.time) for m in movers))
    return (f"t={sim.time:6.2f} x={s.x:5.2f} y={s.y:5.2f} theta={s.theta:5.2f} v={s.v:5.2f} "
            f"w={s.omega:5.2f} {navigator.status.state.value} admissible={admissible} "
            f"movers {seen}")


def alone(scenario: str) -> float:
    """Travel time [s] of the scene without movers."""
    return run_simulation(scene_grid(scenario), START, GOAL, options=RUN).travel_time


def jobs(seeds: int = SEEDS) -> list[tuple[str, str, int]]:
    """Every run: each scenario and report mode with ``seeds`` seeds (``--seeds N``)."""
    return [(s, mode, seed) for s in SCENARIOS for mode in ("scan", "velocities", "no tracking")
            for seed in range(seeds)]


def slow_runs(runs: list[Run], alone: dict[str, float], limit: float = 1.3) -> list[str]:
    """A line for every arrived run slower than ``limit`` x its scene without movers, slowest
    first, with its escapes and the command that traces it (where a row's maximum comes from)."""
    slow = sorted(((r.outcome.travel_time / alone[r.scenario], r) for r in runs
                   if r.outcome.success and r.outcome.travel_time > limit * alone[r.scenario]),
                  key=lambda item: -item[0])
    return [f"  {ratio:.3f}x {r.scenario} {r.mode} seed {r.seed}, "
            f"{sum(e.kind == 'evade' for e in r.outcome.events)} escapes: python -m "
            f"bench.navigation --trace {r.scenario} {r.mode.replace(' ', '-')} {r.seed}"
            for ratio, r in slow]


def report(runs: list[Run], alone: dict[str, float], targets: Targets) -> list[str]:
    """The table of the mover runs; adds the targets."""
    lines = ["Moving obstacles that do not avoid the robot (contact standing still counts); time "
             "ratio = travel time / the same scene without movers",
             f"{'scenario':11}{'report':13}{'n':>3}{'arrival':>9}{'coll':>5}{'clear m':>9}"
             f"{'time x':>8}{'max x':>7}{'evade':>7}{'v err':>7}{'p90':>6}"]
    tracked = [r for r in runs if r.mode != "no tracking"]
    for scenario in SCENARIOS:
        for mode in ("scan", "velocities", "no tracking"):
            group = [r for r in runs if (r.scenario, r.mode) == (scenario, mode)]
            arrived = [r for r in group if r.outcome.success]
            ratios = [r.outcome.travel_time / alone[scenario] for r in arrived]
            errors = [e for r in group for e in r.errors]
            evasions = statistics.mean(sum(e.kind == "evade" for e in r.outcome.events)
                                       for r in group)
            lines.append(
                f"{scenario:11}{mode:13}{len(group):>3}"
                f"{100 * len(arrived) / len(group):>8.0f}%"
                f"{sum(r.outcome.collisions for r in group):>5}"
                f"{min(r.outcome.min_clearance for r in group):>9.3f}"
                f"{statistics.median(ratios) if ratios else math.nan:>8.2f}"
                f"{max(ratios) if ratios else math.nan:>7.2f}{evasions:>7.1f}"
                f"{statistics.median(errors) if errors else math.nan:>7.3f}"
                f"{float(np.percentile(errors, 90)) if errors else math.nan:>6.3f}")
    for r in runs:
        if not r.outcome.success and r.mode != "no tracking":
            lines.append(f"  {r.scenario} {r.mode} seed {r.seed}: {r.outcome.reason}: "
                         f"{r.outcome.message}")
    lines += slow_runs(tracked, alone)
    ratios = [r.outcome.travel_time / alone[r.scenario] for r in tracked if r.outcome.success]
    errors = [e for r in tracked for e in r.errors]
    targets.check("mover scenarios: collisions (tracking, with and without velocities)",
                  sum(r.outcome.collisions for r in tracked), "<=", 0)
    targets.check("mover scenarios: arrival",
                  100 * sum(r.outcome.success for r in tracked) / len(tracked), ">=", 100, "%")
    targets.check("mover scenarios: time / without movers, max", max(ratios, default=math.nan),
                  "<=", 1.3, "x")
    lines.append(f"  tracked velocity error over every tracked run: median "
                 f"{statistics.median(errors) if errors else math.nan:.3f} m/s, p90 "
                 f"{float(np.percentile(errors, 90)) if errors else math.nan:.3f} m/s "
                 f"(every step, transients included; bench tracking has the 1 s target)")
    return lines
