"""A robot's recent odometry poses, for the pose at another message's stamp.

Samples come in stamp order (an older or repeated stamp is refused); the pose at a stamp between
two samples is interpolated linearly (yaw along the shorter arc), after the newest one it is
extrapolated at the newest twist for at most ``max_extrapolation`` [s]; before the oldest kept
sample there is no answer.
"""

from __future__ import annotations

import math

import numpy as np

from link.ros2 import Pose2


class OutOfHistory(LookupError):
    """No pose at the stamp asked for."""


class PoseHistory:
    """The last ``capacity`` poses of one frame in another (e.g. ``base_link`` in ``odom``)."""

    def __init__(self, capacity: int = 256, max_extrapolation: float = 0.25) -> None:
        if capacity < 2:
            raise ValueError(f"capacity must be >= 2, got {capacity}")
        self.capacity = capacity
        self.max_extrapolation = max_extrapolation
        self._data = np.empty((2 * capacity, 4))  # stamp, x, y, yaw
        self._n = 0
        self._twist = (0.0, 0.0)

    def __len__(self) -> int:
        return min(self._n, self.capacity)

    @property
    def newest_stamp(self) -> float | None:
        return float(self._data[self._n - 1, 0]) if self._n else None

    def add(self, stamp: float, pose: Pose2, v: float, omega: float) -> None:
        """Append a sample; raises ``ValueError`` when ``stamp`` [s] is not newer than the
        newest."""
        newest = self.newest_stamp
        if newest is not None and not stamp > newest:
            raise ValueError(f"odometry stamped {stamp:.6f} s is not newer than the previous "
                             f"{newest:.6f} s")
        if self._n == len(self._data):
            self._data[:self.capacity] = self._data[self._n - self.capacity:self._n]
            self._n = self.capacity
        self._data[self._n] = (stamp, pose.x, pose.y, pose.yaw)
        self._n += 1
        self._twist = (v, omega)

    def at(self, stamp: float) -> Pose2:
        """The pose at ``stamp`` [s]; raises :class:`OutOfHistory` with the reason."""
        n = self._n
        if n == 0:
            raise OutOfHistory("no odometry yet")
        data = self._data[max(0, n - self.capacity):n]
        newest = data[-1]
        if stamp >= newest[0]:
            dt = stamp - newest[0]
            if dt > self.max_extrapolation:
                raise OutOfHistory(f"stamped {dt:.3f} s after the newest odometry (at most "
                                   f"{self.max_extrapolation} s)")
            return _advance(Pose2(*newest[1:]), *self._twist, dt)
        if stamp < data[0, 0]:
            raise OutOfHistory(f"stamped {data[0, 0] - stamp:.3f} s before the oldest odometry "
                               f"kept ({len(data)} samples)")
        i = int(np.searchsorted(data[:, 0], stamp, side="right"))
        (t0, x0, y0, a0), (t1, x1, y1, a1) = data[i - 1], data[i]
        f = (stamp - t0) / (t1 - t0)
        return Pose2(float(x0 + f * (x1 - x0)), float(y0 + f * (y1 - y0)),
                     math.remainder(a0 + f * math.remainder(a1 - a0, math.tau), math.tau))


def _advance(pose: Pose2, v: float, omega: float, dt: float) -> Pose2:
    """``pose`` moved on the arc of ``v`` [m/s], ``omega`` [rad/s] for ``dt`` [s]."""
    half = 0.5 * omega * dt
    chord = v * dt * (math.sin(half) / half if half else 1.0)
    return Pose2(pose.x + chord * math.cos(pose.yaw + half),
                 pose.y + chord * math.sin(pose.yaw + half),
                 math.remainder(pose.yaw + omega * dt, math.tau))
