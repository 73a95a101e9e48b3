"""The fusion navigator: following, blocked ways (recovery + re-plan), clear failures, the goal
yaw, the sensed-obstacle filter, and every command inside the limits and the dynamic window."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from service.core import GridMap, InvalidOptions, Obstacle, RobotState, Twist
from service.core.nav.navigator import FusionNavigator
from service.core.nav.options import NavigatorOptions
from service.offline import RunOptions, command_violations, run_simulation


def walled(width: int, height: int) -> np.ndarray:
    data = np.zeros((height, width), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    return data


def two_corridors() -> GridMap:
    """Two rooms joined by a short corridor (y = 5) and a long one (y = 9), both 1 m wide."""
    data = np.full((11, 20), 100, dtype=np.int8)
    data[1:10, 1:4] = 0
    data[1:10, 16:19] = 0
    data[5, 4:16] = 0
    data[9, 4:16] = 0
    return GridMap(data, 1.0)


@pytest.fixture(scope="module")
def blocked_corridor_run():
    """The robot drives up to the blocked corridor (no re-planning ahead) and recovers."""
    grid = two_corridors()
    options = RunOptions(nav=NavigatorOptions(replan_interval=None))
    outcome = run_simulation(grid, (1.5, 5.5, 0.0), (17.5, 5.5), [Obstacle(10.5, 5.5, 0.35)],
                             options=options)
    return grid, outcome


def test_a_blocked_path_seen_ahead_is_replanned_before_the_robot_gets_stuck(
        blocked_corridor_run) -> None:
    grid = two_corridors()
    out = run_simulation(grid, (1.5, 5.5, 0.0), (17.5, 5.5), [Obstacle(10.5, 5.5, 0.35)])
    assert out.success and out.collisions == 0, out.message
    assert out.replans >= 1 and out.recoveries == 0
    kinds = [e.kind for e in out.events]
    assert "replan" in kinds and "blocked" not in kinds
    assert out.final_plan.smoothed_stats.length > 20.0  # the long corridor
    assert out.travelled_length < blocked_corridor_run[1].travelled_length  # no drive up to it


def test_blocked_corridor_forces_a_replan_and_the_robot_still_arrives(blocked_corridor_run):
    _, out = blocked_corridor_run
    assert out.success, out.message
    assert out.collisions == 0 and out.min_clearance > 0.0
    assert out.replans >= 1 and out.recoveries >= 1
    kinds = [e.kind for e in out.events]
    assert kinds.index("blocked") < kinds.index("recovery") < kinds.index("replan")
    assert out.plan.smoothed_stats.length == pytest.approx(16.0)  # the first plan: short corridor
    assert out.final_plan.smoothed_stats.length > 20.0  # the re-plan: the long one
    assert out.trajectory[:, 2].max() > 8.5  # and the robot went through it
    assert math.dist(out.trajectory[-1, 1:3], (17.5, 5.5)) <= NavigatorOptions().xy_goal_tolerance


def test_every_command_is_inside_the_limits_and_the_window(blocked_corridor_run):
    _, out = blocked_corridor_run
    assert command_violations(out) == []
    assert (out.commands[:, 0] < 0).any()  # the back-off reversed, inside the window too


def test_a_goal_enclosed_by_new_obstacles_fails_clearly() -> None:
    grid = GridMap(walled(20, 20), 1.0)
    ring = [Obstacle(15.5 + 1.3 * math.cos(a), 15.5 + 1.3 * math.sin(a), 0.3)
            for a in np.linspace(0.0, 2 * math.pi, 14, endpoint=False)]
    out = run_simulation(grid, (3.5, 3.5, 0.0), (15.5, 15.5), ring,
                         options=RunOptions(max_time=400.0))
    assert not out.success
    assert out.reason in {"NO_VALID_PATH", "GOAL_OCCUPIED", "TOO_MANY_RECOVERIES",
                          "TOO_MANY_REPLANS"}, out.message
    assert out.travel_time < 300.0  # gave up on its own, long before the time limit
    assert out.collisions == 0
    assert out.events[-1].kind == "failed" and out.events[-1].reason == out.reason
    assert command_violations(out) == []


def test_goal_yaw_is_reached_by_rotating_in_place() -> None:
    grid = GridMap(walled(12, 12), 1.0)
    out = run_simulation(grid, (2.5, 2.5, 0.0), (8.5, 8.5), goal_yaw=-math.pi / 2,
                         options=RunOptions(max_time=120.0))
    assert out.success, out.message
    final = out.trajectory[-1]
    yaw_error = abs(math.remainder(final[3] + math.pi / 2, math.tau))
    assert yaw_error <= NavigatorOptions().yaw_goal_tolerance
    assert final[4] == 0.0 and final[5] == pytest.approx(0.0, abs=1e-12)
    assert command_violations(out) == []


@pytest.mark.parametrize("start, goal, reason", [
    ((5.5, 5.5), (2.5, 2.5), "START_OCCUPIED"),
    ((2.5, 2.5), (50.0, 2.5), "GOAL_OUTSIDE_MAP"),
    ((2.5, 2.5), (5.5, 5.5), "GOAL_OCCUPIED"),
])
def test_planning_errors_become_the_failure_reason(start, goal, reason) -> None:
    data = walled(10, 10)
    data[5, 5] = 100
    nav = FusionNavigator(GridMap(data, 1.0), goal)
    step = nav.step(RobotState(*start, 0.0), [], 0.0)
    assert step.status.state == "failed" and step.status.reason == reason
    assert step.command == Twist(0.0, 0.0)
    assert step.status.events[-1].kind == "failed"
    again = nav.step(RobotState(*start, 0.0), [], 0.1)
    assert again.status.state == "failed" and again.command == Twist(0.0, 0.0)


def test_a_non_finite_state_fails_instead_of_crashing() -> None:
    nav = FusionNavigator(GridMap(walled(10, 10), 1.0), (7.5, 7.5))
    step = nav.step(RobotState(float("nan"), 2.5, 0.0), [], 0.0)
    assert step.status.state == "failed" and step.status.reason == "INVALID_STATE"


class RecordingController:
    """A stand-in controller: drives straight ahead (or stands still) and records what it sees."""

    def __init__(self, speed: float) -> None:
        self.speed = speed
        self.seen: list[list[Obstacle]] = []
        self.paths: list[np.ndarray] = []
        self.grids: list[GridMap] = []
        self.current_index = 1
        self.last = None

    def new_path(self, path: np.ndarray) -> None:
        self.paths.append(np.array(path))

    def set_grid(self, grid: GridMap) -> None:
        self.grids.append(grid)

    def compute_command(self, state: RobotState, obstacles: Sequence[Obstacle]) -> Twist:
        self.seen.append(list(obstacles))
        return Twist(min(self.speed, state.v + 0.05), 0.0)


def test_returns_on_known_walls_are_filtered_unknown_ones_passed_on() -> None:
    grid = GridMap(walled(10, 10), 1.0)
    fake = RecordingController(0.0)
    nav = FusionNavigator(grid, (7.5, 2.5), controller=fake)
    wall = [Obstacle(1.0, 2.2, 0.02), Obstacle(9.0, 9.0, 0.02), Obstacle(4.0, 1.0, 0.0)]
    new = Obstacle(5.0, 2.6, 0.02)
    nav.step(RobotState(2.5, 2.5, 0.0), [*wall, new], 0.0)
    assert fake.seen[-1] == [new]


def test_a_stuck_robot_recovers_then_gives_up_with_a_reason() -> None:
    grid = GridMap(walled(12, 12), 1.0)
    fake = RecordingController(0.0)  # never moves
    opts = NavigatorOptions(progress_timeout=1.0, max_recoveries=2, backoff_distance=0.0)
    nav = FusionNavigator(grid, (9.5, 2.5), controller=fake, nav_options=opts)
    state, kinds = RobotState(2.5, 2.5, 0.0), []
    for k in range(400):
        step = nav.step(state, [], 0.1 * k)
        kinds += [e.kind for e in step.status.events]
        if nav.done:
            break
    assert step.status.state == "failed" and step.status.reason == "TOO_MANY_RECOVERIES"
    assert kinds.count("recovery") == 2 and kinds.count("replan") == 2
    assert kinds.count("blocked") == 3
    assert len(fake.paths) == 3 and len(fake.grids) == 2  # first plan + 2 re-plans


def test_navigator_options_are_validated() -> None:
    for field, kwargs in (("planner", {"planner": "dijkstra"}),
                          ("waypoints", {"waypoints": "all"}),
                          ("xy_goal_tolerance", {"xy_goal_tolerance": 0.0}),
                          ("max_replans", {"max_replans": -1}),
                          ("backoff_speed", {"backoff_speed": float("nan")})):
        with pytest.raises(InvalidOptions) as err:
            NavigatorOptions(**kwargs)
        assert err.value.field == field


# --------------------------------------------------------------- fusionnav simulate
@pytest.fixture(scope="module")
def map_file(tmp_path_factory) -> str:
    from service.core.mapfiles import save_map

    path = tmp_path_factory.mktemp("maps") / "room.yaml"
    save_map(GridMap(walled(12, 12), 1.0), path)
    return str(path)


def test_cli_simulate_prints_the_outcome_as_json(map_file, tmp_path, capsys) -> None:
    import json

    from service.cli import main

    obstacles = tmp_path / "obstacles.json"
    obstacles.write_text(json.dumps([{"x": 5.5, "y": 5.0, "radius": 0.3, "vx": 0.0, "vy": 0.1}]))
    png = tmp_path / "run.png"
    code = main(["simulate", map_file, "--start", "2.5,2.5,0", "--goal", "9.5,9.5",
                 "--obstacles", str(obstacles), "--json", "--png", str(png), "--max-time", "120"])
    from schemas.simulation import SimulationReport

    doc = json.loads(capsys.readouterr().out)
    report = SimulationReport.model_validate(doc)  # the robot API's models
    assert code == 0 and report.navigation.state == "succeeded" and report.collision is None
    assert set(doc["trajectory"][0]) == {"t", "x", "y", "theta", "v", "omega"}
    assert len(report.commands) == len(report.trajectory) - 1
    assert [c.seq for c in report.commands] == list(range(len(report.commands)))
    last = report.trajectory[-1]
    assert math.dist((last.x, last.y), (9.5, 9.5)) <= 0.25
    assert report.navigation.travelled > math.dist((2.5, 2.5), (9.5, 9.5)) - 0.3
    assert report.navigation.elapsed == pytest.approx(last.t)
    assert report.plan is not None and report.plan.raw_length >= report.plan.smoothed_length
    assert report.obstacles[0].vy == 0.1
    assert png.stat().st_size > 0


@pytest.mark.parametrize("content, field", [
    ("not json", "obstacles"),
    ('{"x": 1}', "obstacles"),
    ('[{"x": 1, "y": 2}]', "obstacles[0].radius"),
    ('[{"x": 1, "y": 2, "radius": -1}]', "obstacles[0].radius"),
    ('[{"x": 1, "y": 2, "radius": 0.2, "z": 3}]', "obstacles[0].z"),
    ('[{"x": "a", "y": 2, "radius": 0.2}]', "obstacles[0].x"),
])
def test_cli_simulate_rejects_bad_obstacle_files(map_file, tmp_path, capsys, content,
                                                 field) -> None:
    from service.cli import main

    bad = tmp_path / "bad.json"
    bad.write_text(content)
    code = main(["simulate", map_file, "--start", "2.5,2.5,0", "--goal", "9.5,9.5",
                 "--obstacles", str(bad)])
    err = capsys.readouterr().err
    assert code == 2 and f" {field}:" in err


def test_cli_simulate_reports_a_failure_with_its_reason(map_file, capsys) -> None:
    from service.cli import main

    code = main(["simulate", map_file, "--start", "2.5,2.5,0", "--goal", "0.5,9.5"])
    out = capsys.readouterr().out
    assert code == 1 and "FAILED [GOAL_OCCUPIED]" in out
    assert main(["simulate", map_file + ".missing", "--start", "2.5,2.5,0", "--goal", "5,5"]) == 2


# --------------------------------------------------------------- shared control grids
def test_control_maps_share_one_lookup_per_grid_and_evict_the_oldest() -> None:
    from service.core.nav.maps import ControlMaps

    maps = ControlMaps(capacity=2)
    a, b, c = (GridMap(np.zeros((8, 8), dtype=np.int8), resolution=1.0) for _ in range(3))
    first = maps.get(a, 0.25, 0.05)
    assert maps.get(a, 0.25, 0.05)[1] is first[1]  # the same lookup object, not a rebuild
    assert first[0].resolution == 0.25 and first[0].width == 32
    assert maps.get(a, 0.5, 0.05)[1] is not first[1]  # another control cell is another entry
    maps.get(b, 0.25, 0.05)
    maps.get(c, 0.25, 0.05)  # capacity 2: the entries of a are gone
    assert maps.get(a, 0.25, 0.05)[1] is not first[1]


def test_the_path_heading_points_ahead_once_the_robot_has_left_the_plan_start():
    """Simulated time: planned at (1, 5) towards (9, 5), then the robot is 0.64 m away from
    where the plan began (an escape took it aside). The heading escapes and recovery spins turn
    to is the goal's bearing, not back to the plan's first waypoint."""
    grid = GridMap(walled(100, 100), 0.1)
    nav = FusionNavigator(grid, (9.0, 5.0))
    nav.step(RobotState(1.0, 5.0, 0.0), [], 0.0)
    assert nav.route is not None and np.allclose(nav.route.waypoints[0], (1.0, 5.0))
    moved = RobotState(1.5, 4.6, -0.5, 0.2, 0.0, 1.0)
    nav.step(moved, [], 1.0)
    assert nav.path_heading(moved) == pytest.approx(math.atan2(0.4, 7.5), abs=0.02)
    assert nav.route.heading(moved, 0.25, index=0) == pytest.approx(math.atan2(0.4, 7.5),
                                                                   abs=0.02)
