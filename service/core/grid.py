"""Occupancy grid following ``nav_msgs/OccupancyGrid`` semantics.

* ``data`` is an ``int8`` array of shape ``(height, width)``; row 0 is the *bottom* row, so cell
  ``(x, y)`` is ``data[y, x]``; ``-1`` is unknown and ``0..100`` the occupancy probability.
* ``resolution`` [m/cell]; ``origin`` = world ``(x [m], y [m], yaw [rad])`` of the lower-left
  corner of cell ``(0, 0)``. Only ``yaw == 0`` is supported for now.
* A cell is an obstacle when ``data >= occupied_thresh`` (map_server's 0.65 -> 65) or when it is
  unknown and ``unknown_is_occupied`` (the default).

Clearance: an obstacle is the square of its cell.

* ``exact_clearance`` is the exact Euclidean distance from each cell centre to the nearest
  obstacle square: the nearest point of a square to a cell centre has integer or half-integer
  coordinates, so an EDT on the half-cell lattice is exact there.
* Inflation (``blocked(radius)``) blocks every cell whose exact clearance is below the inflation
  radius ``robot_radius + safety_margin`` [m]. A free cell is always at least half a cell from
  any square, so a radius of at most half a cell blocks nothing but the obstacles themselves
  (and then needs no distance transform at all).
* Why exact matters: a search step joins two cell centres, and with no corner cutting it lies in
  the box of at most four free cells. The distance to an axis-aligned square is smallest over
  such a box at one of its corners, so every step of a search path keeps the inflation radius
  exactly, not just its cell centres.
* ``clearance`` is the cheaper face distance used by the controller's lookups: centre EDT minus
  half a cell, exact against faces and at most ``(sqrt(2) - 1) / 2`` cell optimistic next to a
  lone corner.

Derived grids (``with_discs``): a re-plan writes a few discs into a copy of a big grid, plans on
it and drops it. Its fields are derived from the parent's, to the same values as a grid built
from scratch, by a distance transform of a window around the new obstacle cells only: a cell
farther than ``m`` from every new cell keeps the parent's value when the parent's value is at
most ``m`` (the windowed fields), and for ``blocked(r)`` only the cells within ``r`` of a new
square can change. scipy's EDT holds the GIL for its whole run (18 ms for the half-cell lattice
of the 30 m x 20 m warehouse at 0.1 m on this 2-core machine, 1.8 ms for its centre EDT): a
re-plan thread's full-map transforms stalled the control loop thread that long; a window around
a few remembered discs takes a fraction of a millisecond.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cached_property
from typing import Any, TypeVar

import numpy as np
from numba import njit
from scipy import ndimage

from .errors import InvalidMap
from .jps import scattered_dead_ends
from .jumptable import paying_table

MAX_CELLS = 64_000_000
JUMP_TABLES = 2
"""Jump tables a grid keeps (8 bytes per cell each), the most recently built ones."""
_FAR = float(2**62)
_T = TypeVar("_T")


def _kept(cache: dict[float, _T], key: float, size: int, build: Callable[[], _T]) -> _T:
    """``cache[key]``, built by ``build`` at the first call and kept; the oldest entry is
    dropped when ``size`` are kept already."""
    if key not in cache:
        value = build()
        if len(cache) >= size:
            cache.pop(next(iter(cache)))
        cache[key] = value
    return cache[key]


class GridMap:
    """An occupancy grid with cached distance fields. Treat instances as immutable."""

    def __init__(
        self,
        data: np.ndarray,
        resolution: float = 1.0,
        origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
        *,
        occupied_thresh: int = 65,
        unknown_is_occupied: bool = True,
    ) -> None:
        arr = np.asarray(data)
        if arr.dtype != np.int8:
            raise InvalidMap(f"map data must be int8, got {arr.dtype}", field="data",
                             value=str(arr.dtype))
        if arr.ndim != 2:
            raise InvalidMap(f"map data must be 2-D (height, width), got shape {arr.shape}",
                             field="data", value=arr.shape)
        if arr.shape[0] == 0 or arr.shape[1] == 0:
            raise InvalidMap(f"map is empty: shape {arr.shape}", field="data", value=arr.shape)
        if arr.size > MAX_CELLS:
            raise InvalidMap(f"map has {arr.size} cells, more than {MAX_CELLS}", field="data",
                             value=arr.size)
        if arr.min() < -1 or arr.max() > 100:
            raise InvalidMap("map values must be -1 (unknown) or 0..100", field="data",
                             value=(int(arr.min()), int(arr.max())))
        res = float(resolution)
        if not np.isfinite(res) or res <= 0:
            raise InvalidMap(f"resolution must be a positive finite number, got {resolution!r}",
                             field="resolution", value=resolution)
        if len(origin) != 3 or not all(np.isfinite(float(v)) for v in origin):
            raise InvalidMap(f"origin must be three finite numbers (x, y, yaw), got {origin!r}",
                             field="origin", value=origin)
        if float(origin[2]) != 0.0:
            raise InvalidMap("only origin yaw 0 is supported", field="origin.yaw", value=origin[2])
        if not 0 <= int(occupied_thresh) <= 101:
            raise InvalidMap("occupied_thresh must be in 0..101", field="occupied_thresh",
                             value=occupied_thresh)
        self.data = np.ascontiguousarray(arr)
        self.data.setflags(write=False)
        self.resolution = res
        self.origin = (float(origin[0]), float(origin[1]), float(origin[2]))
        self.occupied_thresh = int(occupied_thresh)
        self.unknown_is_occupied = bool(unknown_is_occupied)
        self._blocked_cache: dict[float, np.ndarray] = {}
        self._jump_tables: dict[float, np.ndarray | None] = {}
        self._dead_ends: dict[float, np.ndarray | None] = {}
        self._parent: GridMap | None = None  # with_discs: the grid this one's fields derive from
        self._held: tuple[tuple[object, ...], int] = ((), 0)  # held_bytes' stamp and count

    # ----------------------------------------------------------------- shape
    @property
    def height(self) -> int:
        return int(self.data.shape[0])

    @property
    def width(self) -> int:
        return int(self.data.shape[1])

    @property
    def shape(self) -> tuple[int, int]:
        return self.height, self.width

    @property
    def size_m(self) -> tuple[float, float]:
        """World extent ``(width [m], height [m])``."""
        return self.width * self.resolution, self.height * self.resolution

    # ------------------------------------------------------------ frames
    def world_to_cell(self, x: float | np.ndarray, y: float | np.ndarray) -> tuple[Any, Any]:
        """World ``(x, y)`` [m] -> cell indices ``(cx, cy)`` (may lie outside the map)."""
        if isinstance(x, (float, int)) and isinstance(y, (float, int)):
            return self._point_to_cell(float(x), float(y))
        with np.errstate(over="ignore", invalid="ignore"):
            fx = np.floor((np.asarray(x, dtype=float) - self.origin[0]) / self.resolution)
            fy = np.floor((np.asarray(y, dtype=float) - self.origin[1]) / self.resolution)
        # Far-away or non-finite points map to a sentinel far outside any map, never wrap around.
        cx = np.nan_to_num(np.clip(fx, -_FAR, _FAR), nan=-_FAR).astype(np.int64)
        cy = np.nan_to_num(np.clip(fy, -_FAR, _FAR), nan=-_FAR).astype(np.int64)
        if cx.ndim == 0:
            return int(cx), int(cy)
        return cx, cy

    def _point_to_cell(self, x: float, y: float) -> tuple[int, int]:
        """:meth:`world_to_cell` of one point in plain floats: the same cell (the same float64
        arithmetic, the same sentinels) at about 1 us instead of the array path's 36 us (its
        ``nan_to_num`` and ``clip``), a tenth of a small map's plan."""
        fx = (x - self.origin[0]) / self.resolution  # may overflow to +-inf: clamped below
        fy = (y - self.origin[1]) / self.resolution
        return (-int(_FAR) if math.isnan(fx) else math.floor(min(max(fx, -_FAR), _FAR)),
                -int(_FAR) if math.isnan(fy) else math.floor(min(max(fy, -_FAR), _FAR)))

    def cell_to_world(self, cx: int | np.ndarray, cy: int | np.ndarray) -> tuple[Any, Any]:
        """Cell indices -> world ``(x, y)`` [m] of the cell centre (floats accepted)."""
        x = self.origin[0] + (np.asarray(cx, dtype=float) + 0.5) * self.resolution
        y = self.origin[1] + (np.asarray(cy, dtype=float) + 0.5) * self.resolution
        if x.ndim == 0:
            return float(x), float(y)
        return x, y

    def cells_to_world(self, cells: np.ndarray) -> np.ndarray:
        """``(N, 2)`` array of ``(cx, cy)`` (ints or floats) -> ``(N, 2)`` world points [m]."""
        c = np.asarray(cells, dtype=float).reshape(-1, 2)
        # cell_to_world's arithmetic on both columns at once (a plan converts three polylines)
        out: np.ndarray = (c + 0.5) * self.resolution + self.origin[:2]
        return out

    def world_to_grid(self, points: np.ndarray) -> np.ndarray:
        """``(N, 2)`` world points [m] -> continuous grid coordinates (cell centres are
        integers)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        return np.asarray((p - np.array(self.origin[:2])) / self.resolution - 0.5)

    def contains_cell(self, cx: int, cy: int) -> bool:
        return 0 <= cx < self.width and 0 <= cy < self.height

    # ------------------------------------------------------- occupancy
    @cached_property
    def occupied(self) -> np.ndarray:
        """Boolean ``(height, width)`` array of obstacle cells (before inflation)."""
        occ = self.data >= self.occupied_thresh
        if self.unknown_is_occupied:
            occ |= self.data < 0
        occ.setflags(write=False)
        return occ

    @cached_property
    def centre_distance(self) -> np.ndarray:
        """Exact EDT [m] from each cell centre to the nearest obstacle cell centre (0 on obstacles,
        ``inf`` everywhere when the map has no obstacle)."""
        return self._field("centre_distance", _centre_field, 1.0)

    @cached_property
    def clearance(self) -> np.ndarray:
        """Clearance [m] of each cell centre: distance to the nearest obstacle face (0 on
        obstacles)."""
        clr = np.where(self.occupied, 0.0, self.centre_distance - 0.5 * self.resolution)
        clr.setflags(write=False)
        return clr

    @cached_property
    def exact_clearance(self) -> np.ndarray:
        """Exact distance [m] from each cell centre to the nearest obstacle square (0 on
        obstacles, ``inf`` when the map has none): an EDT on the half-cell lattice."""
        return self._field("exact_clearance", _square_field, 0.5)

    def _field(self, name: str, field: Callable[[np.ndarray, float], np.ndarray],
               gap: float) -> np.ndarray:
        """The field ``name`` (read-only): :meth:`_derived` from the parent's where it can be,
        else ``field`` of the whole obstacle mask."""
        out = self._derived(name, field, gap)
        if out is None:
            out = field(self.occupied, self.resolution)
        out.setflags(write=False)
        return out

    @cached_property
    def _fresh(self) -> np.ndarray:
        """The obstacle cells this grid has and its parent (``with_discs``) has not (computed
        once: every derived field of a re-plan's grid starts from them)."""
        assert self._parent is not None
        fresh = np.asarray(self.occupied & ~self._parent.occupied)
        fresh.setflags(write=False)
        return fresh

    def _derived(self, name: str, field: Callable[[np.ndarray, float], np.ndarray],
                 gap: float) -> np.ndarray | None:
        """The field ``name`` [m] (``centre_distance`` or ``exact_clearance``, computed from an
        obstacle mask by ``field``) as the parent's, lowered in a window around the new obstacle
        cells to ``field`` of those; ``None`` when this grid has no parent or the window would be
        most of the map. A cell outside the new cells' box grown by ``reach`` cells is at least
        ``reach + gap`` cells from them (``gap``: 1 to their centres, 0.5 to their squares), so
        the window reaches as far as the parent's largest value: beyond, the parent's is less."""
        if self._parent is None:
            return None
        parent = getattr(self._parent, name)
        fresh = self._fresh
        if not fresh.any():
            return np.array(parent)
        if not np.isfinite(parent).all():  # the parent has no obstacle: the window is the map
            return None
        reach = math.ceil(float(parent.max()) / self.resolution - gap)
        box = _window(fresh, max(reach, 0))
        if box is None:
            return None
        out = np.array(parent)
        out[box] = np.minimum(parent[box], field(fresh[box], self.resolution))
        return out

    def blocked(self, radius: float = 0.0) -> np.ndarray:
        """Cells a robot centre may not occupy: obstacles plus every cell whose exact clearance
        is below ``radius`` [m]."""
        r = float(radius)
        if not np.isfinite(r) or r < 0:
            raise ValueError(f"inflation radius must be finite and >= 0, got {radius!r}")
        return _kept(self._blocked_cache, r, 8, lambda: self._read_only_inflated(r))

    def _read_only_inflated(self, r: float) -> np.ndarray:
        """:meth:`_inflated` as a contiguous read-only array (for :meth:`blocked`)."""
        out = np.ascontiguousarray(self._inflated(r))
        out.setflags(write=False)
        return out

    def jump_table(self, radius: float = 0.0) -> np.ndarray | None:
        """The JPS+ table of ``blocked(radius)`` (:mod:`service.core.jumptable`), built at the
        first call and kept (at most :data:`JUMP_TABLES`, 8 bytes per cell each: 128 MB for a
        4000x4000 map); None where jumps are too short for it to pay
        (:func:`~service.core.jumptable.paying_table`: random-like maps; then only that is
        kept) and on
        a grid derived by :meth:`with_discs`: a re-plan's grid serves one search, cheaper than
        the table's build (a pass over the whole map: 30-42 ms per million cells on the 2-core
        bench machine at load 15, 0.5 s for 4000x4000). The first jps plan on a stored map pays
        the build, the later ones reuse it."""
        if self._parent is not None:
            return None
        r = float(radius)
        return _kept(self._jump_tables, r, JUMP_TABLES, lambda: paying_table(self.blocked(r)))

    def dead_ends(self, radius: float = 0.0) -> np.ndarray | None:
        """The dead ends of ``blocked(radius)`` (:mod:`service.core.deadends`, 1 byte per cell)
        where the weighted search runs A* on them (a scattered map:
        :func:`~service.core.jps.scattered_dead_ends`), else None; built at the first call and
        kept like :meth:`jump_table`; None on a grid derived by :meth:`with_discs`."""
        if self._parent is not None:
            return None
        r = float(radius)
        return _kept(self._dead_ends, r, JUMP_TABLES, lambda: scattered_dead_ends(self.blocked(r)))

    @property
    def held_bytes(self) -> int:
        """Bytes of the arrays this grid holds now: its data and every field, inflated grid and
        jump table built so far (each array counted once; they are built lazily, so this grows
        with use). Counted again only when one was built since (about 1 us otherwise)."""
        kept = [t for t in (*self._jump_tables.values(), *self._dead_ends.values())
                if t is not None]
        stamp = (len(self.__dict__), tuple(self._blocked_cache), tuple(id(t) for t in kept))
        if stamp != self._held[0]:
            arrays = [v for v in self.__dict__.values() if isinstance(v, np.ndarray)]
            arrays += self._blocked_cache.values()
            arrays += kept
            self._held = (stamp, sum({id(a): a.nbytes for a in arrays}.values()))
        return self._held[1]

    def _inflated(self, r: float, full: bool = False) -> np.ndarray:
        """``blocked(r)`` computed: from the parent's and the squares of the new cells within
        ``r`` [m] (a window around them) when this grid has a parent, else (or ``full``) from
        the exact clearance."""
        if r <= 0.5 * self.resolution:
            return self.occupied
        if full or self._parent is None or "exact_clearance" in self.__dict__:
            return np.asarray(self.occupied | (self.exact_clearance < r))
        fresh = self._fresh
        out = np.asarray(self._parent.blocked(r) | self.occupied)
        box = _window(fresh, int(math.ceil(r / self.resolution - 0.5)))
        if box is None:
            return out if not fresh.any() else self._inflated(r, full=True)
        out[box] |= _square_field(fresh[box], self.resolution) < r
        return out

    def clearance_at(self, points: np.ndarray) -> np.ndarray:
        """Clearance [m] at world points ``(N, 2)``: bilinear interpolation of the cell clearance,
        0 inside obstacle cells and outside the map, 1e9 on a map without obstacles."""
        g = self.world_to_grid(points)
        clr = self.clearance
        h, w = clr.shape
        x = np.clip(g[:, 0], 0.0, w - 1.0)
        y = np.clip(g[:, 1], 0.0, h - 1.0)
        x0 = np.minimum(np.floor(x).astype(np.int64), max(w - 2, 0))
        y0 = np.minimum(np.floor(y).astype(np.int64), max(h - 2, 0))
        x1 = np.minimum(x0 + 1, w - 1)
        y1 = np.minimum(y0 + 1, h - 1)
        fx, fy = x - x0, y - y0
        corners = np.stack([clr[y0, x0], clr[y0, x1], clr[y1, x0], clr[y1, x1]])
        corners = np.minimum(corners, 1e9)  # an obstacle-free map has infinite clearance
        val = (corners[0] * (1 - fx) * (1 - fy) + corners[1] * fx * (1 - fy)
               + corners[2] * (1 - fx) * fy + corners[3] * fx * fy)
        cx, cy = self.world_to_cell(points[:, 0], points[:, 1])
        inside = (cx >= 0) & (cx < w) & (cy >= 0) & (cy < h)
        out = np.zeros(len(g))
        occ = np.ones(len(g), dtype=bool)
        occ[inside] = self.occupied[cy[inside], cx[inside]]
        out[~occ] = val[~occ]
        return out

    # ------------------------------------------------------- derived maps
    def with_discs(self, discs: np.ndarray) -> GridMap:
        """A copy with extra obstacles: ``discs`` is ``(N, 3)`` of world ``x, y, radius`` [m];
        every cell whose square meets a disc becomes occupied (100)."""
        data = self.data.copy()
        _paint_discs(data, self.origin[0], self.origin[1], self.resolution,
                     np.ascontiguousarray(np.asarray(discs, dtype=np.float64).reshape(-1, 3)))
        child = GridMap(data, self.resolution, self.origin, occupied_thresh=self.occupied_thresh,
                        unknown_is_occupied=self.unknown_is_occupied)
        child._parent = self._parent or self  # one level: a grandchild derives from the root
        return child

    def __repr__(self) -> str:
        return (f"GridMap({self.width}x{self.height}, resolution={self.resolution}, "
                f"origin={self.origin})")


def _centre_field(occ: np.ndarray, resolution: float) -> np.ndarray:
    """Exact distance [m] from each cell centre to the nearest centre of an ``occ`` cell
    (``inf`` everywhere when there is none)."""
    if not occ.any():
        return np.full(occ.shape, np.inf)
    return np.asarray(ndimage.distance_transform_edt(~occ) * resolution)


def _square_field(occ: np.ndarray, resolution: float) -> np.ndarray:
    """Exact distance [m] from each cell centre to the nearest square of an ``occ`` cell
    (``inf`` when there is none): an EDT on the half-cell lattice."""
    if not occ.any():
        return np.full(occ.shape, np.inf)
    h, w = occ.shape
    lattice = np.zeros((2 * h + 1, 2 * w + 1), dtype=bool)
    for dy in range(3):  # a square covers the 3x3 lattice points around its centre
        for dx in range(3):
            lattice[dy:dy + 2 * h:2, dx:dx + 2 * w:2] |= occ
    return np.asarray(ndimage.distance_transform_edt(~lattice)[1::2, 1::2] * (0.5 * resolution))


_MAX_WINDOW = 0.5
"""A window over more than this share of the map is not worth it: the whole map is computed."""


def _window(cells: np.ndarray, reach: int) -> tuple[slice, slice] | None:
    """The box of the ``True`` cells of ``cells`` grown by ``reach`` cells on every side
    (clipped to the map); ``None`` when there is none or it covers more than
    :data:`_MAX_WINDOW` of the map."""
    ys = np.flatnonzero(cells.any(axis=1))
    if ys.size == 0:
        return None
    xs = np.flatnonzero(cells.any(axis=0))
    h, w = cells.shape
    y0, y1 = max(int(ys[0]) - reach, 0), min(int(ys[-1]) + reach + 1, h)
    x0, x1 = max(int(xs[0]) - reach, 0), min(int(xs[-1]) + reach + 1, w)
    if (y1 - y0) * (x1 - x0) > _MAX_WINDOW * h * w:
        return None
    return slice(y0, y1), slice(x0, x1)


@njit(cache=True, nogil=True)
def _paint_discs(data: np.ndarray, ox: float, oy: float, res: float, discs: np.ndarray) -> None:
    """Set to 100 every cell of ``data`` whose square meets one of ``discs`` ``(N, 3)`` (world
    ``x, y, radius`` [m]; one with a non-finite centre or a NaN radius meets nothing, an
    infinite radius every cell); ``(ox, oy)`` the map's origin [m]."""
    h, w = data.shape
    for k in range(discs.shape[0]):
        x, y, r = discs[k, 0], discs[k, 1], discs[k, 2]
        if not (np.isfinite(x) and np.isfinite(y)) or np.isnan(r):
            continue
        x0 = max(np.floor(max((x - r - ox) / res, -1.0)), 0.0)
        x1 = min(np.floor(min((x + r - ox) / res, float(w))), w - 1.0)
        y0 = max(np.floor(max((y - r - oy) / res, -1.0)), 0.0)
        y1 = min(np.floor(min((y + r - oy) / res, float(h))), h - 1.0)
        for cy in range(int(y0), int(y1) + 1):
            lo_y = oy + cy * res
            ny = min(max(y, lo_y), lo_y + res)
            for cx in range(int(x0), int(x1) + 1):
                lo_x = ox + cx * res
                nx = min(max(x, lo_x), lo_x + res)
                if (nx - x) ** 2 + (ny - y) ** 2 <= r * r:
                    data[cy, cx] = 100
