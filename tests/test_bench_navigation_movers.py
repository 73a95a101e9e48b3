"""The mover table of ``bench navigation`` names the runs its maximum comes from."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from bench.navigation_movers import SCENARIOS, Run, report, slow_runs
from bench.targets import Targets


def run(scenario: str, mode: str, seed: int, time: float, success: bool = True,
        escapes: int = 0) -> Run:
    events = [SimpleNamespace(kind="evade")] * escapes + [SimpleNamespace(kind="replan")]
    outcome: Any = SimpleNamespace(success=success, travel_time=time, events=events,
                                   collisions=0 if success else 1, min_clearance=0.1,
                                   reason=None if success else "COLLISION", message="")
    return Run(scenario, mode, seed, outcome, [])


def test_slow_runs_lists_the_arrived_runs_above_the_limit_slowest_first_with_their_trace():
    runs = [run("corridor", "scan", 5, 31.0, escapes=2), run("corridor", "velocities", 1, 25.0),
            run("walkers", "scan", 0, 15.0), run("corridor", "scan", 2, 28.0, escapes=1),
            run("corridor", "scan", 3, 40.0, success=False)]
    lines = slow_runs(runs, {"corridor": 20.0, "walkers": 14.0})
    assert lines == [
        "  1.550x corridor scan seed 5, 2 escapes: python -m bench.navigation --trace corridor "
        "scan 5",
        "  1.400x corridor scan seed 2, 1 escapes: python -m bench.navigation --trace corridor "
        "scan 2",
    ]


def test_the_report_ends_its_rows_with_the_slow_tracked_runs():
    runs = [run(s, mode, 0, 10.0) for s in SCENARIOS for mode in ("scan", "velocities",
                                                                   "no tracking")]
    runs[0] = run(SCENARIOS[0], "scan", 0, 14.0, escapes=3)
    runs[2] = run(SCENARIOS[0], "no tracking", 0, 19.0)  # a peer row, not the target's
    lines = report(runs, dict.fromkeys(SCENARIOS, 10.0), Targets())
    slow = [line for line in lines if "--trace" in line]
    assert slow == [f"  1.400x {SCENARIOS[0]} scan seed 0, 3 escapes: python -m "
                    f"bench.navigation --trace {SCENARIOS[0]} scan 0"]
