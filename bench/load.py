"""Bounded load test of the HTTP service: ``python -m bench load`` (or ``python -m bench.load
--seconds 10 --clients 64`` for a shorter or different run).

``fusionnav serve`` runs in its own process on loopback with authentication on (a token file
with one full-scope token), 2 planning workers and the default planning queue. Then:

1. **single client**: one client posts plans back to back (the MovingAI map
   ``random512-40-5``, bucket 50 scenarios) for a sixth of the run: the peer p50/p99;
2. **load**: ``--clients`` concurrent clients (default 64, threads with their own keep-alive
   connection) for ``--seconds`` (default 30) run a mix of 70 % plans, 20 % reads
   (``GET /v1/maps/{id}``, every fifth one ``GET /v1/maps``) and 10 % uploads of a new
   64x64 map. A client answered ``429`` waits the ``Retry-After`` it was given plus a random
   jitter of up to as much again, as well-behaved clients do (no synchronised retries).

Targets: no answer other than 2xx and 429, and the p99 of the accepted plans at most
3x the single-client p99. Prints NOT MET and exits 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import random
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bench.http import (
    LOAD_BUCKET,
    MAP,
    P99_RATIO_TARGET,
    WORKERS,
    _pct,
    _plan_bodies,
    _print,
    _server,
)
from service.tokens import append_token

MIX = (("plan", 0.7), ("read", 0.2), ("upload", 0.1))
UPLOAD_SIDE = 64


class Connection:
    """One keep-alive HTTP/1.1 connection (standard library: a light load generator)."""

    def __init__(self, url: str, token: str) -> None:
        host, port = url.removeprefix("http://").split(":")
        self._conn = http.client.HTTPConnection(host, int(port), timeout=60)
        self._auth = {"Authorization": f"Bearer {token}"}

    def request(self, method: str, path: str, body: bytes | None = None,
                content_type: str = "application/json") -> tuple[int, str | None, bytes]:
        """Status, ``Retry-After`` and body of one request."""
        headers = {**self._auth, **({"Content-Type": content_type} if body is not None else {})}
        self._conn.request(method, path, body, headers)
        response = self._conn.getresponse()
        return response.status, response.getheader("Retry-After"), response.read()

    def close(self) -> None:
        self._conn.close()


@dataclass
class Tally:
    """What one client saw."""

    plan_latencies: list[float] = field(default_factory=list)
    statuses: Counter[tuple[str, int]] = field(default_factory=Counter)
    failures: Counter[str] = field(default_factory=Counter)


def _upload_body(rng: random.Random) -> tuple[str, bytes]:
    cells = np.frombuffer(rng.randbytes(UPLOAD_SIDE * UPLOAD_SIDE), dtype=np.uint8)
    data = np.where(cells < 50, 100, 0).astype(np.int8)  # about 20 % obstacles, a new map
    query = f"width={UPLOAD_SIDE}&height={UPLOAD_SIDE}&resolution=0.1"
    return f"/v1/maps?{query}", data.tobytes()


def _client(url: str, token: str, map_id: str, bodies: Sequence[bytes], seconds: float,
            seed: int, mix: Sequence[tuple[str, float]]) -> Tally:
    rng, tally = random.Random(seed), Tally()
    kinds, weights = zip(*mix, strict=True)
    conn = Connection(url, token)
    stop = time.monotonic() + seconds
    try:
        while time.monotonic() < stop:
            kind = rng.choices(kinds, weights)[0]
            t0 = time.perf_counter()
            try:
                if kind == "plan":
                    status, retry, _ = conn.request("POST", "/v1/plan", rng.choice(bodies))
                elif kind == "read":
                    path = "/v1/maps" if rng.random() < 0.2 else f"/v1/maps/{map_id}"
                    status, retry, _ = conn.request("GET", path)
                else:
                    path, body = _upload_body(rng)
                    status, retry, _ = conn.request("POST", path, body,
                                                    "application/octet-stream")
            except (OSError, http.client.HTTPException) as exc:
                tally.failures[type(exc).__name__] += 1
                conn.close()
                conn = Connection(url, token)
                continue
            elapsed = time.perf_counter() - t0
            tally.statuses[(kind, status)] += 1
            if kind == "plan" and status == 200:
                tally.plan_latencies.append(elapsed)
            if status == 429:  # wait Retry-After plus up to as much again (jitter)
                wait = float(retry or 1) * (1 + rng.random())
                time.sleep(min(wait, max(stop - time.monotonic(), 0.0)))
    finally:
        conn.close()
    return tally


def _run(url: str, token: str, map_id: str, clients: int, seconds: float,
         mix: Sequence[tuple[str, float]]) -> tuple[Tally, float]:
    bodies = _plan_bodies(map_id, LOAD_BUCKET)
    t0 = time.perf_counter()
    with ThreadPoolExecutor(clients) as pool:
        tallies = list(pool.map(lambda i: _client(url, token, map_id, bodies, seconds, i, mix),
                                range(clients)))
    total = Tally()
    for t in tallies:
        total.plan_latencies += t.plan_latencies
        total.statuses.update(t.statuses)
        total.failures.update(t.failures)
    return total, time.perf_counter() - t0


def _upload_map(url: str, token: str) -> str:
    conn = Connection(url, token)
    try:
        boundary = "fusionnavbenchload"
        part = (f"--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; "
                f"filename=\"{MAP.name}\"\r\n\r\n").encode() + MAP.read_bytes() + \
            f"\r\n--{boundary}--\r\n".encode()
        status, _, body = conn.request("POST", "/v1/maps", part,
                                       f"multipart/form-data; boundary={boundary}")
        if status != 201:
            raise RuntimeError(f"map upload failed: {status} {body[:200]!r}")
        return json.loads(body)["id"]
    finally:
        conn.close()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.load", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=30.0,
                        help="duration of the loaded run [s] (default 30)")
    parser.add_argument("--clients", type=int, default=64,
                        help="concurrent clients (default 64)")
    args = parser.parse_args(argv or [])
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"fusionnav serve (uvicorn, {WORKERS} planning workers, auth on) on loopback; "
          f"{args.clients} clients for {args.seconds:g} s, mix "
          f"{', '.join(f'{k} {w:.0%}' for k, w in MIX)}; load average {load} on "
          f"{os.cpu_count()} CPUs", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        token_file = Path(tmp) / "tokens"
        token = append_token(token_file, "bench", ["all"])
        with _server(tmp, {"FUSIONNAV_API_TOKENS_FILE": str(token_file)}) as (url, _):
            map_id = _upload_map(url, token)
            _run(url, token, map_id, 1, 1.0, (("plan", 1.0),))  # warm (EDT, caches)
            single, _ = _run(url, token, map_id, 1, max(args.seconds / 6, 2.0),
                             (("plan", 1.0),))
            loaded, elapsed = _run(url, token, map_id, args.clients, args.seconds, MIX)
    return _report(single, loaded, elapsed, args.clients)


def _report(single: Tally, loaded: Tally, elapsed: float, clients: int) -> int:
    base50, base99 = (_pct(single.plan_latencies, q) * 1e3 for q in (50, 99))
    p50, p99 = (_pct(loaded.plan_latencies, q) * 1e3 for q in (50, 99))
    ratio = p99 / base99
    shed = sum(n for (_, status), n in loaded.statuses.items() if status == 429)
    errors = sum(n for (_, status), n in loaded.statuses.items()
                 if not (200 <= status < 300 or status == 429)) + sum(loaded.failures.values())
    by_kind = Counter[str]()
    for (kind, status), n in loaded.statuses.items():
        if 200 <= status < 300:
            by_kind[kind] += n
    ratio_ok, errors_ok = ratio <= P99_RATIO_TARGET, errors == 0
    rows = [
        ("accepted plans p50 / p99, 1 client (peer)", f"{base50:.1f} / {base99:.1f} ms",
         f"{len(single.plan_latencies)} plans", "1.00x"),
        (f"accepted plans p50 / p99, {clients} clients", f"{p50:.1f} / {p99:.1f} ms",
         f"target p99 <= {P99_RATIO_TARGET:g}x: {'met' if ratio_ok else 'NOT MET'}",
         f"{ratio:.2f}x"),
        (f"answers in {elapsed:.0f} s", ", ".join(f"{k} {by_kind[k]}" for k, _ in MIX),
         f"{sum(by_kind.values()) / elapsed:.0f}/s ok", ""),
        ("shed (429 TOO_MANY_REQUESTS)", str(shed), "clients wait Retry-After", ""),
        ("errors other than 429", str(errors),
         f"target 0: {'met' if errors_ok else 'NOT MET'}"
         + (f" ({dict(loaded.statuses)}, {dict(loaded.failures)})" if errors else ""), ""),
    ]
    _print(rows)
    if not (ratio_ok and errors_ok):
        print("NOT MET: " + "; ".join(
            m for ok, m in ((ratio_ok, f"p99 ratio {ratio:.2f}x > {P99_RATIO_TARGET:g}x"),
                            (errors_ok, f"{errors} errors")) if not ok))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
