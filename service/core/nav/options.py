"""Options of the fusion navigator (frozen; SI units)."""

from __future__ import annotations

from dataclasses import dataclass, fields

from ..dwa import DWAOptions
from ..errors import InvalidOptions
from ..options import check_number
from ..planners import PLANNERS
from .sensing import Sensing

WAYPOINTS = ("smoothed", "key_points", "path")
_NAMES = {"planner", "waypoints", "sensing", "tracking"}  # the options that are not numbers
_COUNTS = {"max_recoveries", "max_replans"}  # integers >= 0
_POSITIVE = {"xy_goal_tolerance", "yaw_goal_tolerance", "progress_timeout", "progress_distance",
             "oscillation_timeout", "recovery_yaw_rate", "align_tolerance", "recovery_timeout",
             "wait_time", "replan_interval", "obstacle_memory", "control_cell",
             "replan_cell", "rotate_threshold", "sensor_timeout", "sensor_lost_timeout",
             "event_interval", "evade_horizon"}
"""The options that must be > 0 (the other numbers >= 0; ``None`` is checked by no rule)."""


@dataclass(frozen=True)
class NavigatorOptions:
    """Options of :class:`FusionNavigator` (see the module docstring for how they act).

    planner: global planner name (``"improved_astar"`` or ``"astar"``).
    waypoints: which polyline of the plan DWA follows: ``"smoothed"``, ``"key_points"``, ``"path"``.
    xy_goal_tolerance [m]; yaw_goal_tolerance [rad] or ``None`` (ignore the goal yaw).
    progress_timeout [s], progress_distance [m]: the stuck check.
    oscillation_timeout [s]: the no-improvement check of the distance remaining.
    blocked_timeout [s]: how long no admissible command is tolerated.
    backoff_distance [m], backoff_speed [m/s]: the back-up of a recovery (0 disables it).
    wait_time [s]: how long the wait recovery holds still.
    replan_interval [s] or ``None`` (never): while following, re-plan at most this often when
        remembered returns lie on the rest of the path (nearer than the footprint and margin),
        so that the robot takes another way as soon as it sees the way blocked instead of
        driving up to the obstacle (these re-plans do not count towards ``max_replans``).
    detour_switch_margin [m] or ``None`` (never), detour_switch_fraction: on a re-planned path,
        new returns that do not block it make the navigator plan from where the robot stands
        (at most once per ``replan_interval``) and take that way when it is shorter than the
        rest of the path by this margin and this fraction of the rest, whichever is more (the
        detour rule, :func:`service.core.nav.recovery.takes_shortcut`).
    replan_hold [s]: hysteresis of the re-plans: a remembered return forgotten because a ray
        from the robot passed it is still planned around for this long (not seen by the
        controller; seen again, it is remembered as before; :mod:`service.core.nav.memory`), so a
        way found blocked is not switched back to on the next re-plan when a grazing ray drops
        its blocking returns (0: no hold). Without it, on the navigation benchmark with
        ``replan_cell`` 0.2 m two static scenes switched between two ways every second until
        the time limit. Only returns of a static track are held (with ``tracking`` off nothing
        is known to stand, and a held return may be where a mover was).
    recovery_yaw_rate [rad/s]: rotation speed in place; align_tolerance [rad].
    recovery_timeout [s]: bound of each recovery phase.
    max_recoveries, max_replans: the run fails when one more would be needed (with
        ``NO_VALID_PATH`` when no way is left around what was seen, see
        :mod:`service.core.nav.recovery`).
    obstacle_memory [s] or ``None`` (forever): how long a sensed return is remembered.
    obstacle_inflation [m]: disc radius of each remembered return in the re-planning map.
    start_search_radius [m]: search radius for a free re-planning start.
    control_cell [m] or ``None``: the controller sees the planning grid re-rendered into cells of
        at most this size (the same obstacle squares; like a local costmap finer than the global
        one, it keeps DWA's conservative distance bound tight on coarse maps), at most
        ``CONTROL_GRID_CELLS`` cells; ``None`` gives it the planning grid itself.
    replan_cell [m] or ``None``: re-plans around remembered returns also plan on the planning
        grid re-rendered into cells of at most this size, by an odd factor
        (:func:`.maps.replan_grid`; ``None``: the planning grid only), and take that path when
        it is shorter than the planning grid's by the detour rule's margin and fraction (or the
        planning grid has none). On a coarse map a remembered return blocks a whole cell, so
        the gap beside a small obstacle closes and the re-plan takes a long way round (on the
        paper scenes' 1 m cells: 1.27x the 3 m sensing oracle on the worst benchmark scene);
        but the fine grid's paths hug the inflation limit, 0.3 m off a 1 m corridor's wall
        where the coarse path is down its middle, and DWA stalled at such a corridor's mouth,
        hence the margin. 0.2 m is a factor 5 there. Maps already that fine are planned as
        they are.
    guard_margin [m] or ``None`` (no guard): the collision guard's margin.
    rotate_threshold [rad] or ``None`` (never): rotate in place when the local goal is further
        off the heading than this, until it is within ``align_tolerance``.
    sensing: ``"required"`` (the robot reports its sensor's view) or ``"none"`` (no obstacle
        sensor); sensor_timeout [s]: a stream older than this holds the robot;
        sensor_lost_timeout [s]: older than this fails the navigation (``SENSOR_LOST``); see
        :mod:`service.core.nav.sensing`.
    event_interval [s]: at most one guard / rotation event per this interval (all are counted).
    tracking: track the sensed returns (:mod:`.movers`): moving tracks are not remembered and the
        controller and the guard see them where they will be; ``False``: every return is taken
        as it is reported (its velocity as given), as before the tracker.
    evade_horizon [s] or ``None`` (never evade): how far ahead standing still is checked
        against the movers' predicted sweep, and escapes are predicted (:mod:`.movers`).
    mover_margin [m]: how much wider a berth the controller, the guard and the escapes give a
        moving track than its radius (it may turn towards the robot).
    mover_accel [m/s^2]: how fast a moving track's velocity may change (turning towards the
        robot) for the check of a command that stands or turns in place: the track's predicted
        circle grows to the disc it can reach, ``0.5 mover_accel min(t, 1 s)^2`` (0.25 m at
        0.5 m/s^2; :func:`.movers.reach`); 0: the constant-velocity line alone.
    evade_reverse_speed [m/s]: the fastest an escape backs up (0: escapes never reverse), also
        when DWA's ``min_speed`` is 0: DWA itself never reverses then, but a robot backed into
        by a mover must get away faster than the recovery's ``backoff_speed``. The robot's
        reverse limit is :func:`reverse_limit`; a robot that cannot reverse sets both this
        and ``backoff_speed`` to 0.
    """

    planner: str = "improved_astar"
    waypoints: str = "smoothed"
    xy_goal_tolerance: float = 0.25
    yaw_goal_tolerance: float | None = 0.1
    progress_timeout: float = 5.0
    progress_distance: float = 0.2
    oscillation_timeout: float = 20.0
    blocked_timeout: float = 1.0
    backoff_distance: float = 0.25
    backoff_speed: float = 0.1
    recovery_yaw_rate: float = 1.0
    align_tolerance: float = 0.35
    recovery_timeout: float = 8.0
    wait_time: float = 2.0
    replan_interval: float | None = 1.0
    detour_switch_margin: float | None = 1.0
    detour_switch_fraction: float = 0.1
    replan_hold: float = 30.0
    max_recoveries: int = 12
    max_replans: int = 12
    obstacle_memory: float | None = None
    obstacle_inflation: float = 0.0
    start_search_radius: float = 1.5
    control_cell: float | None = 0.05
    replan_cell: float | None = 0.2
    rotate_threshold: float | None = 1.2
    guard_margin: float | None = 0.02
    sensing: str = Sensing.REQUIRED
    sensor_timeout: float = 0.5
    sensor_lost_timeout: float = 5.0
    event_interval: float = 1.0
    tracking: bool = True
    evade_horizon: float | None = 3.0
    mover_margin: float = 0.15
    mover_accel: float = 0.5
    evade_reverse_speed: float = 0.3

    def __post_init__(self) -> None:
        if self.sensing not in tuple(Sensing):
            raise InvalidOptions(f"sensing must be one of {tuple(map(str, Sensing))}, got "
                                 f"{self.sensing!r}", field="sensing", value=self.sensing)
        if self.planner not in PLANNERS:
            raise InvalidOptions(f"planner must be one of {PLANNERS}, got {self.planner!r}",
                                 field="planner", value=self.planner)
        if self.waypoints not in WAYPOINTS:
            raise InvalidOptions(f"waypoints must be one of {WAYPOINTS}, got {self.waypoints!r}",
                                 field="waypoints", value=self.waypoints)
        if not isinstance(self.tracking, bool):
            raise InvalidOptions(f"tracking must be true or false, got {self.tracking!r}",
                                 field="tracking", value=self.tracking)
        for f in fields(self):
            if f.name not in _NAMES and getattr(self, f.name) is not None:
                check_number(self, f.name, positive=f.name in _POSITIVE,
                             integer=f.name in _COUNTS)
        if not self.sensor_lost_timeout > self.sensor_timeout:
            raise InvalidOptions(f"sensor_lost_timeout ({self.sensor_lost_timeout} s) must exceed "
                                 f"sensor_timeout ({self.sensor_timeout} s)",
                                 field="sensor_lost_timeout", value=self.sensor_lost_timeout)


def reverse_limit(dwa: DWAOptions, nav: NavigatorOptions) -> float:
    """The fastest the navigator backs up [m/s, >= 0]: DWA's own reversing (``-min_speed``),
    the recovery's back-up and, when it evades movers, an escape's."""
    evade = nav.evade_reverse_speed if nav.tracking and nav.evade_horizon is not None else 0.0
    return max(-dwa.min_speed, nav.backoff_speed, evade)
