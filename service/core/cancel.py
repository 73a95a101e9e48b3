"""Cooperative cancellation for long computations (searches poll it between chunks of work)."""

from __future__ import annotations

import threading
import time


class CancelToken:
    """Set by another thread with :meth:`cancel`, or expires at ``deadline``
    (``time.monotonic`` seconds)."""

    def __init__(self, deadline: float | None = None) -> None:
        self._event = threading.Event()
        self.deadline = deadline

    @classmethod
    def with_budget(cls, seconds: float | None) -> CancelToken:
        """A token that expires ``seconds`` from now (never, when ``None``)."""
        return cls(None if seconds is None else time.monotonic() + seconds)

    def cancel(self) -> None:
        self._event.set()

    @property
    def cancelled(self) -> bool:
        """True once :meth:`cancel` was called (not merely expired)."""
        return self._event.is_set()

    @property
    def expired(self) -> bool:
        return self.deadline is not None and time.monotonic() >= self.deadline

    def should_stop(self) -> bool:
        return self._event.is_set() or self.expired
