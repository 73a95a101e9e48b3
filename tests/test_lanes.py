"""One-way lanes found on a map (service.core.lanes): which corridors get a direction, and that a
navigation planned on the walled map never enters one against it, in a fleet run too."""

from __future__ import annotations

import numpy as np
import pytest

from bench.fleet_traffic import (
    OPTIONS,
    cell_centre,
    corridor_map,
    intersection,
    one_lane_aisle,
    open_map,
    room_map,
    warehouse_map,
    warehouse_picks,
)
from service.core import GridMap
from service.core.lanes import Lanes
from service.core.planners import GridPlanner
from service.core.timed_traffic import TimedTrafficOptions
from service.offline_fleet import run_fleet

ROOM = 3 * 0.2 + 0.15  # [m] the runner's: three robot radii and the gap
CLEAR = 0.4  # [m] the runner's: the planner's inflation and a cell


def lanes_of(grid: GridMap) -> Lanes:
    return Lanes.of(grid, ROOM, CLEAR)


def test_the_warehouse_aisles_are_one_way_in_alternating_directions() -> None:
    lanes = lanes_of(warehouse_map())
    assert len(lanes.lanes) == 7  # the aisles between the shelf rows and along the walls
    by_y = sorted(lanes.lanes, key=lambda lane: np.nonzero(lane.cells)[0].mean())
    east = [bool(np.nonzero(lane.exit)[1].mean() > np.nonzero(lane.entry)[1].mean())
            for lane in by_y]
    assert east in ([True, False] * 3 + [True], [False, True] * 3 + [False])
    assert all(lane.halls == by_y[0].halls for lane in by_y)  # both cross aisles


@pytest.mark.parametrize("grid", [open_map(), room_map(), corridor_map(), intersection()[0]])
def test_maps_without_one_lane_corridors_have_no_lanes(grid: GridMap) -> None:
    assert lanes_of(grid).lanes == []


def test_the_only_way_between_two_halls_stays_two_way() -> None:
    lanes = lanes_of(one_lane_aisle()[0])
    assert [lane.way for lane in lanes.lanes] == [-1]  # a bridge: batched by direction
    grid = one_lane_aisle()[0]
    assert lanes.grid_for((1.5, 4.0), (14.5, 4.0)) is lanes.grid_for((14.5, 4.0), (1.5, 4.0))
    assert np.array_equal(lanes.grid_for((1.5, 4.0), (14.5, 4.0)).data, grid.data)


def planned(grid: GridMap, start: tuple[float, float], goal: tuple[float, float]) -> np.ndarray:
    return GridPlanner("astar", OPTIONS.planner).plan(grid, start, goal).path


def test_a_path_on_the_walled_map_enters_an_aisle_at_its_entry_and_leaves_at_its_exit() -> None:
    grid = warehouse_map()
    lanes = lanes_of(grid)
    wrong = 0
    for row in range(0, 13, 2):  # a pick in each aisle, from the west cross aisle and on east
        start, pick, drop = cell_centre(row, 1), cell_centre(row, 6), cell_centre(6, 1)
        for a, b in ((start, pick), (pick, drop)):
            assert not lanes.against(planned(lanes.grid_for(a, b), a, b)), (row, a, b)
            wrong += lanes.against(planned(grid, a, b))
    assert wrong >= 3  # the shortest paths go in and out the way they came, against it


def test_a_robot_inside_a_lane_with_its_goal_behind_it_in_the_lane_may_turn() -> None:
    lanes = lanes_of(warehouse_map())
    a, b = cell_centre(2, 10), cell_centre(2, 5)
    assert np.array_equal(lanes.grid_for(a, b).data, lanes.grid_for(b, a).data)
    assert len(planned(lanes.grid_for(a, b), a, b)) > 0


@pytest.mark.timeout(900)
def test_a_small_warehouse_fleet_on_lanes_keeps_their_directions_and_arrives() -> None:
    """Four robots whose shortest paths take four of their eight legs into or out of an aisle
    against its direction (seed 3): on lanes, none does, and all arrive without contact."""
    grid, robots, _ = warehouse_picks(4, seed=3)
    out = run_fleet(grid, robots, options=OPTIONS, timed=TimedTrafficOptions(lanes=True),
                    max_time=300.0)
    assert out.arrived == len(robots) and out.contacts == 0
    lanes = lanes_of(grid)
    for rid, track in out.trajectories.items():
        assert not lanes.against(track[:, 1:]), rid


def test_every_pick_face_is_reached_from_both_cross_aisles_and_left_on_the_lanes() -> None:
    """A wall is left open where a goal or start is too near it to plan (a pick face at an
    aisle's very end): every pick face has a path there and back on the walled maps."""
    grid = warehouse_map()
    lanes = lanes_of(grid)
    for row in range(0, 13, 2):
        for col in range(3, 17):
            pick = cell_centre(row, col)
            for hall in (cell_centre(6, 1), cell_centre(6, 18)):
                for a, b in ((hall, pick), (pick, hall)):
                    assert len(planned(lanes.grid_for(a, b), a, b)) > 0
