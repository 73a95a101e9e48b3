"""Shared building blocks of the wire models: the base model and constrained numbers."""

from __future__ import annotations

from typing import Annotated, Literal, Self, TypeVar

from pydantic import BaseModel, ConfigDict, Field

Number = Annotated[float, Field(strict=True)]
"""A float given as a JSON number: an integer is fine, ``"5"`` and ``true`` are not (pydantic's
strict mode, which also takes numpy scalars in Python; validated in Rust, no slower than lax)."""

Integer = Annotated[int, Field(strict=True)]
"""An integer given as a JSON integer (``"5"``, ``true`` and ``5.0`` are not)."""

Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]
"""A finite float given as a JSON number: NaN, +-inf, strings and booleans are rejected."""

NonNegative = Annotated[float, Field(strict=True, ge=0, allow_inf_nan=False)]
"""A finite float >= 0 given as a JSON number."""

Unknown = Literal["forbid", "ignore"]
"""What validation does with a field the model does not know: reject it or drop it."""


class WireModel(BaseModel):
    """Base of every fusionnav wire model; instances are immutable.

    Unknown fields follow the direction of the message (forward compatibility):

    * what the service receives (HTTP bodies, robot payloads over Zenoh) is validated as the
      models are, ``extra="forbid"``: an unknown field is a 422 (or a rejected payload) naming
      it, so a misspelt option is caught instead of silently ignored;
    * what is read back from the service (HTTP answers, Zenoh status and commands, the live
      feed, records a replica stored) goes through :meth:`from_json`, which drops unknown fields
      at every level, so a newer service that adds a field does not break an older reader.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    @classmethod
    def from_json(cls, data: str | bytes | bytearray, *, unknown: Unknown = "ignore") -> Self:
        """Validate JSON ``data``, ignoring unknown fields (nested ones too) unless ``unknown``
        is ``"forbid"``; every known field is validated as usual (pydantic's per-call
        ``extra``, pydantic >= 2.12)."""
        return cls.model_validate_json(data, extra=unknown)


M = TypeVar("M", bound=BaseModel)


def exactly_one(model: M, first: str, second: str) -> M:
    """``model`` if exactly one of its fields ``first`` and ``second`` is set (not ``None``),
    else ``ValueError("give exactly one of {first} or {second}")``: an "after" validator's body."""
    if (getattr(model, first) is None) == (getattr(model, second) is None):
        raise ValueError(f"give exactly one of {first} or {second}")
    return model


class Point2D(WireModel):
    """A point in the map frame: ``x``, ``y`` [m] (REP-103)."""

    x: Finite
    y: Finite
