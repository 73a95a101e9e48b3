"""Typed HTTP clients of the planning service: :class:`PlannerClient` (sync) and
:class:`AsyncPlannerClient`, built on httpx and the wire models of :mod:`schemas`.

Both take a ``base_url``, a bearer ``token`` (default ``$FUSIONNAV_TOKEN``) and optionally a
``transport`` (``httpx.MockTransport``, ``httpx.ASGITransport`` for the async client,
:class:`client.inprocess.InProcessTransport` for the sync one) or a ready ``httpx`` client. They
have the same methods (the async ones awaited): health, maps, plans and robots (list, get,
navigate, cancel, :meth:`PlannerClient.wait` for the end of a navigation). Results are the wire
models of :mod:`schemas`. Errors follow the tree of :mod:`client.errors`: an error answer raises
a :class:`~client.errors.ProblemError` subclass chosen by its code, no answer raises
:class:`~client.errors.ServiceUnreachable`, a malformed success body
:class:`~client.errors.InvalidResponse`. Answers are read with
:meth:`schemas.WireModel.from_json`: fields a newer service added are ignored (a missing or
invalid known field is still an ``InvalidResponse``).

Maps go up in their most compact form: a grid (:class:`service.core.GridMap`, or anything with
``data`` (int8, ``(height, width)``), ``resolution`` and ``origin``) as raw int8 bytes
(``application/octet-stream``), a :class:`schemas.OccupancyGrid` as JSON, a file as multipart.
"""

from __future__ import annotations

import base64
import functools
import inspect
import json
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, Protocol, TypeVar
from urllib.parse import quote

import anyio
import httpx
import numpy as np
import yaml
from pydantic import ValidationError

from schemas import (
    PROBLEM_MEDIA_TYPE,
    Health,
    MapInfo,
    MapList,
    OccupancyGrid,
    PlannerName,
    PlanOptions,
    PlanResponse,
    Point2D,
    Problem,
    Readiness,
    WireModel,
)
from schemas.robot import (
    ControllerOptions,
    Goal,
    NavigateResponse,
    NavigationOptions,
    NavigationStatus,
    NavState,
    RobotDetail,
    RobotList,
    RobotSummary,
)

from .errors import InvalidResponse, ServiceUnreachable, WaitTimeout, problem_error

DEFAULT_URL = "http://127.0.0.1:8080"
TOKEN_ENV = "FUSIONNAV_TOKEN"
"""The environment variable a client reads its bearer token from when given none."""
T = TypeVar("T")
W = TypeVar("W", bound=WireModel)


class GridLike(Protocol):
    """What the client needs of a grid (:class:`service.core.GridMap` fits)."""

    data: np.ndarray
    resolution: float
    origin: tuple[float, float, float]


PointLike = Point2D | tuple[float, float] | Mapping[str, float]
GoalLike = Goal | PointLike | tuple[float, float, float]
MapSource = GridLike | OccupancyGrid | str | os.PathLike[str]
Options = PlanOptions | ControllerOptions | NavigationOptions | Mapping[str, Any]
StatusCallback = Callable[[NavigationStatus], object]
"""Called with each new status :meth:`PlannerClient.wait` sees (awaited if it returns an
awaitable, in the async client)."""
FINAL_STATES = frozenset({NavState.SUCCEEDED, NavState.FAILED, NavState.CANCELLED})


def _point(p: PointLike) -> dict[str, Any]:
    if isinstance(p, Point2D):
        return p.model_dump()
    if isinstance(p, Mapping):
        return dict(p)
    x, y = p
    return {"x": x, "y": y}


def _goal(g: GoalLike) -> dict[str, Any]:
    if isinstance(g, (Goal, Point2D)):
        return g.model_dump(exclude_none=True)
    if isinstance(g, Mapping):
        return dict(g)
    x, y, *theta = g
    return {"x": x, "y": y, **({"theta": theta[0]} if theta else {})}


def _options(options: Options | None) -> dict[str, Any]:
    if options is None:
        return {}
    if isinstance(options, Mapping):
        return dict(options)
    return options.model_dump(exclude_unset=True)


def _segment(value: str) -> str:
    """One URL path segment (ids are quoted, so a bad id gets the service's own answer)."""
    return quote(value, safe="")


def _is_grid(obj: object) -> bool:
    return all(hasattr(obj, a) for a in ("data", "resolution", "origin"))


def occupancy_of(grid: GridLike, name: str | None = None) -> OccupancyGrid:
    """A grid as a compact (``data_base64``) :class:`schemas.OccupancyGrid`."""
    data = np.ascontiguousarray(grid.data, dtype=np.int8)
    ox, oy, oyaw = (float(v) for v in grid.origin)
    return OccupancyGrid(width=data.shape[1], height=data.shape[0], resolution=grid.resolution,
                         origin={"x": ox, "y": oy, "yaw": oyaw}, name=name,
                         data_base64=base64.b64encode(data.tobytes()).decode("ascii"))


def _origin_params(origin: tuple[float, float] | tuple[float, float, float] | None
                   ) -> dict[str, float]:
    return {} if origin is None else {"origin_x": float(origin[0]), "origin_y": float(origin[1])}


def _newer_problem(content: bytes) -> tuple[str, str, str | None] | None:
    """``code``, ``detail`` and ``field`` of a problem body that is not a :class:`Problem` of
    this version (a newer service's error code); ``None`` if it is no problem body at all."""
    try:
        body = json.loads(content)
    except ValueError:
        return None
    if not (isinstance(body, dict) and isinstance(body.get("code"), str)
            and isinstance(body.get("detail"), str)):
        return None
    field = body.get("field")
    return body["code"], body["detail"], field if isinstance(field, str) else None


def _raise_for_problem(response: httpx.Response) -> None:
    if response.is_success:
        return
    media = response.headers.get("content-type", "").split(";")[0].strip()
    retry = response.headers.get("retry-after", "")
    retry_after = float(retry) if retry.strip().isdigit() else None  # not an HTTP-date
    if media in (PROBLEM_MEDIA_TYPE, "application/json"):
        try:
            problem = Problem.from_json(response.content)
        except ValidationError:
            pass
        else:
            raise problem_error(problem.code.value, response.status_code, problem.detail,
                                problem.field, problem, retry_after)
        newer = _newer_problem(response.content)
        if newer is not None:  # a code this client does not know: its class goes by status
            code, detail, field = newer
            raise problem_error(code, response.status_code, detail, field,
                                retry_after=retry_after)
    text = response.text[:200] or response.reason_phrase
    raise problem_error(f"HTTP_{response.status_code}", response.status_code, text,
                        retry_after=retry_after)


@dataclass
class _Call(Generic[T]):
    """One request and how to read its answer; shared by the sync and the async client."""

    method: str
    url: str
    parse: Callable[[httpx.Response], T]
    kwargs: dict[str, Any] = field(default_factory=dict)
    ok_statuses: tuple[int, ...] = ()

    def request_kwargs(self, auth: dict[str, str]) -> dict[str, Any]:
        """httpx keywords of the request, with the ``auth`` headers."""
        if not auth:
            return self.kwargs
        return {**self.kwargs, "headers": {**auth, **self.kwargs.get("headers", {})}}

    def result(self, response: httpx.Response) -> T:
        if response.status_code not in self.ok_statuses:
            _raise_for_problem(response)
        try:
            return self.parse(response)
        except ValueError as exc:  # pydantic's ValidationError is a ValueError
            raise InvalidResponse(response.status_code, str(exc)[:500]) from exc

    def unreachable(self, exc: httpx.TransportError) -> ServiceUnreachable:
        try:
            request: httpx.Request | None = exc.request
        except RuntimeError:  # httpx raises when the error has no request
            request = None
        return ServiceUnreachable(f"{self.method} {self.url}: no answer from the service: "
                                  f"{type(exc).__name__}: {exc}", request=request)


def _model(cls: type[W]) -> Callable[[httpx.Response], W]:
    """Read an answer as ``cls``, ignoring fields a newer service added (see
    :meth:`schemas.WireModel.from_json`)."""
    return lambda r: cls.from_json(r.content)


# ------------------------------------------------------------------ request builders
def _health() -> _Call[Health]:
    return _Call("GET", "/healthz", _model(Health))


def _ready() -> _Call[Readiness]:
    return _Call("GET", "/readyz", _model(Readiness), ok_statuses=(503,))


def _metrics() -> _Call[str]:
    return _Call("GET", "/metrics", lambda r: r.text)


def _upload_grid(grid: GridLike, name: str | None) -> _Call[MapInfo]:
    data = np.ascontiguousarray(grid.data, dtype=np.int8)
    params: dict[str, Any] = {"width": data.shape[1], "height": data.shape[0],
                              "resolution": float(grid.resolution),
                              **_origin_params(grid.origin)}
    if name is not None:
        params["name"] = name
    return _Call("POST", "/v1/maps", _model(MapInfo), {
        "content": data.tobytes(), "params": params,
        "headers": {"content-type": "application/octet-stream"}})


def _upload_json(msg: OccupancyGrid) -> _Call[MapInfo]:
    return _Call("POST", "/v1/maps", _model(MapInfo), {
        "content": msg.model_dump_json(exclude_none=True),
        "headers": {"content-type": "application/json"}})


def _upload_file(path: str | os.PathLike[str], image: str | os.PathLike[str] | None,
                 resolution: float | None, origin: tuple[float, float] | None,
                 name: str | None) -> _Call[MapInfo]:
    p = Path(path)
    files = {"file": (p.name, p.read_bytes())}
    if image is None and p.suffix.lower() in (".yaml", ".yml"):
        image = _yaml_image(p)
    if image is not None:
        img = Path(image)
        files["image"] = (img.name, img.read_bytes())
    params: dict[str, Any] = _origin_params(origin)
    if resolution is not None:
        params["resolution"] = resolution
    if name is not None:
        params["name"] = name
    return _Call("POST", "/v1/maps", _model(MapInfo), {"files": files, "params": params})


def _yaml_image(path: Path) -> Path | None:
    """The image a map_server YAML names, next to it (``None`` when unreadable: the service
    then reports what is wrong with the YAML)."""
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError, UnicodeDecodeError):
        return None
    image = doc.get("image") if isinstance(doc, dict) else None
    if not isinstance(image, str):
        return None
    candidate = path.parent / image.strip()
    return candidate if candidate.is_file() else None


def _upload(source: MapSource, name: str | None, resolution: float | None,
            origin: tuple[float, float] | None) -> _Call[MapInfo]:
    if isinstance(source, OccupancyGrid):
        return _upload_json(source if name is None else source.model_copy(update={"name": name}))
    if isinstance(source, (str, os.PathLike)):
        return _upload_file(source, None, resolution, origin, name)
    if _is_grid(source):
        return _upload_grid(source, name)
    raise TypeError(f"cannot upload a {type(source).__name__}: give a grid, an OccupancyGrid "
                    "or a file path")


def _list_maps() -> _Call[list[MapInfo]]:
    return _Call("GET", "/v1/maps", lambda r: MapList.from_json(r.content).maps)


def _get_map(map_id: str) -> _Call[MapInfo]:
    return _Call("GET", f"/v1/maps/{_segment(map_id)}", _model(MapInfo))


def _delete_map(map_id: str) -> _Call[None]:
    return _Call("DELETE", f"/v1/maps/{_segment(map_id)}", lambda r: None)


def _map_png(map_id: str) -> _Call[bytes]:
    return _Call("GET", f"/v1/maps/{_segment(map_id)}.png", lambda r: r.content)


def _plan(start: PointLike, goal: PointLike, map_id: str | None,
          map: GridLike | OccupancyGrid | None, planner: str,
          options: PlanOptions | Mapping[str, Any] | None,
          option_fields: dict[str, Any]) -> _Call[PlanResponse]:
    """The service validates the request (the client sends what it is given, so every invalid
    input gets the service's 422 with the field at fault)."""
    opts = dict(options.model_dump(exclude_unset=True) if isinstance(options, PlanOptions)
                else (options or {}))
    opts.update(option_fields)
    body: dict[str, Any] = {"start": _point(start), "goal": _point(goal), "planner": planner}
    if opts:
        body["options"] = opts
    if map_id is not None:
        body["map_id"] = map_id
    if map is not None:
        inline = map if isinstance(map, OccupancyGrid) else occupancy_of(map)
        body["map"] = inline.model_dump(mode="json", exclude_none=True)
    return _Call("POST", "/v1/plan", _model(PlanResponse), {
        "content": json.dumps(body), "headers": {"content-type": "application/json"}})


def _list_robots() -> _Call[list[RobotSummary]]:
    return _Call("GET", "/v1/robots", lambda r: RobotList.from_json(r.content).robots)


def _get_robot(robot_id: str) -> _Call[RobotDetail]:
    return _Call("GET", f"/v1/robots/{_segment(robot_id)}", _model(RobotDetail))


def _navigate(robot_id: str, goal: GoalLike, map_id: str, planner: str,
              options: Options | None, controller: Options | None,
              navigation: Options | None) -> _Call[NavigateResponse]:
    """Sent as given: the service names any invalid field (422)."""
    body: dict[str, Any] = {"map_id": map_id, "goal": _goal(goal), "planner": planner}
    for key, value in (("options", options), ("controller", controller),
                       ("navigation", navigation)):
        if value is not None:
            body[key] = _options(value)
    return _Call("POST", f"/v1/robots/{_segment(robot_id)}/navigate", _model(NavigateResponse),
                 {"content": json.dumps(body), "headers": {"content-type": "application/json"}})


def _cancel(robot_id: str) -> _Call[RobotSummary]:
    return _Call("POST", f"/v1/robots/{_segment(robot_id)}/cancel", _model(RobotSummary))


class _Follower:
    """One :meth:`PlannerClient.wait`: follows the robot's latest navigation session (a new
    goal's session replaces the one followed) until its state is final."""

    def __init__(self, robot_id: str, timeout: float) -> None:
        self.robot_id = robot_id
        self.timeout = timeout
        self.deadline = time.monotonic() + timeout
        self.last: NavigationStatus | None = None

    def update(self, detail: RobotDetail) -> NavigationStatus | None:
        """The robot's status if it is new (to report), else ``None``."""
        nav = detail.navigation
        if nav is None or (self.last is not None and (nav.session_id, nav.seq) == (
                self.last.session_id, self.last.seq)):
            return None
        self.last = nav
        return nav

    @property
    def done(self) -> bool:
        return self.last is not None and self.last.state in FINAL_STATES

    def pause(self, interval: float) -> float:
        """Seconds to sleep before the next look; :class:`WaitTimeout` past the deadline."""
        left = self.deadline - time.monotonic()
        if left <= 0:
            state = "no navigation" if self.last is None else f"still {self.last.state}"
            raise WaitTimeout(f"robot {self.robot_id!r}: {state} after {self.timeout:g} s",
                              self.last)
        return min(interval, left)


def auth_headers(token: str | None) -> dict[str, str]:
    """``Authorization: Bearer`` of ``token``, else of ``$FUSIONNAV_TOKEN`` (``""``: none)."""
    token = os.environ.get(TOKEN_ENV, "") if token is None else token
    return {"Authorization": f"Bearer {token}"} if token else {}


# --------------------------------------------------------------------------- clients
H = TypeVar("H", httpx.Client, httpx.AsyncClient)
Tr = TypeVar("Tr", httpx.BaseTransport, httpx.AsyncBaseTransport)


class _Client(Generic[H, Tr]):
    """What both clients are made of: ``base_url``, an injectable ``transport``, or a whole
    ``http`` client of the caller's (then not closed with this one), ``timeout`` [s] and the
    bearer ``token`` (default ``$FUSIONNAV_TOKEN``). A subclass names its ``_HTTP`` class,
    called with ``base_url``, ``transport`` and ``timeout``."""

    _HTTP: Callable[..., H]

    def __init__(self, base_url: str = DEFAULT_URL, *, transport: Tr | None = None,
                 http: H | None = None, timeout: float = 60.0,
                 token: str | None = None) -> None:
        self._owns = http is None
        self._http: H = http if http is not None else self._HTTP(
            base_url=base_url, transport=transport, timeout=timeout)
        self._auth = auth_headers(token)


class PlannerClient(_Client[httpx.Client, httpx.BaseTransport]):
    """Synchronous client. Use as a context manager or call :meth:`close`."""

    _HTTP = httpx.Client

    def _run(self, call: _Call[T]) -> T:
        try:
            response = self._http.request(call.method, call.url,
                                          **call.request_kwargs(self._auth))
        except httpx.TransportError as exc:
            raise call.unreachable(exc) from exc
        return call.result(response)

    def close(self) -> None:
        if self._owns:
            self._http.close()

    def __enter__(self) -> PlannerClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def health(self) -> Health:
        """``GET /healthz``."""
        return self._run(_health())

    def ready(self) -> Readiness:
        """``GET /readyz`` (a not-ready service answers ``ready=False``, no exception)."""
        return self._run(_ready())

    def metrics(self) -> str:
        """``GET /metrics``: the Prometheus text."""
        return self._run(_metrics())

    def upload_map(self, source: MapSource, *, name: str | None = None,
                   resolution: float | None = None,
                   origin: tuple[float, float] | None = None) -> MapInfo:
        """Store a map (grid, :class:`OccupancyGrid` or file path); ``resolution`` [m/cell] and
        ``origin`` ``(x, y)`` [m] apply to files only. Returns its metadata (same map, same id)."""
        return self._run(_upload(source, name, resolution, origin))

    def upload_map_file(self, path: str | os.PathLike[str], *,
                        image: str | os.PathLike[str] | None = None,
                        resolution: float | None = None,
                        origin: tuple[float, float] | None = None,
                        name: str | None = None) -> MapInfo:
        """Upload a ROS YAML (its image is found next to it unless ``image`` is given), a PGM/PNG
        or a MovingAI ``.map``."""
        return self._run(_upload_file(path, image, resolution, origin, name))

    def list_maps(self) -> list[MapInfo]:
        return self._run(_list_maps())

    def get_map(self, map_id: str) -> MapInfo:
        return self._run(_get_map(map_id))

    def delete_map(self, map_id: str) -> None:
        return self._run(_delete_map(map_id))

    def map_png(self, map_id: str) -> bytes:
        """The map as a PNG image."""
        return self._run(_map_png(map_id))

    def plan(self, start: PointLike, goal: PointLike, *, map_id: str | None = None,
             map: GridLike | OccupancyGrid | None = None,
             planner: PlannerName = "jps",
             options: PlanOptions | Mapping[str, Any] | None = None,
             **option_fields: Any) -> PlanResponse:
        """Plan from ``start`` to ``goal`` [m] on the stored ``map_id`` or an inline ``map``;
        options as a :class:`PlanOptions`, a mapping or keywords (``robot_radius=0.2``)."""
        return self._run(_plan(start, goal, map_id, map, planner, options, option_fields))

    def list_robots(self) -> list[RobotSummary]:
        """Every robot the service has heard of, with its latest navigation status."""
        return self._run(_list_robots())

    def get_robot(self, robot_id: str) -> RobotDetail:
        """A robot, its latest navigation, its global plan, path and trajectory."""
        return self._run(_get_robot(robot_id))

    def navigate(self, robot_id: str, goal: GoalLike, *, map_id: str,
                 planner: PlannerName = "improved_astar", options: Options | None = None,
                 controller: Options | None = None,
                 navigation: Options | None = None) -> NavigateResponse:
        """Drive the robot from its latest odometry to ``goal`` (``(x, y)``, ``(x, y, theta)``
        [m, rad] or a :class:`schemas.robot.Goal`) on the stored map ``map_id``; ``options``
        are the global planner's, ``controller`` the DWA's, ``navigation`` the navigator's
        (models or mappings). Returns the started session (its first status and the plan)."""
        return self._run(_navigate(robot_id, goal, map_id, planner, options, controller,
                                   navigation))

    def cancel(self, robot_id: str) -> RobotSummary:
        """Stop the robot (its navigation ends ``cancelled``); stopping again is harmless."""
        return self._run(_cancel(robot_id))

    def wait(self, robot_id: str, timeout: float = 300.0, *,
             on_status: StatusCallback | None = None,
             poll_interval: float = 0.2) -> NavigationStatus:
        """Follow the robot's navigation until it ends (``succeeded``, ``failed`` or
        ``cancelled``) and return its final status; ``on_status`` gets each new status seen
        (polled every ``poll_interval`` s). A new goal's session replaces the one followed.
        Raises :class:`~client.errors.WaitTimeout` after ``timeout`` s."""
        follower = _Follower(robot_id, timeout)
        while True:
            status = follower.update(self.get_robot(robot_id))
            if status is not None and on_status is not None:
                on_status(status)
            if follower.done:
                assert follower.last is not None
                return follower.last
            time.sleep(follower.pause(poll_interval))


class AsyncPlannerClient(_Client[httpx.AsyncClient, httpx.AsyncBaseTransport]):
    """Asynchronous client with the methods of :class:`PlannerClient`, awaited."""

    _HTTP = httpx.AsyncClient

    async def _run(self, call: _Call[T]) -> T:
        try:
            response = await self._http.request(call.method, call.url,
                                                **call.request_kwargs(self._auth))
        except httpx.TransportError as exc:
            raise call.unreachable(exc) from exc
        return call.result(response)

    async def _run_built(self, build: Callable[[], _Call[T]]) -> T:
        """Build the request in a worker thread (file reads, encoding), then send it: the
        event loop never waits for a disk or a large encode."""
        return await self._run(await anyio.to_thread.run_sync(build))

    async def aclose(self) -> None:
        if self._owns:
            await self._http.aclose()

    async def __aenter__(self) -> AsyncPlannerClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()

    async def health(self) -> Health:
        return await self._run(_health())

    async def ready(self) -> Readiness:
        return await self._run(_ready())

    async def metrics(self) -> str:
        return await self._run(_metrics())

    async def upload_map(self, source: MapSource, *, name: str | None = None,
                         resolution: float | None = None,
                         origin: tuple[float, float] | None = None) -> MapInfo:
        """Like :meth:`PlannerClient.upload_map`; files are read and grids encoded off the
        event loop."""
        return await self._run_built(functools.partial(_upload, source, name, resolution,
                                                       origin))

    async def upload_map_file(self, path: str | os.PathLike[str], *,
                              image: str | os.PathLike[str] | None = None,
                              resolution: float | None = None,
                              origin: tuple[float, float] | None = None,
                              name: str | None = None) -> MapInfo:
        return await self._run_built(functools.partial(_upload_file, path, image, resolution,
                                                       origin, name))

    async def list_maps(self) -> list[MapInfo]:
        return await self._run(_list_maps())

    async def get_map(self, map_id: str) -> MapInfo:
        return await self._run(_get_map(map_id))

    async def delete_map(self, map_id: str) -> None:
        return await self._run(_delete_map(map_id))

    async def map_png(self, map_id: str) -> bytes:
        return await self._run(_map_png(map_id))

    async def plan(self, start: PointLike, goal: PointLike, *, map_id: str | None = None,
                   map: GridLike | OccupancyGrid | None = None,
                   planner: PlannerName = "jps",
                   options: PlanOptions | Mapping[str, Any] | None = None,
                   **option_fields: Any) -> PlanResponse:
        build = functools.partial(_plan, start, goal, map_id, map, planner, options,
                                  option_fields)
        if map is None:
            return await self._run(build())
        return await self._run_built(build)  # an inline map is encoded off the event loop

    async def list_robots(self) -> list[RobotSummary]:
        return await self._run(_list_robots())

    async def get_robot(self, robot_id: str) -> RobotDetail:
        return await self._run(_get_robot(robot_id))

    async def navigate(self, robot_id: str, goal: GoalLike, *, map_id: str,
                       planner: PlannerName = "improved_astar", options: Options | None = None,
                       controller: Options | None = None,
                       navigation: Options | None = None) -> NavigateResponse:
        return await self._run(_navigate(robot_id, goal, map_id, planner, options, controller,
                                         navigation))

    async def cancel(self, robot_id: str) -> RobotSummary:
        return await self._run(_cancel(robot_id))

    async def wait(self, robot_id: str, timeout: float = 300.0, *,
                   on_status: StatusCallback | None = None,
                   poll_interval: float = 0.2) -> NavigationStatus:
        """Like :meth:`PlannerClient.wait`; ``on_status`` may be a coroutine function."""
        follower = _Follower(robot_id, timeout)
        while True:
            status = follower.update(await self.get_robot(robot_id))
            if status is not None and on_status is not None:
                reported = on_status(status)
                if inspect.isawaitable(reported):
                    await reported
            if follower.done:
                assert follower.last is not None
                return follower.last
            await anyio.sleep(follower.pause(poll_interval))
