"""Wire models: strict validation with field-level errors, and agreement with the core."""

from __future__ import annotations

import base64
import dataclasses
import math

import pytest
from pydantic import ValidationError

from schemas import ErrorCode, OccupancyGrid, PlanOptions, PlanRequest, Problem
from schemas.errors import problem_type
from service.core import PlannerOptions, errors


def _grid(**kw: object) -> OccupancyGrid:
    return OccupancyGrid.model_validate({"width": 2, "height": 2, "resolution": 0.5, **kw})


def _locs(exc: pytest.ExceptionInfo[ValidationError]) -> list[tuple]:
    return [e["loc"] for e in exc.value.errors()]


def test_occupancy_grid_accepts_list_or_base64_and_round_trips() -> None:
    listed = _grid(data=[0, 100, -1, 50])
    packed = _grid(data_base64=base64.b64encode(bytes([0, 100, 255, 50])).decode())
    assert listed.data == [0, 100, -1, 50]
    assert packed.data_base64 == bytes([0, 100, 255, 50])
    again = OccupancyGrid.model_validate_json(packed.model_dump_json())
    assert again.data_base64 == packed.data_base64


@pytest.mark.parametrize(("cells", "loc"), [
    ({"data": [0, 0, 0]}, ("data",)),                     # wrong count
    ({"data": [0, 0, 0, 101]}, ("data", 3)),              # value above 100
    ({"data": [0, 0, -2, 0]}, ("data", 2)),               # value below -1
    ({"data": [0, 0, 0.5, 0]}, ("data", 2)),              # not an integer
    ({"data": [0, 0, True, 0]}, ("data", 2)),             # booleans are not cells
    ({"data_base64": "AAAA"}, ("data_base64",)),          # 3 bytes for 4 cells
    ({"data_base64": "AA!A"}, ("data_base64",)),          # not base64
    ({"data_base64": "AAA"}, ("data_base64",)),           # bad padding
])
def test_occupancy_grid_rejects_bad_cells_naming_the_field(cells: dict, loc: tuple) -> None:
    with pytest.raises(ValidationError) as exc:
        _grid(**cells)
    assert loc in _locs(exc)


def test_occupancy_grid_needs_exactly_one_encoding() -> None:
    for cells in ({}, {"data": [0] * 4, "data_base64": "AAAAAA=="}):
        with pytest.raises(ValidationError, match="exactly one of data or data_base64"):
            _grid(**cells)


@pytest.mark.parametrize(("field", "value"), [
    ("resolution", 0.0), ("resolution", -1.0), ("resolution", math.nan), ("resolution", math.inf),
    ("width", 0), ("width", 10**7), ("height", -3),
])
def test_occupancy_grid_rejects_bad_geometry(field: str, value: float) -> None:
    with pytest.raises(ValidationError) as exc:
        _grid(**{field: value, "data": [0] * 4})
    assert (field,) in _locs(exc)


def test_origin_must_be_finite_and_unknown_fields_are_rejected() -> None:
    with pytest.raises(ValidationError) as exc:
        _grid(data=[0] * 4, origin={"x": math.inf, "y": 0})
    assert ("origin", "x") in _locs(exc)
    with pytest.raises(ValidationError) as exc:
        _grid(data=[0] * 4, colour="red")
    assert ("colour",) in _locs(exc)


def test_plan_options_defaults_are_the_core_defaults_but_the_footprint() -> None:
    """An omitted footprint is the service's default (the driven one, GET /v1/defaults), not the
    core's point robot."""
    core = dataclasses.asdict(PlannerOptions())
    wire = PlanOptions().model_dump()
    assert wire.pop("time_budget_ms") is None and core.pop("time_budget") is None
    assert (wire.pop("robot_radius"), wire.pop("safety_margin")) == (None, None)
    assert (core.pop("robot_radius"), core.pop("safety_margin")) == (0.0, 0.0)
    assert wire == core


@pytest.mark.parametrize(("options", "loc"), [
    ({"robot_radius": -0.1}, ("options", "robot_radius")),
    ({"safety_margin": math.nan}, ("options", "safety_margin")),
    ({"direction_mode": 4}, ("options", "direction_mode")),
    ({"time_budget_ms": 0}, ("options", "time_budget_ms")),
    ({"heuristic_factor": math.inf}, ("options", "heuristic_factor")),
    ({"speed": 1}, ("options", "speed")),
])
def test_plan_request_rejects_bad_options(options: dict, loc: tuple) -> None:
    with pytest.raises(ValidationError) as exc:
        PlanRequest.model_validate({"map_id": "m", "start": {"x": 0, "y": 0},
                                    "goal": {"x": 1, "y": 1}, "options": options})
    assert loc in _locs(exc)


def test_plan_request_needs_exactly_one_map_and_a_known_planner() -> None:
    base = {"start": {"x": 0, "y": 0}, "goal": {"x": 1, "y": 1}}
    with pytest.raises(ValidationError, match="exactly one of map_id or map"):
        PlanRequest.model_validate(base)
    with pytest.raises(ValidationError, match="exactly one of map_id or map"):
        PlanRequest.model_validate({**base, "map_id": "m", "map": _grid(data=[0] * 4)})
    with pytest.raises(ValidationError) as exc:
        PlanRequest.model_validate({**base, "map_id": "m", "planner": "dijkstra"})
    assert ("planner",) in _locs(exc)
    with pytest.raises(ValidationError) as exc:
        PlanRequest.model_validate({**base, "map_id": "m", "start": {"x": "nan", "y": 0}})
    assert ("start", "x") in _locs(exc)


def test_every_core_error_code_is_a_wire_code() -> None:
    core_errors = [c for c in vars(errors).values()
                   if isinstance(c, type) and issubclass(c, errors.PlanningError)
                   and c is not errors.PlanningError]
    assert len(core_errors) >= 9
    for cls in core_errors:
        assert ErrorCode(cls.code).value == cls.code


def test_problem_type_is_derived_from_the_code() -> None:
    problem = Problem(type=problem_type("START_OCCUPIED"), title="Start occupied", status=422,
                      detail="x", code=ErrorCode.START_OCCUPIED, field="start")
    assert problem.type == "urn:fusionnav:problem:start-occupied"
    assert Problem.model_validate_json(problem.model_dump_json()) == problem
