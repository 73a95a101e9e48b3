"""Shared building blocks of the wire models: the strict base model and constrained numbers."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

Finite = Annotated[float, Field(allow_inf_nan=False)]
"""A finite float: NaN and +-inf are rejected."""

NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
"""A finite float >= 0."""


class WireModel(BaseModel):
    """Base of every fusionnav wire model: unknown fields are rejected, instances are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class Point2D(WireModel):
    """A point in the map frame: ``x``, ``y`` [m] (REP-103)."""

    x: Finite
    y: Finite
