"""``GET /v1/defaults``: the planner, controller and navigation defaults of this service (the
core's option defaults, with the service's settings where it has one: the time budget, the
sensor timeouts, the control rate); :func:`add_defaults` writes the same values into the OpenAPI
document (each option's ``default`` and a ``Default: ...`` sentence in its description)."""

from __future__ import annotations

import dataclasses
from typing import Any

from fastapi import APIRouter, Response
from pydantic import BaseModel

from schemas import PlanOptions
from schemas.robot import ControllerOptions, NavigationOptions, ServiceDefaults
from service.convert import DEFAULT_FOOTPRINT
from service.core import PlannerOptions
from service.core.dwa import DWAOptions
from service.core.nav.options import NavigatorOptions
from service.settings import Settings

from ..deps import Runtime
from ..responses import model_response

router = APIRouter(prefix="/v1", tags=["defaults"])


def _fields(model: type[BaseModel], core: Any, **override: object) -> dict[str, Any]:
    """The wire ``model``'s fields with the value of the core options object ``core`` (a
    dataclass)."""
    values = dataclasses.asdict(core)
    return {name: override[name] if name in override else values[name]
            for name in model.model_fields if name in override or name in values}


def service_defaults(settings: Settings) -> ServiceDefaults:
    """The defaults under ``settings``."""
    radius, margin = DEFAULT_FOOTPRINT
    planner = PlanOptions(**_fields(PlanOptions, PlannerOptions(), robot_radius=radius,
                                    safety_margin=margin,
                                    time_budget_ms=settings.default_time_budget_ms))
    controller = ControllerOptions(**_fields(ControllerOptions, DWAOptions()))
    navigation = NavigationOptions(**_fields(
        NavigationOptions, NavigatorOptions(), sensor_timeout=settings.sensor_timeout,
        sensor_lost_timeout=settings.sensor_lost_timeout))
    return ServiceDefaults(planner=planner, controller=controller, navigation=navigation,
                           control_rate=settings.control_rate, odom_timeout=settings.odom_timeout)


@router.get("/defaults", response_model=ServiceDefaults, summary="The service's defaults")
async def get_defaults(runtime: Runtime) -> Response:
    """What applies to an option a request leaves out (and, for navigate, the robot's stored
    config too): ``planner`` for ``POST /v1/plan`` (its footprint is the one navigate drives),
    ``controller`` and ``navigation`` for ``POST /v1/robots/{id}/navigate``."""
    return model_response(service_defaults(runtime.settings))


def add_defaults(doc: dict[str, Any], settings: Settings) -> dict[str, Any]:
    """``doc`` (an OpenAPI document) with each option's default of :func:`service_defaults` in
    the ``PlanOptions``, ``ControllerOptions`` and ``NavigationOptions`` components."""
    defaults = service_defaults(settings)
    components = doc.get("components", {}).get("schemas", {})
    for part in ("planner", "controller", "navigation"):
        values = getattr(defaults, part).model_dump(mode="json")
        for name in (n for n in components if n.startswith(type(getattr(defaults, part))
                                                           .__name__)):
            for field, prop in components[name].get("properties", {}).items():
                if values.get(field) is None:
                    continue
                prop["default"] = values[field]
                text = prop.get("description", "").rstrip()
                stop = "" if not text or text.endswith(".") else "."
                prop["description"] = f"{text}{stop} Default: {values[field]}.".lstrip()
    return doc
