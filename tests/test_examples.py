"""Every example in examples/ runs, with short settings, as a user would run it."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np
import pytest
from PIL import Image

from link.config import ZenohSettings, free_tcp_port
from schemas.robot import SensedObstacle
from service.cli.simulate import load_obstacles
from service.control import ControlPlane
from service.core import GridMap
from tests.livekit import wait_for

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


def run_example(name: str, *args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


def test_plan_on_a_ros_map_prints_both_planners_and_draws_them(tmp_path: Path) -> None:
    out = tmp_path / "plan.png"
    done = run_example("plan_on_a_ros_map.py", "--out", str(out))
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert any(line.startswith("improved_astar  follow") for line in lines), done.stdout
    assert any(line.startswith("astar           follow") for line in lines), done.stdout
    with Image.open(out) as image:
        assert image.format == "PNG" and image.width > image.height > 300


def test_plan_on_a_ros_map_reports_a_bad_goal(tmp_path: Path) -> None:
    done = run_example("plan_on_a_ros_map.py", "--goal", "0.5,0.5", "--out",
                       str(tmp_path / "x.png"))
    assert done.returncode == 2 and "[GOAL_OCCUPIED] goal:" in done.stderr


def test_the_example_obstacle_file_is_the_documented_format() -> None:
    doc = json.loads((EXAMPLES / "obstacles.json").read_text())
    models = [SensedObstacle.model_validate(item) for item in doc]
    cores = load_obstacles(str(EXAMPLES / "obstacles.json"))  # what simulate and sim read
    assert [(o.x, o.y, o.radius, o.vx, o.vy) for o in cores] == \
        [(o.x, o.y, o.radius, o.vx, o.vy) for o in models]
    assert "examples/obstacles.json" in (ROOT / "README.md").read_text()


def test_own_robot_drives_to_the_goal_and_its_watchdog_stops_it() -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    grid = GridMap(np.zeros((30, 50), dtype=np.int8), 0.1)  # 5 m x 3 m, empty
    with ControlPlane(ZenohSettings(listen=endpoint)) as plane:
        robot = subprocess.Popen(
            [sys.executable, str(EXAMPLES / "own_robot.py"), "--connect", endpoint,
             "--start", "1.0,1.5,0.0", "--obstacles", str(EXAMPLES / "obstacles.json"),
             "--seconds", "120"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            wait_for(lambda: (rec := plane.registry.get("r1")) is not None and rec.odometry(),
                     60, "the example robot's odometry")
            plane.navigate("r1", grid, (3.5, 1.5))
            wait_for(lambda: plane.session_of("r1").final, 60, "the navigation to end")
            assert plane.session_of("r1").status.state == "succeeded"
            odom = plane.registry.get("r1").odometry()
            assert math.dist((odom.pose.x, odom.pose.y), (3.5, 1.5)) < 0.3
        except BaseException:
            robot.kill()
            raise
    # the service is gone: the watchdog stops the robot, which keeps running until told to end
    time.sleep(1.5)
    robot.terminate()
    output, _ = robot.communicate(timeout=30)
    lines = output.splitlines()
    assert "r1: stopped (NO_COMMAND)" in lines and "r1: driving" in lines, output
    after = lines[lines.index("r1: driving") + 1:]
    assert any(line in ("r1: stopped (CONTROLLER_LOST)", "r1: stopped (COMMAND_TIMEOUT)")
               for line in after), output
    assert "3 obstacles" in lines[0] and lines[-1].startswith("r1: stopped at (3."), output


@pytest.mark.parametrize("name", sorted(p.name for p in EXAMPLES.glob("*.py")))
def test_every_example_has_a_help(name: str) -> None:
    done = run_example(name, "--help", timeout=120)
    assert done.returncode == 0 and "usage:" in done.stdout


def test_drive_three_goals_uploads_the_map_and_reports_each_goal(tmp_path: Path) -> None:
    """The service and ``fusionnav sim`` as processes; three goals a few metres apart."""
    port, zenoh = free_tcp_port(), f"tcp/127.0.0.1:{free_tcp_port()}"
    env = {**os.environ, "FUSIONNAV_STORE": "memory", "FUSIONNAV_WORKERS": "1",
           "FUSIONNAV_ZENOH_LISTEN": zenoh, "FUSIONNAV_LOG_LEVEL": "warning"}
    cli = [sys.executable, "-m", "service.cli"]
    serve = subprocess.Popen([*cli, "serve", "--port", str(port)], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    sim = subprocess.Popen([*cli, "sim", "--robot-id", "r1", "--map", "maps/scene2.yaml",
                            "--start", "30.5,1.5,2.356", "--connect", zenoh], cwd=ROOT,
                           stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        def robot_seen() -> bool:
            try:
                ready = httpx.get(f"{url}/readyz", timeout=5).status_code == 200
                robots = httpx.get(f"{url}/v1/robots", timeout=5).json()["robots"]
            except (httpx.TransportError, KeyError, ValueError):
                return False
            return ready and any(r["robot_id"] == "r1" and r["odometry"] for r in robots)

        wait_for(robot_seen, 120, "the service and the simulated robot")
        done = run_example("drive_three_goals.py", "--url", url, "--goal", "28.5,2.5",
                           "--goal", "27.5,3.5", "--goal", "29.5,1.5", "--timeout", "120")
    finally:
        for proc in (sim, serve):
            proc.terminate()
        for proc in (sim, serve):
            proc.wait(timeout=30)
    assert done.returncode == 0, done.stdout + done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith("map ") and "(32x32 cells of 1 m)" in lines[0]
    for k, goal in enumerate(("28.5, 2.5", "27.5, 3.5", "29.5, 1.5"), 1):
        label = f"goal {k}/3 ({goal})"
        assert any(line.startswith(f"{label}: planned") for line in lines), done.stdout
        assert any(line.startswith(f"{label}: succeeded") for line in lines), done.stdout
        assert any(line.startswith(f"  {label}: following") for line in lines), done.stdout
