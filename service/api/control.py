"""The robot app: the planning service with the robot endpoints and the Zenoh control plane.

:func:`create_robot_app` mounts :mod:`.routes.robots` (and the robot config, recordings and live
routes) with :func:`lifespan`, which opens the :class:`~service.control.ControlPlane` (the Zenoh
session) and its coordinator and keeps their state in ``app.state.zenoh_readiness`` for
``/readyz``. When Zenoh cannot open (e.g. its listen port is taken) it logs one line naming the
endpoints and the cause; with ``FUSIONNAV_ZENOH_REQUIRED`` the start-up then fails, otherwise the
HTTP service runs, ``/readyz`` answers 503 with the reason and the robot endpoints answer
``503 NOT_READY``.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import AsyncIterator, Callable

import zenoh
from anyio import to_thread
from fastapi import FastAPI

from link.config import (
    ZenohOpenError,
    ZenohSettings,
    session_endpoints,
    zenoh_cause,
)
from link.keys import KeySpace
from schemas import ZenohReadiness
from service.control import ControlOptions, ControlPlane
from service.control.coordination import CoordinationOptions, Coordinator
from service.control.placement import MapAffinity
from service.control.registry import RegistryLimits, RobotRegistry
from service.settings import Settings
from service.store.sql import SqlMapStore
from service.workers import ChildRouter, ControlWorkers, front_zenoh, routed, worker_ids

from .metrics import Metrics
from .ros2 import register_ros2_metrics, ros2_bridge
from .routes import robot_config
from .routes.robot_config import RobotConfigs
from .runtime import PlanningRuntime

log = logging.getLogger(__name__)


def zenoh_settings(settings: Settings) -> ZenohSettings:
    """The service settings' ``zenoh_*`` fields as :class:`ZenohSettings`."""
    return front_zenoh(settings)


def control_plane(settings: Settings) -> ControlPlane:
    return ControlPlane(zenoh_settings(settings), keys=KeySpace(settings.zenoh_prefix),
                        options=ControlOptions(control_rate=settings.control_rate,
                                               odom_timeout=settings.odom_timeout,
                                               robot_lost_timeout=settings.robot_lost_timeout,
                                               ros2_namespace=settings.ros2_namespace,
                                               fleet_awareness=settings.fleet_awareness),
                        service_id=settings.replica_id,
                        limits=RegistryLimits(max_robots=settings.max_robots,
                                              max_payload_bytes=settings.max_payload_bytes))


def coordinator(plane: ControlPlane, runtime: PlanningRuntime) -> Coordinator:
    """The plane's coordinator on the runtime's store: navigations and leases in the store,
    maps through the runtime's cache (validated against the store on use); with
    ``control_workers``, the front of the workers (:mod:`service.workers`)."""
    store = runtime.store
    if not isinstance(store, SqlMapStore):  # every store make_store makes is one
        raise TypeError(f"the robot endpoints need an SQL store (navigations and leases), "
                        f"got {type(store).__name__}")
    settings = runtime.settings
    tick = min(0.1, 1.0 / settings.control_rate)
    workers = settings.control_workers
    return Coordinator(plane, store, runtime.load_grid,
                       default_budget_ms=settings.default_time_budget_ms,
                       options=CoordinationOptions(lease_ttl=settings.lease_ttl, tick=tick),
                       placement=MapAffinity(worker_ids(plane.service_id, workers))
                       if workers else None, drives=not workers)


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
    router = ChildRouter(settings) if routed(settings) else None
    try:
        if router is not None:  # the workers' and the robots' router (service/workers.py)
            await to_thread.run_sync(router.start)
        plane = control_plane(settings)
        await to_thread.run_sync(plane.open)
    except (ValueError, zenoh.ZError) as exc:
        if router is not None:
            await to_thread.run_sync(router.close)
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
    workers = ControlWorkers(settings, plane.service_id) if settings.control_workers else None
    try:
        await to_thread.run_sync(coord.open)
        if workers is not None:
            await to_thread.run_sync(workers.start)
    except BaseException:
        if workers is not None:
            await to_thread.run_sync(workers.close)
        await to_thread.run_sync(plane.close)
        if router is not None:
            await to_thread.run_sync(router.close)
        raise
    try:
        ros2 = await to_thread.run_sync(ros2_bridge, settings, plane)
    except BaseException:
        if workers is not None:
            await to_thread.run_sync(workers.close)
        await to_thread.run_sync(coord.close)
        await to_thread.run_sync(plane.close)
        if router is not None:
            await to_thread.run_sync(router.close)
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
        if workers is not None:  # while the front still routes their last commands
            await to_thread.run_sync(workers.close)
        await to_thread.run_sync(coord.close)  # hands the robots over to the other replicas
        await to_thread.run_sync(plane.close)
        if router is not None:
            await to_thread.run_sync(router.close)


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
    from .app import create_app
    from .routes import robots, viewer

    app = create_app(settings, extra_routers=[robots.router, robot_config.router,
                                              viewer.recordings_router, viewer.live_router],
                     lifespan_hooks=[lifespan, viewer.live_lifespan])
    app.state.robot_configs = RobotConfigs(app.state.runtime.settings.max_robots)
    return app
