"""A named daemon thread with its stop event: what the live feed and the ROS 2 bridge's
liveliness watch both run (start, then stop and join)."""

from __future__ import annotations

import threading
from collections.abc import Callable


class Background:
    """Runs ``target`` in a daemon thread called ``name`` from :meth:`start`; ``stopping`` is the
    event ``target`` waits on, set by :meth:`stop`, which then joins for up to ``timeout`` [s]."""

    def __init__(self, target: Callable[[], None], name: str) -> None:
        self.target = target
        self.name = name
        self.stopping = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self.stopping.clear()
        self._thread = threading.Thread(target=self.target, name=self.name, daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        self.stopping.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
