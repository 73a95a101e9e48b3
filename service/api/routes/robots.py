"""``/v1/robots``: robots heard of over Zenoh and their navigation sessions.

Mount with ``create_app(settings, extra_routers=[router], lifespan_hooks=[lifespan])``
(:func:`create_robot_app` does). The lifespan opens the :class:`~service.control.ControlPlane`
(the Zenoh session) and keeps its state in ``app.state.zenoh_readiness`` for ``/readyz``. When
Zenoh cannot open (e.g. its listen port is taken) it logs one line naming the endpoints and the
cause; with ``FUSIONNAV_ZENOH_REQUIRED`` the start-up then fails, otherwise the HTTP service runs,
``/readyz`` answers 503 with the reason and these endpoints answer ``503 NOT_READY``.
"""

from __future__ import annotations

import contextlib
import functools
import logging
from collections.abc import AsyncIterator, Callable
from typing import Annotated

import zenoh
from anyio import to_thread
from fastapi import APIRouter, Depends, FastAPI, Request, Response

from link.config import (
    DEFAULT_ENDPOINT,
    ZenohOpenError,
    ZenohSettings,
    endpoints_or_default,
    session_endpoints,
    split_endpoints,
    zenoh_cause,
)
from link.keys import KeySpace
from schemas import ErrorCode, ZenohReadiness
from schemas.robot import NavigateRequest, NavigateResponse, RobotDetail, RobotList, RobotSummary
from service import convert
from service.control import ControlError, ControlOptions, ControlPlane
from service.control.coordination import CoordinationOptions, Coordinator
from service.control.registry import RegistryLimits, RobotRegistry
from service.core import InvalidOptions
from service.settings import Settings
from service.store.sql import SqlMapStore

from ..auth import require
from ..deps import RobotIdPath, Runtime, control_part
from ..errors import ServiceError, problem_responses
from ..metrics import Metrics
from ..responses import model_response
from ..ros2 import register_ros2_metrics, ros2_bridge
from ..runtime import PlanningRuntime
from . import robot_config
from .robot_config import Configs, RobotConfigs

log = logging.getLogger(__name__)

router = APIRouter(prefix="/v1/robots", tags=["robots"])


def zenoh_settings(settings: Settings) -> ZenohSettings:
    """The service settings' ``zenoh_*`` fields as :class:`ZenohSettings`."""
    listen = endpoints_or_default(settings.zenoh_listen, DEFAULT_ENDPOINT,
                                  settings.zenoh_config_file)
    return ZenohSettings(mode=settings.zenoh_mode, listen=listen,
                         connect=split_endpoints(settings.zenoh_connect),
                         multicast=settings.zenoh_multicast,
                         config_file=settings.zenoh_config_file)


def control_plane(settings: Settings) -> ControlPlane:
    return ControlPlane(zenoh_settings(settings), keys=KeySpace(settings.zenoh_prefix),
                        options=ControlOptions(control_rate=settings.control_rate,
                                               odom_timeout=settings.odom_timeout,
                                               ros2_namespace=settings.ros2_namespace,
                                               fleet_awareness=settings.fleet_awareness),
                        service_id=settings.replica_id,
                        limits=RegistryLimits(max_robots=settings.max_robots,
                                              max_payload_bytes=settings.max_payload_bytes))


def coordinator(plane: ControlPlane, runtime: PlanningRuntime) -> Coordinator:
    """The plane's coordinator on the runtime's store: navigations and leases in the store,
    maps through the runtime's cache (validated against the store on use)."""
    store = runtime.store
    if not isinstance(store, SqlMapStore):  # every store make_store makes is one
        raise TypeError(f"the robot endpoints need an SQL store (navigations and leases), "
                        f"got {type(store).__name__}")
    settings = runtime.settings
    tick = min(0.1, 1.0 / settings.control_rate)
    return Coordinator(plane, store, runtime.load_grid,
                       default_budget_ms=settings.default_time_budget_ms,
                       options=CoordinationOptions(lease_ttl=settings.lease_ttl, tick=tick))


def zenoh_readiness(settings: Settings, *, open: bool, error: str | None = None
                    ) -> ZenohReadiness:
    """The control plane's part of ``/readyz``."""
    zs = zenoh_settings(settings)
    listen, connect = session_endpoints(zs)
    return ZenohReadiness(open=open, required=settings.zenoh_required, mode=zs.mode,
                          listen=listen, connect=connect, error=error)


def _endpoints(readiness: ZenohReadiness) -> str:
    return (f"zenoh {readiness.mode}, listening on {', '.join(readiness.listen) or '-'}, "
            f"connecting to {', '.join(readiness.connect) or '-'}")


def register_link_metrics(metrics: Metrics, registry: RobotRegistry) -> None:
    """The registry's refusals as Prometheus counters (see service/control/registry.py)."""
    snapshot = registry.faults.snapshot
    metrics.family("fusionnav_zenoh_bad_payloads_total", "counter",
                   "Robot-link payloads that did not decode, by robot ('*': no record) and key.",
                   lambda: {(("robot", r), ("key", k)): n for (r, k), n in snapshot()[0].items()})
    metrics.family("fusionnav_zenoh_oversized_payloads_total", "counter",
                   "Robot-link payloads over FUSIONNAV_MAX_PAYLOAD_BYTES, dropped unread.",
                   lambda: {(("key", k),): n for k, n in snapshot()[1].items()})
    metrics.family("fusionnav_zenoh_link_faults_total", "counter",
                   "Robot-link payloads the service could not use (or, clock_skew, only with a "
                   "caveat), by robot ('*': no record), key and reason (docs/robots.md).",
                   lambda: {(("robot", r), ("key", k), ("reason", f.value)): n
                            for (r, k, f), n in registry.faults.reasons().items()})
    metrics.family("fusionnav_zenoh_ignored_robots_total", "counter",
                   "Samples of robots given no record, by reason (limit: FUSIONNAV_MAX_ROBOTS "
                   "reached, invalid_id, unknown: obstacles or a route first).",
                   lambda: {(("reason", k),): n for k, n in snapshot()[2].items()})
    metrics.family("fusionnav_zenoh_removed_robots_total", "counter",
                   "Robot records removed, by reason (expired: no token and not heard of for "
                   "30 s; evicted: the registry was full when a robot declared its token).",
                   lambda: {(("reason", k),): n for k, n in snapshot()[3].items()})


@contextlib.asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Open the control plane and its coordinator for the app's life (``app.state.control``,
    ``app.state.coordinator``); at shutdown hand the driven robots over to the other replicas
    (a zero command first), then close. Raises :class:`ZenohOpenError` when the plane cannot
    open and ``settings.zenoh_required``."""
    settings = app.state.runtime.settings
    app.state.control, app.state.control_error = None, None
    app.state.zenoh_readiness = zenoh_readiness(settings, open=False, error="not started")
    try:
        plane = control_plane(settings)
        await to_thread.run_sync(plane.open)
    except (ValueError, zenoh.ZError) as exc:
        reason = zenoh_cause(exc)
        if "in use" in reason.lower():
            reason += (" (another service on this endpoint? choose another with --zenoh-listen "
                       "or FUSIONNAV_ZENOH_LISTEN, and point robots at it)")
        app.state.control_error = reason
        app.state.zenoh_readiness = zenoh_readiness(settings, open=False, error=reason)
        if settings.zenoh_required:
            log.error("%s; stopping (FUSIONNAV_ZENOH_REQUIRED is on)", reason)
            raise ZenohOpenError(reason) from None
        log.error("robot control is off: %s (FUSIONNAV_ZENOH_REQUIRED is off: the HTTP service "
                  "runs and /readyz answers 503)", reason)
        yield
        return
    coord = coordinator(plane, app.state.runtime)
    try:
        await to_thread.run_sync(coord.open)
    except BaseException:
        await to_thread.run_sync(plane.close)
        raise
    try:
        ros2 = await to_thread.run_sync(ros2_bridge, settings, plane)
    except BaseException:
        await to_thread.run_sync(coord.close)
        await to_thread.run_sync(plane.close)
        raise
    app.state.control, app.state.coordinator = plane, coord
    app.state.zenoh_readiness = zenoh_readiness(settings, open=True)
    log.info("robot control on %s (key prefix %s)", _endpoints(app.state.zenoh_readiness),
             plane.keys.prefix)
    register_metrics(app)
    metrics = app.state.runtime.metrics
    metrics.gauge("fusionnav_zenoh_robots", "Robot records held.", lambda: len(plane.registry))
    register_link_metrics(metrics, plane.registry)
    if ros2 is not None:
        register_ros2_metrics(metrics, ros2)
    try:
        yield
    finally:
        app.state.control = None
        app.state.zenoh_readiness = zenoh_readiness(settings, open=False, error="shut down")
        if ros2 is not None:
            await to_thread.run_sync(ros2.close)
        await to_thread.run_sync(coord.close)  # hands the robots over to the other replicas
        await to_thread.run_sync(plane.close)


INTERVENTION_METRICS = (
    ("fusionnav_guard_interventions_total", "guard",
     "Commands replaced by the collision guard, per robot."),
    ("fusionnav_rotation_shim_total", "rotations", "Takeovers of the rotation shim, per robot."),
    ("fusionnav_recoveries_total", "recoveries", "Recoveries started, per robot."),
    ("fusionnav_sensor_stale_seconds_total", "sensor_stale_seconds",
     "Time held because the obstacle stream was stale [s], per robot."),
)


def register_metrics(app: FastAPI) -> None:
    """The per-robot intervention counters of the control plane on ``/metrics``."""
    def reader(attribute: str) -> Callable[[], dict]:
        def read() -> dict:
            plane = getattr(app.state, "control", None)
            counts = plane.interventions() if plane is not None else {}
            return {(("robot", rid),): getattr(c, attribute) for rid, c in counts.items()}
        return read

    for name, attribute, help_text in INTERVENTION_METRICS:
        app.state.runtime.metrics.family(name, "counter", help_text, reader(attribute))


def create_robot_app(settings: Settings | None = None) -> FastAPI:
    """The planning service with the robot endpoints and the Zenoh control plane."""
    from ..app import create_app
    from . import viewer

    app = create_app(settings, extra_routers=[router, robot_config.router,
                                              viewer.recordings_router, viewer.live_router],
                     lifespan_hooks=[lifespan, viewer.live_lifespan])
    app.state.robot_configs = RobotConfigs(app.state.runtime.settings.max_robots)
    return app


def get_control(request: Request) -> ControlPlane:
    return control_part(request, "control", "robot control")


Control = Annotated[ControlPlane, Depends(get_control)]


def get_coordinator(request: Request, plane: Control) -> Coordinator:
    return request.app.state.coordinator


Coordination = Annotated[Coordinator, Depends(get_coordinator)]


def _problem(exc: ControlError) -> ServiceError:
    """A control-plane error as the problem the client gets."""
    try:
        code = ErrorCode(exc.code)
    except ValueError:
        code = ErrorCode.VALIDATION_ERROR
    return ServiceError(code, exc.message, field=exc.field)


_ERRORS = problem_responses(ErrorCode.ROBOT_NOT_FOUND, ErrorCode.NOT_READY)
_NAVIGATE_ERRORS = problem_responses(
    ErrorCode.ROBOT_NOT_FOUND, ErrorCode.NO_ODOMETRY, ErrorCode.MAP_NOT_FOUND,
    ErrorCode.START_OUTSIDE_MAP, ErrorCode.GOAL_OUTSIDE_MAP, ErrorCode.START_OCCUPIED,
    ErrorCode.GOAL_OCCUPIED, ErrorCode.NO_VALID_PATH, ErrorCode.TIMEOUT,
    ErrorCode.VALIDATION_ERROR, ErrorCode.SENSOR_LOST, ErrorCode.NOT_READY)


@router.get("", response_model=RobotList, responses=_ERRORS, summary="List the robots",
            dependencies=[require("robots:read")])
async def list_robots(plane: Control) -> Response:
    """Every robot heard of (odometry or liveliness), with its latest navigation status and its
    link ``warnings``; the list's own ``warnings`` are recent samples of ids that got no record
    (an id breaking the rule, obstacles before odometry)."""
    return model_response(RobotList(robots=plane.summaries(),
                                    warnings=plane.registry.faults.recent_warnings()))


@router.get("/{robot_id}", response_model=RobotDetail, responses=_ERRORS,
            summary="A robot, its navigation, plan and trajectory",
            dependencies=[require("robots:read")])
async def get_robot(robot_id: RobotIdPath, plane: Control) -> Response:
    try:
        return model_response(plane.detail(robot_id))
    except ControlError as exc:
        raise _problem(exc) from exc


@router.post("/{robot_id}/navigate", status_code=202, response_model=NavigateResponse,
             responses=_NAVIGATE_ERRORS, summary="Drive the robot to a goal",
             dependencies=[require("robots:drive")])
async def navigate(robot_id: RobotIdPath, req: NavigateRequest, runtime: Runtime,
                   plane: Control, coord: Coordination, configs: Configs) -> Response:
    """Plans from the robot's latest odometry on the stored map, then streams one command per
    control period until the goal is reached, the navigation fails, it is cancelled or a new
    goal replaces it. Planning errors answer like ``POST /v1/plan``; ``409 NO_ODOMETRY`` when
    the robot's odometry is missing or stale. Any replica takes the request: it plans here to
    check the goal, then the robot's owner (or the least-loaded live replica) drives it.
    Options the request leaves out come from the robot's stored config
    (``PUT /v1/robots/{id}/config``), else the service defaults (``GET /v1/defaults``)."""
    settings = runtime.settings
    req = configs.apply(robot_id, req)
    grid = await runtime.grid(req.map_id)
    try:
        planner, dwa, nav = convert.navigate_options(
            req, plane.options.timing.period, settings.default_time_budget_ms,
            sensor_timeout=settings.sensor_timeout,
            sensor_lost_timeout=settings.sensor_lost_timeout)
    except InvalidOptions as exc:
        raise ServiceError(ErrorCode.VALIDATION_ERROR, exc.message, field=exc.field) from exc
    if planner.inflation_radius > settings.max_inflation_radius:
        raise ServiceError(ErrorCode.VALIDATION_ERROR,
                           f"the inflation radius is {planner.inflation_radius:g} m, more than "
                           f"the limit of {settings.max_inflation_radius:g} m",
                           field="options.robot_radius")
    assert planner.time_budget is not None  # convert.planner_options always sets one
    budget_ms = planner.time_budget * 1e3
    if budget_ms > settings.max_time_budget_ms:
        raise ServiceError(ErrorCode.VALIDATION_ERROR,
                           f"time_budget_ms is {budget_ms:g}, more than the limit of "
                           f"{settings.max_time_budget_ms:g}", field="options.time_budget_ms")
    call = functools.partial(plane.prepare, robot_id, grid, (req.goal.x, req.goal.y),
                             goal_yaw=req.goal.theta, planner_options=planner, dwa_options=dwa,
                             nav_options=nav)
    try:
        prepared = await to_thread.run_sync(call)
    except ControlError as exc:
        raise _problem(exc) from exc
    session = await to_thread.run_sync(coord.submit, prepared, req)
    assert session.navigator.plan is not None
    body = NavigateResponse(robot_id=robot_id, session_id=session.session_id,
                            status=session.status,
                            plan=convert.plan_response(
                                session.navigator.plan, req.map_id,
                                (planner.robot_radius, planner.safety_margin)),
                            path=session.path())
    return model_response(body, status_code=202)


@router.post("/{robot_id}/cancel", response_model=RobotSummary, responses=_ERRORS,
             summary="Stop the robot", dependencies=[require("robots:drive")])
async def cancel(robot_id: RobotIdPath, plane: Control, coord: Coordination) -> Response:
    """Ends the robot's navigation (``cancelled``) on whichever replica drives it (within one
    control period) and sends a zero command, also when no navigation runs; it can be
    repeated. A robot never heard of is ``404 ROBOT_NOT_FOUND``."""
    try:
        plane.summary(robot_id)  # ROBOT_NOT_FOUND first
        await to_thread.run_sync(coord.cancel, robot_id)
        return model_response(plane.summary(robot_id))
    except ControlError as exc:
        raise _problem(exc) from exc
