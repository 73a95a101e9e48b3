"""Moving obstacles in the navigator (simulated time): a mover aimed at a standing robot, the
evasive choice, no escape, the guard's predicted positions, a head-on mover in a full run."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bench.navigation_movers import GOAL, RUN, START, scene_grid, scene_movers
from service.core import GridMap, RobotState, Twist
from service.core.dwa import DWAOptions
from service.core.nav.codes import EventKind
from service.core.nav.guard import stops_clear
from service.core.nav.movers import aside, yield_speed
from service.core.nav.navigator import FusionNavigator
from service.core.nav.options import NavigatorOptions, reverse_limit
from service.offline import RunOptions, run_simulation, sim_options_for
from service.sim import DiffDriveSim, RangeSensor, SensorOptions, through

DWA = DWAOptions(robot_radius=0.2)


def open_room(size: float = 10.0) -> GridMap:
    return GridMap(np.zeros((round(size / 0.05), round(size / 0.05)), np.int8), 0.05)


def held_run(grid: GridMap, start, mover, nav: NavigatorOptions, velocities: bool,
             seconds: float = 15.0):
    """A robot held (yielding to another robot) while ``mover`` goes its way; the events, the
    commands, the sim and the navigator at the end."""
    sim = DiffDriveSim(grid, start, (), sim_options_for(DWA, nav), [mover])
    sensor = RangeSensor(SensorOptions(velocities=velocities))
    navigator = FusionNavigator(grid, (start[0] + 3.0, start[1]), dwa_options=DWA,
                                nav_options=nav)
    events, commands = [], []
    for _ in range(round(seconds / DWA.dt)):
        s = sim.state
        scan = sensor.scan(grid, (s.x, s.y, s.theta), sim.obstacles_now())
        out = navigator.step(s, scan.obstacles(), sim.time, sim.time, hold="yielding to r2")
        events += out.status.events
        commands.append((out.command.linear_x, out.command.angular_z))
        if sim.step(out.command, DWA.dt).collision is not None:
            break
    return events, np.array(commands), sim, navigator


@pytest.mark.parametrize("velocities", [False, True])
def test_a_standing_robot_moves_out_of_a_movers_way(velocities):
    mover = through([(5.0, 9.5), (5.0, 0.5)], 0.4, 0.25)  # straight through the robot
    events, commands, sim, navigator = held_run(open_room(), (5.0, 5.0, 0.0), mover,
                                                NavigatorOptions(), velocities)
    assert sim.collision is None
    assert sim.time >= 14.9  # the mover has long passed the robot's place
    evades = [e for e in events if e.kind is EventKind.EVADE]
    assert evades and "track" in evades[0].message
    assert any(e.kind is EventKind.EVADE_END for e in events)
    assert abs(sim.state.x - 5.0) > 0.45  # out of the sweep of the mover's line
    assert np.all(commands[-10:] == 0.0)  # held again once out of the way
    # the mover's returns are not remembered: nothing blocks the mover's line in the memory
    cells = np.array([v[:2] for v in navigator.memory.cells.values()]).reshape(-1, 2)
    assert not np.any(np.abs(cells[:, 0] - 5.0) < 0.3)


def test_without_tracking_the_standing_robot_is_hit():
    """The failure of the issue: every return at rest, the robot holds and is run into."""
    mover = through([(5.0, 9.5), (5.0, 0.5)], 0.4, 0.25)
    _, _, sim, _ = held_run(open_room(), (5.0, 5.0, 0.0), mover,
                         NavigatorOptions(tracking=False), velocities=False)
    assert sim.collision is not None and sim.collision.what == "mover"


def test_no_escape_brakes_and_names_the_track():
    """In a dead end as wide as the robot and its margins, a mover coming in: no escape is
    clear, the navigator brakes and says which track it cannot escape."""
    data = np.zeros((200, 200), np.int8)
    data[:, :] = 100
    data[90:110, 20:160] = 0  # a corridor 1 m wide from x = 1 to 8 m, closed at x = 1
    grid = GridMap(data, 0.05)
    mover = through([(7.5, 5.0), (1.3, 5.0)], 0.4, 0.25)
    events, _, sim, _ = held_run(grid, (1.35, 5.0, 0.0), mover, NavigatorOptions(),
                                 velocities=False, seconds=20.0)
    blocked = [e for e in events if e.kind is EventKind.NO_ESCAPE]
    assert blocked and "track" in blocked[0].message
    assert sim.collision is not None and sim.collision.what == "mover"
    assert abs(sim.state.v) < 1e-9


def corridor() -> GridMap:
    """A corridor 2 m wide along y = 5 m, from x = 0.5 to 9.5 m."""
    data = np.full((200, 200), 100, np.int8)
    data[80:120, 10:190] = 0
    return GridMap(data, 0.05)


@pytest.mark.parametrize("velocities", [False, True])
def test_a_standing_robot_steps_aside_from_a_head_on_mover_in_a_corridor(velocities):
    """A mover coming head-on along the middle of a corridor: backing up only postpones the
    contact (the mover is faster); the escape steps to the side wall and stands there, clear of
    the mover's way, until it has passed."""
    mover = through([(9.0, 5.0), (0.8, 5.0)], 0.4, 0.25, start=2.0)
    events, commands, sim, _ = held_run(corridor(), (4.0, 5.0, 0.0), mover, NavigatorOptions(),
                                        velocities, seconds=25.0)
    assert sim.collision is None
    assert sim.time >= 24.9  # the mover has reached the far end, past the robot
    assert any(e.kind is EventKind.EVADE for e in events)
    assert not any(e.kind is EventKind.NO_ESCAPE for e in events)
    assert abs(sim.state.y - 5.0) >= 0.45  # stood beside the mover's way, not in it
    assert commands[:, 0].min() >= -reverse_limit(DWA, NavigatorOptions()) - 1e-9


def test_escapes_reverse_only_within_the_declared_limit():
    """A robot that cannot reverse (no back-up, no reversing escape) is never commanded
    backwards, even with a mover coming at its front."""
    nav = NavigatorOptions(backoff_speed=0.0, evade_reverse_speed=0.0)
    assert reverse_limit(DWA, nav) == 0.0
    assert reverse_limit(DWA, NavigatorOptions()) == 0.3
    mover = through([(8.0, 5.0), (0.5, 5.0)], 0.4, 0.25)
    _, commands, _, _ = held_run(open_room(), (5.0, 5.0, 0.0), mover, nav, velocities=True)
    assert commands[:, 0].min() >= 0.0


def test_guard_checks_moving_circles_where_they_will_be():
    state = RobotState(0.0, 0.0, 0.0, 0.3, 0.0)
    command = Twist(0.3, 0.0)
    crossing = np.array([[0.4, -0.6, 0.2, 0.0, 1.0]])  # reaches the robot's way in 0.4 s
    assert stops_clear(state, command, crossing[:, :3], DWA, 0.02)  # where it is now: clear
    assert not stops_clear(state, command, crossing, DWA, 0.02)


@pytest.mark.parametrize("velocities", [False, True])
def test_head_on_mover_in_an_open_room(velocities):
    grid = open_room()
    mover = through([(9.0, 5.0), (0.5, 5.0)], 0.4, 0.25, start=1.0)
    options = RunOptions(dwa=DWA, sensor=SensorOptions(velocities=velocities), max_time=120.0)
    out = run_simulation(grid, (1.0, 5.0, 0.0), (9.0, 5.0), movers=[mover], options=options)
    assert out.collisions == 0, out.message
    assert out.success, out.message


def test_a_mover_coming_head_on_makes_the_path_shift_to_the_right():
    """Give way like people do: a mover ahead coming along the path shifts the followed line to
    the right of the mover's by its radius, the robot's and two safety margins; a mover
    crossing, one behind the robot, or none: on the path; no room on the right: the left."""
    grid = open_room()
    state = RobotState(2.0, 5.0, 0.0, 0.5, 0.0)
    anchor, goal = np.array([1.0, 5.0]), np.array([9.0, 5.0])
    head_on = np.array([[5.0, 5.1, 0.4, -0.4, 0.0]])
    need = 0.4 + DWA.robot_radius + 2 * DWA.safety_margin
    assert aside(state, anchor, goal, head_on, grid, DWA) == pytest.approx(0.1 - need)
    assert aside(state, anchor, goal, np.array([[5.0, 5.0, 0.4, 0.0, -0.4]]), grid, DWA) == 0.0
    assert aside(state, anchor, goal, np.array([[1.0, 5.0, 0.4, 0.4, 0.0]]), grid, DWA) == 0.0
    assert aside(state, anchor, goal, np.zeros((0, 5)), grid, DWA) == 0.0
    data = np.zeros((200, 200), np.int8)
    data[:92] = 100  # a wall 0.4 m right of the path
    walled = GridMap(data, 0.05)
    assert aside(state, anchor, goal, head_on, walled, DWA) == pytest.approx(0.1 + need)


def test_a_drifting_mover_is_passed_behind():
    """A walker going the robot's way beside its line and drifting right, which the robot
    would shadow, shifts the followed line to the walker's left (behind it); a mover coming
    head-on that drifts right across the path (at half its closing speed or more) is passed
    on its left, where it comes from, beside its line where the robot comes level with it."""
    grid = open_room()
    state = RobotState(2.0, 5.0, 0.0, 0.5, 0.0)
    anchor, goal = np.array([1.0, 5.0]), np.array([9.0, 5.0])
    need = 0.4 + DWA.robot_radius + 2 * DWA.safety_margin
    walker = np.array([[3.0, 5.1, 0.4, 0.25, -0.3]])
    assert aside(state, anchor, goal, walker, grid, DWA) == pytest.approx(0.1 + need)
    head_on = np.array([[5.0, 5.6, 0.4, -0.4, -0.25]])
    level = 0.6 - 0.25 * 3.0 / (DWA.max_speed + 0.4)
    assert aside(state, anchor, goal, head_on, grid, DWA) == pytest.approx(level + need)


def test_a_crossing_mover_is_passed_in_front_when_a_small_shift_does():
    """A mover crossing the path whose line, when the robot (at full speed) comes level with it,
    passes near the robot's shifts the followed line to the side it drifts to by ``need``
    beside that line, when that is a small shift; one that would need a large shift: none."""
    grid = open_room()
    state = RobotState(2.0, 5.0, 0.0, 0.5, 0.0)
    anchor, goal = np.array([1.0, 5.0]), np.array([9.0, 5.0])
    need = 0.4 + DWA.robot_radius + 2 * DWA.safety_margin
    level = 2.1 - 0.4 * 2.0 / DWA.max_speed  # its line when the robot is level with it
    crosser = np.array([[4.0, 5.0 + 2.1, 0.4, 0.0, -0.4]])
    assert aside(state, anchor, goal, crosser, grid, DWA) == pytest.approx(level - need)
    late = np.array([[4.0, 6.5, 0.4, 0.0, -0.4]])  # in front: 0.8 m to the right
    assert aside(state, anchor, goal, late, grid, DWA) == 0.0


@pytest.mark.parametrize(("seed", "keep"), [(2, (0,)), (7, (0, 1))])
def test_the_robot_passes_behind_walkers_drifting_across_its_way(seed, keep):
    """Simulated time, walkers of the ``bench navigation`` walkers scene (plain scan): seed 2's
    first walker turns ahead of the robot and goes its way drifting right; seed 7's first
    comes head-on bearing right while the second crosses. Passing behind them (:func:`aside`)
    the robot arrives within 1.3x the scene without movers (before: seed 2 shadowed the walker
    2.5 m off the path and was hit by it at 12.5 s; seed 7 kept right, into the first one's
    way, and stood in escapes: 1.37x)."""
    movers = [m for k, m in enumerate(scene_movers("walkers", seed)) if k in keep]
    outcome = run_simulation(scene_grid("walkers"), START, GOAL,
                             options=replace(RUN, seed=seed), movers=movers)
    assert outcome.success and outcome.collisions == 0, outcome.message
    alone = run_simulation(scene_grid("walkers"), START, GOAL, options=RUN).travel_time
    assert outcome.travel_time <= 1.3 * alone


@pytest.mark.parametrize("velocities", [False, True])
def test_a_robot_passing_in_front_of_a_crossing_mover_drives_on(velocities):
    """Simulated time, the crossing scene of ``bench navigation`` with one mover crossing the
    robot's line at 0.4 m/s 1.6 m behind it: stopping in front of it would be hit, but
    driving on (the command held) keeps as clear of the mover's reachable disc as the clearest
    escape, so the robot drives on: no escape (before: one, backing up towards its way)."""
    mover = through([(6.0, 7.5), (6.0, 0.5)], 0.4, 0.25, start=6.0)
    options = replace(RUN, sensor=SensorOptions(velocities=velocities))
    outcome = run_simulation(scene_grid("crossing"), START, GOAL, options=options,
                             movers=[mover])
    assert outcome.success and outcome.collisions == 0, outcome.message
    assert EventKind.EVADE not in [e.kind for e in outcome.events]
    alone = run_simulation(scene_grid("crossing"), START, GOAL, options=RUN).travel_time
    assert outcome.travel_time <= 1.05 * alone


@pytest.mark.parametrize("velocities", [False, True])
def test_a_driving_robot_keeps_right_of_a_head_on_mover_in_a_corridor(velocities):
    """Driving down the corridor towards a mover coming along its middle, the robot keeps to
    the right and passes it there, without contact, and arrives."""
    grid = corridor()
    mover = through([(9.3, 5.0), (0.6, 5.0)], 0.4, 0.25, start=2.0)
    passing: list[float] = []

    def observe(navigator: FusionNavigator, sim: DiffDriveSim) -> None:
        m = sim.obstacles_now()[0]
        if abs(m.x - sim.state.x) < 0.3:
            passing.append(sim.state.y)

    options = RunOptions(dwa=DWA, sensor=SensorOptions(velocities=velocities), max_time=60.0)
    out = run_simulation(grid, (1.0, 5.0, 0.0), (9.0, 5.0), movers=[mover], options=options,
                         observe=observe)
    assert out.collisions == 0, out.message
    assert out.success, out.message
    assert passing and max(passing) < 5.0 - 0.45  # abreast of the mover: right of its way


@pytest.mark.parametrize("velocities", [False, True])
def test_a_standing_robot_keeps_out_of_reach_of_a_walker_that_turns_towards_it(velocities):
    """A walker passes 0.30 m from a held robot on a line that misses it, then turns towards it
    at the nearest point: on its constant-velocity line alone the robot stands until the track
    shows the turn, too late to get away; with the mover's reachable disc
    (``mover_accel``) standing beside its line is not safe and the robot steps aside first.
    (Passing 0.35 m or more away the disc, grown for 1 s, does not cover the turn: README.)"""
    mover = through([(8.0, 5.75), (5.0, 5.75), (5.0, 0.5)], 0.4, 0.25)
    _, _, sim, _ = held_run(open_room(), (5.0, 5.0, 0.0), mover,
                            NavigatorOptions(mover_accel=0.0), velocities)
    assert sim.collision is not None and sim.collision.what == "mover"
    events, _, sim, _ = held_run(open_room(), (5.0, 5.0, 0.0), mover, NavigatorOptions(),
                                 velocities)
    assert sim.collision is None
    assert sim.time >= 14.9
    assert any(e.kind is EventKind.EVADE for e in events)


def test_waiting_in_a_refuge_for_a_mover_to_pass_is_not_being_stuck():
    """Simulated time, the walkers scene of ``bench navigation`` (seed 7, velocities in the
    report): the robot stands aside for about 5 s while walkers cross its way. Its progress
    timers do not run meanwhile: no recovery (before, NO_PROGRESS fired at 15.4 s and the
    recovery backed up for 5 s after the walkers had gone)."""
    options = replace(RUN, seed=7, sensor=SensorOptions(velocities=True))
    outcome = run_simulation(scene_grid("walkers"), START, GOAL, options=options,
                             movers=scene_movers("walkers", 7))
    assert outcome.success and outcome.collisions == 0
    kinds = [e.kind for e in outcome.events]
    assert EventKind.EVADE in kinds
    assert EventKind.BLOCKED not in kinds and EventKind.RECOVERY not in kinds


def test_a_crosser_that_gets_to_the_robots_line_first_limits_the_speed():
    """A mover crossing the path that comes within ``need`` of the robot's line before the
    robot at full speed comes level with it: the fastest speed that lets it pass in front,
    below full speed (full speed meets its sweep); one the robot gets to first, or one coming
    head-on: no limit (:func:`yield_speed`)."""
    state = RobotState(2.0, 5.0, 0.0, 0.5, 0.0)
    anchor, goal = np.array([1.0, 5.0]), np.array([9.0, 5.0])
    first = np.array([[4.0, 3.6, 0.4, 0.0, 0.4]])  # within need of the line in 1.9 s, level 4 s
    limit = yield_speed(state, anchor, goal, first, DWA)
    assert limit is not None and 0.0 < limit < DWA.max_speed

    def least_gap(speed: float) -> float:  # braking at max_decel to ``speed``, then held
        t = np.arange(0.0, 5.2, 0.01)  # until the crosser's circle has left the line by need
        v = np.maximum(speed, 0.5 - DWA.max_decel * t)
        x = 2.0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * 0.01)])
        return float((np.hypot(x - 4.0, 5.0 - (3.6 + 0.4 * t)) - 0.4).min())

    assert least_gap(limit) >= DWA.robot_radius + DWA.safety_margin - 0.01
    assert least_gap(DWA.max_speed) < DWA.robot_radius
    later = np.array([[5.0, 1.0, 0.4, 0.0, 0.4]])  # the robot is level with it long before
    assert yield_speed(state, anchor, goal, later, DWA) is None
    head_on = np.array([[5.0, 5.0, 0.4, -0.4, 0.0]])
    assert yield_speed(state, anchor, goal, head_on, DWA) is None


@pytest.mark.parametrize("velocities", [False, True])
def test_the_robot_slows_down_to_pass_behind_a_walker_crossing_first(velocities):
    """Simulated time, the first walker of the ``bench navigation`` walkers scene, seed 6: it
    crosses the robot's line northwards at 0.4 m/s about when the robot gets there. The robot
    slows down on its heading and passes behind it (:func:`yield_speed`), keeping near its
    line, and arrives within 1.3x the scene without movers (before: it turned north ahead of
    the walker, 0.85 m off the line, stood 3 s in an escape while it passed: 1.34x)."""
    movers = scene_movers("walkers", 6)[:1]
    off: list[float] = []

    def observe(navigator: FusionNavigator, sim: DiffDriveSim) -> None:
        off.append(abs(sim.state.y - START[1]))

    options = replace(RUN, seed=6, sensor=SensorOptions(velocities=velocities))
    outcome = run_simulation(scene_grid("walkers"), START, GOAL, options=options,
                             movers=movers, observe=observe)
    assert outcome.success and outcome.collisions == 0, outcome.message
    alone = run_simulation(scene_grid("walkers"), START, GOAL, options=RUN).travel_time
    assert outcome.travel_time <= 1.3 * alone
    assert max(off) < 0.5
