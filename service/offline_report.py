"""An offline run's outcome (:class:`service.offline.Outcome`) -> the wire's
:class:`schemas.simulation.SimulationReport` (``fusionnav simulate --json``).

Beside the offline runner rather than in :mod:`service.convert`: the outcome holds the
simulator's types (:class:`service.sim.Collision`), which sit above the conversions, so the
conversion of a run looks down at both.
"""

from __future__ import annotations

import numpy as np

from schemas import Point2D
from schemas.robot import (
    Goal,
    NavigationStatus,
    SensedObstacle,
    TrajectoryPoint,
    Vector3,
    VelocityCommand,
)
from schemas.simulation import SimulatedCollision, SimulationReport
from service.convert import finite, nav_event, plan_response
from service.offline import Outcome


def simulation_report(outcome: Outcome, goal: tuple[float, float], goal_yaw: float | None,
                      waypoints: str = "smoothed") -> SimulationReport:
    """A :func:`service.offline.run_simulation` outcome -> :class:`SimulationReport` (the robot
    API's models; times are simulated seconds). ``waypoints``: the plan's polyline the navigator
    followed (``NavigatorOptions.waypoints``)."""
    followed = (np.empty((0, 2)) if outcome.final_plan is None
                else getattr(outcome.final_plan, waypoints))
    reached = max((e.key_point for e in outcome.events if e.kind == "key_point"), default=-1)
    status = NavigationStatus(
        robot_id="sim", session_id="simulate", seq=len(outcome.commands),
        stamp=outcome.travel_time, state=outcome.state, reason=outcome.reason,
        message=outcome.message, goal=Goal(x=goal[0], y=goal[1], theta=goal_yaw),
        current_key_point=max(0, min(reached + 1, len(followed) - 1)), waypoints=len(followed),
        distance_remaining=0.0 if outcome.success else None, elapsed=outcome.travel_time,
        travelled=outcome.travelled_length, min_clearance=finite(outcome.min_clearance),
        replans=outcome.replans, recoveries=outcome.recoveries,
        guard_interventions=outcome.interventions.guard,
        rotations=outcome.interventions.rotations,
        sensor_stale_seconds=outcome.interventions.sensor_stale_seconds,
        events=[nav_event(e, e.t) for e in outcome.events])
    c = outcome.collision
    collision = None if c is None else SimulatedCollision(
        t=c.t, x=c.x, y=c.y, point=Point2D(x=c.point[0], y=c.point[1]), what=c.what,
        index=c.index)
    rows = outcome.trajectory.tolist()
    return SimulationReport(
        navigation=status,
        plan=None if outcome.plan is None else plan_response(outcome.plan, None),
        path=[Point2D(x=x, y=y) for x, y in followed.tolist()],
        trajectory=[TrajectoryPoint(t=t, x=x, y=y, theta=th, v=v, omega=w)
                    for t, x, y, th, v, w in rows],
        commands=[VelocityCommand(seq=k, stamp=rows[k][0], source="simulate",
                                  linear=Vector3(x=v), angular=Vector3(z=w))
                  for k, (v, w) in enumerate(outcome.commands.tolist())],
        obstacles=[SensedObstacle(x=o.x, y=o.y, radius=o.radius, vx=o.vx, vy=o.vy)
                   for o in outcome.obstacles],
        collision=collision, wall_time_ms=outcome.wall_time * 1e3)
