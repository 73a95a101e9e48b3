"""``fusionnav sim`` and ``fusionnav router`` refuse bad input with exit code 2 and one line
naming the option (in process: these fail before any Zenoh session or signal handler)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from service.cli import main
from service.core import GridMap
from service.core.mapfiles import save_map


@pytest.fixture
def map_file(tmp_path: Path) -> Path:
    return save_map(GridMap(np.zeros((10, 10), dtype=np.int8), 0.5), tmp_path / "m.yaml")[0]


@pytest.mark.parametrize("start", ["1,2", "a,b,c", "1,2,nan"])
def test_sim_rejects_a_bad_start(map_file: Path, start: str,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["sim", "--map", str(map_file), "--start", start])
    assert exc.value.code == 2
    assert "--start" in capsys.readouterr().err


def test_sim_reports_a_missing_map(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "--map", str(tmp_path / "none.yaml"), "--start", "1,1,0"]) == 2
    assert "none.yaml" in capsys.readouterr().err


def test_sim_reports_a_bad_obstacle_file(map_file: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "obstacles.json"
    bad.write_text('[{"x": 1, "y": 2, "radius": -1}]')
    assert main(["sim", "--map", str(map_file), "--start", "1,1,0", "--obstacles",
                 str(bad)]) == 2
    assert "radius" in capsys.readouterr().err


def test_sim_needs_a_goal_for_random_obstacles(map_file: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "--map", str(map_file), "--start", "1,1,0",
                 "--unknown-obstacles", "2"]) == 2
    assert "--goal" in capsys.readouterr().err


def test_sim_rejects_a_bad_robot_id(map_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "--map", str(map_file), "--start", "1,1,0", "--robot-id", "a/b"]) == 2
    assert "robot id" in capsys.readouterr().err
