"""A JSON request body validated by pydantic straight from its bytes (``model_validate_json``),
for a hot route that takes ``request: Request`` instead of a model parameter: FastAPI's way
(``json.loads``, a dict, dependency solving, then the model) costs the event loop more per
request. Errors are those FastAPI raises for a model parameter, so the problem bodies stay the
same: ``415`` for a body not declared JSON, ``RequestValidationError`` (locations under
``body``) for a missing or invalid one, a 400 for one that cannot be parsed (not UTF-8, nested
too deep). :func:`openapi_body` and :func:`add_body_schemas` document the body as FastAPI does
for the parameter."""

from __future__ import annotations

import json
from typing import Any, TypeVar

from fastapi import FastAPI, Request
from fastapi.exceptions import HTTPException, RequestValidationError
from pydantic import BaseModel, ValidationError

from .errors import media_error

M = TypeVar("M", bound=BaseModel)
REF_TEMPLATE = "#/components/schemas/{model}"


def _as_fastapi(model: type[M], body: bytes) -> M:
    """``body`` as FastAPI reads a ``model`` parameter (``json.loads``, then the model from
    Python), raising its errors: the slow path, taken once the fast one failed."""
    if not body:
        raise RequestValidationError([{"type": "missing", "loc": ("body",),
                                       "msg": "Field required", "input": None}])
    try:
        value = json.loads(body)
    except json.JSONDecodeError as exc:
        raise RequestValidationError([{"type": "json_invalid", "loc": ("body", exc.pos),
                                       "msg": "JSON decode error", "input": {},
                                       "ctx": {"error": exc.msg}}]) from None
    except Exception as exc:  # not UTF-8, nested too deep: FastAPI's 400 (body_unparsable)
        raise HTTPException(400, "There was an error parsing the body") from exc
    try:
        return model.model_validate(value, from_attributes=True)  # as FastAPI validates
    except ValidationError as exc:
        raise RequestValidationError(
            [{**e, "loc": ("body", *e["loc"])} for e in exc.errors(include_url=False)]) from None


async def json_body(request: Request, model: type[M]) -> M:
    """The request's body as ``model``; raises as FastAPI does for a ``model`` parameter."""
    media = media_error(request)
    if media is not None:
        raise media
    body = await request.body()
    try:
        return model.model_validate_json(body)
    except ValidationError:
        return _as_fastapi(model, body)


def openapi_body(model: type[BaseModel]) -> dict[str, Any]:
    """The ``openapi_extra`` of a route reading ``model`` with :func:`json_body`: its required
    JSON body (the schemas it refers to: :func:`add_body_schemas`)."""
    return {"requestBody": {"content": {"application/json": {"schema": {
        "$ref": REF_TEMPLATE.format(model=model.__name__)}}}, "required": True}}


def add_body_schemas(doc: dict[str, Any], *models: type[BaseModel]) -> dict[str, Any]:
    """``doc`` with the schemas of ``models`` and those they use in its components, exactly as
    FastAPI writes them for a body parameter (taken from a probe app with one such route per
    model), sorted by name as FastAPI sorts the ones it collects (those already there kept)."""
    probe = FastAPI()
    for i, model in enumerate(models):
        async def endpoint(body: Any) -> None:
            del body
        endpoint.__annotations__ = {"body": model, "return": None}
        probe.post(f"/{i}")(endpoint)
    components = doc.setdefault("components", {}).setdefault("schemas", {})
    for name, schema in probe.openapi()["components"]["schemas"].items():
        if name not in ("HTTPValidationError", "ValidationError"):
            components.setdefault(name, schema)
    doc["components"]["schemas"] = dict(sorted(components.items()))
    return doc
