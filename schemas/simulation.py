"""``fusionnav simulate --json``: one simulated run, told in the robot API's models.

The same documents as ``GET /v1/robots/{id}`` (``navigation``, ``plan``, ``path``,
``trajectory``), ``POST /v1/plan`` (``plan``) and the Zenoh link (``commands``, ``obstacles``),
so one parser reads a simulation and a real robot alike. Every time in this document is
simulated time [s] since the start (``stamp``, ``elapsed``, ``t``), not wall-clock time; angles
are radians.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from .base import Point2D, WireModel
from .planning import PlanResponse
from .robot import NavigationStatus, SensedObstacle, TrajectoryPoint, VelocityCommand


class SimulatedCollision(WireModel):
    """The footprint touched an obstacle at ``t`` [s]: robot centre ``x``, ``y`` [m] at its last
    free pose, the contact ``point``, and ``what``: ``map`` (an occupied cell or the map's edge)
    or ``obstacle`` (``index`` into ``obstacles``) or ``robot`` (another robot)."""

    t: float
    x: float
    y: float
    point: Point2D
    what: Literal["map", "obstacle", "robot"]
    index: int = -1


class SimulationReport(WireModel):
    """A simulated run: the final ``navigation`` status (robot ``sim``, session ``simulate``),
    the first global ``plan`` (null when planning failed at the start), the ``path`` followed at
    the end, the ``trajectory`` (one point per control period), the ``commands`` sent (one per
    period, ``seq`` from 0), the unknown ``obstacles`` (true positions at the start) and the
    ``collision``, if any."""

    navigation: NavigationStatus
    plan: PlanResponse | None
    path: list[Point2D]
    trajectory: list[TrajectoryPoint]
    commands: list[VelocityCommand]
    obstacles: list[SensedObstacle]
    collision: SimulatedCollision | None
    wall_time_ms: float = Field(description="wall-clock time the run took [ms]")
