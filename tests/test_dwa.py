"""The DWA controller: dynamic window, admissibility, critics, key points, closed-loop runs."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from service.core import GridMap, InvalidOptions, Obstacle, RobotState
from service.core.dwa import DWAController, DWADiagnostics, DWAOptions, dynamic_window
from service.core.dwa.costmap import StaticClearance
from service.core.dwa.critics import band
from service.core.dwa.kernels import in_sight
from service.core.dwa.rollout import horizon_times, rollout
from service.core.dwa.window import reachable, sample_velocities
from service.sim import DiffDriveSim, SimOptions

OPTS = DWAOptions()


def empty_grid(width_m: float = 10.0, height_m: float = 10.0, res: float = 0.05) -> GridMap:
    return GridMap(np.zeros((round(height_m / res), round(width_m / res)), np.int8), res)


def grid_with(boxes: list[tuple[float, float, float, float]], width_m: float = 10.0,
              height_m: float = 10.0, res: float = 0.05, fill: int = 0) -> GridMap:
    """A map whose boxes ``(x0, y0, x1, y1)`` [m] are set to ``100 - fill`` on a ``fill`` map."""
    data = np.full((round(height_m / res), round(width_m / res)), fill, np.int8)
    for x0, y0, x1, y1 in boxes:
        data[round(y0 / res):round(y1 / res), round(x0 / res):round(x1 / res)] = 100 - fill
    return GridMap(data, res)


def exact_static_distance(grid: GridMap, p: np.ndarray) -> np.ndarray:
    """Brute force: distance from points ``(n, 2)`` to the nearest occupied square or the edge."""
    cy, cx = np.nonzero(grid.occupied)
    lo_x, lo_y = cx * grid.resolution, cy * grid.resolution
    dx = np.maximum(np.maximum(lo_x[None] - p[:, :1], 0), p[:, :1] - (lo_x[None] + grid.resolution))
    dy = np.maximum(np.maximum(lo_y[None] - p[:, 1:], 0), p[:, 1:] - (lo_y[None] + grid.resolution))
    w, h = grid.size_m
    edge = np.minimum.reduce([p[:, 0], w - p[:, 0], p[:, 1], h - p[:, 1]])
    return np.minimum(np.hypot(dx, dy).min(axis=1), edge)


# ------------------------------------------------------------------ dynamic window
def test_dynamic_window_hand_computed() -> None:
    # v: [0.3 - 1.0 * 0.1, 0.3 + 0.5 * 0.1]; omega: [0.5 - 3.0 * 0.1, 0.5 + 2.0 * 0.1]
    assert dynamic_window(0.3, 0.5, OPTS).as_tuple() == pytest.approx((0.2, 0.35, 0.2, 0.7))
    # clipped by Vm: v_max 0.5, omega_max 72 deg/s
    w = dynamic_window(0.48, 1.2, OPTS)
    assert (w.v_hi, w.w_hi) == pytest.approx((0.5, math.radians(72)))
    # braking through zero: omega 0.1 stops after 0.1/3 s, then turns the other way at 2.0
    w = dynamic_window(0.05, 0.1, OPTS)
    assert w.w_lo == pytest.approx(-2.0 * (0.1 - 0.1 / 3.0))
    assert w.v_lo == 0.0  # v_min = 0 although -0.5 * 0.05 would be reachable
    assert reachable(0.05, 0.5, 1.0, 0.1) == pytest.approx((-0.025, 0.1))
    assert reachable(-0.3, 0.5, 1.0, 0.1) == pytest.approx((-0.35, -0.2))
    rev = DWAOptions(min_speed=-0.2)
    assert dynamic_window(0.05, 0.0, rev).v_lo == pytest.approx(-0.025)
    # a state above the limits by more than one period: the nearest reachable speed
    assert dynamic_window(0.8, 0.0, OPTS).as_tuple()[:2] == pytest.approx((0.7, 0.7))


def test_samples_cover_the_window_and_contain_zero() -> None:
    window = dynamic_window(0.05, 0.1, OPTS)
    vs, ws = sample_velocities(window, OPTS)
    assert vs.size == OPTS.v_samples and ws.size == OPTS.w_samples
    assert vs[0] == window.v_lo and vs[-1] == window.v_hi
    assert ws[0] == window.w_lo and ws[-1] == window.w_hi
    assert 0.0 in ws and 0.0 in vs
    assert np.all(np.diff(vs) >= 0) and np.all(np.diff(ws) >= 0)


def test_rollout_matches_fine_euler_integration() -> None:
    t = horizon_times(OPTS)
    r = rollout(1.0, 2.0, 0.3, np.array([0.4]), np.array([0.0, 0.9]), t)
    assert r.n == 2 and r.x.shape == (2, t.size)
    for i, w in enumerate((0.0, 0.9)):
        x, y, th, h = 1.0, 2.0, 0.3, 1e-4
        for _ in range(round(t[-1] / h)):
            x, y, th = x + 0.4 * h * math.cos(th), y + 0.4 * h * math.sin(th), th + w * h
        assert tuple(r.trajectory(i)[-1]) == pytest.approx((x, y, th), abs=1e-4)


# ------------------------------------------------------------------ static clearance
@pytest.mark.parametrize("res", [0.05, 1.0])
def test_static_clearance_is_a_tight_lower_bound(res: float) -> None:
    rng = np.random.default_rng(1)
    size = 40 if res < 1 else 12
    data = np.where(rng.random((size, size)) < 0.15, 100, 0).astype(np.int8)
    grid = GridMap(data, res)
    static = StaticClearance(grid, OPTS.lookup_resolution)
    p = rng.uniform(-0.2 * res, size * res * 1.02, (3000, 2))
    exact = exact_static_distance(grid, p)
    inside = (p >= 0).all(axis=1) & (p < size * res).all(axis=1)
    cx, cy = grid.world_to_cell(p[:, 0], p[:, 1])
    free = inside.copy()
    free[inside] = ~grid.occupied[cy[inside], cx[inside]]
    bound = static.at(p[:, 0], p[:, 1])
    assert np.all(bound[free] <= exact[free] + 1e-9)
    assert np.all(bound[~inside] <= 0) and np.all(bound[inside & ~free] <= 0)
    slack = (3 * math.sqrt(2) - 1) / 2 * static.resolution + 1e-9
    assert static.resolution <= OPTS.lookup_resolution
    assert np.all(bound[free] >= exact[free] - slack)


# ------------------------------------------------------------------ admissibility
def wall_ahead(gap: float) -> tuple[DWAController, RobotState]:
    """Robot at (1, 5) heading +x at 0.5 m/s with a wall whose face is ``gap`` [m] beyond the
    footprint; fine sampling so that the free distance is known to about a centimetre."""
    opts = DWAOptions(sim_step=0.02, lookup_resolution=0.01)
    face = 1.0 + opts.robot_radius + gap
    grid = grid_with([(face, 0.0, 10.0, 10.0)], res=0.01)
    ctl = DWAController(grid, opts)
    ctl.new_path(np.array([(1.0, 5.0), (9.0, 5.0)]))
    return ctl, RobotState(1.0, 5.0, 0.0, 0.5, 0.0)


def test_wall_ahead_excludes_samples_that_cannot_stop() -> None:
    ctl, state = wall_ahead(gap=0.1)
    ctl.compute_command(state, [])
    d = ctl.last
    assert d is not None and d.window[:2] == pytest.approx((0.4, 0.5))
    straight = d.samples[:, 1] == 0.0
    v, ok = d.samples[straight, 0], d.admissible[straight]
    # free distance ~0.1 m (at most ~2 cm less, conservative): v <= sqrt(2 * d * v_b)
    assert np.all(ok[v <= math.sqrt(2 * 0.08 * ctl.options.max_decel)])
    assert not np.any(ok[v > math.sqrt(2 * 0.1 * ctl.options.max_decel)])
    assert 0 < ok.sum() < ok.size
    assert d.command[0] <= math.sqrt(2 * 0.1 * ctl.options.max_decel)


def test_no_admissible_sample_brakes_and_reports_zero() -> None:
    ctl, state = wall_ahead(gap=0.005)
    state = RobotState(state.x, state.y, state.theta, 0.5, 0.5)
    cmd = ctl.compute_command(state, [])
    assert ctl.last is not None and ctl.last.n_admissible == 0
    assert ctl.last.scores == {}
    # v decreases at max decel (0.5 - 1.0 * 0.1), omega towards 0 (0.5 - 3.0 * 0.1)
    assert (cmd.linear_x, cmd.angular_z) == pytest.approx((0.4, 0.2))
    assert all(math.isfinite(x) for x in ctl.last.trajectory.ravel())


def test_sensed_obstacle_ahead_is_admissibility_too() -> None:
    ctl = DWAController(empty_grid(), DWAOptions(sim_step=0.02))
    ctl.new_path(np.array([(1.0, 5.0), (9.0, 5.0)]))
    ctl.compute_command(RobotState(1.0, 5.0, 0.0, 0.5, 0.0), [Obstacle(1.5, 5.0, 0.1)])
    d = ctl.last
    assert d is not None
    straight = d.samples[:, 1] == 0.0
    # the circle's face is 0.2 m from the footprint: v <= sqrt(2 * 0.2 * 1.0) = 0.447
    assert not np.any(d.admissible[straight][d.samples[straight, 0] > math.sqrt(0.4) + 1e-9])
    assert d.command[0] <= 0.5


# ------------------------------------------------------------------ closed loop
@dataclass
class Run:
    reached: bool
    steps: int
    poses: np.ndarray
    min_clearance: float
    records: list[tuple[RobotState, DWADiagnostics]] = field(default_factory=list)


def drive(grid: GridMap, path: list[tuple[float, float]], start: tuple[float, float, float],
          obstacles: tuple[Obstacle, ...] = (), options: DWAOptions = OPTS,
          max_steps: int = 500, tol: float = 0.1, relieved: bool = False) -> Run:
    """Closed loop with the simulated robot (same limits); asserts no collision on the way.
    ``relieved``: the controller is told that the robot was parked in the band on purpose
    (:meth:`DWAController.relieve_band`, what the navigator does when an escape ends)."""
    o = options
    sim = DiffDriveSim(grid, start, obstacles, SimOptions(
        radius=o.robot_radius, max_speed=o.max_speed, max_reverse_speed=-o.min_speed,
        max_yaw_rate=o.max_yaw_rate, max_accel=o.max_accel, max_decel=o.max_decel,
        max_yaw_accel=o.max_yaw_accel, max_yaw_decel=o.max_yaw_decel))
    ctl = DWAController(grid, o)
    ctl.new_path(np.array(path, dtype=float))
    if relieved:
        ctl.relieve_band()
    goal = np.array(path[-1])
    records, poses, clearance = [], [start[:2]], math.inf
    for k in range(max_steps):
        state = sim.state
        cmd = ctl.compute_command(state, sim.obstacles_now())
        assert ctl.last is not None and ctl.last.command == (cmd.linear_x, cmd.angular_z)
        records.append((state, ctl.last))
        step = sim.step(cmd, o.dt)
        assert step.collision is None, step.collision
        clearance = min(clearance, step.clearance)
        poses.append((step.state.x, step.state.y))
        if math.hypot(step.state.x - goal[0], step.state.y - goal[1]) <= tol:
            return Run(True, k + 1, np.array(poses), clearance, records)
    return Run(False, max_steps, np.array(poses), clearance, records)


def assert_commands_in_window(run: Run, o: DWAOptions = OPTS) -> None:
    eps = 1e-9
    for state, d in run.records:
        v, w = d.command
        assert math.isfinite(v) and math.isfinite(w)
        assert o.min_speed - eps <= v <= o.max_speed + eps
        assert abs(w) <= o.max_yaw_rate + eps
        v_lo, v_hi = reachable(state.v, o.max_accel, o.max_decel, o.dt)
        w_lo, w_hi = reachable(state.omega, o.max_yaw_accel, o.max_yaw_decel, o.dt)
        assert v_lo - eps <= v <= v_hi + eps and w_lo - eps <= w <= w_hi + eps
        assert d.window == dynamic_window(state.v, state.omega, o).as_tuple()


def test_reaches_goal_on_empty_map_inside_the_window() -> None:
    run = drive(empty_grid(), [(1.0, 1.0), (8.0, 6.0)], (1.0, 1.0, 0.0))
    assert run.reached
    assert_commands_in_window(run)
    # straight-ish: travelled length close to the distance
    length = np.hypot(*np.diff(run.poses, axis=0).T).sum()
    assert length < 1.1 * math.hypot(7.0, 5.0)


def test_reaches_goal_behind_the_robot() -> None:
    run = drive(empty_grid(), [(5.0, 5.0), (2.0, 5.5)], (5.0, 5.0, 0.0))
    assert run.reached
    assert_commands_in_window(run)


def test_follows_key_points_through_an_l_shaped_corridor() -> None:
    # free: y in [1, 2] for x in [0.5, 5]; x in [4, 5] for y in [1, 5.5]; the rest occupied
    grid = grid_with([(0.5, 1.0, 5.0, 2.0), (4.0, 1.0, 5.0, 5.5)], width_m=6, height_m=6,
                     fill=100)
    run = drive(grid, [(0.8, 1.5), (4.5, 1.5), (4.5, 5.2)], (0.8, 1.5, 0.0))
    assert run.reached and run.min_clearance > 0
    assert_commands_in_window(run)


def test_steers_around_a_sensed_circle_on_the_straight_line() -> None:
    obstacle = Obstacle(5.0, 5.0, 0.3)
    run = drive(empty_grid(), [(1.0, 5.0), (9.0, 5.0)], (1.0, 5.0, 0.0), (obstacle,))
    assert run.reached
    assert_commands_in_window(run)
    assert run.min_clearance > 0.05
    near = np.abs(run.poses[:, 0] - 5.0) < 0.1
    assert np.all(np.abs(run.poses[near, 1] - 5.0) > obstacle.radius + OPTS.robot_radius)


def test_avoids_a_moving_obstacle_crossing_the_path() -> None:
    # crosses the line y = 5 at x = 5 about when the robot gets there
    crossing = Obstacle(5.0, 2.5, 0.3, vx=0.0, vy=0.3)
    run = drive(empty_grid(), [(1.0, 5.0), (9.0, 5.0)], (1.0, 5.0, 0.0), (crossing,))
    assert run.reached and run.min_clearance > 0.05
    assert_commands_in_window(run)


def test_avoids_a_head_on_moving_obstacle() -> None:
    oncoming = Obstacle(9.0, 5.05, 0.25, vx=-0.3, vy=0.0)
    run = drive(empty_grid(), [(1.0, 5.0), (9.0, 5.0)], (1.0, 5.0, 0.0), (oncoming,))
    assert run.reached and run.min_clearance > 0.05


CORRIDOR = [(0.0, 0.0, 12.0, 3.0), (0.0, 5.0, 12.0, 8.0)]  # 2 m wide, y 3..5


@pytest.mark.parametrize("relieved", [False, True])
def test_a_robot_an_escape_parked_beside_a_wall_drives_off(relieved: bool) -> None:
    # Where an escape left the robot in a 2 m corridor (bench navigation's corridor): at rest,
    # 0.27 m from the wall's face (at the band robot_radius + safety_margin, less the lookup's
    # pessimism), facing its key point up and away from the wall. With the full band standing
    # outscores every motion (clearance 0.5 against 0): it stood until the navigator's
    # recovery. Relieved, it is charged for coming nearer, not for being there.
    grid = grid_with(CORRIDOR, width_m=12, height_m=8)
    run = drive(grid, [(5.45, 3.98), (7.525, 4.575), (11.0, 4.0)], (6.09, 3.266, 0.665),
                max_steps=40, relieved=relieved)
    moved = float(np.hypot(*(run.poses[-1] - run.poses[0])))
    if relieved:
        assert run.records[0][1].command[0] > 0.0
        assert moved > 1.0  # in 4 s of simulated time
        assert run.min_clearance > 0.05
        assert_commands_in_window(run)
    else:
        assert moved < 0.05


@pytest.mark.parametrize("y, heading", [(3.22, 0.0), (3.22, -0.3), (4.78, 0.0)])
def test_a_robot_parked_0_22_m_from_a_wall_drives_off(y: float, heading: float) -> None:
    # The near-wall trap: at rest 0.02 m from contact with a corridor's wall, parallel to
    # it or heading towards it (where an escape, or DWA with its band relieved, may leave the
    # robot). The lookup's bound (up to 4 cm pessimistic) put every motion's first point in
    # contact: only standing was admissible, and the robot stood (moved 0 m in 4 s). With the
    # first points refined to the exact distance, it drives off, no nearer to the wall than
    # the refinement's slack per step allows, and without contact (drive asserts it).
    grid = grid_with(CORRIDOR, width_m=12, height_m=8)
    start = min(y - 3.0, 5.0 - y) - OPTS.robot_radius
    run = drive(grid, [(2.0, 4.0), (11.0, 4.0)], (6.0, y, heading), max_steps=40,
                relieved=True)
    assert run.records[0][1].n_admissible > 1
    assert float(np.hypot(*(run.poses[-1] - run.poses[0]))) > 0.3
    assert run.min_clearance > start - 0.01
    assert_commands_in_window(run)


def test_the_relief_ends_once_the_robot_is_clear_of_the_band() -> None:
    grid = grid_with(CORRIDOR, width_m=12, height_m=8)
    ctl = DWAController(grid, OPTS)
    ctl.new_path(np.array([(2.0, 4.0), (11.0, 4.0)]))
    ctl.relieve_band()
    ctl.compute_command(RobotState(2.0, 4.0, 0.0), [])  # the middle: 1 m from either wall
    assert not ctl.band_relieved


def test_the_band_is_no_nearer_than_the_robot_stands() -> None:
    full = OPTS.robot_radius + OPTS.safety_margin
    assert band(OPTS, 1.0, 0.04) == full
    assert band(OPTS, full + 0.01, 0.04) == pytest.approx(full - 0.03)
    assert band(OPTS, OPTS.robot_radius + 0.01, 0.04) == pytest.approx(OPTS.robot_radius - 0.03)


def test_slows_down_smoothly_on_the_last_key_point() -> None:
    run = drive(empty_grid(), [(1.0, 5.0), (4.0, 5.0)], (1.0, 5.0, 0.0), tol=0.05)
    assert run.reached
    for state, d in run.records:
        dist = math.hypot(4.0 - state.x, 5.0 - state.y)
        cap = math.sqrt(2 * OPTS.goal_decel * dist)
        assert d.command[0] <= max(cap, d.window[0]) + 1e-9
    assert run.records[-1][0].v < 0.25



def test_a_speed_limit_caps_the_samples_until_lifted() -> None:
    """:meth:`DWAController.limit_speed` (the navigator's yield to a crossing mover): no
    command faster than the limit, but for the braking the window forces from a faster
    speed; ``None`` lifts it."""
    ctl = DWAController(empty_grid(), OPTS)
    ctl.new_path(np.array([(1.0, 5.0), (9.0, 5.0)]))
    ctl.limit_speed(0.2)
    state = RobotState(1.0, 5.0, 0.0, 0.5, 0.0)
    speeds = []
    for _ in range(10):
        cmd = ctl.compute_command(state, ())
        speeds.append(cmd.linear_x)
        state = RobotState(state.x + cmd.linear_x * OPTS.dt, 5.0, 0.0, cmd.linear_x, 0.0)
    assert speeds[0] == pytest.approx(0.5 - OPTS.max_decel * OPTS.dt)  # braking at most
    assert max(speeds[3:]) <= 0.2 + 1e-9
    ctl.limit_speed(None)
    assert ctl.compute_command(state, ()).linear_x > 0.2

# ------------------------------------------------------------------ key points
def test_key_points_advance_on_clear_sight() -> None:
    ctl = DWAController(empty_grid())
    ctl.new_path(np.array([(1.0, 1.0), (3.0, 1.0), (3.0, 3.0), (8.0, 8.0)]))
    assert ctl.current_index == 0
    ctl.compute_command(RobotState(1.0, 1.0, 0.0), [])
    assert ctl.current_index == 3  # the goal is in clear sight from the start
    # a sensed obstacle between the robot and (3, 3) blocks the view: stop at (3, 1)
    ctl.new_path(np.array([(1.0, 1.0), (3.0, 1.0), (3.0, 3.0)]))
    ctl.compute_command(RobotState(1.0, 1.0, 0.0), [Obstacle(2.0, 2.0, 0.3)])
    assert ctl.current_index == 1
    assert ctl.last is not None and ctl.last.local_goal == (3.0, 1.0)


def segment_is_clear(static: StaticClearance, obs: np.ndarray, a: np.ndarray, b: np.ndarray,
                     radius: float) -> bool:
    """Whether a disc of ``radius`` [m] slides from ``a`` to ``b`` clear of the static bound and
    of ``obs``: the key-point tracker's line-of-sight kernel."""
    return in_sight(*static.lookup_args, obs, float(a[0]), float(a[1]), float(b[0]),
                    float(b[1]), radius)


def test_key_points_wait_for_the_switching_radius_behind_a_corner() -> None:
    # a wall block fills the inside of the corner, so (4.5, 5) is hidden until the corner
    grid = grid_with([(0.0, 2.0, 4.0, 10.0)])
    path = [(1.0, 1.0), (4.5, 1.0), (4.5, 5.0), (4.5, 8.0)]
    run = drive(grid, path, (1.0, 1.0, 0.0), max_steps=400, tol=0.1)
    assert run.reached
    static = StaticClearance(grid, OPTS.lookup_resolution)
    radius = OPTS.robot_radius + OPTS.safety_margin
    indices = [d.key_index for _, d in run.records]
    assert indices == sorted(indices) and indices[0] == 1 and indices[-1] == 3
    first = indices.index(2)
    state = run.records[first][0]
    here = np.array([state.x, state.y])
    near_corner = math.hypot(*(here - np.array(path[1]))) <= OPTS.switching_radius
    no_obstacles = np.zeros((0, 5))
    assert near_corner or segment_is_clear(static, no_obstacles, here, np.array(path[2]), radius)
    before = run.records[first - 1][0]
    assert not segment_is_clear(static, no_obstacles, np.array([before.x, before.y]),
                                np.array(path[2]), radius) or first == 0


# ------------------------------------------------------------------ contract details
def test_same_inputs_same_command() -> None:
    def once() -> tuple[float, float]:
        ctl = DWAController(empty_grid())
        ctl.new_path(np.array([(1.0, 5.0), (9.0, 5.0)]))
        cmd = ctl.compute_command(RobotState(1.0, 5.0, 0.0, 0.3, 0.0), [Obstacle(2.5, 5.0, 0.3)])
        return cmd.linear_x, cmd.angular_z

    assert once() == once()


def test_diagnostics_describe_the_step() -> None:
    ctl = DWAController(empty_grid())
    ctl.new_path(np.array([(1.0, 5.0), (9.0, 5.0)]))
    cmd = ctl.compute_command(RobotState(1.0, 5.0, 0.0, 0.2, 0.0), [Obstacle(3.0, 5.5, 0.2)])
    d = ctl.last
    assert d is not None
    assert d.n_samples == OPTS.n_samples == len(d.samples) == len(d.admissible)
    assert d.n_admissible == int(d.admissible.sum()) > 0
    assert d.trajectory.shape == (OPTS.horizon_steps, 3)
    assert set(d.scores) == {"heading", "clearance", "velocity", "path_align"}
    assert all(0.0 <= s <= 1.0 for s in d.scores.values())
    assert 0 < d.min_clearance < math.inf
    assert d.command == (cmd.linear_x, cmd.angular_z)


@pytest.mark.parametrize(("name", "value"), [
    ("max_speed", 0.0), ("max_speed", math.nan), ("min_speed", 0.1), ("dt", -0.1),
    ("v_samples", 0), ("w_samples", 2.5), ("robot_radius", -1.0), ("sim_step", 10.0),
    ("heading_weight", -1.0), ("lookup_resolution", 0.0), ("max_decel", True)])
def test_bad_options_name_the_field(name: str, value: object) -> None:
    with pytest.raises(InvalidOptions) as err:
        DWAOptions(**{name: value})
    assert err.value.field == name


def test_bad_inputs_are_clear_errors() -> None:
    ctl = DWAController(empty_grid())
    with pytest.raises(RuntimeError, match="new_path"):
        ctl.compute_command(RobotState(1.0, 1.0, 0.0), [])
    with pytest.raises(ValueError, match="shape"):
        ctl.new_path(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        ctl.new_path(np.array([(0.0, 0.0), (math.inf, 1.0)]))
    ctl.new_path(np.array([(1.0, 1.0), (2.0, 2.0)]))
    with pytest.raises(ValueError, match="state.theta"):
        ctl.compute_command(RobotState(1.0, 1.0, math.nan), [])
    # non-finite sensed obstacles are ignored, not propagated
    cmd = ctl.compute_command(RobotState(1.0, 1.0, 0.0), [Obstacle(math.nan, 1.0, 0.2)])
    assert math.isfinite(cmd.linear_x) and math.isfinite(cmd.angular_z)


def test_set_grid_takes_new_obstacles_into_account() -> None:
    ctl = DWAController(empty_grid())
    ctl.new_path(np.array([(1.0, 5.0), (9.0, 5.0)]))
    state = RobotState(1.0, 5.0, 0.0, 0.5, 0.0)
    ctl.compute_command(state, [])
    assert ctl.last is not None and ctl.last.n_admissible == ctl.last.n_samples
    ctl.set_grid(grid_with([(1.0 + OPTS.robot_radius + 0.005, 0.0, 10.0, 10.0)]))
    ctl.compute_command(state, [])
    assert ctl.last.n_admissible == 0 and ctl.current_index == 1
