"""``fusionnav plan`` through ``service.cli.main``, the pictures it draws and the v1 demo."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import httpx
import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

from client.http import PlannerClient
from client.inprocess import InProcessTransport
from schemas import PlanResponse
from service import demo
from service.api import create_app
from service.cli import SUBCOMMANDS, main
from service.cli.kernels import KernelLoad, cache_is_cold
from service.core import GridMap, load_map, plan
from service.core.mapfiles import save_map
from service.plotting import draw_map, draw_obstacles, map_extent
from service.settings import Settings
from tests.apikit import wait_ready

SQRT2 = math.sqrt(2)

WALL_MAP = """type octile
height 6
width 8
map
........
...@....
...@....
...@....
...@....
........
"""


@pytest.fixture
def wall_map(tmp_path: Path) -> Path:
    path = tmp_path / "wall.map"
    path.write_text(WALL_MAP)
    return path


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_help_lists_every_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert all(name in out for name in SUBCOMMANDS)


def test_json_is_the_http_plan_response(capsys: pytest.CaptureFixture[str],
                                        wall_map: Path) -> None:
    rc, out, err = run_cli(capsys, "plan", str(wall_map), "--start", "0.5,2.5", "--goal",
                           "7.5,2.5", "--planner", "astar", "--json")
    assert rc == 0 and err == ""
    doc = json.loads(out)
    assert set(doc) == set(PlanResponse.model_fields)
    with pytest.warns(DeprecationWarning):  # the deprecated alias of raw_length
        assert PlanResponse.model_validate(doc).length == doc["raw_length"]
    want = plan(load_map(wall_map), (0.5, 2.5), (7.5, 2.5), planner="astar")
    assert doc["planner"] == "astar" and doc["map_id"] is None
    assert doc["expanded"] == want.expanded
    # round the wall's lower end: 4 diagonal and 3 straight moves, no corner cutting
    assert doc["raw_length"] == pytest.approx(want.raw_length) == pytest.approx(3 + 4 * SQRT2)
    assert doc["smoothed_length"] == pytest.approx(want.smoothed_length)
    assert doc["smoothed_length"] < doc["raw_length"]
    for key in ("path", "key_points", "smoothed"):
        np.testing.assert_allclose([[p["x"], p["y"]] for p in doc[key]], getattr(want, key))
    assert doc["stats"]["smoothed"]["turning_angle"] == pytest.approx(
        want.smoothed_stats.turning_angle)  # radians
    assert doc["planning_time_ms"] == pytest.approx(
        doc["search_time_ms"] + doc["postprocess_time_ms"])
    assert isinstance(doc["fallback"], bool)


def test_cli_and_http_answer_the_same_document(capsys: pytest.CaptureFixture[str],
                                               wall_map: Path) -> None:
    rc, out, _ = run_cli(capsys, "plan", str(wall_map), "--start", "0.5,2.5", "--goal",
                         "7.5,2.5", "--robot-radius", "0.2", "--json")
    assert rc == 0
    cli = json.loads(out)
    transport = InProcessTransport(create_app(Settings(store="memory")))
    try:
        client = PlannerClient("http://fusionnav.test", transport=transport)
        wait_ready(client)
        map_id = client.upload_map_file(wall_map).id
        body = {"map_id": map_id, "start": {"x": 0.5, "y": 2.5}, "goal": {"x": 7.5, "y": 2.5},
                "options": {"robot_radius": 0.2, "safety_margin": 0.0}}
        with httpx.Client(transport=transport, base_url="http://fusionnav.test") as raw:
            http = raw.post("/v1/plan", json=body).json()
    finally:
        transport.close()
    timings = ("planning_time_ms", "search_time_ms", "postprocess_time_ms")
    assert http["map_id"] == map_id
    assert {k: v for k, v in cli.items() if k not in (*timings, "map_id")} == \
        {k: v for k, v in http.items() if k not in (*timings, "map_id")}


def test_summary_reports_the_three_paths(capsys: pytest.CaptureFixture[str],
                                         wall_map: Path) -> None:
    rc, out, _ = run_cli(capsys, "plan", str(wall_map), "--start", "0.5,2.5", "--goal",
                         "7.5,2.5", "--planner", "improved_astar", "--direction-mode", "3")
    assert rc == 0
    want = plan(load_map(wall_map), (0.5, 2.5), (7.5, 2.5), planner="improved_astar",
                direction_mode=3)
    lines = {line.split()[0] + (" " + line.split()[1] if line.startswith(("raw", "key")) else ""):
             line for line in out.splitlines() if line.strip()}
    assert f"{want.raw_length:.3f}" in lines["raw path"]
    assert f"{want.key_points_stats.length:.3f}" in lines["key points"]
    assert f"{want.smoothed_length:.3f}" in lines["smoothed"]
    degrees = math.degrees(want.smoothed_stats.turning_angle)
    assert "turning [deg]" in out and f"{degrees:.1f}" in lines["smoothed"]
    assert f"{want.expanded} nodes" in lines["expanded"]
    assert "(3 directions)" in lines["planner"]
    assert "smoothed path" in lines["follow"]
    assert "not part of the planning time" in lines["kernels"]
    assert re.search(r"loaded from numba's cache in [\d.]+ s|compiled in", lines["kernels"])


def test_kernel_load_is_reported_apart_and_a_cold_cache_is_announced(tmp_path: Path) -> None:
    assert "compiled in 12.00 s (3 kernels; first run only" in KernelLoad(12.0, 3).describe()
    assert KernelLoad(0.2, 0).describe() == "loaded from numba's cache in 0.20 s"
    assert not cache_is_cold()  # this process loaded the kernels from the project's cache
    probe = "from service.cli.kernels import cache_is_cold; print(cache_is_cold())"
    cold = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}, check=True)
    assert cold.stdout.strip() == "True"


def test_resolution_and_negative_coordinates(capsys: pytest.CaptureFixture[str],
                                             tmp_path: Path) -> None:
    grid = GridMap(np.zeros((10, 10), dtype=np.int8), 0.1, (-1.0, -1.0, 0.0))
    save_map(grid, tmp_path / "m.yaml")
    rc, out, _ = run_cli(capsys, "plan", str(tmp_path / "m.yaml"), "--start=-0.95,-0.95",
                         "--goal=-0.05,-0.95", "--json")
    assert rc == 0
    doc = json.loads(out)
    assert doc["raw_length"] == pytest.approx(0.9)
    assert doc["path"][0] == pytest.approx({"x": -0.95, "y": -0.95})
    assert doc["min_clearance"] is None  # no obstacle on the map: no infinity in JSON
    rc, out, _ = run_cli(capsys, "plan", str(tmp_path / "m.yaml"), "--resolution", "0.2",
                         "--start=-0.95,-0.95", "--goal=0.9,-0.95", "--json")
    assert rc == 0 and json.loads(out)["raw_length"] == pytest.approx(1.8)


def test_png_is_written(capsys: pytest.CaptureFixture[str], wall_map: Path,
                        tmp_path: Path) -> None:
    out_png = tmp_path / "pics" / "plan.png"
    rc, out, _ = run_cli(capsys, "plan", str(wall_map), "--start", "0.5,2.5", "--goal",
                         "7.5,2.5", "--png", str(out_png))
    assert rc == 0 and str(out_png) in out
    with Image.open(out_png) as img:
        assert img.format == "PNG" and img.width > 300 and img.height > 200


def test_unwritable_png_exits_2(capsys: pytest.CaptureFixture[str], wall_map: Path) -> None:
    target = wall_map  # a file, so "wall.map/plan.png" cannot be created
    rc, out, err = run_cli(capsys, "plan", str(wall_map), "--start", "0.5,2.5", "--goal",
                           "7.5,2.5", "--png", str(target / "plan.png"))
    assert rc == 2 and out == "" and "--png" in err and "Traceback" not in err


@pytest.mark.parametrize(("args", "code", "field"), [
    (["--start", "3.5,2.5", "--goal", "7.5,2.5"], "START_OCCUPIED", "start"),
    (["--start", "0.5,2.5", "--goal", "9.5,2.5"], "GOAL_OUTSIDE_MAP", "goal"),
    (["--start", "0.5,2.5", "--goal", "7.5,2.5", "--robot-radius", "-1"], "VALIDATION_ERROR",
     "robot_radius"),
    (["--start", "0.5,2.5", "--goal", "7.5,2.5", "--resolution", "nan"], "INVALID_MAP",
     "resolution"),
    (["--start", "0.5,0.5", "--goal", "2.5,2.5", "--robot-radius", "0.6"], "GOAL_OCCUPIED",
     "goal"),
])
def test_planning_errors_exit_2(capsys: pytest.CaptureFixture[str], wall_map: Path,
                                args: list[str], code: str, field: str) -> None:
    rc, out, err = run_cli(capsys, "plan", str(wall_map), *args)
    assert rc == 2 and out == ""
    assert f"[{code}] {field}:" in err and "Traceback" not in err


def test_bad_map_file_exits_2(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    bad = tmp_path / "bad.map"
    bad.write_text("type octile\nheight 2\nwidth 3\nmap\n...\n..\n")
    rc, _, err = run_cli(capsys, "plan", str(bad), "--start", "0.5,0.5", "--goal", "1.5,0.5")
    assert rc == 2 and "line 6" in err and str(bad) in err
    rc, _, err = run_cli(capsys, "plan", str(tmp_path / "none.yaml"), "--start", "0,0",
                         "--goal", "1,1")
    assert rc == 2 and "none.yaml" in err


@pytest.mark.parametrize("value", ["1.5", "a,b", "1,2,3", "nan,1"])
def test_bad_point_is_an_argparse_error(capsys: pytest.CaptureFixture[str], wall_map: Path,
                                        value: str) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["plan", str(wall_map), "--start", value, "--goal", "7.5,2.5"])
    assert exc.value.code == 2
    assert "--start" in capsys.readouterr().err


# --------------------------------------------------------------------------- pictures
def test_draw_map_colours_cells_in_world_coordinates() -> None:
    data = np.zeros((10, 12), dtype=np.int8)
    data[2, 3] = 100
    data[8, 0] = -1
    grid = GridMap(data, 0.5, (-1.0, 2.0, 0.0))
    ax = Figure().subplots()
    draw_map(ax, grid, inflation_radius=0.3)
    codes = np.asarray(ax.images[0].get_array())
    assert ax.images[0].origin == "lower"
    assert tuple(ax.images[0].get_extent()) == map_extent(grid) == (-1.0, 5.0, 2.0, 7.0)
    assert codes[2, 3] == 3 and codes[8, 0] == 2
    assert codes[2, 4] == 1 and codes[3, 4] == 0  # clearance 0.25 m < 0.3, 0.457 m >= 0.3
    assert (codes == 1).sum() == 4 + 3  # the obstacle's and the unknown cell's face neighbours
    draw_obstacles(ax, np.array([[0.0, 3.0, 0.4], [1.0, 4.0, 0.2]]))
    assert [p.radius for p in ax.patches] == [0.4, 0.2]


def test_demo_writes_the_picture(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                 movingai_dir: Path) -> None:
    assert demo.main([str(movingai_dir / "den312d.map"), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "den312d" in out and "improved_astar" in out
    (gap,) = re.findall(r"A\* raw length - optimal = (\S+) m", out)
    assert abs(float(gap)) < 1e-6  # A* hits the scenario's optimal length
    with Image.open(tmp_path / "demo_plan.png") as img:
        assert img.width > img.height > 300
