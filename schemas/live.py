"""The live feed (``GET /v1/live``, Server-Sent Events) and the recordings of
``/v1/robots/{id}/recordings``."""

from __future__ import annotations

from datetime import datetime

from pydantic import Field

from .base import Finite, WireModel


class LivePose(WireModel):
    """Latest odometry: ``x``, ``y`` [m], ``theta`` [rad] (map frame, REP-103), ``v`` [m/s],
    ``omega`` [rad/s]."""

    x: Finite
    y: Finite
    theta: Finite
    v: Finite
    omega: Finite


class LiveLimits(WireModel):
    """The controller's limits of the running session: forward speed [m/s] (``min_speed`` < 0
    allows reverse) and yaw rate [rad/s]."""

    max_speed: float
    min_speed: float
    max_yaw_rate: float


class LiveRobot(WireModel):
    """One robot at one instant. The navigation fields are ``null`` before its first session;
    ``path`` holds the waypoints being followed [m] (``[x, y]`` pairs), ``key_point`` the index
    in ``path`` of the current key point, ``obstacles`` what the robot senses now
    (``[x, y, radius]`` [m]), ``command`` the last ``[v, omega]`` sent [m/s, rad/s]."""

    robot_id: str
    online: bool = Field(description="its liveliness token is there")
    pose: LivePose | None
    odom_age: float | None = Field(description="age of the odometry [s]")
    obstacles: list[tuple[float, float, float]]
    session_id: str | None = None
    map_id: str | None = None
    state: str | None = Field(None, description="navigation state (NavState)")
    reason: str | None = None
    goal: tuple[float, float] | None = None
    path: list[tuple[float, float]] = []
    key_point: int | None = None
    distance_remaining: float | None = Field(None, description="[m]")
    travelled: float | None = Field(None, description="[m]")
    elapsed: float | None = Field(None, description="[s]")
    missed_periods: int | None = None
    command: tuple[float, float] | None = None
    radius: float | None = Field(None, description="footprint radius [m]")
    limits: LiveLimits | None = None
    warnings: list[str] = Field(default_factory=list, description="the robot's link warnings "
                                "as 'key: reason' (details in GET /v1/robots/{id})")


class LiveFrame(WireModel):
    """The robots that are online or driven, at wall time ``stamp`` [s since the epoch];
    ``seq`` counts the feed's frames (a gap means frames were dropped for a slow client);
    ``omitted`` robots were left out to keep the frame under its size bound (64 KiB; paths
    and obstacles are thinned first)."""

    seq: int
    stamp: float
    robots: list[LiveRobot]
    omitted: int = Field(0, description="robots left out of this frame (size bound)")


class RecordingInfo(WireModel):
    """One MCAP recording of a navigation session."""

    name: str = Field(description="file name: {robot_id}-{UTC start time}.mcap")
    robot_id: str = Field(description="the robot whose session it recorded")
    size: int = Field(description="[bytes]")
    modified: datetime = Field(description="last write (UTC)")
    complete: bool = Field(description="false while the session is still being recorded")


class RecordingList(WireModel):
    """The robot's recordings, oldest first; ``enabled`` is false when the service records
    nothing (``FUSIONNAV_RECORD_DIR`` unset)."""

    enabled: bool
    recordings: list[RecordingInfo]
