"""One robot's Foxglove channels and the conversion of a live-feed frame to Foxglove's own
messages (``foxglove.messages``, protobuf on the wire), so that the 3D and Plot panels show
them with no configuration.

Topics (ROS-like namespaces, one set per robot ``{id}``):

* ``/{id}/map``: ``foxglove.Grid`` of the map the robot navigates on, frame ``map``, one
  ``occupancy`` int8 field (``nav_msgs/OccupancyGrid`` values: -1 unknown, 0..100), rows from
  the bottom-left corner at the map's origin; sent when the session (or map) changes and when
  a client subscribes;
* ``/{id}/tf``: ``foxglove.FrameTransforms``, ``map`` -> ``{id}/base_link``;
* ``/{id}/odom``: ``foxglove.Odometry`` (pose, ``linear_velocity.x`` = v [m/s],
  ``angular_velocity.z`` = omega [rad/s]);
* ``/{id}/scene``: ``foxglove.SceneUpdate`` with the entities ``footprint`` (a disc of the
  robot's radius, frame ``{id}/base_link``), ``path`` (the waypoints followed), ``key_points``
  (the current one larger, orange), ``goal`` and ``obstacles`` (what the robot senses, frame
  ``map``);
* ``/{id}/cmd_vel``: the last command sent, JSON with the wire schema ``VelocityCommand``
  (Twist-like: ``linear.x`` [m/s], ``angular.z`` [rad/s]; Foxglove has no Twist schema of its
  own).
"""

from __future__ import annotations

import json
import math

import foxglove
from foxglove import channels as fc
from foxglove import messages as fm

from schemas.live import LiveRobot
from schemas.robot import VelocityCommand
from service.core import GridMap

PATH_COLOR = fm.Color(r=0.1, g=0.45, b=0.95, a=1.0)
KEY_COLOR = fm.Color(r=0.1, g=0.45, b=0.95, a=0.9)
CURRENT_COLOR = fm.Color(r=1.0, g=0.55, b=0.0, a=1.0)
ROBOT_COLOR = fm.Color(r=0.0, g=0.65, b=0.3, a=0.8)
OBSTACLE_COLOR = fm.Color(r=0.85, g=0.1, b=0.1, a=0.8)
GOAL_COLOR = fm.Color(r=0.6, g=0.0, b=0.8, a=1.0)
COMMAND_SCHEMA = foxglove.Schema(
    name="fusionnav.VelocityCommand", encoding="jsonschema",
    data=json.dumps(VelocityCommand.model_json_schema()).encode())


def stamp(ns: int) -> fm.Timestamp:
    return fm.Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def yaw(theta: float) -> fm.Quaternion:
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2))


def at(x: float, y: float, theta: float = 0.0, z: float = 0.0) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=x, y=y, z=z), orientation=yaw(theta))


def grid_message(grid: GridMap, ns: int) -> fm.Grid:
    """The map as a Grid in frame ``map``: cell (0, 0) at the origin, rows upwards."""
    data = grid.data.astype("int8", copy=False)
    return fm.Grid(
        timestamp=stamp(ns), frame_id="map",
        pose=at(float(grid.origin[0]), float(grid.origin[1])),
        column_count=int(data.shape[1]),
        cell_size=fm.Vector2(x=grid.resolution, y=grid.resolution),
        row_stride=int(data.shape[1]), cell_stride=1,
        fields=[fm.PackedElementField(name="occupancy", offset=0,
                                      type=fm.PackedElementFieldNumericType.Int8)],
        data=data.tobytes())


def scene_message(robot: LiveRobot, ns: int) -> fm.SceneUpdate:
    """Footprint, path, key points, goal and sensed obstacles of ``robot``."""
    t, base = stamp(ns), f"{robot.robot_id}/base_link"
    entities = [fm.SceneEntity(timestamp=t, frame_id=base, id="footprint", cylinders=[
        fm.CylinderPrimitive(pose=at(0, 0, z=0.05), size=fm.Vector3(
            x=2 * (robot.radius or 0.2), y=2 * (robot.radius or 0.2), z=0.1),
            bottom_scale=1.0, top_scale=1.0, color=ROBOT_COLOR)], arrows=[
        fm.ArrowPrimitive(pose=at(0, 0, z=0.1), shaft_length=robot.radius or 0.2,
                          shaft_diameter=0.04, head_length=0.08, head_diameter=0.1,
                          color=ROBOT_COLOR)])]
    points = [fm.Point3(x=x, y=y, z=0.02) for x, y in robot.path]
    if points:
        current = robot.key_point if robot.key_point is not None else -1
        entities.append(fm.SceneEntity(timestamp=t, frame_id="map", id="path", lines=[
            fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=0.04,
                             points=points, color=PATH_COLOR)]))
        entities.append(fm.SceneEntity(timestamp=t, frame_id="map", id="key_points", spheres=[
            fm.SpherePrimitive(pose=at(x, y, z=0.05), size=fm.Vector3(x=s, y=s, z=s),
                               color=CURRENT_COLOR if i == current else KEY_COLOR)
            for i, (x, y) in enumerate(robot.path) for s in [0.25 if i == current else 0.12]]))
    if robot.goal is not None:
        entities.append(fm.SceneEntity(timestamp=t, frame_id="map", id="goal", spheres=[
            fm.SpherePrimitive(pose=at(*robot.goal, z=0.1), size=fm.Vector3(x=0.3, y=0.3, z=0.3),
                               color=GOAL_COLOR)]))
    entities.append(fm.SceneEntity(timestamp=t, frame_id="map", id="obstacles", cylinders=[
        fm.CylinderPrimitive(pose=at(x, y, z=0.15), size=fm.Vector3(
            x=max(2 * r, 0.05), y=max(2 * r, 0.05), z=0.3), bottom_scale=1.0, top_scale=1.0,
            color=OBSTACLE_COLOR) for x, y, r in robot.obstacles]))
    return fm.SceneUpdate(entities=entities)


class RobotChannels:
    """The channels of one robot in ``context`` (see the module doc for the topics)."""

    def __init__(self, context: foxglove.Context, robot_id: str) -> None:
        p = f"/{robot_id}"
        self.robot_id = robot_id
        self.map = fc.GridChannel(f"{p}/map", context=context)
        self.tf = fc.FrameTransformsChannel(f"{p}/tf", context=context)
        self.odom = fc.OdometryChannel(f"{p}/odom", context=context)
        self.scene = fc.SceneUpdateChannel(f"{p}/scene", context=context)
        self.cmd = foxglove.Channel(f"{p}/cmd_vel", schema=COMMAND_SCHEMA,
                                    message_encoding="json", context=context)

    def log_map(self, grid: GridMap, ns: int) -> None:
        self.map.log(grid_message(grid, ns), log_time=ns)

    def log(self, robot: LiveRobot, command: VelocityCommand | None, ns: int) -> None:
        """Pose, odometry, scene of ``robot`` and the last ``command`` sent to it at ``ns``
        [ns since the epoch]."""
        t, pose = stamp(ns), robot.pose
        if pose is not None:
            self.tf.log(fm.FrameTransforms(transforms=[fm.FrameTransform(
                timestamp=t, parent_frame_id="map", child_frame_id=f"{robot.robot_id}/base_link",
                translation=fm.Vector3(x=pose.x, y=pose.y, z=0.0), rotation=yaw(pose.theta))]),
                log_time=ns)
            self.odom.log(fm.Odometry(
                timestamp=t, frame_id="map", body_frame_id=f"{robot.robot_id}/base_link",
                pose=at(pose.x, pose.y, pose.theta), linear_velocity=fm.Vector3(x=pose.v),
                angular_velocity=fm.Vector3(z=pose.omega)), log_time=ns)
            self.scene.log(scene_message(robot, ns), log_time=ns)
        if command is not None:
            self.cmd.log(command.model_dump(mode="json"), log_time=ns)

    def close(self) -> None:
        for channel in (self.map, self.tf, self.odom, self.scene, self.cmd):
            channel.close()
