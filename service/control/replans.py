"""The planning pool of a control plane: re-plans and traffic updates start between the control
loop's passes.

The work beside the loop (the navigators' re-plans, the traffic rule's updates) is Python that
takes the interpreter's lock as the loop does, on a host with few cores; started during a
pass, a job takes turns with the loop and every robot stepped after it in that pass gets its
command later (a waiting thread gets the lock back only every switch interval, 5 ms). The loop
is what must not wait: a robot drives on its old plan until the new one is accepted, a late
plan costs nothing more than being late, a late command is a missed period. So a job waits for
the loop to be idle (:class:`ControlLoop`'s ``idle``: set between passes) before it starts, up
to ``patience`` [s] (a period by default: a loop that is never idle, one overloaded, still gets
its re-plans, at most that much late). A job already running is not stopped by a pass that
begins meanwhile; the jobs are short (a few ms at 50 robots), so most that start in the idle
time after a pass end before the next one.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any


class IdleFirst(ThreadPoolExecutor):
    """``workers`` threads named ``replan_*`` whose jobs start once ``idle`` is set, or after
    ``patience`` [s] of waiting for it (module docstring)."""

    def __init__(self, workers: int, idle: threading.Event, patience: float) -> None:
        super().__init__(workers, thread_name_prefix="replan")
        self.idle = idle
        self.patience = patience

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        return super().submit(self._when_idle, fn, *args, **kwargs)

    def _when_idle(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        self.idle.wait(self.patience)
        return fn(*args, **kwargs)
