"""Wire models of the robot link (Zenoh payloads, JSON) and of the ``/v1/robots`` endpoints.

SI units, REP-103 frames (x forward, y left, yaw counter-clockwise [rad]). Stamps are wall-clock
seconds since the Unix epoch (``time.time()``), as ROS ``header.stamp``; both ends of a link are
expected to run NTP-synchronised clocks. Velocity commands are Twist-like (``linear.x`` [m/s],
``angular.z`` [rad/s]); the other Twist components exist for ROS compatibility and must be 0 for
a differential-drive robot.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Literal

from pydantic import Field

from .base import Finite, Integer, NonNegative, Point2D, WireModel
from .maps import MapId
from .planning import PlannerName, PlanOptions, PlanResponse

RobotId = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_-]+$",
                               description="robot id: letters, digits, '_' and '-' (a Zenoh key "
                                           "chunk, so no '/', '*', '$' or '?')")]


class Vector3(WireModel):
    """A 3-vector (ROS ``geometry_msgs/Vector3``)."""

    x: Finite = 0.0
    y: Finite = 0.0
    z: Finite = 0.0


class Pose2D(WireModel):
    """Planar pose: ``x``, ``y`` [m] and heading ``theta`` [rad, CCW from +x]."""

    x: Finite = Field(description="[m], map frame")
    y: Finite = Field(description="[m], map frame")
    theta: Finite = Field(0.0, description="heading [rad], counter-clockwise from +x")


class VelocityCommand(WireModel):
    """Service -> robot on ``{prefix}/robots/{id}/cmd_vel``.

    ``seq`` increases by one per command of one controlling ``source`` (the service id whose
    liveliness token the robot watches); the robot drops a command whose ``seq`` is not newer than
    the last one it applied from the same source, or whose ``stamp`` [s] is too old, or whose
    ``epoch`` is lower than the highest it has seen. ``odom_stamp`` (optional, newer services
    send it) names the odometry the command answers.
    """

    seq: int = Field(ge=0, description="+1 per command of one source")
    stamp: Finite = Field(description="when the service sent it: wall-clock UNIX time [s]")
    source: str = Field(default="", max_length=64, description="controlling service id")
    epoch: int = Field(default=0, ge=0, description="the controller lease's epoch: the robot "
                       "drops commands of an epoch lower than the highest it has seen (a "
                       "replica that lost the robot); 0 for a controller without leases")
    linear: Vector3 = Field(Vector3(), description="linear.x: forward speed [m/s] (y, z: 0)")
    angular: Vector3 = Field(Vector3(), description="angular.z: yaw rate [rad/s], "
                                                    "counter-clockwise (x, y: 0)")
    odom_stamp: Finite | None = Field(
        None, description="the stamp of the odometry this command was computed from, as the "
                          "robot sent it [s] (the robot may time its odometry -> command delay "
                          "with it; ignore it otherwise); unset for a command that answers no "
                          "odometry, e.g. a session's final zero")


class Odometry(WireModel):
    """Robot -> service on ``{prefix}/robots/{id}/odom``: pose in ``frame_id``, forward speed
    ``v`` [m/s], yaw rate ``omega`` [rad/s], ``stamp`` [s] of the measurement."""

    seq: int = Field(default=0, ge=0, description="+1 per message (informational)")
    stamp: Finite = Field(description="when the pose was measured: wall-clock UNIX time [s] "
                                      "(time.time()), not a monotonic clock")
    frame_id: str = Field(default="map", max_length=64,
                          description="frame of the pose: the service's map frame, 'map'")
    pose: Pose2D = Field(description="the robot's pose in the map frame")
    v: Finite = Field(0.0, description="forward speed [m/s]")
    omega: Finite = Field(0.0, description="yaw rate [rad/s], counter-clockwise")
    footprint: NonNegative | None = Field(
        None, le=100.0, description="footprint radius [m], for the other robots' navigation "
                                    "(unset: the service assumes its default robot radius)")
    map_id: MapId | None = Field(
        None, description="the stored map the pose is on, when the robot knows it (unset: the "
                          "map of its latest navigation)")


class SensedObstacle(WireModel):
    """A circular obstacle seen by the robot: centre ``x``, ``y`` [m], ``radius`` [m] (0 for a
    point, e.g. one range return) and its velocity ``vx``, ``vy`` [m/s] when known."""

    x: Finite = Field(description="centre [m], map frame")
    y: Finite = Field(description="centre [m], map frame")
    radius: NonNegative = Field(0.0, description="[m]; 0 for a point (one range return)")
    vx: Finite = Field(0.0, description="velocity [m/s], map frame (0 when unknown)")
    vy: Finite = Field(0.0, description="velocity [m/s], map frame (0 when unknown)")


class SensedObstacles(WireModel):
    """Robot -> service on ``{prefix}/robots/{id}/obstacles``: everything the sensor sees now
    (an empty list means nothing in range), in ``frame_id``."""

    seq: int = Field(default=0, ge=0, description="+1 per message (informational)")
    stamp: Finite = Field(description="when the sensor saw them: wall-clock UNIX time [s]")
    frame_id: str = Field(default="map", max_length=64,
                          description="frame of the circles: the service's map frame, 'map'")
    obstacles: list[SensedObstacle] = Field(
        default_factory=list, max_length=10_000,
        description="everything in range now, at most 10,000 circles (empty: nothing in range)")


# ----------------------------------------------------------------------------- navigation
class NavState(StrEnum):
    """State of a navigation session. ``paused``: braked and holding while the robot's obstacle
    stream is stale (reason ``SENSOR_STALE``) or its odometry is (``ODOM_STALE``).
    ``succeeded``, ``failed`` and ``cancelled`` are final."""

    PLANNING = "planning"
    FOLLOWING = "following"
    PAUSED = "paused"
    RECOVERING = "recovering"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"


class SensingState(StrEnum):
    """The robot's obstacle stream: ``waiting`` (no report yet, within ``sensor_timeout`` of the
    start: driven on the map alone), ``fresh``, ``stale`` (the robot is held), ``lost`` (the
    navigation failed) or ``none`` (the robot declared no obstacle sensor)."""

    WAITING = "waiting"
    FRESH = "fresh"
    STALE = "stale"
    LOST = "lost"
    NONE = "none"


class EventKind(StrEnum):
    """What a :class:`NavEvent` reports: ``guard``, the collision guard replaced commands;
    ``rotate``, the rotation shim took over; ``yielding``, holding for another robot (named in
    the message) until ``yield_end``; ``deadlock``, re-planning around the robots it waited
    for; ``evade``, moving out of a mover's predicted way (the track named in the message) until
    ``evade_end``; ``no_escape``, braking in a mover's way with no escape clear (the track named);
    ``odom_stale``, held on stale odometry until ``odom_fresh``; ``cancelled`` and
    ``robot_lost`` end a session from outside the navigator."""

    PLANNED = "planned"
    KEY_POINT = "key_point"
    BLOCKED = "blocked"
    RECOVERY = "recovery"
    REPLAN = "replan"
    GUARD = "guard"
    ROTATE = "rotate"
    SENSOR_STALE = "sensor_stale"
    SENSOR_FRESH = "sensor_fresh"
    YIELDING = "yielding"
    YIELD_END = "yield_end"
    DEADLOCK = "deadlock"
    EVADE = "evade"
    EVADE_END = "evade_end"
    NO_ESCAPE = "no_escape"
    ODOM_STALE = "odom_stale"
    ODOM_FRESH = "odom_fresh"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"
    ROBOT_LOST = "robot_lost"


class NavReason(StrEnum):
    """The codes of a status's and an event's ``reason`` beyond the planner's
    (:class:`~schemas.errors.ErrorCode`: ``NO_VALID_PATH``, ``START_OCCUPIED``...): blocked
    while recovering, paused, and why a navigation failed or was cancelled (see
    :class:`NavigationStatus`)."""

    NO_ADMISSIBLE_COMMAND = "NO_ADMISSIBLE_COMMAND"
    NO_PROGRESS = "NO_PROGRESS"
    OSCILLATION = "OSCILLATION"
    SENSOR_STALE = "SENSOR_STALE"
    SENSOR_LOST = "SENSOR_LOST"
    ODOM_STALE = "ODOM_STALE"
    YIELDING = "YIELDING"
    DEADLOCK = "DEADLOCK"
    TOO_MANY_RECOVERIES = "TOO_MANY_RECOVERIES"
    TOO_MANY_REPLANS = "TOO_MANY_REPLANS"
    INVALID_STATE = "INVALID_STATE"
    ROBOT_LOST = "ROBOT_LOST"
    OWNER_LOST = "OWNER_LOST"
    CANCELLED = "CANCELLED"
    REPLACED = "REPLACED"
    INTERNAL_ERROR = "INTERNAL_ERROR"


class NavEvent(WireModel):
    """Something that happened at ``stamp`` [s]: ``kind`` an :class:`EventKind`, ``reason`` a
    code (blocked, paused, failed: a :class:`NavReason` or a planner's
    :class:`~schemas.errors.ErrorCode`); both plain strings on the wire, so that a reader
    accepts kinds and codes newer than it knows.
    Guard and rotation events are rate-limited (their counts in the status are complete)."""

    stamp: float = Field(description="when it happened: wall-clock UNIX time [s]")
    kind: str = Field(description="what happened: an EventKind value")
    message: str = Field(description="the event in a sentence")
    reason: str | None = Field(None, description="the code of a blocked, paused or failed "
                                                 "event: a NavReason or an ErrorCode value")
    key_point: int = Field(-1, description="of a key_point event: the index in the waypoints "
                                           "of the new local goal; -1 for the other kinds")


class Goal(WireModel):
    """Goal position ``x``, ``y`` [m, map frame]; optional final heading ``theta`` [rad]."""

    x: Finite
    y: Finite
    theta: Finite | None = None


class NavigationStatus(WireModel):
    """Service -> anyone on ``{prefix}/robots/{id}/status``, on every change of what it says and
    otherwise every ``status_interval`` (0.5 s) while navigating, and the ``navigation`` of
    ``GET /v1/robots/{id}``.

    ``reason`` is the failure code when ``failed`` (the planner's ``NO_VALID_PATH``...,
    the navigator's ``TOO_MANY_REPLANS``..., ``DEADLOCK`` when the fleet's traffic rule had to
    break more than ``max_replans`` of its deadlocks, ``SENSOR_LOST`` when the obstacle stream
    stayed away longer than ``sensor_lost_timeout``, or ``ROBOT_LOST`` when odometry stayed away
    longer than ``robot_lost_timeout`` or the robot's liveliness token disappeared), the blocked
    code while ``recovering``, ``SENSOR_STALE``, ``ODOM_STALE`` or ``YIELDING`` (to the robot
    ``message`` names) while ``paused``, ``CANCELLED`` or ``REPLACED`` (by a new goal) when
    ``cancelled``; ``field`` the request field at fault of a failure, if any.
    ``current_key_point`` indexes the ``waypoints`` being followed; ``events`` are those of this
    period on the stream, all of the session's (bounded) in ``GET``. The intervention counts
    (``guard_interventions``, ``rotations``, ``recoveries``, ``sensor_stale_seconds``) are the
    session's; ``sensing`` and ``warning`` tell how the robot's obstacle stream stands.
    """

    robot_id: RobotId
    session_id: str
    seq: int = Field(ge=0)
    stamp: float = Field(description="wall-clock time of this status [s]")
    state: NavState
    reason: str | None = None
    message: str | None = None
    field: str | None = Field(None, description="request field at fault of a failure")
    sensing: SensingState = SensingState.FRESH
    warning: str | None = Field(None, description="a standing caveat, e.g. no obstacle sensor")
    goal: Goal
    current_key_point: int = Field(description="index of the local goal in the waypoints")
    waypoints: int = Field(description="number of waypoints of the followed path")
    key_point: Point2D | None = Field(None, description="the local goal now")
    distance_remaining: float | None = Field(None, description="along the path [m]; null "
                                                               "before the first plan")
    elapsed: float = Field(description="since the session started [s]")
    travelled: float = Field(description="odometer since the session started [m]")
    min_clearance: float | None = Field(
        None, description="smallest distance [m] between the footprint (controller "
                          "robot_radius) and the map or the sensed obstacles so far")
    replans: int = 0
    recoveries: int = 0
    guard_interventions: int = Field(0, description="commands replaced by the collision guard")
    rotations: int = Field(0, description="takeovers of the rotation shim")
    sensor_stale_seconds: float = Field(0.0, description="time held on a stale obstacle "
                                                         "stream [s]")
    missed_periods: int = Field(0, description="control periods without a command")
    events: list[NavEvent] = Field(default_factory=list)


MAX_ROUTE_POINTS = 1000
"""Most waypoints a :class:`RouteAhead` carries (a longer route is cut after them)."""


class RouteAhead(WireModel):
    """Service -> services on ``{prefix}/robots/{id}/route``, on every change of its path or key
    point and otherwise every 0.4 odometry timeouts (while another service subscribes) by the
    replica that drives the robot (the ``source`` service id, under its controller lease
    ``epoch``), so that every replica's traffic rule sees the same route for it: the
    ``waypoints`` still ahead (from the current key point; empty once the navigation has ended),
    the nominal ``speed`` [m/s] and the ``distance_remaining`` along the path [m], on the stored
    map ``map_id`` (``None``: a map given inline). The pose comes from the robot's odometry.
    Waypoints are ``[x, y]`` pairs [m], not ``Point2D`` objects: the message goes out every
    control period for every driven robot and is read by every other replica, and pairs cost
    about a third as much to encode and validate."""

    seq: int = Field(ge=0)
    stamp: Finite = Field(description="wall-clock time of this route [s]")
    source: str = Field(min_length=1, max_length=64, description="the driving service's id")
    epoch: int = Field(default=0, ge=0, description="its controller lease's epoch")
    session_id: str = Field(max_length=64, description="the navigation it drives")
    map_id: MapId | None = None
    waypoints: list[tuple[Finite, Finite]] = Field(default_factory=list,
                                                   max_length=MAX_ROUTE_POINTS)
    speed: Finite = Field(gt=0, le=100, description="nominal speed [m/s]")
    distance_remaining: NonNegative = Field(description="along the path [m]")


class ControllerOptions(WireModel):
    """DWA controller options; an omitted field keeps the core default (see
    ``service.core.dwa.DWAOptions``). The control period is the service's, not the request's.
    Every option is bounded (what a wheeled mobile robot does; the same bounds as the core's),
    and ``v_samples x w_samples x predict_time / 0.1 s`` is at most 50,000 rollout points per
    control step (422 beyond)."""

    max_speed: Finite | None = Field(None, gt=0, le=5, description="[m/s], at most 5")
    min_speed: Finite | None = Field(None, ge=-5, le=0,
                                     description="[m/s], -5..0; < 0 allows reversing")
    max_yaw_rate: Finite | None = Field(None, gt=0, le=10, description="[rad/s], at most 10")
    max_accel: Finite | None = Field(None, gt=0, le=20, description="[m/s^2], at most 20")
    max_decel: Finite | None = Field(None, gt=0, le=20, description="[m/s^2], at most 20")
    max_yaw_accel: Finite | None = Field(None, gt=0, le=50, description="[rad/s^2], at most 50")
    max_yaw_decel: Finite | None = Field(None, gt=0, le=50, description="[rad/s^2], at most 50")
    predict_time: Finite | None = Field(None, gt=0, le=10, description="horizon [s]")
    v_samples: Integer | None = Field(None, ge=1, le=100)
    w_samples: Integer | None = Field(None, ge=1, le=100)
    robot_radius: NonNegative | None = Field(None, le=10, description="footprint radius [m]")
    safety_margin: NonNegative | None = Field(None, le=10, description="[m]")
    heading_weight: NonNegative | None = Field(None, le=1000)
    clearance_weight: NonNegative | None = Field(None, le=1000)
    velocity_weight: NonNegative | None = Field(None, le=1000)
    path_weight: NonNegative | None = Field(None, le=1000)
    switching_radius: NonNegative | None = Field(None, le=10, description="[m]")


class NavigationOptions(WireModel):
    """Fusion navigator options; an omitted field keeps the core default (see
    ``service.core.nav.options.NavigatorOptions``)."""

    waypoints: Literal["smoothed", "key_points", "path"] | None = Field(
        None, description="the polyline of the plan DWA follows (default: smoothed)")
    xy_goal_tolerance: Finite | None = Field(None, gt=0, description="[m]")
    yaw_goal_tolerance: Finite | None = Field(None, gt=0, description="[rad]")
    progress_timeout: Finite | None = Field(None, gt=0, description="[s]")
    max_recoveries: Integer | None = Field(None, ge=0, le=100)
    max_replans: Integer | None = Field(None, ge=0, le=100)
    sensing: Literal["required", "none"] | None = Field(
        None, description="required (default): the robot reports obstacles and is held when "
                          "they go stale; none: it has no obstacle sensor and is driven on the "
                          "map alone")
    sensor_timeout: Finite | None = Field(
        None, gt=0, le=60, description="obstacle reports older than this hold the robot [s] "
                                       "(default: the service's FUSIONNAV_SENSOR_TIMEOUT)")
    sensor_lost_timeout: Finite | None = Field(
        None, gt=0, le=600, description="older than this fail the navigation with SENSOR_LOST "
                                        "[s] (default: FUSIONNAV_SENSOR_LOST_TIMEOUT)")
    backoff_speed: NonNegative | None = Field(
        None, le=1, description="how fast a recovery backs up [m/s] (default 0.1; 0: never)")
    evade_reverse_speed: NonNegative | None = Field(
        None, le=1, description="how fast an escape from a moving obstacle may back up [m/s] "
                                "(default 0.3; 0: never). A robot that cannot reverse sets "
                                "this and backoff_speed to 0")


class RobotConfig(WireModel):
    """``PUT /v1/robots/{id}/config``: a robot's own settings, stored once: its footprint and
    limits (``controller``: ``robot_radius``, ``safety_margin``, ``max_speed``...) and its
    sensing (``navigation``: ``sensing``, ``sensor_timeout``...). A navigate request uses them
    for every field it leaves out: the request's field, else the robot's config, else the
    service's default (``GET /v1/defaults``)."""

    controller: ControllerOptions = ControllerOptions()
    navigation: NavigationOptions = NavigationOptions()


class ServiceDefaults(WireModel):
    """``GET /v1/defaults``: what applies to a field that neither the request nor the robot's
    config gives: the global ``planner`` options of ``POST /v1/plan`` (and of a navigation that
    gives ``options``), the DWA ``controller`` and the ``navigation`` options of
    ``POST /v1/robots/{id}/navigate``, and the service's control loop."""

    planner: PlanOptions
    controller: ControllerOptions
    navigation: NavigationOptions
    control_rate: float = Field(description="navigation steps and commands per second [Hz]")
    odom_timeout: float = Field(description="odometry older than this makes a robot lost [s]")


class NavigateRequest(WireModel):
    """``POST /v1/robots/{id}/navigate``: drive the robot from its latest odometry to ``goal`` on
    the stored map ``map_id``. ``options`` are the global planner's; omitted, the inflation
    follows the controller's ``robot_radius`` and ``safety_margin``."""

    map_id: MapId
    goal: Goal
    planner: PlannerName = "improved_astar"
    options: PlanOptions | None = None
    controller: ControllerOptions = ControllerOptions()
    navigation: NavigationOptions = NavigationOptions()


class TrajectoryPoint(WireModel):
    """The robot's odometry as the session saw it: ``t`` [s since the session started]."""

    t: float
    x: float
    y: float
    theta: float
    v: float
    omega: float


class LinkFault(StrEnum):
    """Why the service could not use (or only warns about) a payload on the robot link:
    ``undecodable`` (not JSON, or not the message's schema: a bare list, an unknown or missing
    field), ``unknown_frame`` (``frame_id`` is not ``map``), ``clock_skew`` (``stamp`` far off the
    service's wall clock; the payload is used), ``oversized`` (over the payload limit),
    ``invalid_id`` (the key's robot id breaks the id rule), ``unknown_robot`` (obstacles before
    the robot's odometry or token), ``limit`` (the registry is full)."""

    UNDECODABLE = "undecodable"
    UNKNOWN_FRAME = "unknown_frame"
    CLOCK_SKEW = "clock_skew"
    OVERSIZED = "oversized"
    INVALID_ID = "invalid_id"
    UNKNOWN_ROBOT = "unknown_robot"
    LIMIT = "limit"


class LinkWarning(WireModel):
    """A standing problem with what a robot publishes on ``key``: it stays until a payload on
    that key is used without it (docs/robots.md, Mistakes)."""

    key: str = Field(description="the Zenoh key the payloads came on")
    reason: LinkFault
    message: str = Field(description="what is wrong, e.g. the first validation error")
    count: int = Field(description="payloads with this fault so far")
    last_seen: float = Field(description="when the latest came: wall-clock UNIX time [s]")


class RobotSummary(WireModel):
    """A robot the service has heard of: ``online`` while its liveliness token is there (a
    robot that declares none is listed ``online: false``); ``warnings``: what it publishes that
    the service cannot use (or only with a caveat)."""

    robot_id: RobotId
    online: bool
    map_id: MapId | None = Field(
        None, description="the map the robot is on: the one its odometry names, else the map of "
                          "the route another replica publishes for it, else the map of its "
                          "latest navigation here; robots on different maps never interact")
    odometry: Odometry | None = None
    odometry_age: float | None = Field(None, description="since the last odometry [s]")
    navigation: NavigationStatus | None = Field(None, description="the latest session")
    warnings: list[LinkWarning] = Field(default_factory=list)


class RobotDetail(RobotSummary):
    """``GET /v1/robots/{id}``: the summary plus the latest session's global ``plan``, the
    ``path`` followed (waypoints, after re-plans) and the ``trajectory`` (one point per control
    period, bounded)."""

    plan: PlanResponse | None = None
    path: list[Point2D] = Field(default_factory=list)
    trajectory: list[TrajectoryPoint] = Field(default_factory=list)


class RobotList(WireModel):
    """Every robot heard of; ``warnings``: recent samples of robots that got no record (an id
    that breaks the id rule, obstacles before odometry), the latest per key, bounded."""

    robots: list[RobotSummary]
    warnings: list[LinkWarning] = Field(default_factory=list)


class NavigateResponse(WireModel):
    """The session started by ``POST /v1/robots/{id}/navigate`` (``202``): its first status, the
    global ``plan`` (cell centres) and the ``path`` followed: the plan's waypoints from the robot's
    exact position to the exact goal."""

    robot_id: RobotId
    session_id: str
    status: NavigationStatus
    plan: PlanResponse
    path: list[Point2D]
