"""Following the global path: the route (waypoints and the distance remaining along them), the
rotation shim and the checks that tell a blocked way.

* Rotation shim (after Nav2's ``RotationShimController``): while the current key point is more
  than ``rotate_threshold`` off the heading (and farther than the switching radius), the robot
  brakes and rotates in place towards it until within ``align_tolerance``, then DWA drives on;
  this turns into narrow openings that an arc at speed would overshoot.
* Blocked: no admissible command for ``blocked_timeout`` (``NO_ADMISSIBLE_COMMAND``), the robot
  within ``progress_distance`` of a reference pose for ``progress_timeout`` (``NO_PROGRESS``,
  stuck), or the distance remaining not improved on its best by ``progress_distance`` for
  ``oscillation_timeout`` (``OSCILLATION``: moving without getting closer).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..types import RobotState
from .codes import NavReason
from .motion import wrap


class Route:
    """The waypoints ``(N, 2)`` being followed and the distance remaining along them [m]."""

    def __init__(self, waypoints: np.ndarray) -> None:
        self.waypoints = waypoints
        seg = np.hypot(*np.diff(waypoints, axis=0).T) if len(waypoints) > 1 else np.zeros(0)
        self._suffix = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])

    def remaining(self, state: RobotState, index: int) -> float:
        """From ``state`` to waypoint ``index``, then along the rest."""
        i = min(index, len(self.waypoints) - 1)
        wx, wy = self.waypoints[i]
        return math.hypot(wx - state.x, wy - state.y) + float(self._suffix[i])

    def blocked_by(self, state: RobotState, index: int, circles: np.ndarray,
                   clearance: float) -> bool:
        """Whether a circle ``(x, y, radius)`` of ``circles`` ``(N, 3)`` comes nearer than
        ``clearance`` [m] to the rest of the route (from ``state`` through waypoint ``index``
        to the end)."""
        if len(circles) == 0:
            return False
        return bool(_blocked(state.x, state.y, self.waypoints[min(index, len(self.waypoints) - 1):],
                             np.ascontiguousarray(circles, dtype=float), clearance))

    def heading(self, state: RobotState, radius: float, index: int = 1) -> float:
        """Bearing to the first waypoint from ``index`` on (the current key point) farther than
        ``radius`` [m] (the goal at the end). Never the first waypoint of a longer route: that is
        where the plan began, behind a robot that has moved on (pointing back at it once the
        robot was a switching radius away from it, it turned escapes and recovery spins away
        from the goal)."""
        rest = self.waypoints[min(max(index, 1), len(self.waypoints) - 1):]
        d = np.hypot(rest[:, 0] - state.x, rest[:, 1] - state.y)
        ahead = np.nonzero(d > radius)[0]
        i = int(ahead[0]) if ahead.size else len(rest) - 1
        return math.atan2(rest[i, 1] - state.y, rest[i, 0] - state.x)


@njit(cache=True)
def _blocked(x: float, y: float, rest: np.ndarray, circles: np.ndarray,
             clearance: float) -> bool:
    """:meth:`Route.blocked_by`: whether a circle ``(N, 3+)`` comes nearer than ``clearance``
    [m] to the polyline from ``(x, y)`` through the waypoints ``rest`` ``(M, 2)`` (each point
    projected onto each segment, clipped to its ends; the first hit ends the search)."""
    for s in range(rest.shape[0]):
        ax, ay = (x, y) if s == 0 else (rest[s - 1, 0], rest[s - 1, 1])
        bx, by = rest[s, 0] - ax, rest[s, 1] - ay
        length2 = max(bx * bx + by * by, 1e-12)
        for i in range(circles.shape[0]):
            rx, ry = circles[i, 0] - ax, circles[i, 1] - ay
            t = min(max((rx * bx + ry * by) / length2, 0.0), 1.0)
            if math.hypot(rx - t * bx, ry - t * by) - circles[i, 2] < clearance:
                return True
    return False


class RotationShim:
    """Whether to rotate in place towards the local goal (module docstring); ``takeovers``
    counts the starts of such rotations."""

    def __init__(self, threshold: float | None, tolerance: float, radius: float) -> None:
        self.threshold = threshold
        self.tolerance = tolerance
        self.radius = radius
        self.rotating = False
        self.takeovers = 0

    def error(self, state: RobotState, target: tuple[float, float]) -> float | None:
        """The heading error [rad] to rotate away, or ``None`` when DWA drives."""
        if self.threshold is None or math.hypot(target[0] - state.x,
                                                target[1] - state.y) <= self.radius:
            self.rotating = False
            return None
        err = wrap(math.atan2(target[1] - state.y, target[0] - state.x) - state.theta)
        was = self.rotating
        self.rotating = abs(err) > (self.tolerance if was else self.threshold)
        if self.rotating and not was:
            self.takeovers += 1
        return err if self.rotating else None


class ProgressMonitor:
    """The blocked checks of the module docstring."""

    def __init__(self, progress_distance: float, progress_timeout: float,
                 oscillation_timeout: float, blocked_timeout: float) -> None:
        self.distance = progress_distance
        self.timeout = progress_timeout
        self.oscillation_timeout = oscillation_timeout
        self.blocked_timeout = blocked_timeout
        self._blocked_since: float | None = None
        self._ref = (0.0, 0.0, 0.0)
        self._best = (math.inf, 0.0)

    def reset(self, state: RobotState, remaining: float, now: float) -> None:
        self._blocked_since = None
        self._ref = (state.x, state.y, now)
        self._best = (remaining, now)

    def check(self, state: RobotState, remaining: float, admissible: bool,
              now: float) -> tuple[NavReason, str] | None:
        """The blocked reason and a sentence, or ``None`` while the way is open."""
        if not admissible:
            if self._blocked_since is None:
                self._blocked_since = now
            if now - self._blocked_since >= self.blocked_timeout:
                return NavReason.NO_ADMISSIBLE_COMMAND, (f"no admissible command for "
                                                         f"{now - self._blocked_since:.1f} s")
        else:
            self._blocked_since = None
        rx, ry, rt = self._ref
        if math.hypot(state.x - rx, state.y - ry) >= self.distance:
            self._ref = (state.x, state.y, now)
        elif now - rt >= self.timeout:
            return NavReason.NO_PROGRESS, (f"moved less than {self.distance} m in "
                                           f"{now - rt:.1f} s")
        best, best_t = self._best
        if remaining <= best - self.distance:
            self._best = (remaining, now)
        elif now - best_t >= self.oscillation_timeout:
            return NavReason.OSCILLATION, (f"the distance remaining did not shrink by "
                                           f"{self.distance} m in {now - best_t:.1f} s")
        return None
