"""``fusionnav sim``: the simulated diff-drive robot as a process on the Zenoh link, a drop-in
for a real robot: it publishes odometry and what its range sensor sees, and drives by the
commands it gets, stopping when they stop (the command watchdog).

The true obstacles the planner does not know come from ``--obstacles FILE`` (the JSON list
``[{"x": .., "y": .., "radius": .., "vx": .., "vy": ..}, ...]`` of ``fusionnav simulate``;
``vx``, ``vy`` optional) or are placed at random on the global path to ``--goal`` with
``--unknown-obstacles N --seed S``. By default the robot matches the controller's default
limits. Runs until SIGINT or SIGTERM; prints one line per link state change.

``--ros2 --namespace NS``: the robot speaks what ``zenoh-bridge-ros2dds`` puts on Zenoh for a
ROS 2 robot in namespace ``NS`` (:mod:`service.sim.ros2`: CDR odometry, tf with a drifting
``map -> odom``, a latched ``tf_static`` with the laser ``--laser-x`` ahead of the base, a
full-circle ``LaserScan``; Twist or, with ``--twist-stamped``, TwistStamped commands in),
without any fusionnav key: no liveliness token, no sensing of the other robots.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from . import one_line_errors
from .plan import point
from .router import DEFAULT_CONNECT, add_zenoh_arguments, shutdown_event, zenoh_settings
from .simulate import add_dropout_argument, dropouts, load_obstacles, pose


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("sim", help="run a simulated robot on the Zenoh link",
                            description="Run a simulated diff-drive robot as a process on "
                                        "the Zenoh link, a drop-in for a real robot: it "
                                        "publishes odometry and what its range sensor sees, and "
                                        "drives by the commands it gets, stopping when they "
                                        "stop (the command watchdog).")
    parser.add_argument("--robot-id", default="r1", help="robot id (default r1)")
    parser.add_argument("--map", required=True, type=Path, help="map file (.yaml, .png, .pgm, "
                                                                 ".map)")
    parser.add_argument("--resolution", type=float,
                        help="override the map's resolution [m] (default: the file's)")
    parser.add_argument("--start", required=True, metavar="X,Y,THETA", type=pose,
                        help="start pose [m, m, rad]")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--obstacles", type=Path, metavar="FILE",
                       help="JSON list of true obstacles unknown to the planner, e.g. "
                            "examples/obstacles.json (default: none)")
    group.add_argument("--unknown-obstacles", type=int, metavar="N",
                       help="place N random obstacles on the path to --goal (default: none)")
    parser.add_argument("--goal", metavar="X,Y", type=point,
                        help="goal whose path --unknown-obstacles are placed on [m] "
                             "(default: none)")
    parser.add_argument("--seed", type=int, default=0, help="seed of --unknown-obstacles")
    parser.add_argument("--radius", type=float,
                        help="footprint radius [m] (default: the controller's, 0.2)")
    parser.add_argument("--max-speed", type=float,
                        help="forward speed limit [m/s] (default: the controller's, 0.5)")
    parser.add_argument("--sensor-range", type=float, default=3.0, help="[m] (default 3)")
    parser.add_argument("--tick", type=float, default=0.05,
                        help="simulation and odometry period [s] (default 0.05)")
    parser.add_argument("--command-timeout", type=float, default=0.5,
                        help="watchdog: stop without a fresh command for this long [s]")
    parser.add_argument("--max-command-age", type=float, default=0.5,
                        help="drop commands stamped longer ago than this [s] (wall clocks of "
                             "robot and service must agree; 0 disables the check)")
    add_dropout_argument(parser, "seconds since the first motion command")
    parser.add_argument("--prefix", default="fusionnav", help="Zenoh key space prefix")
    parser.add_argument("--ignore-peers", action="store_true",
                        help="do not sense the other robots on the prefix (by default their "
                             "odometry makes them moving circles for the sensor and for "
                             "collisions)")
    parser.add_argument("--mode", choices=("peer", "client"), default="peer",
                        help="Zenoh session mode (default peer: straight to the service; "
                             "client: through a router, which routes samples between clients "
                             "but not between peers, so robots that must sense each other "
                             "through a router run as clients)")
    ros2 = parser.add_argument_group("ROS 2 (what zenoh-bridge-ros2dds would publish)")
    ros2.add_argument("--ros2", action="store_true",
                      help="speak ROS 2 CDR on the bridge's keys {namespace}/odom, scan, tf, "
                           "tf_static, cmd_vel instead of the fusionnav keys")
    ros2.add_argument("--namespace", metavar="NS",
                      help="the ROS 2 namespace (default: the robot id; '' for none)")
    ros2.add_argument("--laser-x", type=float, default=0.1,
                      help="laser mounted this far ahead of the base [m] (default 0.1)")
    ros2.add_argument("--twist-stamped", action="store_true",
                      help="commands are TwistStamped (Nav2 from Jazzy on), not Twist")
    ros2.add_argument("--no-drift", action="store_true",
                      help="a fixed map -> odom of (0.3, -0.2, 0.05 rad) instead of one that "
                           "drifts at 1 cm/s, 0.5 cm/s and 0.002 rad/s")
    add_zenoh_arguments(parser, listen="", connect=DEFAULT_CONNECT)
    parser.set_defaults(handler=run)


@one_line_errors("sim")  # also the InputError of load_obstacles, naming its field
def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from client.robot_link import RobotLink
    from link.config import open_session
    from link.keys import KeySpace, check_chunk
    from service.core import PlanningError, load_map, plan
    from service.core.dwa import DWAOptions
    from service.core.nav.options import NavigatorOptions
    from service.core.scenes import place_unknown_obstacles
    from service.offline import sim_options_for
    from service.sim import DiffDriveSim, RangeSensor, SensorOptions
    from service.sim.peers import PeerWatch
    from service.sim.process import SimRobot
    from service.sim.ros2 import Drift, Ros2SimLink, Ros2SimRobot

    try:
        rid = check_chunk(args.robot_id, "robot id")
        grid = load_map(args.map, resolution=args.resolution)
        sim_options = sim_options_for(DWAOptions(), NavigatorOptions())
        overrides = {k: v for k, v in (("radius", args.radius), ("max_speed", args.max_speed))
                     if v is not None}
        sim_options = replace(sim_options, **overrides)
        obstacles = []
        if args.obstacles is not None:
            obstacles = load_obstacles(args.obstacles)
        elif args.unknown_obstacles:
            if args.goal is None:
                raise ValueError("--unknown-obstacles needs --goal X,Y")
            path = plan(grid, args.start[:2], args.goal, robot_radius=sim_options.radius,
                        safety_margin=0.05).smoothed
            obstacles = place_unknown_obstacles(grid, path, args.unknown_obstacles,
                                                seed=args.seed, robot_radius=sim_options.radius)
        sensor_dropouts = dropouts(args.sensor_dropout)
        sim = DiffDriveSim(grid, args.start, obstacles, sim_options)
        sensor = RangeSensor(SensorOptions(max_range=args.sensor_range))
        session = open_session(zenoh_settings(args, args.mode, timestamping=args.ros2))
    except PlanningError as exc:
        raise ValueError(exc.message) from exc
    stop = shutdown_event()
    keys = KeySpace(args.prefix)

    def on_event(message: str) -> None:
        print(f"sim {rid} t={sim.time:.2f} s: {message}", flush=True)

    ready = (f"sim {rid} ready at {tuple(round(v, 3) for v in args.start)} with "
             f"{len(obstacles)} unknown obstacles: "
             f"{json.dumps([[o.x, o.y, o.radius] for o in obstacles])}")
    if args.ros2:
        namespace = rid if args.namespace is None else args.namespace
        drift = Drift(vx=0.0, vy=0.0, w=0.0) if args.no_drift else Drift()
        with session, Ros2SimLink(session, namespace, laser_x=args.laser_x, drift=drift,
                                  command_timeout=args.command_timeout,
                                  twist_stamped=args.twist_stamped) as ros2_link:
            print(f"{ready} (ROS 2, keys {ros2_link.key('*')})", flush=True)
            report = Ros2SimRobot(ros2_link, sim, sensor, tick=args.tick,
                                  dropouts=sensor_dropouts, on_event=on_event).run(stop)
    else:
        with session, RobotLink(session, rid, keys=keys, command_timeout=args.command_timeout,
                                max_age=args.max_command_age or None,
                                footprint=sim_options.radius) as link, \
                PeerWatch(session, rid, keys=keys, default_radius=sim_options.radius) as peers:
            robot = SimRobot(link, sim, sensor, tick=args.tick, dropouts=sensor_dropouts,
                             on_event=on_event, peers=None if args.ignore_peers else peers.circles)
            print(ready, flush=True)
            report = robot.run(stop)
    collision = "none" if report.collision is None else report.collision.what
    s = sim.state
    print(f"sim {rid} stopped at ({s.x:.3f}, {s.y:.3f}, {s.theta:.3f}): {report.ticks} ticks "
          f"({report.late} late), travelled {report.travelled:.2f} m, collision {collision}",
          flush=True)
    return 0
