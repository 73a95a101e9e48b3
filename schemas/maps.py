"""Occupancy grids on the wire (``nav_msgs/OccupancyGrid`` shape) and stored-map metadata."""

from __future__ import annotations

import base64
import binascii
from datetime import datetime
from typing import Annotated, Any

from pydantic import (
    BeforeValidator,
    Field,
    PlainSerializer,
    ValidationInfo,
    WithJsonSchema,
    field_validator,
    model_validator,
)

from .base import Finite, Integer, Number, WireModel, exactly_one

MAX_SIDE = 1_000_000
"""Largest accepted ``width`` or ``height`` [cells]; the service's cell limit is usually lower."""
MIN_RESOLUTION = 0.001
"""Finest accepted map resolution [m/cell] (1 mm)."""
MAX_RESOLUTION = 100.0
"""Coarsest accepted map resolution [m/cell] (100 m)."""
MAX_ORIGIN = 1e6
"""Largest accepted ``|origin.x|`` and ``|origin.y|`` of an uploaded map [m] (1000 km)."""

MapId = Annotated[str, Field(min_length=1, max_length=128,
                             description="content hash of the map (same map, same id)")]
MapName = Annotated[str, Field(max_length=200, description="free label, e.g. the file name")]

CellValue = Annotated[int, Field(strict=True, ge=-1, le=100)]


def _decode_base64(value: Any) -> Any:
    """Strict base64 (RFC 4648 alphabet, padding required); ``bytes`` pass through as raw bytes."""
    if isinstance(value, str):
        try:
            return base64.b64decode(value, validate=True)
        except (binascii.Error, ValueError) as exc:
            raise ValueError(f"invalid base64: {exc}") from exc
    return value


Base64Int8 = Annotated[
    bytes,
    BeforeValidator(_decode_base64),
    PlainSerializer(lambda raw: base64.b64encode(raw).decode("ascii"), return_type=str),
    WithJsonSchema({"type": "string", "contentEncoding": "base64",
                    "description": "base64 of width*height int8 cells, row-major from the "
                                   "bottom-left (the compact alternative to data)"}),
]


class MapOrigin(WireModel):
    """World pose of the lower-left corner of cell (0, 0): ``x``, ``y`` [m], ``yaw`` [rad]
    (``map_server``'s ``origin: [x, y, yaw]``; only yaw 0 is supported)."""

    x: Finite = 0.0
    y: Finite = 0.0
    yaw: Finite = 0.0


OriginCoordinate = Annotated[Finite, Field(ge=-MAX_ORIGIN, le=MAX_ORIGIN, description="[m]")]


class GridOrigin(MapOrigin):
    """The origin of a map given to the service: ``|x|``, ``|y|`` <= 1e6 m."""

    x: OriginCoordinate = 0.0
    y: OriginCoordinate = 0.0


class OccupancyGrid(WireModel):
    """An occupancy grid as ``nav_msgs/OccupancyGrid``: cells row-major from the bottom-left
    (cell ``(cx, cy)`` is ``data[cy * width + cx]``), ``-1`` unknown, ``0..100`` occupancy
    probability (>= 65 is an obstacle, unknown counts as an obstacle).

    Give the cells either as ``data`` (a JSON list of integers) or as ``data_base64`` (the same
    cells as int8 bytes, base64), never both.
    """

    width: Integer = Field(ge=1, le=MAX_SIDE, description="[cells]")
    height: Integer = Field(ge=1, le=MAX_SIDE, description="[cells]")
    resolution: Number = Field(ge=MIN_RESOLUTION, le=MAX_RESOLUTION, allow_inf_nan=False,
                               description="cell size [m/cell], 0.001 to 100")
    origin: GridOrigin = GridOrigin()
    data: list[CellValue] | None = Field(None, description="width*height cells, -1 or 0..100")
    data_base64: Base64Int8 | None = None
    name: MapName | None = None

    @field_validator("data", "data_base64")
    @classmethod
    def _check_count(cls, cells: list[int] | bytes | None,
                     info: ValidationInfo) -> list[int] | bytes | None:
        width, height = info.data.get("width"), info.data.get("height")
        if cells is not None and width is not None and height is not None:
            if len(cells) != width * height:
                raise ValueError(f"has {len(cells)} cells, expected width*height = "
                                 f"{width * height}")
        return cells

    @model_validator(mode="after")
    def _check_one_encoding(self) -> OccupancyGrid:
        return exactly_one(self, "data", "data_base64")


class MapInfo(WireModel):
    """Metadata of a stored map."""

    id: MapId
    name: MapName | None = None
    width: int = Field(description="[cells]")
    height: int = Field(description="[cells]")
    resolution: float = Field(description="[m/cell]")
    origin: MapOrigin
    created_at: datetime = Field(description="first upload (UTC)")
    stored_bytes: int = Field(description="compressed size in the store [bytes]")


class MapList(WireModel):
    """Every stored map, oldest first."""

    maps: list[MapInfo]
