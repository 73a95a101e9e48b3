"""Safe defaults: ``GET /v1/defaults`` lists the planner, controller and navigation defaults (the
core's, with the service's settings), the OpenAPI document carries the same values, and
``PUT /v1/robots/{id}/config`` stores a robot's footprint, limits and sensing once for every
navigate that leaves them out (in-process service, its own Zenoh session, a scripted robot)."""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import numpy as np
import pytest

from link.config import ZenohSettings, free_tcp_port, open_session
from service.convert import occupancy_from_grid
from service.core import GridMap
from service.core.dwa import DWAOptions
from service.core.nav.options import NavigatorOptions
from service.settings import Settings
from tests.apikit import app_http
from tests.livekit import wait_for
from tests.test_zenoh_robots_api import ScriptedRobot


@pytest.fixture(scope="module")
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_tcp_port()}"


@pytest.fixture(scope="module")
def http(endpoint: str) -> Iterator[httpx.Client]:
    settings = Settings(store="memory", zenoh_listen=endpoint, sensor_timeout=0.7)
    with app_http(settings) as client:
        wait_for(lambda: client.get("/readyz").status_code == 200, 120, "the service")
        yield client


@pytest.fixture(scope="module")
def map_id(http: httpx.Client) -> str:
    grid = occupancy_from_grid(GridMap(np.zeros((20, 40), dtype=np.int8), 0.1))
    return http.post("/v1/maps", json=grid.model_dump(mode="json")).json()["id"]


@pytest.fixture
def robot(endpoint: str) -> Iterator[ScriptedRobot]:
    with open_session(ZenohSettings(connect=endpoint)) as session:
        robot = ScriptedRobot(session, "cfg")
        yield robot
        robot.close()


def empty(config: dict) -> bool:
    """No option set in a ``RobotConfig`` body."""
    return all(v is None for part in config.values() for v in part.values())


def test_defaults_are_the_core_ones_with_the_settings(http: httpx.Client) -> None:
    got = http.get("/v1/defaults").json()
    core = DWAOptions()
    assert got["controller"]["max_speed"] == core.max_speed
    assert got["controller"]["max_yaw_rate"] == core.max_yaw_rate
    assert (got["controller"]["robot_radius"], got["controller"]["safety_margin"]) == \
        (core.robot_radius, core.safety_margin)
    assert (got["planner"]["robot_radius"], got["planner"]["safety_margin"]) == \
        (core.robot_radius, core.safety_margin)  # plan and navigate: one footprint
    assert got["navigation"]["progress_timeout"] == NavigatorOptions().progress_timeout
    assert got["navigation"]["sensor_timeout"] == 0.7  # the settings'
    assert got["control_rate"] == 10.0


def test_the_openapi_document_states_the_defaults(http: httpx.Client) -> None:
    defaults = http.get("/v1/defaults").json()
    schemas = http.get("/openapi.json").json()["components"]["schemas"]
    for component, part in (("ControllerOptions", "controller"),
                            ("NavigationOptions", "navigation"), ("PlanOptions", "planner")):
        props = schemas[component]["properties"]
        for field, value in defaults[part].items():
            assert props[field]["default"] == value, (component, field)
            assert f"Default: {value}." in props[field]["description"], (component, field)


def test_a_stored_config_is_used_by_navigate_and_the_request_wins(
        http: httpx.Client, robot: ScriptedRobot, map_id: str) -> None:
    config = {"controller": {"max_speed": 0.2, "robot_radius": 0.3},
              "navigation": {"sensing": "none"}}
    put = http.put("/v1/robots/cfg/config", json=config)
    assert put.status_code == 200 and put.json()["controller"]["max_speed"] == 0.2
    assert http.get("/v1/robots/cfg/config").json()["navigation"]["sensing"] == "none"
    wait_for(lambda: http.get("/v1/robots/cfg").status_code == 200
             and http.get("/v1/robots/cfg").json()["odometry"] is not None)
    started = http.post("/v1/robots/cfg/navigate",
                        json={"map_id": map_id, "goal": {"x": 3.5, "y": 0.5}})
    assert started.status_code == 202, started.text
    body = started.json()
    assert body["status"]["sensing"] == "none"  # the config's sensing
    assert (body["plan"]["robot_radius"], body["plan"]["safety_margin"]) == (0.3, 0.05)
    wait_for(lambda: len(robot.commands) >= 10)
    assert max(c.linear.x for c in robot.commands) <= 0.2 + 1e-9  # the config's limit
    again = http.post("/v1/robots/cfg/navigate", json={
        "map_id": map_id, "goal": {"x": 3.5, "y": 0.5},
        "controller": {"robot_radius": 0.1}, "navigation": {"sensing": "required"}})
    assert again.status_code == 202, again.text
    assert again.json()["plan"]["robot_radius"] == 0.1
    assert again.json()["status"]["sensing"] == "fresh"
    http.post("/v1/robots/cfg/cancel")
    assert http.delete("/v1/robots/cfg/config").status_code == 204
    assert empty(http.get("/v1/robots/cfg/config").json())


@pytest.mark.parametrize(("config", "field"), [
    ({"controller": {"max_speed": -1}}, "controller.max_speed"),
    ({"controller": {"predict_time": 0.05}}, "controller.sim_step"),
    ({"navigation": {"sensing": "maybe"}}, "navigation.sensing"),
])
def test_a_bad_config_is_refused_naming_the_field(http: httpx.Client, config: dict,
                                                  field: str) -> None:
    got = http.put("/v1/robots/cfg2/config", json=config)
    assert (got.status_code, got.json()["code"], got.json()["field"]) == (
        422, "VALIDATION_ERROR", field)
    assert empty(http.get("/v1/robots/cfg2/config").json())
