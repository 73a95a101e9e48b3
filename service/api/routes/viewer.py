"""The browser viewer and what feeds it.

* ``GET /viewer``: the viewer page (static files of :mod:`service.viewer`, plain ES modules, no
  CDN); ``GET /`` redirects to it.
* ``GET /v1/live``: the live feed as Server-Sent Events, one ``frame`` event (a
  :class:`~schemas.live.LiveFrame`) per feed period (``FUSIONNAV_FEED_RATE``, 10 Hz); a client
  that reads too slowly loses the oldest frames (a gap in ``seq``), never slowing the control
  loop. The page reads it with ``fetch`` so that it can send ``Authorization``.
* ``GET /v1/robots/{id}/recordings`` and ``.../recordings/{name}``: the MCAP recordings of the
  robot's navigation sessions (``FUSIONNAV_RECORD_DIR``).

The page and its files are open (they hold no data); the feed and the recordings need the
scope ``robots:read`` when auth is on. The page keeps its token in the tab's session storage
(``/viewer#token=...`` stores one and drops it from the address bar) and sends it as
``Authorization: Bearer`` on every call, the stream included.

:func:`live_lifespan` starts the live feed over the control plane, the Foxglove server
(``FUSIONNAV_FOXGLOVE_PORT``) and the recorder (``FUSIONNAV_RECORD_DIR``) for the app's life. As
with Zenoh, a Foxglove port that is taken or a recording directory that cannot be made is logged
as an error and the service runs without them.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from collections.abc import AsyncIterator, Callable, Iterator
from importlib.resources import files
from types import FrameType
from typing import TYPE_CHECKING, Annotated

from anyio import to_thread
from fastapi import APIRouter, FastAPI, Path, Request
from fastapi.responses import FileResponse, RedirectResponse, Response, StreamingResponse
from fastapi.staticfiles import StaticFiles

from schemas import ErrorCode
from schemas.live import LiveFrame, RecordingList

if TYPE_CHECKING:
    from service.control.feed import LiveFeed, Subscription
    from service.foxglove import Recorder

from ..auth import is_loopback, require
from ..deps import control_part
from ..errors import ServiceError, problem_responses
from ..responses import model_response

log = logging.getLogger(__name__)

STATIC = files("service.viewer") / "static"
HEARTBEAT = 15.0  # [s] an SSE comment when no frame came (keeps proxies from closing)
QUEUE_FRAMES = 4  # frames queued per viewer before the oldest are dropped

SSE_FRAME = {"type": "object", "description": "one server-sent event (OpenAPI 3.2 style)",
             "properties": {
                 "event": {"type": "string", "enum": ["frame"]},
                 "data": {"type": "string", "contentMediaType": "application/json",
                          "contentSchema": {"$ref": "#/components/schemas/LiveFrame"}}}}
live_router = APIRouter(tags=["viewer"])
recordings_router = APIRouter(prefix="/v1/robots", tags=["robots"])

RobotIdPath = Annotated[str, Path(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_-]+$",
                                  description="robot id (letters, digits, '_', '-')")]


def install_page(app: FastAPI) -> None:
    """``/viewer``, its static files under ``/viewer/static`` and ``/`` -> ``/viewer``."""
    app.mount("/viewer/static", StaticFiles(directory=str(STATIC)), name="viewer-static")

    @app.get("/viewer", include_in_schema=False)
    async def viewer_page() -> FileResponse:
        return FileResponse(str(STATIC / "index.html"), media_type="text/html",
                            headers={"Cache-Control": "no-cache"})

    @app.get("/", include_in_schema=False)
    async def root() -> RedirectResponse:
        return RedirectResponse("viewer", status_code=307)


@contextlib.asynccontextmanager
async def live_lifespan(app: FastAPI) -> AsyncIterator[None]:
    """The live feed over ``app.state.control`` (none when robot control is off) and its
    Foxglove and recorder sinks; after the robots' lifespan, stopped before it."""
    from service.control.feed import LiveFeed
    from service.foxglove import FoxgloveLive, Recorder

    settings = app.state.runtime.settings
    plane = getattr(app.state, "control", None)
    app.state.feed = app.state.foxglove = app.state.recorder = None
    if plane is None:
        yield
        return
    feed = LiveFeed(plane, settings.feed_rate)
    fox = recorder = None
    try:
        if settings.foxglove_port is not None:
            if app.state.auth.enabled and not is_loopback(settings.foxglove_host):
                log.warning("the Foxglove server on %s has no authentication, while the HTTP "
                            "API requires tokens: anyone who reaches the port sees every "
                            "robot", settings.foxglove_host)
            try:
                fox = await to_thread.run_sync(lambda: FoxgloveLive(settings.foxglove_host,
                                                                    settings.foxglove_port))
                feed.add_sink(fox)
            except Exception as exc:  # e.g. the port is taken: the service runs without
                log.error("the Foxglove server is off: it could not start on %s:%s: %s",
                          settings.foxglove_host, settings.foxglove_port, exc)
        if settings.record_dir is not None:
            try:
                recorder = Recorder(settings.record_dir)
                feed.add_sink(recorder)
            except OSError as exc:
                log.error("recording is off: %s", exc)
        metrics = app.state.runtime.metrics
        metrics.gauge("fusionnav_live_viewers", "Viewers connected to /v1/live.",
                      lambda: feed.subscribers)
        metrics.gauge("fusionnav_live_frames_dropped", "Live frames dropped for the viewers "
                      "connected now (too slow to take them).", lambda: feed.dropped)
        app.state.feed, app.state.foxglove, app.state.recorder = feed.start(), fox, recorder
        with _before_exit_signals(feed.close_streams):
            yield
    finally:
        app.state.feed = None
        await to_thread.run_sync(feed.stop)
        if recorder is not None:
            recorder.close()
        if fox is not None:
            await to_thread.run_sync(fox.stop)


@contextlib.contextmanager
def _before_exit_signals(action: Callable[[], None]) -> Iterator[None]:
    """Run ``action`` first when SIGINT or SIGTERM arrives, then the handler that was there
    (uvicorn's, which starts the graceful shutdown). The live streams never end by themselves:
    closed by ``action``, they end before uvicorn waits for the open requests, so a viewer
    neither holds up a shutdown nor is cut off by its grace timeout. Main thread only (where
    signals are handled); elsewhere it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}

    def handler(sig: int, frame: FrameType | None) -> None:
        action()
        old = previous[signal.Signals(sig)]
        if callable(old):
            old(sig, frame)
        elif old == signal.SIG_DFL:
            signal.signal(sig, old)
            signal.raise_signal(sig)

    for sig in previous:
        signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, old in previous.items():
            if signal.getsignal(sig) is handler:  # unless someone replaced it since
                signal.signal(sig, old)


def _feed(request: Request) -> LiveFeed:
    return control_part(request, "feed", "the live feed")


async def _events(feed: LiveFeed, sub: Subscription) -> AsyncIterator[bytes]:
    try:
        yield b"retry: 1000\n\n"
        while not sub.closed:
            data = await sub.get(HEARTBEAT)
            if data is not None:
                yield b"event: frame\ndata: " + data + b"\n\n"
            elif not sub.closed:
                yield b": heartbeat\n\n"
    finally:
        feed.unsubscribe(sub)


@live_router.get(
    "/v1/live", summary="Every robot, live (Server-Sent Events)", response_class=Response,
    dependencies=[require("robots:read")],
    responses={200: {"model": LiveFrame,  # puts LiveFrame in the document's components
                     "content": {"text/event-stream": {"schema": SSE_FRAME}},
                     "description": "`event: frame` with a LiveFrame JSON body (schemas.live) "
                                    "per feed period"},
               **problem_responses(ErrorCode.NOT_READY)})
async def live(request: Request) -> StreamingResponse:
    """Poses, footprints, paths, key points, sensed obstacles, states and commands of every
    robot the service knows, at the feed rate. Frames a slow client cannot take are dropped
    (oldest first)."""
    feed = _feed(request)
    sub = feed.subscribe(QUEUE_FRAMES)
    return StreamingResponse(_events(feed, sub), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})


def _recorder(request: Request) -> Recorder | None:
    return getattr(request.app.state, "recorder", None)


@recordings_router.get("/{robot_id}/recordings", response_model=RecordingList,
                       summary="The MCAP recordings of the robot's sessions",
                       dependencies=[require("robots:read")])
async def list_recordings(robot_id: RobotIdPath, request: Request) -> Response:
    """One file per navigation session (``FUSIONNAV_RECORD_DIR``; ``enabled: false`` and no
    recordings when it is unset). The robot need not be connected."""
    recorder = _recorder(request)
    if recorder is None:
        return model_response(RecordingList(enabled=False, recordings=[]))
    found = await to_thread.run_sync(recorder.recordings, robot_id)
    return model_response(RecordingList(enabled=True, recordings=found))


@recordings_router.get(
    "/{robot_id}/recordings/{name}", response_class=FileResponse,
    summary="Download a recording (MCAP)", dependencies=[require("robots:read")],
    responses={200: {"content": {"application/octet-stream": {"schema": {
        "type": "string", "format": "binary"}}}, "description": "the MCAP file"},
        **problem_responses(ErrorCode.RECORDING_NOT_FOUND, ErrorCode.VALIDATION_ERROR)})
async def get_recording(robot_id: RobotIdPath, request: Request,
                        name: Annotated[str, Path(max_length=128)]) -> FileResponse:
    """The MCAP file (one still being recorded has no index yet: Foxglove still opens it)."""
    recorder = _recorder(request)
    if recorder is None:
        raise ServiceError(ErrorCode.RECORDING_NOT_FOUND,
                           "this service records nothing (FUSIONNAV_RECORD_DIR is unset)",
                           field="name")
    try:
        path = recorder.path(robot_id, name)
    except ValueError as exc:
        raise ServiceError(ErrorCode.VALIDATION_ERROR, str(exc), field="name") from exc
    if path is None:
        raise ServiceError(ErrorCode.RECORDING_NOT_FOUND,
                           f"robot {robot_id} has no recording {name!r}", field="name")
    return FileResponse(str(path), media_type="application/octet-stream", filename=name)
