"""The control plane's step gate: one step at a time in arrival order, and a slow step never
holds the others back for longer than the gate's patience."""

from __future__ import annotations

import threading
import time

from service.control.gate import StepGate


def _run(gate: StepGate, name: str, hold: float, log: list[tuple[str, str, float]],
         lock: threading.Lock) -> None:
    with gate.step():
        with lock:
            log.append((name, "in", time.monotonic()))
        time.sleep(hold)
        with lock:
            log.append((name, "out", time.monotonic()))


def test_steps_run_one_at_a_time_in_arrival_order() -> None:
    gate = StepGate(patience=5.0)
    log: list[tuple[str, str, float]] = []
    lock = threading.Lock()
    threads = []
    for i in range(5):
        t = threading.Thread(target=_run, args=(gate, f"s{i}", 0.01, log, lock))
        t.start()
        threads.append(t)
        time.sleep(0.002)  # arrival order s0, s1, ...
    for t in threads:
        t.join(5)
    events = [(name, kind) for name, kind, _ in log]
    expected = [(f"s{i}", kind) for i in range(5) for kind in ("in", "out")]
    assert events == expected  # never two inside, first come first served


def test_a_slow_step_lets_the_next_one_in_after_the_patience() -> None:
    gate = StepGate(patience=0.05)
    log: list[tuple[str, str, float]] = []
    lock = threading.Lock()
    slow = threading.Thread(target=_run, args=(gate, "slow", 1.0, log, lock))
    slow.start()
    time.sleep(0.01)
    fast = threading.Thread(target=_run, args=(gate, "fast", 0.0, log, lock))
    fast.start()
    fast.join(2)
    slow.join(2)
    t = {(name, kind): stamp for name, kind, stamp in log}
    waited = t[("fast", "in")] - t[("slow", "in")]
    assert 0.05 <= waited < 0.5  # entered after the patience, long before the slow step ended
    assert t[("fast", "out")] < t[("slow", "out")]
