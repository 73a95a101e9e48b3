"""Map files <-> :class:`GridMap`: ROS ``map_server`` YAML + image, plain PGM/PNG, MovingAI.

Pillow and PyYAML are runtime dependencies (not transports); they are imported in this module
only. Every parser works on bytes, so the HTTP service can load uploads without temporary
files; :func:`load_map` merely reads the files and calls the same parsers.

Readings of the formats:

* **ROS ``map_server`` YAML** follows ROS 1 ``map_server``'s ``image_loader.cpp`` exactly:
  ``image`` (relative to the YAML file), ``resolution`` and ``origin`` ``[x, y, yaw]`` are
  required (yaw must be 0); ``negate`` (default 0), ``occupied_thresh`` (0.65), ``free_thresh``
  (0.25) and ``mode`` (``trinary``) are optional; other keys are ignored. A pixel's shade is the
  mean of its channels (colour images: of R, G, B; in ``trinary`` mode the alpha channel is
  averaged in too, as map_server does); with ``negate`` the shade becomes ``255 - shade``.
  ``p = (255 - shade) / 255``; ``p > occupied_thresh`` -> 100, ``p < free_thresh`` -> 0, else -1
  (``trinary``) or ``int(1 + 98 (p - free) / (occ - free))`` (``scale``; -1 for fully
  transparent pixels). ``raw`` stores ``int(shade)``; shades above 100, which ROS 1 would wrap
  into negative int8 values, become -1 (unknown) as in Nav2. Palette images are converted to
  RGB(A) first (map_server would average palette indices); 16-bit and float images are refused.
* **Plain PGM/PNG**: the same pixel rule with the defaults above (trinary, no negate) and the
  given ``resolution`` [m/cell] (default 1.0) and ``origin``.
* **MovingAI ``.map``**: ``type octile``, ``height H``, ``width W``, ``map``, then H rows of W
  characters; ``.``, ``G`` and ``S`` are free (0), every other character is blocked (100).
* Images and MovingAI maps list their top row first, so rows are flipped: grid row 0 is the
  bottom (``nav_msgs/OccupancyGrid``). A MovingAI cell ``(x, y)`` is grid cell
  ``(x, height - 1 - y)`` (:meth:`Scenario.to_cell`).

Malformed input raises :class:`InvalidMap` whose message starts with the file (or upload) name
and whose ``field`` names the key (``"resolution"``) or the line (``"line 7"``).
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, cast

import numpy as np
import yaml
from PIL import Image

from .errors import InvalidMap, MapTooLarge
from .grid import MAX_CELLS, GridMap

FORMATS = {".yaml": "yaml", ".yml": "yaml", ".pgm": "image", ".png": "image", ".map": "movingai"}
MODES = ("trinary", "scale", "raw")
MOVINGAI_FREE = b".GS"
Origin = Sequence[float]


def _invalid(source: str, where: str, reason: str, value: object = None) -> InvalidMap:
    return InvalidMap(f"{source}: {where}: {reason}", field=where, value=value)


# ------------------------------------------------------------------------------ images
@dataclass(frozen=True)
class ImageParams:
    """How image pixels become occupancy (map_server semantics, see the module docstring).

    resolution [m/cell]; origin world ``(x [m], y [m], yaw [rad])`` of the lower-left corner;
    ``occupied_thresh`` and ``free_thresh`` are probabilities in [0, 1]; ``mode`` is one of
    ``trinary``, ``scale``, ``raw``.
    """

    resolution: float = 1.0
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.25
    mode: str = "trinary"

    def overridden(self, resolution: float | None, origin: Origin | None) -> ImageParams:
        """A copy with the caller's ``resolution`` / ``origin`` when given."""
        return replace(
            self,
            resolution=self.resolution if resolution is None else resolution,
            origin=self.origin if origin is None else _origin3(origin),
        )


def _too_large(source: str, where: str, width: int, height: int, max_cells: int) -> MapTooLarge:
    return MapTooLarge(f"{source}: {where}: the header declares {width}x{height} = "
                       f"{width * height} cells, more than the limit of {max_cells}",
                       field=where, value=(width, height))


def _decode_image(data: bytes, source: str, max_cells: int) -> np.ndarray:
    """Decode to ``uint8`` pixels ``(h, w)`` (grey) or ``(h, w, 3|4)`` (RGB/RGBA), top row first.

    Pillow opens lazily: the size comes from the header, and an image of more than
    ``max_cells`` pixels is refused (:class:`MapTooLarge`) before a pixel is decoded."""
    try:
        img: Image.Image = Image.open(io.BytesIO(data))
        width, height = img.size
        if width * height > max_cells:
            raise _too_large(source, "image", width, height, max_cells)
        img.load()
    except InvalidMap:
        raise
    except Exception as exc:  # Pillow's decoders raise many types on corrupt data
        raise _invalid(source, "image", f"cannot decode the image ({exc})") from exc
    if img.mode in ("1", "L"):
        img = img.convert("L")
    elif img.mode.startswith(("I", "F")):
        raise _invalid(source, "image", f"unsupported image mode {img.mode} (use 8-bit images)",
                       img.mode)
    else:
        has_alpha = "A" in img.mode or "transparency" in img.info
        img = img.convert("RGBA" if has_alpha else "RGB")
    return np.asarray(img, dtype=np.uint8)


def _lookup_tables(channels: int, params: ImageParams) -> tuple[np.ndarray, np.ndarray]:
    """Cell value and "between the thresholds" flag for every channel sum ``0..255 channels``,
    computed in float64 exactly as map_server does per pixel (``shade = sum / channels``)."""
    shade = np.arange(255 * channels + 1) / channels
    if params.negate:
        shade = 255.0 - shade
    if params.mode == "raw":
        value = np.floor(shade)
        return np.where(value <= 100, value, -1).astype(np.int8), np.zeros(shade.shape, bool)
    occ = (255.0 - shade) / 255.0
    occ_th, free_th = params.occupied_thresh, params.free_thresh
    between = ~(occ > occ_th) & ~(occ < free_th)
    if params.mode == "scale":
        middle = np.floor(1.0 + 98.0 * (occ - free_th) / (occ_th - free_th))
    else:
        middle = np.full(occ.shape, -1.0)
    value = np.select([occ > occ_th, occ < free_th], [100, 0], middle)
    return value.astype(np.int8), between


def image_to_grid(data: bytes, params: ImageParams, source: str = "<image>", *,
                  max_cells: int = MAX_CELLS) -> GridMap:
    """Image bytes (any format Pillow reads) -> :class:`GridMap` following ``params``; more
    than ``max_cells`` pixels is :class:`MapTooLarge`, found from the header alone."""
    px = _decode_image(data, source, max_cells)
    alpha = px[..., 3] if px.ndim == 3 and px.shape[2] == 4 else None
    if px.ndim == 2:
        averaged = px[..., None]
    elif alpha is not None and params.mode == "trinary":
        averaged = px
    else:
        averaged = px[..., :3]
    value, between = _lookup_tables(averaged.shape[2], params)
    total = averaged.sum(axis=2, dtype=np.uint16)
    cells = value[total]
    if alpha is not None and params.mode == "scale":
        cells[(alpha == 0) & between[total]] = -1
    return _grid(np.ascontiguousarray(cells[::-1]), params.resolution, params.origin, source)


def _origin3(origin: Origin) -> tuple[float, float, float]:
    """``origin`` as the tuple a :class:`GridMap` takes; its length is checked there (an
    :class:`InvalidMap` naming ``origin``), not here."""
    return cast("tuple[float, float, float]", tuple(origin))


def _grid(data: np.ndarray, resolution: float, origin: Origin, source: str) -> GridMap:
    try:
        return GridMap(data, resolution, _origin3(origin))
    except InvalidMap as exc:
        raise InvalidMap(f"{source}: {exc.message}", field=exc.field, value=exc.value) from exc


def load_image_bytes(data: bytes, *, resolution: float | None = None, origin: Origin | None = None,
                     source: str = "<image>", max_cells: int = MAX_CELLS) -> GridMap:
    """A plain PGM/PNG (trinary, thresholds 0.65 / 0.25); ``resolution`` [m/cell] default 1."""
    return image_to_grid(data, ImageParams().overridden(resolution, origin), source,
                         max_cells=max_cells)


# -------------------------------------------------------------------------- ROS YAML
@dataclass(frozen=True)
class RosMapYaml:
    """A parsed map_server YAML: the image path as written and the pixel parameters."""

    image: str
    params: ImageParams


def _number(doc: dict[str, Any], key: str, source: str, default: float | None = None) -> float:
    if key not in doc:
        if default is None:
            raise _invalid(source, key, "missing required key")
        return default
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _invalid(source, key, f"must be a finite number, got {value!r}", value)
    return float(value)


def _origin(doc: dict[str, Any], source: str) -> tuple[float, float, float]:
    if "origin" not in doc:
        raise _invalid(source, "origin", "missing required key")
    value = doc["origin"]
    if not isinstance(value, list) or len(value) != 3:
        raise _invalid(source, "origin", f"must be a list [x, y, yaw], got {value!r}", value)
    nums = []
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise _invalid(source, "origin", f"element {i} must be a finite number, got {v!r}",
                           value)
        nums.append(float(v))
    if nums[2] != 0.0:
        raise _invalid(source, "origin", f"yaw must be 0 (rotated maps are not supported), "
                       f"got {nums[2]}", value)
    return nums[0], nums[1], nums[2]


def parse_ros_yaml(data: bytes | str, source: str = "<yaml>") -> RosMapYaml:
    """Parse a map_server YAML document (see the module docstring for keys and defaults)."""
    try:
        doc = yaml.safe_load(data)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "yaml"
        raise _invalid(source, where, f"not valid YAML ({getattr(exc, 'problem', exc)})") from exc
    if not isinstance(doc, dict):
        raise _invalid(source, "yaml", f"must be a mapping of keys, got {type(doc).__name__}")
    image = doc.get("image")
    if not isinstance(image, str) or not image.strip():
        raise _invalid(source, "image", "missing required key" if image is None
                       else f"must be a file name, got {image!r}", image)
    resolution = _number(doc, "resolution", source)
    if resolution <= 0:
        raise _invalid(source, "resolution", f"must be > 0, got {resolution}", resolution)
    negate = doc.get("negate", 0)
    if negate not in (0, 1) or isinstance(negate, float):
        raise _invalid(source, "negate", f"must be 0 or 1, got {negate!r}", negate)
    occ_th = _number(doc, "occupied_thresh", source, ImageParams.occupied_thresh)
    free_th = _number(doc, "free_thresh", source, ImageParams.free_thresh)
    for key, value in (("occupied_thresh", occ_th), ("free_thresh", free_th)):
        if not 0.0 <= value <= 1.0:
            raise _invalid(source, key, f"must be in [0, 1], got {value}", value)
    if free_th >= occ_th:
        raise _invalid(source, "free_thresh", f"must be below occupied_thresh ({occ_th}), got "
                       f"{free_th}", free_th)
    mode = doc.get("mode", "trinary")
    if mode not in MODES:
        raise _invalid(source, "mode", f"must be one of {', '.join(MODES)}, got {mode!r}", mode)
    params = ImageParams(resolution, _origin(doc, source), bool(negate), occ_th, free_th, mode)
    return RosMapYaml(image.strip(), params)


def load_ros_map_bytes(yaml_data: bytes | str, image_data: bytes, *,
                       resolution: float | None = None, origin: Origin | None = None,
                       source: str = "<yaml>", max_cells: int = MAX_CELLS) -> GridMap:
    """A map_server YAML plus the bytes of its image; ``resolution`` / ``origin`` override."""
    return _ros_grid(parse_ros_yaml(yaml_data, source), image_data, resolution, origin, source,
                     max_cells)


def _ros_grid(doc: RosMapYaml, image_data: bytes, resolution: float | None,
              origin: Origin | None, source: str, max_cells: int = MAX_CELLS) -> GridMap:
    return image_to_grid(image_data, doc.params.overridden(resolution, origin),
                         f"{source} -> {doc.image}", max_cells=max_cells)


# --------------------------------------------------------------------------- MovingAI
def _movingai_header(lines: list[str], source: str, max_cells: int) -> tuple[int, int, int]:
    """Parse ``type octile``, ``height H``, ``width W``, ``map`` -> ``(H, W, first row index)``."""
    fields: dict[str, str] = {}
    for n, line in enumerate(lines, start=1):
        words = line.split()
        if not words:
            continue
        if words == ["map"]:
            break
        if len(words) != 2 or words[0] not in ("type", "height", "width"):
            raise _invalid(source, f"line {n}", "expected 'type octile', 'height H', 'width W' or "
                           f"'map', got {line!r}", line)
        key, value = words
        if key in fields:
            raise _invalid(source, f"line {n}", f"duplicate {key!r}", value)
        if key == "type" and value != "octile":
            raise _invalid(source, f"line {n}", f"type must be 'octile', got {value!r}", value)
        if key != "type" and not (value.isdigit() and int(value) > 0):
            raise _invalid(source, f"line {n}", f"{key} must be a positive integer, got "
                           f"{value!r}", value)
        fields[key] = value
    else:
        raise _invalid(source, f"line {len(lines) + 1}", "missing the 'map' line ending the header")
    for key in ("type", "height", "width"):
        if key not in fields:
            raise _invalid(source, key, "missing from the header")
    height, width = int(fields["height"]), int(fields["width"])
    if height * width > max_cells:
        raise _too_large(source, "height", width, height, max_cells)
    return height, width, n


def load_movingai_bytes(data: bytes | str, *, resolution: float | None = None,
                        origin: Origin | None = None, source: str = "<map>",
                        max_cells: int = MAX_CELLS) -> GridMap:
    """A MovingAI ``.map``; ``resolution`` [m/cell] default 1, ``origin`` default (0, 0, 0); a
    header declaring more than ``max_cells`` cells is :class:`MapTooLarge` before any row is
    read."""
    try:
        text = data.decode("ascii") if isinstance(data, bytes) else data
    except UnicodeDecodeError as exc:
        raise _invalid(source, "file", f"not ASCII text (byte {exc.start})") from exc
    lines = text.splitlines()
    height, width, n = _movingai_header(lines, source, max_cells)
    rows = [line.rstrip() for line in lines[n:n + height]]
    if len(rows) < height:
        raise _invalid(source, f"line {len(lines) + 1}",
                       f"expected {height} map rows, found {len(rows)}", len(rows))
    for i, row in enumerate(rows):
        if len(row) != width or not row.isascii():
            raise _invalid(source, f"line {n + i + 1}",
                           f"row has {len(row)} characters, expected {width}", len(row))
    for i, line in enumerate(lines[n + height:]):
        if line.strip():
            raise _invalid(source, f"line {n + height + i + 1}",
                           "unexpected data after the last map row", line)
    chars = np.frombuffer("".join(rows).encode("ascii"), dtype=np.uint8).reshape(height, width)
    cells = np.where(np.isin(chars, np.frombuffer(MOVINGAI_FREE, dtype=np.uint8)), 0, 100)
    return _grid(np.ascontiguousarray(cells[::-1]).astype(np.int8),
                 1.0 if resolution is None else resolution,
                 (0.0, 0.0, 0.0) if origin is None else origin, source)


@dataclass(frozen=True)
class Scenario:
    """One MovingAI ``.scen`` problem; ``start``/``goal`` in MovingAI cells (row 0 at the top)."""

    bucket: int
    map_name: str
    width: int
    height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal_length: float

    def to_cell(self, x: int, y: int) -> tuple[int, int]:
        """MovingAI cell ``(x, y)`` -> grid cell ``(x, height - 1 - y)``."""
        return x, self.height - 1 - y

    @property
    def start_cell(self) -> tuple[int, int]:
        return self.to_cell(*self.start)

    @property
    def goal_cell(self) -> tuple[int, int]:
        return self.to_cell(*self.goal)


def parse_scen(text: str, source: str = "<scen>") -> list[Scenario]:
    """Parse a MovingAI ``.scen`` (``version 1``, then 9 tab-separated columns per line)."""
    lines = text.splitlines()
    if not lines or lines[0].split() not in (["version", "1"], ["version", "1.0"]):
        raise _invalid(source, "line 1", "expected 'version 1'", lines[0] if lines else "")
    scenarios = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cols = line.split("\t") if "\t" in line else line.split()
        if len(cols) != 9:
            raise _invalid(source, f"line {n}", f"expected 9 columns, got {len(cols)}", line)
        try:
            bucket, width, height, sx, sy, gx, gy = (int(cols[i]) for i in (0, 2, 3, 4, 5, 6, 7))
            optimal = float(cols[8])
        except ValueError as exc:
            raise _invalid(source, f"line {n}", f"bad number ({exc})", line) from exc
        if width <= 0 or height <= 0 or not math.isfinite(optimal) or optimal < 0:
            raise _invalid(source, f"line {n}", "width/height must be > 0 and the optimal "
                           "length finite and >= 0", line)
        for x, y in ((sx, sy), (gx, gy)):
            if not (0 <= x < width and 0 <= y < height):
                raise _invalid(source, f"line {n}", f"cell ({x}, {y}) is outside the "
                               f"{width}x{height} map", line)
        scenarios.append(Scenario(bucket, cols[1].strip(), width, height, (sx, sy), (gx, gy),
                                  optimal))
    return scenarios


def read_scen(path: str | Path) -> list[Scenario]:
    """Read a MovingAI ``.scen`` file."""
    p = Path(path)
    return parse_scen(_read(p).decode("utf-8", errors="replace"), str(p))


# ------------------------------------------------------------------------ entry points
def _read(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise InvalidMap(f"{path}: cannot read the file ({exc.strerror or exc})", field="path",
                         value=str(path)) from exc


def map_format(suffix: str, source: str | None = None) -> str:
    """``"yaml"``, ``"image"`` or ``"movingai"`` for a suffix with or without its dot."""
    key = "." + suffix.strip().lower().lstrip(".")
    if key not in FORMATS:
        raise InvalidMap(f"{source or suffix}: unknown map file suffix {suffix or '(none)'!r}; "
                         f"expected one of {', '.join(FORMATS)}", field="suffix", value=suffix)
    return FORMATS[key]


def load_map_bytes(data: bytes, fmt: str, *, image: bytes | None = None,
                   resolution: float | None = None, origin: Origin | None = None,
                   source: str | None = None, max_cells: int = MAX_CELLS) -> GridMap:
    """Load an upload: ``fmt`` is a suffix or file name (``"yaml"``, ``"map.png"``, ``".map"``).

    YAML needs the image bytes in ``image``; ``resolution`` [m/cell] and ``origin`` override the
    file's values (or the defaults 1.0 and (0, 0, 0) for images and MovingAI maps). A map whose
    header (image size, MovingAI ``height``/``width``) declares more than ``max_cells`` cells is
    :class:`MapTooLarge`, raised before its cells are decoded.
    """
    suffix = Path(fmt).suffix or fmt
    name = source or f"<upload {fmt}>"
    kind = map_format(suffix, name)
    if kind == "yaml":
        if image is None:
            raise InvalidMap(f"{name}: a ROS YAML map needs its image", field="image")
        return load_ros_map_bytes(data, image, resolution=resolution, origin=origin, source=name,
                                  max_cells=max_cells)
    if kind == "image":
        return load_image_bytes(data, resolution=resolution, origin=origin, source=name,
                                max_cells=max_cells)
    return load_movingai_bytes(data, resolution=resolution, origin=origin, source=name,
                               max_cells=max_cells)


def load_map(path: str | Path, *, resolution: float | None = None,
             origin: Origin | None = None) -> GridMap:
    """Load a map file chosen by suffix: ``.yaml``/``.yml`` (map_server), ``.pgm``/``.png``,
    ``.map`` (MovingAI). ``resolution`` [m/cell] and ``origin`` override the file's values."""
    p = Path(path)
    kind = map_format(p.suffix, str(p))
    data = _read(p)
    if kind == "yaml":
        doc = parse_ros_yaml(data, str(p))
        return _ros_grid(doc, _read(p.parent / doc.image), resolution, origin, str(p))
    return load_map_bytes(data, p.suffix, resolution=resolution, origin=origin, source=str(p))


# ----------------------------------------------------------------------------- saving
_TRINARY_PIXELS = {100: 0, 0: 254, -1: 128}  # 128: p = 0.498, unknown for any usual thresholds


def _values(grid: GridMap) -> set[int]:
    return {int(v) for v in np.unique(grid.data)}


def _trinary_image(grid: GridMap, path: Path) -> np.ndarray:
    extra = _values(grid) - set(_TRINARY_PIXELS)
    if extra:
        raise InvalidMap(f"{path}: a trinary image holds only -1, 0 and 100, the map has "
                         f"{sorted(extra)[:5]}; save it as .yaml (raw mode)", field="data",
                         value=sorted(extra))
    pixels = np.zeros(grid.shape, dtype=np.uint8)
    for value, pixel in _TRINARY_PIXELS.items():
        pixels[grid.data == value] = pixel
    return pixels[::-1]


def _write_image(pixels: np.ndarray, path: Path) -> None:
    Image.fromarray(np.ascontiguousarray(pixels), mode="L").save(path)


def save_map(grid: GridMap, path: str | Path) -> list[Path]:
    """Write ``grid`` in the format chosen by the suffix and return the files written.

    ``.yaml``/``.yml``: map_server YAML plus ``<stem>.pgm`` next to it, trinary (free 254,
    occupied 0, unknown 128) when the map holds only -1/0/100, else ``mode: raw`` (lossless).
    ``.png``/``.pgm``: the trinary image only (the resolution is not stored). ``.map``: MovingAI,
    only for maps holding 0 and 100 (``.`` and ``@``). Loading the files back gives the same data.
    """
    p = Path(path)
    kind = map_format(p.suffix, str(p))
    if kind == "image":
        _write_image(_trinary_image(grid, p), p)
        return [p]
    if kind == "movingai":
        extra = _values(grid) - {0, 100}
        if extra:
            raise InvalidMap(f"{p}: a MovingAI map holds only 0 and 100, the map has "
                             f"{sorted(extra)[:5]}", field="data", value=sorted(extra))
        rows = np.where(grid.data[::-1] == 0, ord("."), ord("@")).astype(np.uint8)
        body = "\n".join(r.tobytes().decode("ascii") for r in rows)
        p.write_text(f"type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n{body}\n")
        return [p]
    image_path = p.with_suffix(".pgm")
    if _values(grid) <= set(_TRINARY_PIXELS):
        mode, pixels = "trinary", _trinary_image(grid, image_path)
    else:
        mode, pixels = "raw", np.where(grid.data < 0, 255, grid.data).astype(np.uint8)[::-1]
    _write_image(pixels, image_path)
    doc = {"image": image_path.name, "mode": mode, "resolution": grid.resolution,
           "origin": list(grid.origin), "negate": 0,
           "occupied_thresh": ImageParams.occupied_thresh, "free_thresh": ImageParams.free_thresh}
    p.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    return [p, image_path]
