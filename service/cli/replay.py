"""``fusionnav replay BAG``: a rosbag2 recording (a directory with ``metadata.yaml``, SQLite or
MCAP) played into the service over Zenoh as zenoh-bridge-ros2dds would have forwarded it live
(:mod:`service.ros2.replay`): odometry, scans, TF and ``amcl_pose`` on the keys of their topics,
at the recorded pace, their stamps moved to today. The service must list the robot in
``FUSIONNAV_ROS2_ROBOTS`` (docs/ros2.md). Prints one summary line; stops early on SIGINT or
SIGTERM.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import one_line_errors
from .router import DEFAULT_CONNECT, add_zenoh_arguments, shutdown_event, zenoh_settings


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("replay", help="replay a rosbag2 recording into the service",
                            description="Replay a rosbag2 recording (SQLite or MCAP) into the "
                                        "service over Zenoh as zenoh-bridge-ros2dds would have "
                                        "forwarded it: Odometry, LaserScan, TF and amcl_pose "
                                        "CDR on the keys of their topics, at the recorded pace.")
    parser.add_argument("bag", type=Path, help="the bag directory (or its .db3/.mcap file)")
    parser.add_argument("--namespace", default="",
                        help="put the keys under this namespace, like the bridge's -n "
                             "(default: none, /tb3/scan -> tb3/scan)")
    parser.add_argument("--rate", type=float, default=1.0, help="playback speed factor")
    parser.add_argument("--topics", default="",
                        help="comma-separated topics to replay (default: every topic of a "
                             "type the service reads)")
    parser.add_argument("--no-restamp", action="store_true",
                        help="keep the recorded header stamps (the service then rejects them "
                             "as old unless the bag was just recorded)")
    add_zenoh_arguments(parser, listen="", connect=DEFAULT_CONNECT)
    parser.set_defaults(handler=run)


@one_line_errors("replay")
def run(args: argparse.Namespace) -> int:
    from link.config import open_session
    from service.ros2.replay import ReplayOptions, replay

    options = ReplayOptions(rate=args.rate, restamp=not args.no_restamp, namespace=args.namespace,
                            topics=tuple(t for t in args.topics.split(",") if t))
    bag = args.bag.parent if args.bag.is_file() else args.bag
    if not (bag / "metadata.yaml").is_file():
        raise ValueError(f"{args.bag} is not a rosbag2 recording (no metadata.yaml)")
    session = open_session(zenoh_settings(args, "peer", timestamping=True))
    stop = shutdown_event()
    with session:
        try:
            report = replay(bag, session, options, stop)
        except Exception as exc:  # rosbags' reader errors: an unreadable recording
            print(f"fusionnav replay: cannot read {bag}: {exc}", file=sys.stderr)
            return 2
    sent = ", ".join(f"{topic} {n}" for topic, n in sorted(report.sent.items())) or "nothing"
    print(f"replayed {sum(report.sent.values())} messages ({sent})"
          + (f"; not decodable: {dict(report.bad)}" if report.bad else "")
          + (f"; skipped topics: {', '.join(sorted(report.skipped))}" if report.skipped else ""),
          flush=True)
    return 0
