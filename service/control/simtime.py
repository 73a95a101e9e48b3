"""Driving a control plane in simulated time (tests and :mod:`bench.stepcost`): a clock the
caller sets, and a planning pool whose jobs run only when the caller says so. Pass both to
``ControlPlane(..., clock=clock, drive_loop=False, plans=pool)`` and call
``plane.loop.step_once()`` after each advance of ``clock.now``."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future


class ManualClock:
    """A clock [s] that stands at ``now`` until the caller moves it."""

    def __init__(self, now: float = 1000.0) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


class ManualPool:
    """A planning pool (:class:`~service.core.nav.planning.PlanPool`) whose jobs run only at
    :meth:`run_all` (a re-plan that takes as long as the caller wants)."""

    def __init__(self) -> None:
        self.jobs: list[tuple[Callable[[], object], Future]] = []

    def submit(self, fn: Callable[[], object]) -> Future:
        future: Future = Future()
        self.jobs.append((fn, future))
        return future

    def run_all(self) -> int:
        """Run every job submitted so far, in order; returns how many."""
        jobs, self.jobs = self.jobs, []
        for fn, future in jobs:
            try:
                future.set_result(fn())
            except Exception as exc:  # noqa: BLE001 - handed to the navigator as it is
                future.set_exception(exc)
        return len(jobs)
