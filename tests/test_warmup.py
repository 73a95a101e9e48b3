"""service/warmup.py compiles every numba kernel the service runs: after it, a full navigation
with sensed obstacles and re-planning, and plans on the shipped map with the HTTP options, make
numba compile nothing more (no new signature on any kernel). Run in a fresh interpreter, so that
no other test has compiled anything before the warm-up. The Docker image relies on it
(``make docker-check`` then finds no kernel compiled at run time)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PROBE = r"""
import importlib, itertools, json, pkgutil
import service.core
from numba.core.registry import CPUDispatcher

def signatures():
    found = {}
    for info in pkgutil.walk_packages(service.core.__path__, "service.core."):
        module = importlib.import_module(info.name)
        for name, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and value.__module__ == info.name:
                found[f"{info.name}.{name}"] = {str(s) for s in value.signatures}
    return found

from service.warmup import warm_up
warm_up()
warm = signatures()

from service.core import load_map, plan
from service.offline import paper_run
run = paper_run(2, 3, seed=1)  # unknown obstacles on the path: blocked, recovery, re-plan
grid = load_map("maps/scene2.yaml")
for planner, key_points, floyd, directions, exact in itertools.product(
        ("astar", "improved_astar"), (True, False), (True, False), (3, 5, 8), (True, False)):
    plan(grid, (30.5, 1.5), (1.5, 30.5), planner=planner, key_points=key_points, floyd=floyd,
         direction_mode=directions, exact_safe_distance=exact, robot_radius=0.3,
         time_budget=10.0)
after = signatures()
print(json.dumps({"replans": run.outcome.replans,
                  "warmed": sorted(n for n, s in warm.items() if s),
                  "new": {n: sorted(s - warm[n]) for n, s in after.items() if s - warm[n]}}))
"""


def test_nothing_compiles_after_the_warm_up() -> None:
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report["replans"] >= 1, "the navigation must re-plan to cover that path"
    assert "service.core.dwa.step.command" in report["warmed"]  # every DWA step's
    assert "service.core.search._search_chunk" in report["warmed"]
    assert "service.core.search.astar_chunk" in report["warmed"]  # classic A*
    assert "service.core.tracking._update" in report["warmed"]  # the tracker (one kernel)
    assert report["new"] == {}, f"compiled after service.warmup.warm_up(): {report['new']}"
