"""``sensor_msgs/LaserScan`` -> obstacle circles in the map frame, in numpy.

Beam ``i`` points at ``angle_min + i * angle_increment`` in the laser frame. A return counts
when ``range_min <= range <= range_max``: ``nan`` (no valid measurement), ``+inf`` (nothing
within range) and ``-inf`` (too close, REP-117) are dropped with the rest. The returns are
moved to the map frame with ``T_map_laser`` and binned on a ``voxel_size`` grid there; the
returns of each occupied cell become one circle: centred on their mean, its radius the larger
of their farthest distance from it (the circle covers every return of the cell) and
``range * sin(angle_increment / 2)`` at the cell's nearest return (half the gap between two
beams there, as the simulated sensor reports a return, so that the circles of neighbouring
beams on one surface meet and nothing slips between them). When more than ``max_obstacles``
cells are occupied, those whose nearest return is nearest to the laser are kept, nearest first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from link.ros2 import Pose2, ScanIn


class AllNaN(ValueError):
    """A scan without one number in its ranges (a sensor reporting no valid measurement)."""


@dataclass(frozen=True)
class ScanObstacles:
    """Obstacle ``circles`` ``(m, 3)`` ``x, y, radius`` [m, map frame] of one scan, from
    ``returns`` valid returns of ``beams``."""

    circles: np.ndarray
    returns: int
    beams: int


class ScanConverter:
    """Converts one robot's scans; keeps the beam directions of the last scan layout."""

    def __init__(self, voxel_size: float = 0.05, max_obstacles: int = 300) -> None:
        if not voxel_size > 0:
            raise ValueError(f"voxel_size must be > 0 m, got {voxel_size!r}")
        if max_obstacles < 1:
            raise ValueError(f"max_obstacles must be >= 1, got {max_obstacles!r}")
        self.voxel_size = float(voxel_size)
        self.max_obstacles = int(max_obstacles)
        self._layout: tuple[float, float, int] | None = None
        self._cos = self._sin = np.empty(0)

    def _directions(self, scan: ScanIn) -> tuple[np.ndarray, np.ndarray]:
        layout = (scan.angle_min, scan.angle_increment, len(scan.ranges))
        if layout != self._layout:
            angles = scan.angle_min + scan.angle_increment * np.arange(len(scan.ranges))
            self._cos, self._sin, self._layout = np.cos(angles), np.sin(angles), layout
        return self._cos, self._sin

    def convert(self, scan: ScanIn, map_laser: Pose2) -> ScanObstacles:
        """The obstacles of ``scan`` taken by the laser at ``map_laser`` (``T_map_laser``);
        raises :class:`AllNaN` when no range is a number."""
        ranges = scan.ranges
        valid = (ranges >= scan.range_min) & (ranges <= scan.range_max)
        k = int(np.count_nonzero(valid))
        if k == 0:
            if np.isnan(ranges).all():
                raise AllNaN(f"all {len(ranges)} ranges are NaN: no valid measurement")
            return ScanObstacles(np.empty((0, 3)), 0, len(ranges))
        cos, sin = self._directions(scan)
        r = ranges[valid].astype(np.float64)
        lx, ly = r * cos[valid], r * sin[valid]
        c, s = math.cos(map_laser.yaw), math.sin(map_laser.yaw)
        x = map_laser.x + c * lx - s * ly
        y = map_laser.y + s * lx + c * ly
        v = self.voxel_size
        cells = (np.floor(x / v).astype(np.int64) << 32) + (
            np.floor(y / v).astype(np.int64) & 0xFFFFFFFF)
        order = np.argsort(cells, kind="stable")
        x, y, r, cells = x[order], y[order], r[order], cells[order]
        starts = np.flatnonzero(np.r_[True, cells[1:] != cells[:-1]])
        count = np.diff(np.r_[starts, len(cells)])
        cx = np.add.reduceat(x, starts) / count
        cy = np.add.reduceat(y, starts) / count
        group = np.repeat(np.arange(len(starts)), count)
        spread = np.maximum.reduceat(np.hypot(x - cx[group], y - cy[group]), starts)
        nearest = np.minimum.reduceat(r, starts)
        radius = np.maximum(spread, nearest * math.sin(0.5 * abs(scan.angle_increment)))
        keep = np.argsort(nearest, kind="stable")[:self.max_obstacles]
        circles = np.column_stack([cx[keep], cy[keep], radius[keep]])
        return ScanObstacles(circles, k, len(ranges))
