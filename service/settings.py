"""Service settings, from ``FUSIONNAV_*`` environment variables (pydantic-settings).

Add a group of settings as plain fields with a common prefix (``zenoh_*``, ...) and units in the
description; every field is read from ``FUSIONNAV_<NAME>``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from link.keys import ros2_cmd_vel, ros2_robot_namespace
from service.ros2.options import Ros2Robot, Ros2Robots, load_robots


class Settings(BaseSettings):
    """Settings of ``fusionnav serve`` and of :func:`service.api.app.create_app`."""

    model_config = SettingsConfigDict(env_prefix="FUSIONNAV_", extra="ignore", frozen=True)

    # -- server
    host: str = Field("127.0.0.1", description="listen address")
    port: int = Field(8080, ge=0, le=65535, description="listen port (0: any free port)")
    log_level: Literal["critical", "error", "warning", "info", "debug", "trace"] = "info"
    http_limit_concurrency: int = Field(
        1000, ge=1, description="open HTTP connections (and requests) at most; beyond that "
                                "uvicorn answers 503 and closes the connection")
    http_keep_alive_timeout: float = Field(
        5.0, gt=0, le=600, description="an idle keep-alive connection is closed after this [s]")
    http_request_timeout: float = Field(
        10.0, gt=0, le=600, description="a request's line and headers must arrive within this "
                                        "of the connection (or of the first byte after a "
                                        "keep-alive pause), and its body must not pause longer "
                                        "than this; else the connection is closed [s]")
    http_max_header_bytes: int = Field(
        16 * 1024, ge=1024, le=1024 * 1024,
        description="largest request line plus headers [bytes] (400 beyond)")

    # -- map store
    data_dir: Path = Field(Path("data"), description="directory of the SQLite map store")
    store: Literal["sqlite", "memory", "postgres"] = Field(
        "sqlite", description="store backend (postgres: shared by replicas, needs database_url)")
    map_cache_cells: int = Field(
        64_000_000, ge=0, description="parsed maps kept in memory, bounded by total cells")
    map_cache_bytes: int = Field(
        1 << 30, ge=0, description="bound of the bytes the cached maps hold with their distance "
        "fields, inflated grids and jump tables [bytes]")

    # -- planning
    workers: int = Field(2, ge=1, le=64, description="planning worker threads")
    default_time_budget_ms: float = Field(
        5_000.0, gt=0, description="time budget of a plan that gives none [ms]")
    max_time_budget_ms: float = Field(60_000.0, gt=0, description="largest time budget [ms]")
    max_inflation_radius: float = Field(
        10.0, ge=0, description="largest robot_radius + safety_margin [m]")

    # -- request limits
    max_map_cells: int = Field(16_000_000, ge=1, description="largest map (width*height) [cells]")
    max_body_bytes: int = Field(
        96 * 1024 * 1024, ge=1024,
        description="largest request body [bytes] (a JSON list of 16M cells is ~35-70 MB)")
    max_concurrent_uploads: int = Field(
        2, ge=1, le=64, description="map uploads read, decoded and stored at once; beyond that "
                                    "POST /v1/maps answers 429 TOO_MANY_REQUESTS")

    # -- robot link (Zenoh) and navigation sessions
    zenoh_mode: Literal["peer", "client", "router"] = Field(
        "peer", description="Zenoh session mode (peer: no router needed)")
    zenoh_listen: str | None = Field(
        None, description="comma-separated Zenoh endpoints to listen on (unset: "
                          "tcp/127.0.0.1:7447, or those of zenoh_config_file when it is set)")
    zenoh_connect: str = Field("", description="comma-separated Zenoh endpoints to connect to")
    zenoh_multicast: bool = Field(False, description="Zenoh multicast scouting")
    zenoh_config_file: Path | None = Field(
        None, description="JSON5 Zenoh configuration applied first (TLS, access control...)")
    zenoh_prefix: str = Field("fusionnav", description="key space prefix")
    control_rate: float = Field(10.0, ge=0.5, le=100, description="navigation steps [Hz]")
    odom_timeout: float = Field(
        0.5, gt=0, le=10, description="odometry older than this holds the robot (zero "
                                      "commands, paused ODOM_STALE) [s]")
    robot_lost_timeout: float = Field(
        5.0, gt=0, le=60, description="odometry older than this means the robot is lost "
                                      "(failed ROBOT_LOST) [s]")
    ros2_namespace: str | None = Field(
        None, description="also publish each robot's commands as ROS 2 Twist CDR on "
                          "{namespace}/cmd_vel (the zenoh-bridge-ros2dds key), the namespace "
                          "made per robot from this template, which must contain {robot_id} "
                          "(e.g. '{robot_id}': r1/cmd_vel); unset: off")
    ros2_robots: list[Ros2Robot] = Field(
        default_factory=list, description="ROS 2 robots behind zenoh-bridge-ros2dds, a JSON "
                                          "list of robot settings (docs/ros2.md), e.g. "
                                          "'[{\"robot_id\": \"tb3\"}]'")
    ros2_robots_file: Path | None = Field(
        None, description="YAML or JSON file of more ROS 2 robots (a list, or {robots: [...]})")
    ros2_liveliness_timeout: float = Field(
        1.0, gt=0, le=60, description="a ROS 2 robot without usable odometry for this long is "
                                      "shown offline [s]")

    # -- robot link input bounds (what Zenoh peers can make the service hold)
    max_robots: int = Field(
        1000, ge=1, description="robot records kept; samples of further new ids are ignored")
    max_payload_bytes: int = Field(
        2 * 1024 * 1024, ge=1024,
        description="odometry/obstacle payloads larger than this are dropped unread [bytes] "
                    "(the largest obstacle report, 10,000 circles, is ~1.5 MB)")

    # -- scale-out: the PostgreSQL store shared by the replicas, controller leases
    database_url: str | None = Field(
        None, description="PostgreSQL URL of FUSIONNAV_STORE=postgres, "
                          "postgresql://user[:password]@host:port/db")
    database_pool_size: int = Field(4, ge=1, le=64, description="database connections at most")
    replica_id: str | None = Field(
        None, description="this replica's id (service id on Zenoh); default: svc-<random>")
    lease_ttl: float = Field(1.0, gt=0.2, le=30,
                             description="a robot's controller lease lasts this long unrenewed [s]")
    control_workers: int = Field(
        0, ge=0, le=64,
        description="control worker processes driving the robots (service/workers.py); 0: "
                    "this process drives them itself; N: this process is the HTTP front and N "
                    "child processes split the robots (not with the memory store)")

    # -- HTTP authentication (docs/security.md) and load shedding
    auth: Literal["auto", "on", "off"] = Field(
        "auto", description="auto: bearer tokens required when a token file is set, open on "
                            "loopback without one, refuse to start on any other address "
                            "without one; on: tokens required; off: open on any address")
    api_tokens_file: Path | None = Field(
        None, description="token file: one 'name:sha256hex:scope,scope' line per token "
                          "(fusionnav token create appends to it)")
    plan_queue: int = Field(
        4, ge=0, le=10_000, description="plans that may wait for a free worker; beyond that "
                                        "POST /v1/plan answers 429 TOO_MANY_REQUESTS")
    loop_plan_cells: int = Field(
        128 * 128, ge=0, description="plans on a map of at most this many cells run on the "
                                     "event loop, not in a planning worker (0: every plan in a "
                                     "worker) [cells]")

    # -- live viewer, Foxglove and recordings (service/api/routes/viewer.py, service/foxglove/)
    feed_rate: float = Field(10.0, ge=0.5, le=50,
                             description="live feed frames per second (viewer, Foxglove) [Hz]")
    foxglove_port: int | None = Field(
        None, ge=0, le=65535, description="run a Foxglove WebSocket server on this port "
                                          "(0: any free port); unset: off")
    foxglove_host: str = Field("127.0.0.1", description="listen address of the Foxglove server")
    record_dir: Path | None = Field(
        None, description="write every navigation session as an MCAP file under this "
                          "directory; unset: off")

    # -- readiness of the robot control plane (issue 15)
    zenoh_required: bool = Field(
        False, description="a Zenoh session that cannot open (e.g. its listen port is taken) "
                           "stops the service at start-up; off: the service runs without robot "
                           "control and /readyz answers 503 with the reason (the image sets it on)")
    # -- fail-safe control (issue 14): defaults of the navigate request's navigation options
    sensor_timeout: float = Field(
        0.5, gt=0, le=60, description="obstacle reports older than this brake and hold the "
                                      "robot [s]")
    sensor_lost_timeout: float = Field(
        5.0, gt=0, le=600, description="obstacle reports older than this fail the navigation "
                                       "with SENSOR_LOST [s]")

    # -- fleet awareness (issue 13): the other robots as moving obstacles, the yield rule
    fleet_awareness: bool = Field(
        True, description="every robot sees the others on its map as moving obstacles and "
                          "yields by the traffic rule (docs/deployment.md, Fleet traffic)")

    @field_validator("ros2_namespace")
    @classmethod
    def _one_namespace_per_robot(cls, value: str | None) -> str | None:
        if value is not None:
            ros2_cmd_vel(ros2_robot_namespace(value, "robot"))  # ValueError names the rule
        return value

    def ros2_robot_set(self) -> Ros2Robots:
        """``ros2_robots`` and those of ``ros2_robots_file``, checked together."""
        return Ros2Robots(robots=(*self.ros2_robots,
                                  *load_robots(path=self.ros2_robots_file).robots))

    @model_validator(mode="after")
    def _ros2_robots_valid(self) -> Settings:
        robots = self.ros2_robot_set()  # a ValueError names what is wrong
        if self.ros2_namespace is not None:
            for robot in robots.robots:
                copy = ros2_cmd_vel(ros2_robot_namespace(self.ros2_namespace, robot.robot_id))
                if copy == robot.key("cmd_vel"):
                    raise ValueError(f"ROS 2 robot {robot.robot_id}'s commands already go to "
                                     f"{copy!r}; FUSIONNAV_ROS2_NAMESPACE would send them twice")
        return self

    @model_validator(mode="after")
    def _database_url_for_postgres(self) -> Settings:
        if self.store == "postgres" and not self.database_url:
            raise ValueError("FUSIONNAV_STORE=postgres needs FUSIONNAV_DATABASE_URL")
        return self

    @model_validator(mode="after")
    def _workers_share_a_store(self) -> Settings:
        if self.control_workers and self.store == "memory":
            raise ValueError("FUSIONNAV_CONTROL_WORKERS needs a store the processes share "
                             "(sqlite or postgres), not memory")
        return self

    @property
    def store_path(self) -> Path:
        """The SQLite file of the map store."""
        return self.data_dir / "maps.sqlite3"
