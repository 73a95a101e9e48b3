"""HTTP service benchmark: ``fusionnav serve`` (uvicorn, separate process, loopback) against the
same plans in process.

1. HTTP overhead: the same plans on the stored 512x512 MovingAI map ``random512-40-5`` (bucket
   100 scenarios), sequentially, through the typed client and in process; target: p50 overhead
   of the typed client at most 3 ms (a bare stdlib connection is shown for comparison).
2. Sustained plans per second with 1, 8 and 32 concurrent clients (threads with keep-alive
   stdlib connections, bounded 5 s runs, bucket 50 scenarios round-robin), p50/p99 latency of
   the 200s, the 429s (shed) and other failures counted apart.
3. Upload and store of a 2048x2048 map: compact binary (target: slowest of 3 < 0.5 s), JSON
   base64 and JSON list bodies for comparison.
4. A compiled load generator (:mod:`bench.loadgen`: ``hey``, pinned to another core than the
   server) at 1, 8, 64 and 256 connections over ``POST /v1/plan`` on a stored small map
   (den312d) and a stored 1000x1000 random map, ``GET /v1/robots`` and ``GET /healthz``, then
   the same generator against a bare FastAPI app on the same uvicorn settings
   (:mod:`bench.bare_app`) in the same run: answers/s, 2xx/s, p50/p99/p99.9 of the 2xx answers,
   429s (and their share of the answers) and errors. Targets: p99 at 64 connections at most 3x
   the one-connection p99 (the excess shed as 429), no 5xx (nor other answer than 2xx and 429),
   timeout or failed connection, and stored-map plans per second at least 50 % of the bare
   route's. Skipped with a message when ``hey`` is missing.

   Then the server's CPU time per answer on one connection, split into its event-loop thread
   (HTTP, middleware, FastAPI, validation, JSON; and the plan itself on a map of at most
   ``FUSIONNAV_LOOP_PLAN_CELLS`` cells, den312d's case) and its other threads (the planning
   workers: store check, planner and response body of a larger map), for the small-map plan,
   ``/healthz`` and the bare app's two routes: per answer rather than per second, so far less
   load-dependent than a rate. The CPU-bound share (the bare route's CPU / the plan's) is what
   the throughput target measures on a saturated core, and the bare route's CPU / (its CPU +
   the same plan and response body in process, the part no HTTP layer can cut) is the most
   that share could be with everything else of a plan request as cheap as the bare route's
   whole request.

   The reading of the p99 target: the p99 of the *accepted* (2xx) answers, with the 429s
   counted apart and their share printed next to it. A 429 is the service's answer to excess
   load, sent before the body is read (:class:`service.api.limits.AdmissionMiddleware`), so it
   is neither a failure nor a latency of a plan; folding its sub-millisecond answers into the
   percentiles would make the tail look shorter the more is shed. The share keeps the reading
   honest: a p99 bought by refusing nearly everything shows as such. ``hey`` re-sends a shed
   request at once (it ignores ``Retry-After``), so at 64 connections the event loop answers
   429s back to back and an accepted plan waits for the loop between its hops (parse, worker,
   answer); the bare FastAPI route's ratio in the same run is that floor of the framework.

   The bound a closed loop puts on that ratio (Little's law): ``C`` connections that each send
   their next request when the last is answered hold ``C`` requests in the service at all
   times, so the mean latency over all answers, 429s included, is ``C / answers per s``. The
   event loop serves them about in arrival order, a plan no sooner than the 429s ahead of it,
   so the p99 of the 2xx at 64 connections is at least ``64 / answers per s``: at the 3x
   target and a one-connection p99 of 1.5 ms that takes 14 000 answers per s, about 70 us of
   server CPU per answer, less than uvicorn's h11 protocol alone spends on one (the bare
   FastAPI route's ratio, 40-50x, is that floor). The bench prints the floor next to the
   closed-loop rows. The open-loop rows offer a fixed rate instead
   (:func:`bench.loadgen.run_open`; :data:`OPEN_LOAD` times the route's best 2xx/s, over 64
   connections), as
   clients that do not wait for each other do: the excess is shed as 429 and the admitted
   plans wait behind at most the plan queue, which is what the shedding delivers; the ratio
   target is checked on them too (labelled open loop), the closed-loop rows kept.

The targets are printed after the table (:mod:`bench.targets`); the exit status is 1 when one
is not met.
"""

from __future__ import annotations

import functools
import http.client
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import httpx
import numpy as np

from bench import loadgen, processes
from bench.planners import corner_endpoints, random_map
from bench.targets import Targets
from client.http import PlannerClient, occupancy_of
from link.config import free_tcp_port
from schemas.planning import PlanOptions
from service import convert
from service.core import GridMap, load_map
from service.core import plan as core_plan
from service.core.mapfiles import read_scen
from service.settings import Settings

MOVINGAI = Path(__file__).resolve().parent.parent / "tests" / "data" / "movingai"
MAP = MOVINGAI / "random512-40-5.map"
OVERHEAD_BUCKET, OVERHEAD_ROUNDS = 100, 10
LOAD_BUCKET, LOAD_SECONDS, CONCURRENCY = 50, 5.0, (1, 8, 32)
UPLOAD_SIDE, UPLOAD_RUNS = 2048, 3
WORKERS = 2
OVERHEAD_TARGET_MS, UPLOAD_TARGET_MS = 3.0, 500.0
SMALL_MAP = MOVINGAI / "den312d.map"
BIG_SIDE, BIG_SEED = 1000, 23
GEN_CONNECTIONS, GEN_SECONDS = (1, 8, 64, 256), 4.0
P99_RATIO_TARGET = 3.0
OPEN_LOAD, OPEN_CONNECTIONS = (1.5, 3.0), 64
"""Offered rates of the open-loop runs, in multiples of the route's capacity, and their
connections (those of the p99 target)."""
"""p99 of the accepted plans under load / the one-client p99 (here and in ``bench load``)."""
THROUGHPUT_SHARE_TARGET = 50.0
"""[%] stored-map plans per second against the bare FastAPI route's."""


def plan(grid: GridMap, start: tuple[float, float], goal: tuple[float, float]) -> object:
    """The in-process peer: the planner with the options ``POST /v1/plan`` uses when the
    request sets none (the service's default footprint and margin, any-angle tautening), so
    that the difference to an HTTP plan is the transport's alone."""
    return core_plan(grid, start, goal, **convert.planner_options(PlanOptions()))


@contextmanager
def _server(data_dir: str, extra_env: dict[str, str] | None = None, pin: bool = False
            ) -> Iterator[tuple[str, int]]:
    """The service in its own process (``extra_env``: more settings; ``pin``: on the server's
    core of :mod:`bench.loadgen`); yields its URL and process id."""
    port = free_tcp_port()
    env = {**os.environ, "FUSIONNAV_DATA_DIR": data_dir, "FUSIONNAV_LOG_LEVEL": "warning",
           "FUSIONNAV_WORKERS": str(WORKERS), "FUSIONNAV_MAX_BODY_BYTES": str(256 << 20),
           "FUSIONNAV_ZENOH_LISTEN": f"tcp/127.0.0.1:{free_tcp_port()}", **(extra_env or {})}
    command = [sys.executable, "-m", "service.cli", "serve", "--port", str(port)]
    proc = subprocess.Popen(loadgen.pinned(command, loadgen.SERVER_CORE) if pin else command,
                            env=env)
    url = f"http://127.0.0.1:{port}"
    try:
        with PlannerClient(url, timeout=5) as client:
            processes.await_up(proc, lambda: client.ready().ready,
                               "fusionnav serve did not become ready", timeout=180)
        yield url, proc.pid
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def _endpoints(bucket: int) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """World start/goal [m] of the scenarios of ``bucket`` (1 m cells, origin 0: cell centres)."""
    return [((s.start_cell[0] + 0.5, s.start_cell[1] + 0.5),
             (s.goal_cell[0] + 0.5, s.goal_cell[1] + 0.5))
            for s in read_scen(f"{MAP}.scen") if s.bucket == bucket]


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q))


def _timed(call: Callable[[], object], rounds: int) -> list[float]:
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    return times


def _overhead(url: str, pid: int, grid: GridMap,
              targets: Targets) -> list[tuple[str, str, str, str]]:
    """Each way runs its plans back to back (as a caller would), ``OVERHEAD_ROUNDS`` times."""
    pairs = _endpoints(OVERHEAD_BUCKET)
    with PlannerClient(url) as client:
        map_id = client.upload_map_file(MAP).id
        bodies = _plan_bodies(map_id, OVERHEAD_BUCKET)
        conn = _Connection(url)
        ways: dict[str, list[Callable[[], object]]] = {
            "in process": [functools.partial(plan, grid, s, g) for s, g in pairs],
            "typed client": [functools.partial(client.plan, s, g, map_id=map_id)
                             for s, g in pairs],
            "stdlib http.client, bytes": [functools.partial(conn.post, "/v1/plan", body)
                                          for body in bodies],
        }
        times, cpu = {}, {}
        for name, calls in ways.items():
            # warm (EDT, caches, connections) just before: an idle keep-alive connection
            # would be closed by the server while the other ways run
            for call in calls:
                call()
            c0, s0 = time.process_time(), processes.cpu_seconds(pid)
            times[name] = [t for call in calls for t in _timed(call, OVERHEAD_ROUNDS)]
            cpu[name] = (time.process_time() - c0 if name == "in process"
                         else processes.cpu_seconds(pid) - s0) / len(times[name]) * 1e3
        conn.close()
    base = statistics.median(times["in process"]) * 1e3
    rows = [("in-process plan p50 (peer)", f"{base:.2f} ms", "", "1.00x")]
    for name in ("typed client", "stdlib http.client, bytes"):
        p50 = statistics.median(times[name]) * 1e3
        over = p50 - base
        note = f"overhead {over:.2f} ms"
        if name == "typed client":  # the target: what a user of the client gets
            target = targets.check("HTTP plan p50 overhead, typed client", over, "<=",
                                   OVERHEAD_TARGET_MS, "ms")
            note += f" ({target.verdict})"
        rows.append((f"HTTP plan p50, {name}", f"{p50:.2f} ms", note, f"{p50 / base:.2f}x"))
    per_plan, per_request = cpu["in process"], cpu["stdlib http.client, bytes"]
    rows.append(("CPU per plan, in process (peer)", f"{per_plan:.2f} ms", "", "1.00x"))
    rows.append(("CPU per plan request, server process", f"{per_request:.2f} ms",
                 f"overhead {per_request - per_plan:.2f} ms of CPU (load-independent)",
                 f"{per_request / per_plan:.2f}x"))
    return rows


class _Connection:
    """A keep-alive HTTP/1.1 connection from the standard library: a load generator much lighter
    than httpx, so the figures are the service's rather than the client's."""

    def __init__(self, url: str) -> None:
        host, port = url.removeprefix("http://").split(":")
        self._conn = http.client.HTTPConnection(host, int(port), timeout=60)

    def post(self, path: str, body: bytes) -> int:
        self._conn.request("POST", path, body, {"Content-Type": "application/json"})
        response = self._conn.getresponse()
        response.read()
        return response.status

    def close(self) -> None:
        self._conn.close()


def _plan_bodies(map_id: str, bucket: int) -> list[bytes]:
    return [json.dumps({"map_id": map_id, "start": {"x": s[0], "y": s[1]},
                        "goal": {"x": g[0], "y": g[1]}}).encode() for s, g in _endpoints(bucket)]


def _load(url: str, map_id: str, clients: int) -> tuple[float, float, float, int, int]:
    """``clients`` threads, each on its own connection, post plans back to back for
    ``LOAD_SECONDS``; returns plans/s, p50 and p99 latency [ms] of the 200s, the 429s and the
    other failures."""
    bodies = _plan_bodies(map_id, LOAD_BUCKET)
    stop = time.monotonic() + LOAD_SECONDS

    def worker(offset: int) -> tuple[list[float], int, int]:
        conn, latencies, shed, failures, i = _Connection(url), [], 0, 0, offset
        try:
            while time.monotonic() < stop:
                body = bodies[i % len(bodies)]
                i += clients
                t0 = time.perf_counter()
                status = conn.post("/v1/plan", body)
                if status == 200:
                    latencies.append(time.perf_counter() - t0)
                elif status == 429:
                    shed += 1
                else:
                    failures += 1
        finally:
            conn.close()
        return latencies, shed, failures

    t0 = time.perf_counter()
    with ThreadPoolExecutor(clients) as pool:
        results = list(pool.map(worker, range(clients)))
    elapsed = time.perf_counter() - t0
    latencies = [t for lat, _, _ in results for t in lat]
    return (len(latencies) / elapsed, _pct(latencies, 50) * 1e3, _pct(latencies, 99) * 1e3,
            sum(s for _, s, _ in results), sum(f for _, _, f in results))


def _throughput(url: str, grid: GridMap) -> list[tuple[str, str, str, str]]:
    pairs = _endpoints(LOAD_BUCKET)
    t0 = time.perf_counter()
    for start, goal in pairs * 3:
        plan(grid, start, goal)
    inproc_rate = 3 * len(pairs) / (time.perf_counter() - t0)
    rows = [("in-process plans/s, 1 thread (peer)", f"{inproc_rate:.0f}/s", "", "1.00x")]
    with PlannerClient(url) as client:
        map_id = client.upload_map_file(MAP).id
    for clients in CONCURRENCY:
        rate, p50, p99, shed, failures = _load(url, map_id, clients)
        note = (f"p50 {p50:.1f} ms, p99 {p99:.1f} ms" + (f", {shed} shed (429)" if shed else "")
                + (f", {failures} failed" if failures else ""))
        rows.append((f"HTTP plans/s, {clients} clients", f"{rate:.0f}/s", note,
                     f"{rate / inproc_rate:.2f}x"))
    return rows


def _uploads(url: str, targets: Targets) -> list[tuple[str, str, str, str]]:
    rng = np.random.default_rng(7)
    rows = []
    with PlannerClient(url, timeout=120) as client:
        def timed(body_kind: str, seed: int) -> float:
            data = np.where(rng.random((UPLOAD_SIDE, UPLOAD_SIDE)) < 0.2, 100, 0)
            data[seed % UPLOAD_SIDE, 0] = -1  # a new map, a new id: really stored
            grid = GridMap(data.astype(np.int8), 0.05)
            source = grid if body_kind == "binary" else occupancy_of(grid)
            if body_kind == "JSON list":
                source = source.model_copy(update={"data": grid.data.ravel().tolist(),
                                                   "data_base64": None})
            t0 = time.perf_counter()
            client.upload_map(source)
            return time.perf_counter() - t0

        binary = [timed("binary", k) for k in range(UPLOAD_RUNS)]
        best = statistics.median(binary)
        target = targets.check(f"upload {UPLOAD_SIDE}x{UPLOAD_SIDE} binary, slowest of "
                               f"{UPLOAD_RUNS}", max(binary) * 1e3, "<", UPLOAD_TARGET_MS, "ms")
        rows.append((f"upload {UPLOAD_SIDE}x{UPLOAD_SIDE}, binary (median of {UPLOAD_RUNS})",
                     f"{best * 1e3:.0f} ms", f"max {max(binary) * 1e3:.0f} ms ({target.verdict})",
                     "1.00x"))
        for kind, seed in (("JSON base64", 100), ("JSON list", 200)):
            t = timed(kind, seed)
            rows.append((f"upload {UPLOAD_SIDE}x{UPLOAD_SIDE}, {kind}", f"{t * 1e3:.0f} ms", "",
                         f"{t / best:.2f}x"))
    return rows


# -------------------------------------------------------- 4. a compiled load generator
@contextmanager
def _bare_server() -> Iterator[tuple[str, int]]:
    """:mod:`bench.bare_app` in its own process on the server's core; yields its URL and
    process id."""
    port = free_tcp_port()
    proc = subprocess.Popen(loadgen.pinned([sys.executable, "-m", "bench.bare_app", str(port)],
                                           loadgen.SERVER_CORE))
    url = f"http://127.0.0.1:{port}"
    try:
        processes.await_up(proc, lambda: httpx.get(f"{url}/healthz", timeout=2).status_code == 200,
                           "the bare FastAPI app did not start", timeout=60)
        yield url, proc.pid
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def _plan_body(map_id: str, start: tuple[float, float], goal: tuple[float, float]) -> bytes:
    """A point robot's plan (the maps' 1 m cells leave no room for the default footprint)."""
    return json.dumps({"map_id": map_id, "start": {"x": start[0], "y": start[1]},
                       "goal": {"x": goal[0], "y": goal[1]},
                       "options": {"robot_radius": 0, "safety_margin": 0}}).encode()


SMALL_LABEL = f"POST /v1/plan {SMALL_MAP.stem} (stored)"
CPU_REQUESTS = 1000
"""Requests of each one-connection run measuring the server's CPU time per answer."""


def _small_endpoints() -> tuple[tuple[float, float], tuple[float, float]]:
    """World start and goal [m] of the longest den312d scenario (cell centres)."""
    small = read_scen(f"{SMALL_MAP}.scen")[-1]
    return (tuple(c + 0.5 for c in small.start_cell),  # type: ignore[return-value]
            tuple(c + 0.5 for c in small.goal_cell))


def _thread_cpu(pid: int) -> dict[int, float]:
    """User + system CPU time [s] of each thread of process ``pid`` (Linux ``/proc``)."""
    out = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        out[int(task.name)] = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return out


def _small_plan_cpu() -> float:
    """[ms] CPU time of the small-map plan and its response body in process (the planner with
    the request's options, then its JSON, :func:`service.convert.plan_response_json`): what
    the service cannot save whatever its HTTP layer does."""
    grid, options = load_map(SMALL_MAP), PlanOptions(robot_radius=0, safety_margin=0)
    start, goal = _small_endpoints()
    kwargs = convert.planner_options(options)

    def answer() -> bytes:
        found = core_plan(grid, start, goal, **kwargs)
        return convert.plan_response_json(found, "x", convert.footprint(options))

    for _ in range(20):  # warm: the map's fields and tables
        answer()
    c0 = time.process_time()
    for _ in range(CPU_REQUESTS):
        answer()
    return (time.process_time() - c0) / CPU_REQUESTS * 1e3


def _cpu_per_answer(pid: int, url: str, method: str = "GET",
                    body: bytes | None = None) -> tuple[float, float]:
    """[ms] CPU time per answer of server ``pid``'s event-loop thread (uvicorn runs it in the
    main thread: HTTP, middleware, FastAPI, validation, JSON) and of its other threads (the
    planning workers: store check, planner, response body) over ``CPU_REQUESTS`` requests on one
    connection. Per answer rather than per second, so it depends on the machine's load far
    less than a rate does (though a contended core still slows every instruction)."""
    before = _thread_cpu(pid)
    run = loadgen.run(url, 1, CPU_REQUESTS, method=method, body=body)
    after = _thread_cpu(pid)
    spent = {tid: t - before.get(tid, 0.0) for tid, t in after.items()}
    loop = spent.pop(pid, 0.0)
    answers = max(run.answered, 1)
    return loop / answers * 1e3, sum(spent.values()) / answers * 1e3


def _generator_routes(url: str) -> dict[str, tuple[str, str, bytes | None]]:
    """Label -> (URL, method, body) of the service's routes under the generator: plans on a
    stored small map (the longest den312d scenario) and on a stored 1000x1000 random map
    (30 % blocked, corner to corner), the robot list and the liveness probe."""
    blocked = random_map(BIG_SIDE, BIG_SEED)
    start, goal = corner_endpoints(blocked)
    with PlannerClient(url, timeout=120) as client:
        small_id = client.upload_map_file(SMALL_MAP).id
        big_id = client.upload_map(GridMap(np.where(blocked, 100, 0).astype(np.int8))).id
    centre = 0.5
    return {
        SMALL_LABEL: (f"{url}/v1/plan", "POST", _plan_body(small_id, *_small_endpoints())),
        f"POST /v1/plan random {BIG_SIDE}x{BIG_SIDE} (stored)": (
            f"{url}/v1/plan", "POST", _plan_body(big_id, (start[0] + centre, start[1] + centre),
                                                 (goal[0] + centre, goal[1] + centre))),
        "GET /v1/robots": (f"{url}/v1/robots", "GET", None),
        "GET /healthz": (f"{url}/healthz", "GET", None),
    }


def _generator(targets: Targets) -> None:
    """Every route at every connection count, then the bare app's; the table and targets."""
    if not loadgen.available():
        print(f"\n{loadgen.MISSING}")
        return
    results: dict[str, list[loadgen.LoadRun]] = {}
    cpu: dict[str, tuple[float, float]] = {}
    offered: dict[str, list[loadgen.LoadRun]] = {}
    with tempfile.TemporaryDirectory() as data_dir, \
            _server(data_dir, pin=True) as (url, pid):
        for label, (target_url, method, body) in _generator_routes(url).items():
            results[label] = loadgen.sweep(target_url, GEN_CONNECTIONS, GEN_SECONDS,
                                           method=method, body=body)
            if label.startswith("POST /v1/plan"):
                offered[label] = _open_loop(target_url, body, results[label])
            if label in (SMALL_LABEL, "GET /healthz"):
                cpu[label] = _cpu_per_answer(pid, target_url, method, body)
    with _bare_server() as (bare, pid):
        body = _plan_body("bare", (1.5, 1.5), (60.5, 40.5))
        for label, path, method, route_body in (
                ("bare FastAPI POST /v1/plan", "/v1/plan", "POST", body),
                ("bare FastAPI GET /healthz", "/healthz", "GET", None)):
            results[label] = loadgen.sweep(f"{bare}{path}", GEN_CONNECTIONS, GEN_SECONDS,
                                           method=method, body=route_body)
            cpu[label] = _cpu_per_answer(pid, f"{bare}{path}", method, route_body)
    pin = (f"server on core {loadgen.SERVER_CORE}, {loadgen.GENERATOR} on core "
           f"{loadgen.GENERATOR_CORE} (taskset)" if loadgen.can_pin()
           else "server and generator share the machine's only core")
    print(f"\nCompiled load generator ({loadgen.GENERATOR}, keep-alive, {pin}; "
          f"{WORKERS} planning workers + a plan queue of {Settings().plan_queue} "
          "(FUSIONNAV_PLAN_QUEUE); latencies of the 2xx answers; "
          f"errors: no answer within {loadgen.TIMEOUT_S} s, refused or reset, or an answer "
          "neither 2xx nor 429):")
    print(f"{'route':<42} {'conns':>5} {RUN_HEAD}")
    for label, runs in results.items():
        for r in runs:
            print(f"{label:<42} {r.connections:>5} {_run_columns(r)}")
    _print_open_loop(offered)
    def p99_ratio(label: str) -> tuple[float, float, float, float]:
        by = {r.connections: r for r in results[label]}
        one, many = by[1].percentile(99), by[OPEN_CONNECTIONS].percentile(99)
        return many / one, many, one, by[OPEN_CONNECTIONS].shed_share

    floor = p99_ratio("bare FastAPI POST /v1/plan")[0]
    print(f"\nThe closed loop's floor (Little's law: {OPEN_CONNECTIONS} connections each "
          f"waiting for its answer, mean latency = {OPEN_CONNECTIONS} / answers per s, 429s "
          "included):")
    for label, runs in results.items():
        by = {r.connections: r for r in runs}
        if label.startswith(("POST /v1/plan", "bare FastAPI POST")):
            mean = OPEN_CONNECTIONS / by[OPEN_CONNECTIONS].rate
            print(f"  {label:<42} {OPEN_CONNECTIONS} / {by[OPEN_CONNECTIONS].rate:.0f} per s = "
                  f"{mean * 1e3:.1f} ms mean, {mean / by[1].percentile(99):.1f}x the "
                  "one-connection p99")
    for label in results:
        if label.startswith("POST /v1/plan"):
            ratio, many, one, share = p99_ratio(label)
            targets.check(f"{label}, closed loop: p99 of the 2xx at {OPEN_CONNECTIONS} "
                          f"connections / at 1 ({many * 1e3:.1f} / {one * 1e3:.1f} ms; "
                          f"{share:.0f} % of the answers at {OPEN_CONNECTIONS} were 429; the "
                          f"bare FastAPI route: {floor:.1f}x)", ratio, "<=", P99_RATIO_TARGET,
                          "x")
            one_run = next(r for r in results[label] if r.connections == 1)
            for run in offered.get(label, []):
                many = run.percentile(99)
                assert run.offered is not None
                targets.check(f"{label}, open loop at {run.offered:.0f} per s offered over "
                              f"{OPEN_CONNECTIONS} connections: p99 of the 2xx / the closed "
                              f"loop's at 1 connection ({many * 1e3:.1f} / {one * 1e3:.1f} ms; "
                              f"{run.shed_share:.0f} % 429)", many / one_run.percentile(99),
                              "<=", P99_RATIO_TARGET, "x")
    errors = sum(r.errors for label, runs in (*results.items(), *offered.items())
                 if not label.startswith("bare") for r in runs)
    targets.check("service routes, every connection count and offered rate: 5xx (or other "
                  "non-2xx, non-429) "
                  "answers, timeouts and failed connections", errors, "<=", 0)
    _print_cpu(cpu, _small_plan_cpu())
    small = max(r.accepted_rate for r in results[SMALL_LABEL])
    bare_rate = max(r.accepted_rate for r in results["bare FastAPI POST /v1/plan"])
    targets.check(f"stored-map plan throughput / bare FastAPI route's, best connection count "
                  f"({small:.0f} / {bare_rate:.0f} per s)", 100 * small / bare_rate, ">=",
                  THROUGHPUT_SHARE_TARGET, "%")


def _open_loop(url: str, body: bytes | None, closed: list[loadgen.LoadRun]
               ) -> list[loadgen.LoadRun]:
    """Runs at ``OPEN_LOAD`` times the route's capacity (its best 2xx/s of the closed loop)
    offered over ``OPEN_CONNECTIONS`` connections, each about ``GEN_SECONDS`` long."""
    capacity = max(r.accepted_rate for r in closed)
    return [loadgen.run_open(url, OPEN_CONNECTIONS,
                             max(int(capacity * load * GEN_SECONDS), loadgen.MIN_REQUESTS),
                             capacity * load, method="POST", body=body) for load in OPEN_LOAD]


def _print_open_loop(offered: dict[str, list[loadgen.LoadRun]]) -> None:
    loads = " and ".join(f"{load:g}" for load in OPEN_LOAD)
    print(f"\nOpen loop (a fixed offered rate, {loads} times the route's best 2xx/s above, over "
          f"{OPEN_CONNECTIONS} connections: {loadgen.GENERATOR} -q, {loadgen.OPEN_GROUP} "
          "connections a process, the processes started evenly apart; latencies of the 2xx "
          "answers):")
    print(f"{'route':<42} {'offered/s':>9} {RUN_HEAD}")
    for label, runs in offered.items():
        for r in runs:
            print(f"{label:<42} {r.offered or 0:>9.0f} {_run_columns(r)}")


RUN_HEAD = (f"{'sent':>6} {'answers/s':>9} {'2xx/s':>7} {'p50 ms':>7} {'p99 ms':>7} "
            f"{'p99.9 ms':>8} {'429':>6} {'429 %':>5} {'errors':>6}")
"""The columns of a load run that the closed-loop and open-loop tables share."""


def _run_columns(r: loadgen.LoadRun) -> str:
    """One load run's columns under :data:`RUN_HEAD`."""
    return (f"{r.sent:>6} {r.rate:>9.0f} {r.accepted_rate:>7.0f} "
            f"{r.percentile(50) * 1e3:>7.2f} {r.percentile(99) * 1e3:>7.2f} "
            f"{r.percentile(99.9) * 1e3:>8.2f} {r.shed:>6} {r.shed_share:>5.1f} {r.errors:>6}")


def _print_cpu(cpu: dict[str, tuple[float, float]], in_process: float) -> None:
    """The servers' CPU per answer on one connection, split by thread, and ``in_process`` [ms],
    the small-map plan and its body in process: the load-independent reading of the throughput
    share."""
    print(f"\nServer CPU per answer, 1 connection, {CPU_REQUESTS} requests (user + system time "
          "of the server's threads; per answer, so far less load-dependent than a rate):")
    print(f"  {'route':<42} {'total ms':>8} {'loop ms':>8} {'workers ms':>10}")
    for label, (loop, workers) in cpu.items():
        print(f"  {label:<42} {loop + workers:8.3f} {loop:8.3f} {workers:10.3f}")
    plan_cpu = sum(cpu[SMALL_LABEL])
    bare = sum(cpu["bare FastAPI POST /v1/plan"])
    print(f"  {SMALL_LABEL}: CPU-bound throughput share {100 * bare / plan_cpu:.0f} % of "
          f"the bare route's; the same plan and response body in process {in_process:.3f} ms, "
          f"so with the rest of the request as cheap as the bare route's whole request, at "
          f"most {100 * bare / (bare + in_process):.0f} %")


def _print(rows: list[tuple[str, str, str, str]]) -> None:
    header = ("measure", "value", "note", "vs peer")
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(4)]
    for row in [header, tuple("-" * w for w in widths), *rows]:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())


def main() -> int:
    """Print the table and the targets; 1 when a target is missed."""
    grid = load_map(MAP)
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"fusionnav serve (uvicorn, {WORKERS} planning workers) on loopback vs in process; "
          f"map {MAP.name} {grid.width}x{grid.height}; load average {load} on "
          f"{os.cpu_count()} CPUs (HTTP latency includes every wake-up of client, event loop "
          "and worker: it grows with the machine's load)")
    targets = Targets()
    with tempfile.TemporaryDirectory() as data_dir, _server(data_dir) as (url, pid):
        rows = (_overhead(url, pid, grid, targets) + _throughput(url, grid)
                + _uploads(url, targets))
    _print(rows)
    _generator(targets)
    return targets.report()


if __name__ == "__main__":
    sys.exit(main())
