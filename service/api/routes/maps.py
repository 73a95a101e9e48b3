"""``/v1/maps``: upload (JSON, compact binary or map files), list, metadata, PNG, delete.

Uploads choose their decoder by ``Content-Type``:

* ``application/json``: a :class:`schemas.OccupancyGrid` (``data`` list or ``data_base64``);
* ``application/octet-stream``: the compact binary form, ``width * height`` int8 cells row-major
  from the bottom-left (``nav_msgs/OccupancyGrid`` order), with ``width``, ``height``,
  ``resolution`` and optionally ``origin_x`` / ``origin_y`` as query parameters;
* ``multipart/form-data``: a map file in part ``file`` (ROS ``map_server`` YAML, PGM/PNG or
  MovingAI ``.map``, chosen by its file name or the ``format`` part) and, for a YAML, its image
  in part ``image``; ``resolution`` / ``origin_x`` / ``origin_y`` query parameters override the
  file's values (images and MovingAI maps default to 1 m/cell at the origin).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any

from anyio import to_thread
from fastapi import APIRouter, Path, Query, Request, Response
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel, ValidationError
from starlette.datastructures import UploadFile

from schemas import ErrorCode, MapInfo, MapList, OccupancyGrid
from schemas.maps import MAX_ORIGIN, MAX_RESOLUTION, MAX_SIDE, MIN_RESOLUTION, MapName
from service import convert
from service.core import GridMap
from service.core.mapfiles import FORMATS, load_map_bytes
from service.settings import Settings

from ..auth import require
from ..deps import Runtime
from ..errors import ServiceError, problem_responses
from ..render import map_png
from ..responses import model_response

router = APIRouter(prefix="/v1/maps", tags=["maps"])

MapIdPath = Annotated[str, Path(min_length=1, max_length=128, description="the map id")]

_FILE_PART = {"type": "string", "format": "binary"}
UPLOAD_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "description": "the map: JSON occupancy grid, compact binary cells, or a map file",
        "content": {
            "application/json": {"schema": {"$ref": "#/components/schemas/OccupancyGrid"}},
            "application/octet-stream": {"schema": {
                **_FILE_PART,
                "description": "width*height int8 cells (-1 unknown, 0..100), row-major from "
                               "the bottom-left; width, height, resolution in the query"}},
            "multipart/form-data": {"schema": {
                "type": "object", "required": ["file"],
                "properties": {
                    "file": {**_FILE_PART, "description": "the map file: "
                             + ", ".join(FORMATS)},
                    "image": {**_FILE_PART, "description": "the image of a ROS YAML map"},
                    "format": {"type": "string", "enum": sorted({s.lstrip(".") for s in FORMATS}),
                               "description": "file type when the file name has no suffix"},
                }}},
        },
    }
}
_UPLOAD_ERRORS = problem_responses(ErrorCode.VALIDATION_ERROR, ErrorCode.INVALID_MAP,
                                   ErrorCode.MAP_TOO_LARGE, ErrorCode.PAYLOAD_TOO_LARGE,
                                   ErrorCode.UNSUPPORTED_MEDIA_TYPE,
                                   ErrorCode.TOO_MANY_REQUESTS,
                                   ErrorCode.INSUFFICIENT_STORAGE)
_NOT_FOUND = problem_responses(ErrorCode.MAP_NOT_FOUND)


def parse_json(model: type[BaseModel], raw: bytes) -> Any:
    """Validate a JSON body, reporting errors as a request validation error (422)."""
    try:
        return model.model_validate_json(raw)
    except ValidationError as exc:
        errors = [{**e, "loc": ("body", *e["loc"])} for e in exc.errors(include_input=False)]
        raise RequestValidationError(errors) from None


def check_cells(settings: Settings, width: int, height: int, field: str = "data") -> None:
    """413 ``MAP_TOO_LARGE`` beyond ``settings.max_map_cells``."""
    if width * height > settings.max_map_cells:
        raise ServiceError(ErrorCode.MAP_TOO_LARGE,
                           f"the map has {width}x{height} = {width * height} cells, more than "
                           f"the limit of {settings.max_map_cells}", field=field)


def check_geometry(grid: GridMap) -> None:
    """422 ``INVALID_MAP`` for a resolution outside [1 mm, 100 m] per cell or an origin farther
    than 1e6 m (the values of a map file; the JSON body and the query are bounded by their
    schemas already), naming ``resolution`` or ``origin``."""
    if not MIN_RESOLUTION <= grid.resolution <= MAX_RESOLUTION:
        raise ServiceError(ErrorCode.INVALID_MAP, f"the resolution {grid.resolution:g} m/cell is "
                           f"outside [{MIN_RESOLUTION:g}, {MAX_RESOLUTION:g}]", field="resolution")
    if max(abs(grid.origin[0]), abs(grid.origin[1])) > MAX_ORIGIN:
        raise ServiceError(ErrorCode.INVALID_MAP, f"the origin ({grid.origin[0]:g}, "
                           f"{grid.origin[1]:g}) m is farther than {MAX_ORIGIN:g} m on an axis",
                           field="origin")


def _media_type(request: Request) -> str:
    return request.headers.get("content-type", "").split(";")[0].strip().lower()


Builder = Callable[[], tuple[GridMap, str | None]]
"""Parses an upload off the event loop: the map and its name."""
Origin = tuple[float, float, float]


def _json_builder(raw: bytes, name: str | None, query: dict[str, float | None]) -> Builder:
    """A :class:`schemas.OccupancyGrid` body; its geometry is in the body, not the query."""
    given = [k for k, v in query.items() if v is not None]
    if given:
        raise ServiceError(ErrorCode.VALIDATION_ERROR, f"query parameter {given[0]} is not "
                           "used with a JSON body (put it in the body)", field=given[0])

    def build() -> tuple[GridMap, str | None]:
        msg = parse_json(OccupancyGrid, raw)
        return convert.grid_from_occupancy(msg), name or msg.name

    return build


def _binary_builder(raw: bytes, settings: Settings, width: int | None, height: int | None,
                    resolution: float | None, origin: Origin | None,
                    name: str | None) -> Builder:
    """Raw int8 cells; the geometry comes from the query."""
    if width is None or height is None or resolution is None:
        missing = [k for k, v in (("width", width), ("height", height),
                                  ("resolution", resolution)) if v is None]
        raise ServiceError(ErrorCode.VALIDATION_ERROR, "a binary upload needs the query "
                           f"parameters width, height and resolution; missing {missing}",
                           field=missing[0])
    check_cells(settings, width, height, field="width")

    def build() -> tuple[GridMap, str | None]:
        return convert.grid_from_raw(raw, width, height, resolution,
                                     origin or (0.0, 0.0, 0.0)), name

    return build


async def _multipart_builder(request: Request, settings: Settings, resolution: float | None,
                             origin: Origin | None, name: str | None) -> Builder:
    """A map file in part ``file`` (and a YAML's image in part ``image``); one whose header
    declares more than ``settings.max_map_cells`` cells is refused before it is decoded."""
    async with request.form(max_files=2, max_fields=1) as form:
        unknown = sorted(set(form.keys()) - {"file", "image", "format"})
        if unknown:
            raise ServiceError(ErrorCode.VALIDATION_ERROR,
                               f"unknown form part(s) {unknown}; expected file, image, format",
                               field=unknown[0])
        upload, image, fmt = form.get("file"), form.get("image"), form.get("format")
        if not isinstance(upload, UploadFile):
            raise ServiceError(ErrorCode.VALIDATION_ERROR,
                               "the form needs the map file in part 'file'", field="file")
        if image is not None and not isinstance(image, UploadFile):
            raise ServiceError(ErrorCode.VALIDATION_ERROR, "part 'image' must be a file",
                               field="image")
        fmt = fmt if isinstance(fmt, str) and fmt else upload.filename
        if not fmt:
            raise ServiceError(ErrorCode.VALIDATION_ERROR, "the map file has no name: give "
                               "its type in part 'format'", field="format")
        data = await upload.read()
        image_data = await image.read() if image is not None else None
        source = upload.filename or f"<upload {fmt}>"
    label = name or upload.filename

    def build() -> tuple[GridMap, str | None]:
        return load_map_bytes(data, fmt, image=image_data, resolution=resolution, origin=origin,
                              source=source, max_cells=settings.max_map_cells), label

    return build


@router.post(
    "", status_code=201, response_model=MapInfo, openapi_extra=UPLOAD_BODY,
    responses=_UPLOAD_ERRORS, summary="Upload a map (the id is a content hash)",
    dependencies=[require("maps:write")],
    description=__doc__.split("\n\n", 1)[1])
async def upload_map(
    request: Request,
    runtime: Runtime,
    width: Annotated[int | None, Query(ge=1, le=MAX_SIDE, description="binary body: [cells]")]
    = None,
    height: Annotated[int | None, Query(ge=1, le=MAX_SIDE, description="binary body: [cells]")]
    = None,
    resolution: Annotated[float | None, Query(
        ge=MIN_RESOLUTION, le=MAX_RESOLUTION, allow_inf_nan=False,
        description="[m/cell], 0.001 to 100; overrides a file's")] = None,
    origin_x: Annotated[float | None, Query(ge=-MAX_ORIGIN, le=MAX_ORIGIN, allow_inf_nan=False,
                                            description="[m]")] = None,
    origin_y: Annotated[float | None, Query(ge=-MAX_ORIGIN, le=MAX_ORIGIN, allow_inf_nan=False,
                                            description="[m]")] = None,
    name: Annotated[MapName | None, Query(description="label (default: the file name)")] = None,
) -> Response:
    settings = runtime.settings
    media = _media_type(request)
    origin = None if origin_x is None and origin_y is None else (origin_x or 0.0,
                                                                 origin_y or 0.0, 0.0)
    if media == "application/json" or media.endswith("+json"):
        query = {"width": width, "height": height, "resolution": resolution,
                 "origin_x": origin_x, "origin_y": origin_y}
        build = _json_builder(await request.body(), name, query)
    elif media == "application/octet-stream":
        build = _binary_builder(await request.body(), settings, width, height, resolution,
                                origin, name)
    elif media == "multipart/form-data":
        build = await _multipart_builder(request, settings, resolution, origin, name)
    else:
        raise ServiceError(ErrorCode.UNSUPPORTED_MEDIA_TYPE,
                           f"unsupported Content-Type {media or '(none)'!r}; use "
                           "application/json, application/octet-stream or multipart/form-data",
                           field="content-type")

    def check(grid: GridMap) -> None:
        check_cells(settings, grid.width, grid.height)
        check_geometry(grid)

    record, _ = await runtime.add_map(build, check)
    return model_response(convert.map_info(record), 201,
                          headers={"Location": f"/v1/maps/{record.id}"})


@router.get("", response_model=MapList, summary="List the stored maps",
            dependencies=[require("maps:read")])
async def list_maps(runtime: Runtime) -> Response:
    records = await runtime.records()
    return model_response(MapList(maps=[convert.map_info(r) for r in records]))


@router.get("/{map_id}.png", response_class=Response, summary="The map as a PNG",
            responses={200: {"content": {"image/png": {"schema": _FILE_PART}},
                             "description": "free white, obstacles black, unknown grey"},
                       **_NOT_FOUND}, dependencies=[require("maps:read")])
async def get_map_png(map_id: MapIdPath, runtime: Runtime) -> Response:
    grid = await runtime.grid(map_id)
    png = await to_thread.run_sync(map_png, grid)
    return Response(png, media_type="image/png")


@router.get("/{map_id}", response_model=MapInfo, responses=_NOT_FOUND,
            summary="Metadata of a map", dependencies=[require("maps:read")])
async def get_map(map_id: MapIdPath, runtime: Runtime) -> Response:
    return model_response(convert.map_info(await runtime.record(map_id)))


@router.delete("/{map_id}", status_code=204, response_class=Response, responses=_NOT_FOUND,
               summary="Delete a map", dependencies=[require("maps:write")])
async def delete_map(map_id: MapIdPath, runtime: Runtime) -> Response:
    await runtime.delete_map(map_id)
    return Response(status_code=204)
