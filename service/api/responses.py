"""Response helpers: serialise a wire model straight to JSON (no second validation pass)."""

from __future__ import annotations

from fastapi import Response
from pydantic import BaseModel


def model_response(model: BaseModel, status_code: int = 200,
                   headers: dict[str, str] | None = None) -> Response:
    """``model`` as ``application/json``; the route still declares ``response_model`` for the
    OpenAPI document."""
    return Response(model.model_dump_json(), status_code=status_code,
                    media_type="application/json", headers=headers)
