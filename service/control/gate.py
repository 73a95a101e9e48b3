"""The step gate: the robots' navigation sessions step one at a time, first come first served,
unless a step is slow.

Each session keeps its own thread (its own timing and safety checks), but the steps are
CPU-bound Python and numpy under one GIL: sessions stepping at once only take turns at it, and
each numpy operation that releases the GIL makes the stepping thread wait up to the
interpreter's switch interval (5 ms) to get it back, so with tens of robots a sub-millisecond
step stretched to tens of milliseconds. Through the gate the waiting sessions sleep instead.

A slow robot never delays the others by more than ``patience``: once the newest step inside has
run that long (a re-plan, say), the next waiting session enters anyway.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager


class StepGate:
    """One step at a time in arrival order, or one more whenever the newest step inside has run
    ``patience`` [s]."""

    def __init__(self, patience: float = 0.02,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.patience = patience
        self.clock = clock
        self._lock = threading.Lock()
        self._queue: deque[threading.Event] = deque()  # the waiting steps, the head first
        self._inside: dict[threading.Event, float] = {}  # the steps inside -> when they entered

    @contextmanager
    def step(self) -> Iterator[None]:
        """Hold the gate for one step."""
        me = threading.Event()
        with self._lock:
            self._queue.append(me)
            if self._queue[0] is me:
                me.set()
        timeout: float | None = None
        while True:
            me.wait(timeout)
            with self._lock:
                me.clear()
                timeout = None
                if self._queue[0] is me:
                    newest = max(self._inside.values(), default=-math.inf)
                    timeout = self.patience - (self.clock() - newest)
                    if timeout <= 0:
                        self._queue.popleft()
                        self._inside[me] = self.clock()
                        if self._queue:  # the next head starts its patience
                            self._queue[0].set()
                        break
        try:
            yield
        finally:
            with self._lock:
                del self._inside[me]
                if self._queue:
                    self._queue[0].set()
