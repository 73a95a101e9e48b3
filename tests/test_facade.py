"""The facade ``from service.core import GridMap, load_map, plan``: validation, frames, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

import service.core as core
from service.core import (
    GoalOccupied,
    GoalOutsideMap,
    GridMap,
    InvalidMap,
    InvalidOptions,
    NoPathFound,
    PlanningError,
    PlanningTimeout,
    StartOccupied,
    StartOutsideMap,
    load_map,
    plan,
)

PLANNER_NAMES = ("astar", "improved_astar", "jps")


def open_grid(h: int = 20, w: int = 30, resolution: float = 0.1,
              origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> GridMap:
    return GridMap(np.zeros((h, w), dtype=np.int8), resolution, origin)


def test_facade_names() -> None:
    assert {"GridMap", "load_map", "plan"} <= set(core.__all__)
    assert callable(load_map) and callable(plan) and isinstance(GridMap, type)


# -------------------------------------------------------------------- GridMap validation
@pytest.mark.parametrize(("kwargs", "field"), [
    ({"data": np.zeros((3, 3), dtype=np.int32)}, "data"),
    ({"data": np.zeros((3, 3), dtype=float)}, "data"),
    ({"data": np.zeros(9, dtype=np.int8)}, "data"),
    ({"data": np.zeros((0, 4), dtype=np.int8)}, "data"),
    ({"data": np.full((2, 2), 101, dtype=np.int8)}, "data"),
    ({"data": np.full((2, 2), -2, dtype=np.int8)}, "data"),
    ({"resolution": float("nan")}, "resolution"),
    ({"resolution": 0.0}, "resolution"),
    ({"resolution": -0.05}, "resolution"),
    ({"origin": (0.0, float("inf"), 0.0)}, "origin"),
    ({"origin": (0.0, 0.0)}, "origin"),
    ({"origin": (0.0, 0.0, 0.3)}, "origin.yaw"),
])
def test_gridmap_rejects(kwargs: dict, field: str) -> None:
    args = {"data": np.zeros((3, 3), dtype=np.int8), "resolution": 0.05,
            "origin": (0.0, 0.0, 0.0), **kwargs}
    with pytest.raises(InvalidMap) as err:
        GridMap(args["data"], args["resolution"], args["origin"])
    assert err.value.field == field and err.value.code == "INVALID_MAP"


# ----------------------------------------------------------------------- frames
def test_world_cell_conversions_with_origin_and_fine_resolution() -> None:
    grid = open_grid(40, 60, 0.05, (-3.2, 1.7, 0.0))
    assert grid.world_to_cell(-3.2, 1.7) == (0, 0)
    assert grid.world_to_cell(-3.2 - 1e-9, 1.7) == (-1, 0)
    assert grid.world_to_cell(-3.2 + 10 * 0.05 + 0.049, 1.7 + 7 * 0.05 + 0.001) == (10, 7)
    assert grid.cell_to_world(10, 7) == pytest.approx((-3.2 + 10.5 * 0.05, 1.7 + 7.5 * 0.05))
    cells = np.array([[0, 0], [59, 39], [12, 31]])
    world = grid.cells_to_world(cells)
    cx, cy = grid.world_to_cell(world[:, 0], world[:, 1])
    np.testing.assert_array_equal(np.column_stack([cx, cy]), cells)
    np.testing.assert_allclose(grid.world_to_grid(world), cells, atol=1e-9)
    assert grid.size_m == pytest.approx((3.0, 2.0))


@pytest.mark.parametrize("planner", PLANNER_NAMES)
def test_plan_in_world_frame(planner: str) -> None:
    grid = open_grid(40, 60, 0.05, (-3.2, 1.7, 0.0))
    start, goal = (-3.2 + 0.03, 1.7 + 0.04), (-3.2 + 9 * 0.05 + 0.01, 1.7 + 4 * 0.05 + 0.02)
    result = plan(grid, start, goal, planner=planner)
    np.testing.assert_allclose(result.path[0], grid.cell_to_world(0, 0))
    np.testing.assert_allclose(result.path[-1], grid.cell_to_world(9, 4))
    steps = np.linalg.norm(np.diff(result.path, axis=0), axis=1)
    assert np.all(np.isclose(steps, 0.05) | np.isclose(steps, 0.05 * math.sqrt(2)))
    for pts in (result.path, result.key_points, result.smoothed):
        assert pts.ndim == 2 and pts.shape[1] == 2
        np.testing.assert_allclose(pts[[0, -1]], result.path[[0, -1]])
    if planner in ("astar", "jps"):  # 4 diagonal + 5 straight steps is optimal
        assert result.length == pytest.approx((4 * math.sqrt(2) + 5) * 0.05)
    assert result.smoothed_stats.length == pytest.approx(math.hypot(9, 4) * 0.05)
    # A* closes every cell of the path; jump point search only the start, the bend and the goal
    assert result.expanded >= (3 if planner == "jps" else 9)


# ----------------------------------------------------------------------- errors
@pytest.mark.parametrize("planner", PLANNER_NAMES)
@pytest.mark.parametrize(("start", "goal", "error", "field"), [
    ((-0.01, 0.5), (1.0, 1.0), StartOutsideMap, "start"),
    ((0.5, 2.0), (1.0, 1.0), StartOutsideMap, "start"),
    ((0.5, 0.5), (3.0, 1.0), GoalOutsideMap, "goal"),
    ((0.5, 0.5), (1.0, -5.0), GoalOutsideMap, "goal"),
    ((1.05, 1.05), (0.5, 0.5), StartOccupied, "start"),
    ((0.5, 0.5), (1.05, 1.05), GoalOccupied, "goal"),
])
def test_endpoint_errors(planner: str, start: tuple, goal: tuple, error: type,
                         field: str) -> None:
    data = np.zeros((20, 30), dtype=np.int8)
    data[10, 10] = 100
    with pytest.raises(error) as err:
        plan(GridMap(data, 0.1), start, goal, planner=planner)
    assert err.value.field == field
    assert tuple(err.value.value) == pytest.approx(start if field == "start" else goal)


@pytest.mark.parametrize("start", [(1e308, 0.5), (0.5, -1e308), (-2e300, 3e300)])
def test_far_away_finite_endpoints_are_outside_the_map(start: tuple) -> None:
    """Coordinates whose cell index overflows a float are outside, not an error of their own."""
    with pytest.raises(StartOutsideMap):
        plan(open_grid(origin=(-1.0, 2.0, 0.0)), start, (0.5, 2.5))


def test_one_point_cells_are_those_of_the_array_path() -> None:
    """``world_to_cell`` of one float point (plain arithmetic) gives the array path's cell:
    cell borders, far-away and non-finite coordinates included."""
    grid = open_grid(resolution=0.05, origin=(-1.0, 2.0, 0.0))
    rng = np.random.default_rng(3)
    points = np.concatenate([rng.uniform(-2.0, 3.0, (2000, 2)),
                             np.array([[-1.0, 2.0], [-0.95, 2.05], [0.1, 2.15], [0.5, 2.6],
                                       [1e300, -1e300], [np.nan, 0.0], [0.0, np.inf]])])
    cx, cy = grid.world_to_cell(points[:, 0], points[:, 1])
    for (x, y), want in zip(points.tolist(), zip(cx.tolist(), cy.tolist(), strict=True),
                            strict=True):
        assert grid.world_to_cell(x, y) == want


@pytest.mark.parametrize("planner", PLANNER_NAMES)
def test_endpoint_inside_the_inflation_radius(planner: str) -> None:
    data = np.zeros((20, 30), dtype=np.int8)
    data[10, 10] = 100
    grid = GridMap(data, 0.1)
    near = grid.cell_to_world(11, 10)  # clearance 0.05 m
    far = grid.cell_to_world(25, 15)
    plan(grid, near, far, planner=planner)  # fine without inflation
    with pytest.raises(StartOccupied, match="inflation"):
        plan(grid, near, far, planner=planner, robot_radius=0.06)
    with pytest.raises(GoalOccupied, match="inflation"):
        plan(grid, far, near, planner=planner, robot_radius=0.04, safety_margin=0.02)


@pytest.mark.parametrize("planner", PLANNER_NAMES)
def test_no_path_found(planner: str) -> None:
    data = np.zeros((20, 30), dtype=np.int8)
    data[:, 15] = 100
    with pytest.raises(NoPathFound) as err:
        plan(GridMap(data, 0.1), (0.5, 0.5), (2.5, 1.5), planner=planner)
    assert err.value.field == "goal" and err.value.code == "NO_VALID_PATH"


def test_inflation_closes_a_gap() -> None:
    data = np.zeros((20, 30), dtype=np.int8)
    data[:, 15] = 100
    data[9:12, 15] = 0  # a 0.3 m doorway: a robot with radius 0.2 does not fit
    grid = GridMap(data, 0.1)
    assert plan(grid, (0.5, 1.05), (2.5, 1.05), robot_radius=0.1).length > 0
    with pytest.raises(NoPathFound):
        plan(grid, (0.5, 1.05), (2.5, 1.05), robot_radius=0.2)


@pytest.mark.parametrize("planner", PLANNER_NAMES)
def test_planning_timeout(planner: str) -> None:
    rng = np.random.default_rng(0)
    data = np.where(rng.random((1000, 1000)) < 0.2, 100, 0).astype(np.int8)
    data[0, 0] = data[-1, -1] = 0
    with pytest.raises(PlanningTimeout) as err:
        plan(GridMap(data), (0.5, 0.5), (999.5, 999.5), planner=planner, time_budget=1e-6)
    assert err.value.field == "time_budget" and err.value.code == "TIMEOUT"


@pytest.mark.parametrize(("options", "field"), [
    ({"robot_radius": -0.1}, "robot_radius"),
    ({"safety_margin": float("nan")}, "safety_margin"),
    ({"direction_mode": 4}, "direction_mode"),
    ({"time_budget": 0.0}, "time_budget"),
    ({"heuristic_factor": -1.0}, "heuristic_factor"),
    ({"turbo": True}, "turbo"),
    ({"planner": "dijkstra"}, "planner"),
])
def test_invalid_options(options: dict, field: str) -> None:
    with pytest.raises(InvalidOptions) as err:
        plan(open_grid(), (0.5, 0.5), (1.5, 1.5), **options)
    assert err.value.field == field and err.value.code == "VALIDATION_ERROR"


@pytest.mark.parametrize(("start", "field"), [("abc", "start"), ((float("nan"), 1.0), "start"),
                                              ((1.0,), "start")])
def test_malformed_points(start: object, field: str) -> None:
    with pytest.raises(InvalidOptions) as err:
        plan(open_grid(), start, (1.5, 1.5))  # type: ignore[arg-type]
    assert err.value.field == field


def test_grid_must_be_a_gridmap() -> None:
    with pytest.raises(PlanningError) as err:
        plan(np.zeros((3, 3), dtype=np.int8), (0.5, 0.5), (1.5, 1.5))  # type: ignore[arg-type]
    assert err.value.field == "grid"
