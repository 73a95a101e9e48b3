"""``GET /v1/schemas`` and ``GET /v1/schemas/{name}``: the JSON Schema of every Zenoh message of
the robot link (:data:`link.messages.MESSAGES`), open like ``/openapi.json``; the same models
are added to the OpenAPI document's components (:func:`add_message_schemas`)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Response
from pydantic import Field
from pydantic.json_schema import models_json_schema
from pydantic_core import to_json

from link.messages import MESSAGES, SCHEMAS
from schemas import ErrorCode
from schemas.base import WireModel

from ..errors import ServiceError, problem_responses
from ..responses import model_response

router = APIRouter(prefix="/v1/schemas", tags=["robot link"])


class MessageInfo(WireModel):
    """One message of the robot link: ``key`` under ``{prefix}/robots/{id}/``, who publishes it,
    its rate and QoS, what a robot does with it and the URL of its JSON Schema."""

    name: str
    key: str
    publisher: str = Field(description="robot or service (the other side subscribes)")
    rate: str
    qos: str
    robot: str = Field(description="what the robot must do with it")
    schema_url: str


class MessageList(WireModel):
    messages: list[MessageInfo]


@router.get("", response_model=MessageList, summary="The robot link's messages")
async def list_schemas() -> Response:
    """Every Zenoh message of the robot link (docs/robots.md tells the rules around them)."""
    return model_response(MessageList(messages=[
        MessageInfo(name=m.name, key=f"{{prefix}}/robots/{{id}}/{m.topic}",
                    publisher=m.publisher, rate=m.rate, qos=m.qos, robot=m.robot,
                    schema_url=f"/v1/schemas/{m.name}") for m in MESSAGES]))


@router.get("/{name}", summary="The JSON Schema of one robot-link message",
            responses={200: {"content": {"application/schema+json": {}}},
                       **problem_responses(ErrorCode.NOT_FOUND)})
async def get_schema(name: str) -> Response:
    """The JSON Schema (draft 2020-12, as pydantic writes it) of the message ``name``
    (``Odometry``, ``SensedObstacles``, ``VelocityCommand``, ``NavigationStatus``,
    ``RouteAhead``): for a robot's message what the service accepts (unknown fields are
    refused), for the service's what it sends."""
    message = SCHEMAS.get(name)
    if message is None:
        raise ServiceError(ErrorCode.NOT_FOUND, f"no message schema {name!r}; choose from "
                           f"{', '.join(SCHEMAS)}", field="name")
    return Response(to_json(message.json_schema()), media_type="application/schema+json")


def add_message_schemas(doc: dict[str, Any]) -> dict[str, Any]:
    """``doc`` (an OpenAPI document) with every robot-link message model in its components
    (those already there, e.g. ``Odometry``, are kept)."""
    _, defs = models_json_schema(
        [(m.model, "validation" if m.publisher == "robot" else "serialization")
         for m in MESSAGES], ref_template="#/components/schemas/{model}")
    components = doc.setdefault("components", {}).setdefault("schemas", {})
    for name, schema in defs.get("$defs", {}).items():
        components.setdefault(name, schema)
    return doc
