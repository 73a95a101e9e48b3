"""A compiled HTTP load generator (``hey``, Debian package ``hey``) pinned apart from the server.

``hey -o csv`` writes one line per answered request (latency and status), which gives the
percentiles of the accepted requests apart from the shed ones; it leaves out requests that failed
(refused, reset, timed out), so every run sends a fixed number of requests (``-n``) and the
missing lines are the errors. :func:`run` sizes that number from the rate of the previous run to
last about ``seconds``. :func:`run_open` offers a fixed rate instead (an open loop).

Pinning: on a machine with at least two cores the server runs on core 0 (:func:`pinned`) and the
generator on core 1 (``taskset``), so their CPU time does not mix; with one core both share it
(said in the bench's header).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass

import numpy as np

GENERATOR = "hey"
MISSING = ("no compiled HTTP load generator: `hey` is not on PATH (Debian: `apt-get install "
           "hey`; `make setup` installs it when run as root); the compiled-generator rows are "
           "skipped")
SERVER_CORE, GENERATOR_CORE = 0, 1
TIMEOUT_S = 10
"""[s] hey's per-request timeout: a request slower than this counts as an error."""
MIN_REQUESTS = 100
"""Requests of a run at the least (the slow routes: a few seconds at one connection)."""
OPEN_GROUP = 4
"""Connections of one hey process of an open-loop run (:func:`run_open`)."""


def available() -> bool:
    return shutil.which(GENERATOR) is not None


def can_pin() -> bool:
    return (os.cpu_count() or 1) >= 2 and shutil.which("taskset") is not None


def pinned(command: list[str], core: int) -> list[str]:
    """``command`` run on ``core`` only (unchanged where pinning is impossible)."""
    return ["taskset", "-c", str(core), *command] if can_pin() else command


@dataclass(frozen=True)
class LoadRun:
    """One generator run: ``sent`` requests over ``connections`` keep-alive connections."""

    connections: int
    sent: int
    seconds: float                # [s] from the first request sent to the last answer
    accepted_latency: np.ndarray  # [s] of the 2xx answers
    statuses: dict[int, int]      # answers per HTTP status
    offered: float | None = None  # [1/s] the rate limit of an open-loop run (``None``: closed)

    @property
    def answered(self) -> int:
        return sum(self.statuses.values())

    @property
    def errors(self) -> int:
        """Requests without an answer (refused, reset, timed out) plus the answers neither 2xx
        nor 429 (a 5xx, or a 4xx: the bench's own request is wrong)."""
        return self.sent - self.answered + sum(n for s, n in self.statuses.items()
                                               if not 200 <= s < 300 and s != 429)

    @property
    def shed(self) -> int:
        return self.statuses.get(429, 0)

    @property
    def shed_share(self) -> float:
        """[%] of the answers that were 429 (0 without any answer)."""
        return 100 * self.shed / self.answered if self.answered else 0.0

    @property
    def accepted_rate(self) -> float:
        """2xx answers per second."""
        return len(self.accepted_latency) / self.seconds if self.seconds > 0 else 0.0

    @property
    def rate(self) -> float:
        """Answers per second (2xx and shed alike)."""
        return self.answered / self.seconds if self.seconds > 0 else 0.0

    def percentile(self, q: float) -> float:
        """``q``-th percentile [s] of the accepted latencies (nan without any)."""
        lat = self.accepted_latency
        return float(np.percentile(lat, q)) if lat.size else float("nan")


def _parse(text: str, connections: int, sent: int) -> LoadRun:
    rows = [line.split(",") for line in text.splitlines()[1:] if line.count(",") >= 7]
    latency = np.array([float(r[0]) for r in rows])
    status = np.array([int(r[6]) for r in rows], dtype=np.int64)
    offset = np.array([float(r[7]) for r in rows])
    seconds = float((offset + latency).max()) if rows else 0.0
    values, counts = np.unique(status, return_counts=True)
    ok = (status >= 200) & (status < 300)
    return LoadRun(connections, sent, seconds, latency[ok],
                   {int(v): int(c) for v, c in zip(values, counts, strict=True)})


def _command(url: str, connections: int, requests: int, method: str, body_file: str | None,
             rate: float | None = None) -> list[str]:
    command = [GENERATOR, "-n", str(requests), "-c", str(connections), "-t", str(TIMEOUT_S),
               "-cpus", "1", "-o", "csv", "-m", method]
    if body_file is not None:
        command += ["-T", "application/json", "-D", body_file]
    if rate is not None:
        command += ["-q", f"{rate / connections:.6g}"]
    return pinned([*command, url], GENERATOR_CORE)


def run(url: str, connections: int, requests: int, *, method: str = "GET",
        body: bytes | None = None) -> LoadRun:
    """``requests`` requests (rounded down to a multiple of ``connections``, at least one per
    connection: hey gives each connection ``-n / -c`` of them) to ``url`` over ``connections``
    connections, each sending its next request as soon as the last is answered (a closed
    loop), the generator pinned to its core."""
    requests = max(requests // connections, 1) * connections
    with tempfile.NamedTemporaryFile(suffix=".json") as body_file:
        if body is not None:
            body_file.write(body)
            body_file.flush()
        out = subprocess.run(
            _command(url, connections, requests, method, body_file.name if body else None),
            capture_output=True, text=True, check=True,
            timeout=requests * TIMEOUT_S + 60).stdout
    return _parse(out, connections, requests)


def run_open(url: str, connections: int, requests: int, rate: float, *, method: str = "GET",
             body: bytes | None = None) -> LoadRun:
    """``requests`` requests to ``url`` offered at ``rate`` [1/s] over ``connections``
    connections: an open loop while the answers come faster than a connection's turn.
    ``hey -q`` gives each of its connections a clock ticking at ``-q`` per second, all started
    together, so one hey would send its connections' requests in bursts of ``connections``;
    here ``connections / OPEN_GROUP`` hey processes of ``OPEN_GROUP`` connections each start
    ``OPEN_GROUP / rate`` seconds apart, so the requests arrive evenly, ``OPEN_GROUP`` at a
    time (fewer than the plan slots)."""
    groups = max(connections // OPEN_GROUP, 1)
    per_group = max(requests // (groups * OPEN_GROUP), 1) * OPEN_GROUP
    with tempfile.NamedTemporaryFile(suffix=".json") as body_file:
        if body is not None:
            body_file.write(body)
            body_file.flush()
        command = _command(url, OPEN_GROUP, per_group, method, body_file.name if body else None,
                           rate / groups)
        started = []
        for g in range(groups):
            delay = g * OPEN_GROUP / rate
            started.append((delay, subprocess.Popen(
                ["sh", "-c", f'sleep {delay:.6f} && exec "$@"', "sh", *command],
                stdout=subprocess.PIPE, text=True)))
        parts = []
        for delay, proc in started:
            out, _ = proc.communicate(timeout=per_group * TIMEOUT_S + 60)
            if proc.returncode:
                raise subprocess.CalledProcessError(proc.returncode, command)
            parts.append(_parse(out, OPEN_GROUP, per_group))
            parts[-1] = LoadRun(0, 0, parts[-1].seconds + delay, parts[-1].accepted_latency,
                                parts[-1].statuses)
    statuses: dict[int, int] = {}
    for part in parts:
        for status, n in part.statuses.items():
            statuses[status] = statuses.get(status, 0) + n
    return LoadRun(groups * OPEN_GROUP, groups * per_group, max(p.seconds for p in parts),
                   np.concatenate([p.accepted_latency for p in parts]), statuses, rate)


def sweep(url: str, connections: tuple[int, ...], seconds: float, *, method: str = "GET",
          body: bytes | None = None) -> list[LoadRun]:
    """One run per connection count, each sized to last about ``seconds`` at the rate of the
    run before (a short one-connection run first sets the rate and warms the route)."""
    rate = max(run(url, 1, 20, method=method, body=body).rate, 1.0)
    out = []
    for c in connections:
        result = run(url, c, max(4 * c, MIN_REQUESTS, int(rate * seconds)), method=method,
                     body=body)
        rate = max(result.rate, 1.0)
        out.append(result)
    return out
