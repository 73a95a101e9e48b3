"""Control workers: ``fusionnav serve --control-workers N`` drives the robots in N processes.

The design: the ``serve`` process is the *front*. It serves HTTP, hears every robot on its
control plane (so it validates a navigate request by planning it, and answers statuses from the
streams on Zenoh, as any replica does), and records each navigation for a worker
(:class:`~service.control.placement.MapAffinity`: robots of one map preferably on one worker,
spread evenly when one map holds them all); its coordinator drives nothing
(``Coordinator(drives=False)``). The N workers are child processes, each a replica without
HTTP (``{front id}-w{i}``, :mod:`service.worker`) on the same store: each takes the navigations
named for it within one coordinator tick, under a lease, and sees the robots of the others
through the routes they publish, exactly as replicas on PostgreSQL do. So the rules that hold
between replicas (one controller per robot, fenced by lease epochs; failover) hold between the
workers, and with the embedded SQLite store as well: the front's partition spreads the robots,
the leases fence them, and a worker that dies is restarted by the front (its robots are orphans
meanwhile, taken by a live worker after ``orphan_grace``).

Zenoh: the workers are Zenoh clients. A front in peer mode (the default) starts a Zenoh router
as one more child process (``fusionnav router``, :class:`ChildRouter`) on the front's listen
endpoints, so robots connect exactly as to a single ``serve``; the front and the workers are
its clients (on its first listen endpoint, a wildcard address as ``127.0.0.1``). The router is
a process of its own so that the routing of every robot's messages to the workers never waits
for the front's Python (a session delivers to its own subscribers' callbacks on the threads
that also route). A front in client mode hands the
workers its ``connect`` endpoints (the site's router); one in router mode routes itself and
the workers connect to its first listen endpoint.

The workers read their settings from their stdin (no secret on a command line); the front
closes that pipe to stop them (a handover, as at any replica's shutdown), and a worker whose
front died stops the same way.
"""

from __future__ import annotations

import logging
import subprocess
import sys
import threading
import time
from collections.abc import Sequence

from link.config import DEFAULT_ENDPOINT, ZenohSettings, endpoints_or_default, split_endpoints
from service.settings import Settings

log = logging.getLogger(__name__)

RESTART_DELAY = 1.0
"""[s] between a worker's exit and its restart (a worker that fails at once does not spin)."""
STOP_TIMEOUT = 5.0
"""[s] a worker has to hand its robots over and exit when stopped, then it is killed."""


def worker_ids(front_id: str, count: int) -> tuple[str, ...]:
    """The replica ids of the front's workers."""
    return tuple(f"{front_id}-w{i}" for i in range(count))


def routed(settings: Settings) -> bool:
    """Whether the front starts a router of its own (workers, peer mode)."""
    return bool(settings.control_workers) and settings.zenoh_mode == "peer"


def _listen(settings: Settings) -> tuple[str, ...]:
    return endpoints_or_default(settings.zenoh_listen, DEFAULT_ENDPOINT,
                                settings.zenoh_config_file)


def _local(endpoint: str) -> str:
    """A listen endpoint as a local client connects to it (wildcard hosts become loopback)."""
    for wildcard, local in (("0.0.0.0", "127.0.0.1"), ("[::]", "[::1]")):
        endpoint = endpoint.replace(f"/{wildcard}:", f"/{local}:")
    return endpoint


def worker_settings(settings: Settings, front_id: str, index: int) -> Settings:
    """The settings of worker ``index``: a plain replica (no workers of its own) with its id,
    a Zenoh client of the front (module docstring)."""
    return settings.model_copy(update={
        "control_workers": 0, "replica_id": worker_ids(front_id, settings.control_workers)[index],
        "zenoh_mode": "client", "zenoh_listen": "",
        "zenoh_connect": ",".join(client_endpoints(settings)), "zenoh_multicast": False})


def client_endpoints(settings: Settings) -> tuple[str, ...]:
    """Where a worker (or a routed front) connects: the front's ``connect`` endpoints in
    client mode, else its first listen endpoint (module docstring)."""
    if settings.zenoh_mode == "client":
        return split_endpoints(settings.zenoh_connect)
    return tuple(_local(e) for e in _listen(settings)[:1])


def front_zenoh(settings: Settings) -> ZenohSettings:
    """The Zenoh session of the ``serve`` process: its settings, or a client of its own
    router (:func:`routed`)."""
    if routed(settings):
        return ZenohSettings(mode="client", connect=client_endpoints(settings),
                             config_file=settings.zenoh_config_file)
    return ZenohSettings(mode=settings.zenoh_mode, listen=_listen(settings),
                         connect=split_endpoints(settings.zenoh_connect),
                         multicast=settings.zenoh_multicast,
                         config_file=settings.zenoh_config_file)


class ChildRouter:
    """``fusionnav router`` on the front's listen endpoints, as a child process: :meth:`start`
    returns once it listens (``ValueError`` with its message when it cannot, e.g. a port
    taken), :meth:`close` stops it."""

    def __init__(self, settings: Settings) -> None:
        self.args = [sys.executable, "-m", "service.cli", "router", "--listen",
                     ",".join(_listen(settings))]
        if settings.zenoh_config_file is not None:
            self.args += ["--zenoh-config", str(settings.zenoh_config_file)]
        if settings.zenoh_multicast:
            self.args.append("--multicast")
        self.proc: subprocess.Popen[str] | None = None

    def start(self) -> None:
        self.proc = proc = subprocess.Popen(self.args, stdout=subprocess.PIPE,
                                            stderr=subprocess.STDOUT, text=True)
        assert proc.stdout is not None
        line = proc.stdout.readline()
        if not line.startswith("fusionnav router"):
            rest = proc.stdout.read() if proc.wait(STOP_TIMEOUT) is not None else ""
            self.proc = None
            raise ValueError(f"the control workers' zenoh router did not start: "
                             f"{(line + rest).strip()}")
        log.info("%s", line.strip())
        threading.Thread(target=proc.stdout.read, daemon=True).start()  # the pipe never fills

    def close(self) -> None:
        if self.proc is not None:
            self.proc.terminate()
            try:
                self.proc.wait(STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
            self.proc = None


class ControlWorkers:
    """The front's N worker processes: started by :meth:`start`, restarted when one exits,
    stopped (a handover each) by :meth:`close`."""

    def __init__(self, settings: Settings, front_id: str,
                 command: Sequence[str] = (sys.executable, "-m", "service.worker")) -> None:
        self.settings = settings
        self.front_id = front_id
        self.command = tuple(command)
        self.ids = worker_ids(front_id, settings.control_workers)
        self.procs: list[subprocess.Popen[bytes] | None] = [None] * len(self.ids)
        self.restarts = 0
        self._stop = threading.Event()
        self._watcher: threading.Thread | None = None

    def start(self) -> None:
        for i in range(len(self.ids)):
            self._spawn(i)
        self._watcher = threading.Thread(target=self._watch, name="control-workers",
                                         daemon=True)
        self._watcher.start()
        log.info("control workers %s started", ", ".join(self.ids))

    def _spawn(self, index: int) -> None:
        proc = subprocess.Popen([*self.command, str(index)], stdin=subprocess.PIPE)
        assert proc.stdin is not None
        ws = worker_settings(self.settings, self.front_id, index)
        proc.stdin.write(ws.model_dump_json().encode() + b"\n")
        proc.stdin.flush()  # the pipe stays open: its end tells the worker to stop
        self.procs[index] = proc

    def _watch(self) -> None:
        while not self._stop.wait(RESTART_DELAY):
            for i, proc in enumerate(self.procs):
                if proc is not None and proc.poll() is not None and not self._stop.is_set():
                    log.warning("control worker %s exited (status %s); restarting it",
                                self.ids[i], proc.returncode)
                    self.restarts += 1
                    if proc.stdin is not None:
                        proc.stdin.close()
                    self._spawn(i)

    def close(self) -> None:
        """Stop every worker: close its stdin, wait up to ``STOP_TIMEOUT``, then kill it."""
        self._stop.set()
        if self._watcher is not None:
            self._watcher.join()
        for proc in self.procs:
            if proc is not None and proc.stdin is not None:
                try:
                    proc.stdin.close()
                except OSError:  # already gone
                    pass
        deadline = time.monotonic() + STOP_TIMEOUT
        for i, proc in enumerate(self.procs):
            if proc is None:
                continue
            try:
                proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("control worker %s did not stop in %.0f s; killing it",
                            self.ids[i], STOP_TIMEOUT)
                proc.kill()
                proc.wait()
        self.procs = [None] * len(self.ids)
