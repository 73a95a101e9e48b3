"""A simulated planar range sensor (a 2-D lidar) mounted at the robot's centre.

``n_beams`` rays spread evenly over the field of view ``fov`` centred on the heading (a full
circle when ``fov`` is 2 pi, without a duplicated beam) are cast exactly against the occupied cell
squares of the grid (every crossing of a cell boundary along the ray is visited, no sampling) and
against the circular obstacles, up to ``max_range``. Beyond the map there is nothing to hit.

The sensor reports every return, known walls included, as a small circular :class:`Obstacle`
centred on the return, of radius ``range * sin(spacing / 2)`` (``spacing``: the angle between
neighbouring beams), so that the circles of neighbouring returns on one surface meet and nothing
slips between two beams; the controller and the navigator learn of the obstacles the map does not
have only this way. With ``velocities`` it also reports the velocity of what each beam hit (zero
for the map), as a tracking LiDAR or a simulator's ground truth would; a plain scan reports none.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from service.core import GridMap, InvalidOptions, Obstacle


@dataclass(frozen=True)
class SensorOptions:
    """max_range: [m]; fov: field of view [rad] in (0, 2 pi]; n_beams: number of rays;
    range_noise_std: Gaussian noise on each measured range [m]; seed: of the noise RNG;
    velocities: report the velocity [m/s] of what each beam hit (module docstring)."""

    max_range: float = 3.0
    fov: float = math.tau
    n_beams: int = 90
    range_noise_std: float = 0.0
    seed: int = 0
    velocities: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_range) and self.max_range > 0):
            raise InvalidOptions(f"max_range must be > 0 m, got {self.max_range!r}",
                                 field="max_range", value=self.max_range)
        if not (0 < self.fov <= math.tau + 1e-12):
            raise InvalidOptions(f"fov must be in (0, 2 pi] rad, got {self.fov!r}", field="fov",
                                 value=self.fov)
        if not (isinstance(self.n_beams, int) and self.n_beams >= 1):
            raise InvalidOptions(f"n_beams must be an integer >= 1, got {self.n_beams!r}",
                                 field="n_beams", value=self.n_beams)
        if not (math.isfinite(self.range_noise_std) and self.range_noise_std >= 0):
            raise InvalidOptions(f"range_noise_std must be >= 0 m, got {self.range_noise_std!r}",
                                 field="range_noise_std", value=self.range_noise_std)


@dataclass(frozen=True)
class Scan:
    """One sweep: beam ``angles`` [rad] in the world frame, ``ranges`` [m] (``inf`` = no return
    within range), the world ``points`` ``(K, 2)`` of the returns and their ``radii`` ``(K,)``
    [m] (see the module docstring) and their ``velocities`` ``(K, 2)`` [m/s] (zero unless the
    sensor reports them)."""

    angles: np.ndarray
    ranges: np.ndarray
    points: np.ndarray
    radii: np.ndarray
    velocities: np.ndarray

    def obstacles(self) -> list[Obstacle]:
        """The returns as small circular obstacles (with their velocities)."""
        return [Obstacle(float(x), float(y), float(r), float(vx), float(vy))
                for (x, y), r, (vx, vy) in zip(self.points, self.radii, self.velocities,
                                               strict=True)]


def cast_grid(grid: GridMap, origin: tuple[float, float], angles: np.ndarray,
              max_range: float) -> np.ndarray:
    """Exact distance [m] along each ray from world ``origin`` to the first occupied cell square
    (``inf`` when none within ``max_range``; 0 when the origin is inside an obstacle)."""
    res = grid.resolution
    g = (np.asarray(origin, dtype=float) - np.array(grid.origin[:2])) / res
    reach = max_range / res
    d = np.column_stack([np.cos(angles), np.sin(angles)])
    n_cross = int(math.ceil(reach)) + 1
    steps = np.arange(n_cross, dtype=float)
    params = [np.zeros((len(angles), 1))]
    for axis in (0, 1):
        comp = d[:, axis:axis + 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            first = np.where(comp > 0, np.floor(g[axis]) + 1, np.ceil(g[axis]) - 1)
            lines = first + np.sign(comp) * steps
            t = np.where(comp != 0, (lines - g[axis]) / comp, np.inf)
        params.append(np.where(t > 0, t, np.inf))
    t = np.sort(np.concatenate(params, axis=1), axis=1)
    t = np.where(t <= reach, t, np.inf)
    t_next = np.concatenate([t[:, 1:], np.full((len(angles), 1), np.inf)], axis=1)
    mid = np.where(np.isfinite(t_next), 0.5 * (t + t_next), t + 1e-6)
    valid = np.isfinite(t)
    px = g[0] + d[:, :1] * np.where(valid, mid, 0.0)
    py = g[1] + d[:, 1:] * np.where(valid, mid, 0.0)
    cx, cy = np.floor(px).astype(np.int64), np.floor(py).astype(np.int64)
    inside = valid & (cx >= 0) & (cx < grid.width) & (cy >= 0) & (cy < grid.height)
    occ = np.zeros_like(inside)
    occ[inside] = grid.occupied[cy[inside], cx[inside]]
    first_hit = np.argmax(occ, axis=1)
    rows = np.arange(len(angles))
    return np.where(occ[rows, first_hit], t[rows, first_hit] * res, np.inf)


def cast_circles(origin: tuple[float, float], angles: np.ndarray,
                 circles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance [m] along each ray to the first circle ``(M, 3)`` ``x, y, radius`` it meets
    (``inf`` when none; 0 when the origin is inside one) and that circle's index."""
    if len(circles) == 0:
        return np.full(len(angles), np.inf), np.zeros(len(angles), dtype=np.int64)
    d = np.column_stack([np.cos(angles), np.sin(angles)])
    rel = circles[:, :2] - np.asarray(origin, dtype=float)
    b = d @ rel.T
    c = (rel ** 2).sum(axis=1) - circles[:, 2] ** 2
    disc = b ** 2 - c
    with np.errstate(invalid="ignore"):
        near = b - np.sqrt(disc)
    t = np.where(c <= 0, 0.0, np.where((disc >= 0) & (near >= 0), near, np.inf))
    first = np.argmin(t, axis=1)
    return t[np.arange(len(angles)), first], first


class RangeSensor:
    """Casts :class:`SensorOptions` beams from a robot pose."""

    def __init__(self, options: SensorOptions | None = None) -> None:
        self.options = options or SensorOptions()
        o = self.options
        full = o.fov >= math.tau - 1e-9
        self._offsets = (np.linspace(-math.pi, math.pi, o.n_beams, endpoint=False) if full
                         else np.linspace(-o.fov / 2, o.fov / 2, o.n_beams)
                         if o.n_beams > 1 else np.zeros(1))
        self._rng = np.random.default_rng(o.seed)
        self.spacing = (math.tau / o.n_beams if full
                        else o.fov / (o.n_beams - 1) if o.n_beams > 1 else 0.0)

    def scan(self, grid: GridMap, pose: tuple[float, float, float],
             obstacles: Sequence[Obstacle] = ()) -> Scan:
        """Sweep from ``pose`` (x [m], y [m], theta [rad]) among ``grid`` and the circles
        ``obstacles`` (their current positions)."""
        o = self.options
        origin = (float(pose[0]), float(pose[1]))
        angles = float(pose[2]) + self._offsets
        circles = np.array([(ob.x, ob.y, ob.radius, ob.vx, ob.vy) for ob in obstacles],
                           dtype=float).reshape(-1, 5)
        to_grid = cast_grid(grid, origin, angles, o.max_range)
        to_circle, which = cast_circles(origin, angles, circles[:, :3])
        ranges = np.minimum(to_grid, to_circle)
        velocities = np.zeros((len(angles), 2))
        if o.velocities and len(circles):
            on_circle = to_circle < to_grid
            velocities[on_circle] = circles[which[on_circle], 3:5]
        if o.range_noise_std > 0:
            ranges = np.maximum(ranges + self._rng.normal(0.0, o.range_noise_std, len(ranges)), 0.0)
        ranges = np.where(ranges <= o.max_range, ranges, np.inf)
        hit = np.isfinite(ranges)
        points = np.column_stack([origin[0] + ranges[hit] * np.cos(angles[hit]),
                                  origin[1] + ranges[hit] * np.sin(angles[hit])])
        return Scan(angles, ranges, points, ranges[hit] * math.sin(0.5 * self.spacing),
                    velocities[hit])
