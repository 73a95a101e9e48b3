"""docs/robots.md stays true: its tables are what ``make docs`` generates from the models, every
JSON example validates against its model and against the JSON Schema the service serves at
``GET /v1/schemas/{name}``, every key is documented, and the minimal robot, extracted verbatim
from the Markdown, is driven to a goal by a real service (in-process, its own Zenoh session on a
free loopback port) as a separate process."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import jsonschema_rs
import numpy as np
import pytest

from link.keys import TOPICS
from link.messages import MESSAGES, SCHEMAS
from service.convert import occupancy_from_grid
from service.core import GridMap
from tests.apikit import robot_http
from tests.livekit import wait_for
from tests.test_docs import docs_script

ROOT = Path(__file__).resolve().parent.parent
GUIDE = ROOT / "docs" / "robots.md"
EXAMPLE = re.compile(r"<!-- example: (\w+) -->\n```json\n(.*?)```", re.DOTALL)
ROBOT = re.compile(r"<!-- minimal robot: [^>]*-->\n```python\n(.*?)```", re.DOTALL)


def guide() -> str:
    return GUIDE.read_text()


def examples() -> list[tuple[str, str]]:
    return EXAMPLE.findall(guide())


def test_the_generated_tables_are_up_to_date() -> None:
    text = guide()
    assert text == docs_script().render_robot_guide(text), "docs/robots.md is out of date: " \
                                                           "run make docs"
    for message in MESSAGES:
        assert f"<!-- BEGIN fields of {message.name}:" in text, message.name
    for topic in TOPICS:
        assert f"`{{prefix}}/robots/{{id}}/{topic}`" in text, topic


def test_a_stale_field_table_is_detected() -> None:
    script = docs_script()
    text = guide()
    stale = text.replace("| `pose.x` |", "| `pose.x_old` |", 1)
    assert stale != text and script.render_robot_guide(stale) == text


def test_every_message_has_an_example_that_validates() -> None:
    found = dict(examples())
    assert sorted(found) == sorted(SCHEMAS), "one JSON example per message"
    for name, body in found.items():
        SCHEMAS[name].model.from_json(body, unknown="forbid")  # raises on any mismatch


def test_the_readme_links_the_guide_on_its_first_screen() -> None:
    first_screen = "\n".join((ROOT / "README.md").read_text().splitlines()[:40])
    assert "docs/robots.md" in first_screen


@pytest.fixture(scope="module")
def http(endpoint: str) -> Iterator[httpx.Client]:
    with robot_http(endpoint) as client:
        yield client


def test_schemas_are_served_and_the_examples_follow_them(http: httpx.Client) -> None:
    listed = http.get("/v1/schemas").json()["messages"]
    assert [m["name"] for m in listed] == [m.name for m in MESSAGES]
    components = http.get("/openapi.json").json()["components"]["schemas"]
    for name, body in examples():
        response = http.get(f"/v1/schemas/{name}")
        assert response.status_code == 200
        assert response.headers["content-type"] == "application/schema+json"
        schema = response.json()
        assert schema == SCHEMAS[name].json_schema()
        jsonschema_rs.validate(schema, json.loads(body))
        assert name in components
    bad = http.get("/v1/schemas/Nope")
    assert (bad.status_code, bad.json()["code"], bad.json()["field"]) == (404, "NOT_FOUND",
                                                                          "name")
    assert "SensedObstacles" in bad.json()["detail"]


def test_a_bare_list_does_not_follow_the_obstacle_schema(http: httpx.Client) -> None:
    schema = http.get("/v1/schemas/SensedObstacles").json()
    with pytest.raises(jsonschema_rs.ValidationError):
        jsonschema_rs.validate(schema, [{"x": 1.0, "y": 2.0, "radius": 0.1}])


def test_the_minimal_robot_of_the_guide_drives_to_a_goal(http: httpx.Client, endpoint: str,
                                                         tmp_path: Path) -> None:
    (code,) = ROBOT.findall(guide())
    assert 40 <= len(code.splitlines()) <= 80, "about 60 lines"
    script = tmp_path / "robot.py"
    script.write_text(code)
    data = np.zeros((20, 40), dtype=np.int8)
    data[:12, 20] = 100  # a wall at x = 2.0-2.1 m, open above y = 1.2 m
    grid = occupancy_from_grid(GridMap(data, 0.1)).model_dump(mode="json")
    map_id = http.post("/v1/maps", json=grid).json()["id"]
    env = {**os.environ, "ROBOT_ID": "guide", "ZENOH_CONNECT": endpoint, "START": "0.5,0.5,0"}
    robot = subprocess.Popen([sys.executable, str(script)], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
    try:
        def known() -> bool:
            r = http.get("/v1/robots/guide")
            return r.status_code == 200 and r.json()["odometry"] is not None

        wait_for(known, 60, "the guide's robot's odometry")
        detail = http.get("/v1/robots/guide").json()
        assert detail["online"] is True
        started = http.post("/v1/robots/guide/navigate",
                            json={"map_id": map_id, "goal": {"x": 3.5, "y": 0.5}})
        assert started.status_code == 202, started.text
        assert started.json()["status"]["sensing"] == "fresh"

        def final() -> dict | None:
            nav = http.get("/v1/robots/guide").json()["navigation"]
            return nav if nav["state"] in ("succeeded", "failed", "cancelled") else None

        nav = wait_for(final, 180, "the end of the navigation")
        assert (nav["state"], nav["reason"]) == ("succeeded", None), nav
        pose = http.get("/v1/robots/guide").json()["odometry"]["pose"]
        assert abs(pose["x"] - 3.5) < 0.3 and abs(pose["y"] - 0.5) < 0.3
    finally:
        robot.terminate()
        out, _ = robot.communicate(timeout=30)
    assert "guide: up" in out and "guide: succeeded" in out, out
