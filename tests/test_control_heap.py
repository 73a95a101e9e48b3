"""The control plane freezes the heap once per process, when the first navigation of a plane that
drives its loop starts (service.control.heap): checked in a child process, so that this test
process is not frozen."""

from __future__ import annotations

import subprocess
import sys

CHILD = """
import gc
calls = []
real_freeze = gc.freeze
gc.freeze = lambda: (calls.append(1), real_freeze())[1]
from link.config import ZenohSettings, free_tcp_port
from service.control import ControlOptions, ControlPlane
from service.control.simtime import ManualClock
from tests.test_control_loop import Bench, open_grid

endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
settings = ZenohSettings(listen=(endpoint,))  # multicast and gossip scouting off by default
options = ControlOptions(freeze_heap=FREEZE)


def navigate(plane):
    clock = plane.clock
    Bench(plane, clock).robot("r0", 1.0, 1.0)
    plane.navigate("r0", open_grid(), (7.0, 1.0))


with ControlPlane(settings, options=options, drive_loop=False, clock=ManualClock()) as plane:
    navigate(plane)
    assert gc.get_freeze_count() == 0, "a plane that does not drive its loop froze the heap"
with ControlPlane(settings, options=options, clock=ManualClock()) as plane:
    assert gc.get_freeze_count() == 0, "the heap was frozen before the first navigation"
    navigate(plane)
    frozen = gc.get_freeze_count()
    navigate(plane)
with ControlPlane(settings, options=options, clock=ManualClock()) as plane:
    navigate(plane)
print(frozen, len(calls))
"""


def run(freeze: bool) -> tuple[int, int]:
    """(objects frozen once the first navigation of a driving plane started, calls of gc.freeze
    in all)"""
    out = subprocess.run([sys.executable, "-c", CHILD.replace("FREEZE", str(freeze))],
                         capture_output=True, text=True, check=True, timeout=120)
    frozen, calls = out.stdout.split()
    return int(frozen), int(calls)


def test_the_first_navigation_freezes_the_heap_once_per_process() -> None:
    frozen, calls = run(True)
    assert frozen > 1000  # the modules, schemas and kernels loaded by then
    assert calls == 1  # the second navigation and the second plane did not freeze again


def test_freeze_heap_off_leaves_the_collector_alone() -> None:
    assert run(False) == (0, 0)
