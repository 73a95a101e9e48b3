"""One control worker process (:mod:`service.workers`): ``python -m service.worker INDEX``
with its settings as JSON on the first line of stdin, started by the front."""

from __future__ import annotations

import logging
import logging.config
import signal
import sys
import threading
from collections.abc import Sequence
from typing import IO

from service.api.app import make_store
from service.api.control import control_plane, coordinator
from service.api.logs import log_config
from service.api.metrics import Metrics
from service.api.runtime import PlanningRuntime
from service.settings import Settings
from service.warmup import warm_up

log = logging.getLogger(__name__)


def _stop_on_eof(stream: IO[bytes], stop: threading.Event) -> None:
    stream.read()  # returns when the front closes the pipe or dies
    stop.set()


def run(settings: Settings, stop: threading.Event) -> None:
    """One worker: a replica without HTTP on ``settings`` until ``stop`` is set; then it hands
    its robots over (zero commands, navigations left to the other workers) and returns."""
    warm_up()  # the kernels compiled (or loaded) before the first robot
    runtime = PlanningRuntime(settings, make_store(settings), Metrics())
    runtime.store.open()
    plane = control_plane(settings)
    plane.open()
    coord = coordinator(plane, runtime)
    try:
        coord.open()
        log.info("control worker %s driving", plane.service_id)
        stop.wait()
    finally:
        coord.close()
        plane.close()
        runtime.store.close()


def main(argv: Sequence[str]) -> int:
    """``python -m service.worker INDEX``: the settings as JSON on the first line of stdin."""
    settings = Settings.model_validate_json(sys.stdin.buffer.readline())
    logging.config.dictConfig(log_config(settings.log_level))
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    threading.Thread(target=_stop_on_eof, args=(sys.stdin.buffer, stop), daemon=True).start()
    log.info("control worker %s (index %s) starting", settings.replica_id, argv[0])
    run(settings, stop)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
