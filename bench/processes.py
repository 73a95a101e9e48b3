"""The helper processes of the benchmarks: started as ``python ARGS``, saying ``ready`` on
their first line when they are up, printing their result as JSON on their last line when
stopped (SIGTERM); and their CPU time."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx


def start(args: list[str], log: Path | None = None) -> subprocess.Popen[str]:
    """``python ARGS``; its output (stdout and stderr) to the file ``log`` (a service's logs
    must never fill a pipe nobody reads: the service would block), else its stdout to a pipe
    (``ready``, then the result) and its stderr (warnings) to ours."""
    if log is None:
        out, err = subprocess.PIPE, None
    else:
        out, err = log.open("w"), subprocess.STDOUT
    return subprocess.Popen([sys.executable, *args], stdout=out, stderr=err, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})


def start_ready(args: list[str], what: str) -> subprocess.Popen[str]:
    """:func:`start` (output to a pipe) and wait for its ``ready`` line; ``RuntimeError``
    naming ``what`` when another line or none comes."""
    proc = start(args)
    assert proc.stdout is not None
    if proc.stdout.readline().strip() != "ready":
        stop(proc)
        raise RuntimeError(f"{what} did not start")
    return proc


def await_up(proc: subprocess.Popen[Any], up: Callable[[], bool], failure: str,
             timeout: float = 120.0, poll: float = 0.1) -> None:
    """Ask ``up()`` every ``poll`` s until it says yes (an HTTP error counts as not yet);
    ``RuntimeError(failure)`` when ``proc`` exits or ``timeout`` s pass first."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            if up():
                return
        except httpx.HTTPError:
            pass
        if proc.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(failure)
        time.sleep(poll)


def stop(proc: subprocess.Popen[str], timeout: float = 60.0) -> str:
    """SIGTERM (a kill after ``timeout`` s); its output after ``ready``."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out or ""


def last_json(out: str) -> Any:
    """The result a helper printed: the last line of its output ``out``, as JSON."""
    return json.loads(out.strip().splitlines()[-1])


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` [s] (Linux ``/proc``, clock-tick resolution)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
