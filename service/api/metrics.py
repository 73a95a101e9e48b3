"""Prometheus metrics in the text exposition format (version 0.0.4), without a client library.

``fusionnav_http_requests_total{method,route,status}``, ``fusionnav_http_request_duration_seconds``
(histogram by route), ``fusionnav_plans_total{planner,outcome}`` (``outcome`` is ``ok`` or the
error code) and ``fusionnav_plan_duration_seconds`` (histogram by planner, successful plans).
Routes are the route templates (``/v1/maps/{map_id}``), or ``unmatched``, to bound cardinality.
"""

from __future__ import annotations

import bisect
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence

from starlette.types import ASGIApp, Message, Receive, Scope, Send

CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"
LATENCY_BUCKETS = (0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5,
                   5.0, 10.0, 30.0)
"""Histogram upper bounds [s]."""

Labels = tuple[tuple[str, str], ...]


def _escape(value: str) -> str:
    return value.replace("\\", "\\\\").replace("\n", "\\n").replace('"', '\\"')


def _labels(labels: Labels, extra: str = "") -> str:
    parts = [f'{k}="{_escape(v)}"' for k, v in labels]
    if extra:
        parts.append(extra)
    return "{" + ",".join(parts) + "}" if parts else ""


def _number(value: float) -> str:
    return repr(float(value)) if isinstance(value, float) else str(value)


def family_lines(name: str, kind: str, help_text: str,
                 samples: Mapping[Labels, float]) -> list[str]:
    """A ``kind`` (``counter`` or ``gauge``) family in the text format: its header, then one
    line per label set (the empty label set: an unlabelled value)."""
    return [f"# HELP {name} {help_text}", f"# TYPE {name} {kind}",
            *(f"{name}{_labels(k)} {_number(v)}" for k, v in sorted(samples.items()))]


class _Histogram:
    def __init__(self, buckets: Sequence[float]) -> None:
        self.buckets = tuple(buckets)
        self.counts = [0] * (len(self.buckets) + 1)
        self.sum = 0.0

    def observe(self, value: float) -> None:
        self.counts[bisect.bisect_left(self.buckets, value)] += 1
        self.sum += value

    def lines(self, name: str, labels: Labels) -> list[str]:
        out, cumulative = [], 0
        for bound, count in zip((*self.buckets, float("inf")), self.counts, strict=True):
            cumulative += count
            le = "+Inf" if bound == float("inf") else repr(bound)
            le_label = 'le="' + le + '"'
            out.append(f"{name}_bucket{_labels(labels, le_label)} {cumulative}")
        out.append(f"{name}_sum{_labels(labels)} {self.sum!r}")
        out.append(f"{name}_count{_labels(labels)} {cumulative}")
        return out


class Metrics:
    """The service's counters and histograms (thread-safe); :meth:`render` gives the text."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._requests: dict[Labels, int] = defaultdict(int)
        self._latency: dict[Labels, _Histogram] = {}
        self._plans: dict[Labels, int] = defaultdict(int)
        self._plan_time: dict[Labels, _Histogram] = {}
        self._families: dict[str, tuple[str, str, Callable[[], Mapping[Labels, float]]]] = {}

    def observe_request(self, method: str, route: str, status: int, seconds: float) -> None:
        with self._lock:
            self._requests[(("method", method), ("route", route), ("status", str(status)))] += 1
            key = (("route", route),)
            hist = self._latency.get(key) or self._latency.setdefault(
                key, _Histogram(LATENCY_BUCKETS))
            hist.observe(seconds)

    def observe_plan(self, planner: str, outcome: str, seconds: float | None = None) -> None:
        """Count one plan; ``seconds`` is the planning time of a successful one."""
        with self._lock:
            self._plans[(("planner", planner), ("outcome", outcome))] += 1
            if seconds is not None:
                key = (("planner", planner),)
                hist = self._plan_time.get(key) or self._plan_time.setdefault(
                    key, _Histogram(LATENCY_BUCKETS))
                hist.observe(seconds)

    def gauge(self, name: str, help_text: str, read: Callable[[], float],
              kind: str = "gauge") -> None:
        """Register an unlabelled value read at render time (``kind="counter"`` for a count
        kept elsewhere)."""
        self.family(name, kind, help_text, lambda: {(): read()})

    def family(self, name: str, kind: str, help_text: str,
               read: Callable[[], Mapping[Labels, float]]) -> None:
        """Register (or replace) a labelled ``kind`` (``counter`` or ``gauge``) family read at
        render time, e.g. per-robot counts kept by another component."""
        self._families[name] = (kind, help_text, read)

    def render(self) -> str:
        def histogram(name: str, help_text: str, hists: dict[Labels, _Histogram]) -> list[str]:
            out = [f"# HELP {name} {help_text}", f"# TYPE {name} histogram"]
            for k, h in sorted(hists.items()):
                out += h.lines(name, k)
            return out

        with self._lock:
            lines = [
                *family_lines("fusionnav_http_requests_total", "counter",
                              "HTTP requests by method, route and status.", self._requests),
                *histogram("fusionnav_http_request_duration_seconds",
                           "HTTP request latency by route [s].", self._latency),
                *family_lines("fusionnav_plans_total", "counter",
                              "Plans by planner and outcome code.", self._plans),
                *histogram("fusionnav_plan_duration_seconds",
                           "Planning time of successful plans by planner [s].", self._plan_time),
            ]
            families = sorted(self._families.items())
        for name, (kind, help_text, read) in families:
            lines += family_lines(name, kind, help_text, read())
        return "\n".join(lines) + "\n"


class MetricsMiddleware:
    """ASGI middleware timing every HTTP request into :class:`Metrics`."""

    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = 500

        async def send_status(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, send_status)
        finally:
            route = getattr(scope.get("route"), "path", None) or "unmatched"
            self.metrics.observe_request(scope["method"], route, status,
                                         time.perf_counter() - start)
