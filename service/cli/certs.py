"""fusionnav certs: the certificates and Zenoh configurations of an authenticated robot link.

  fusionnav certs init DIR                                  a certificate authority in DIR
  fusionnav certs issue DIR --name r1 --role robot          a node certificate (robot, service,
                                                            router), common name = --name
  fusionnav certs zenoh-config DIR --role robot --name r1   its Zenoh JSON5 (mutual TLS; access
                                                            control for router and service)

Give the JSON5 to fusionnav router / fusionnav sim as --zenoh-config FILE and to the
service as FUSIONNAV_ZENOH_CONFIG_FILE. See docs/security.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROLE_CHOICES = ("robot", "service", "router")


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("certs", help="certificates and Zenoh TLS/access-control configs",
                            description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    verbs = parser.add_subparsers(dest="certs_command", required=True, metavar="VERB")

    init = verbs.add_parser("init", help="create a certificate authority in DIR")
    init.add_argument("dir", type=Path, metavar="DIR")
    init.add_argument("--days", type=int, default=3650, help="validity [days] (default 3650)")
    init.add_argument("--force", action="store_true", help="replace an existing authority")
    init.set_defaults(handler=run_init)

    issue = verbs.add_parser("issue", help="issue a node certificate with the authority of DIR")
    issue.add_argument("dir", type=Path, metavar="DIR")
    issue.add_argument("--name", required=True,
                       help="node name: the certificate's common name (a robot's id)")
    issue.add_argument("--role", required=True, choices=ROLE_CHOICES)
    issue.add_argument("--san", action="append", default=[], metavar="NAME",
                       help="extra subject alternative name, DNS:host or IP:address "
                            "(repeatable; localhost, 127.0.0.1 and NAME are always in)")
    issue.add_argument("--days", type=int, default=365, help="validity [days] (default 365)")
    issue.add_argument("--force", action="store_true", help="replace an existing certificate")
    issue.set_defaults(handler=run_issue)

    config = verbs.add_parser("zenoh-config", help="write the Zenoh JSON5 of a node")
    config.add_argument("dir", type=Path, metavar="DIR")
    config.add_argument("--role", required=True, choices=ROLE_CHOICES)
    config.add_argument("--name", help="the node's certificate name (default: the role)")
    config.add_argument("--listen", default=None, metavar="EPS",
                        help="tls/ endpoints to listen on, comma-separated (default: "
                             "tls/localhost:7447 for a router, none otherwise)")
    config.add_argument("--connect", default=None, metavar="EPS",
                        help="tls/ endpoints to connect to, comma-separated (default: "
                             "tls/localhost:7447 for a robot or service, none for a router)")
    config.add_argument("--prefix", default="fusionnav", help="Zenoh key space prefix")
    config.add_argument("--certs-path", type=Path, metavar="PATH",
                        help="where the node sees DIR (e.g. a container mount); default DIR")
    config.add_argument("--robots-see-odometry", action="store_true",
                        help="let every robot read every robot's odometry (router/service "
                             "access control; fusionnav sim senses other robots that way)")
    config.add_argument("--output", "-o", type=Path, metavar="FILE",
                        help="where to write (default DIR/NAME.json5; '-' for stdout)")
    config.set_defaults(handler=run_zenoh_config)


def _fail(exc: ValueError) -> int:
    print(f"fusionnav certs: {exc}", file=sys.stderr)
    return 2


def run_init(args: argparse.Namespace) -> int:
    from service.security.certs import init_ca

    try:
        path = init_ca(args.dir, days=args.days, force=args.force)
    except ValueError as exc:
        return _fail(exc)
    print(f"certificate authority {path} (keep {path.with_suffix('.key')} secret)")
    return 0


def run_issue(args: argparse.Namespace) -> int:
    from service.security.certs import issue

    try:
        node = issue(args.dir, args.name, args.role, sans=args.san, days=args.days,
                     force=args.force)
    except ValueError as exc:
        return _fail(exc)
    print(f"{node.role} {node.name}: {node.certificate} {node.private_key}")
    return 0


def run_zenoh_config(args: argparse.Namespace) -> int:
    from link.config import split_endpoints
    from link.keys import KeySpace
    from service.security.certs import identities, identity
    from service.security.zenoh_acl import DEFAULT_ENDPOINT, dumps, node_config

    name = args.name or args.role
    router = args.role == "router"
    listen = split_endpoints(args.listen if args.listen is not None
                             else DEFAULT_ENDPOINT if router else "")
    connect = split_endpoints(args.connect if args.connect is not None
                              else "" if router else DEFAULT_ENDPOINT)
    try:
        node = identity(args.dir, name)
        if node.role != args.role:
            raise ValueError(f"certificate {name!r} is of role {node.role}, not {args.role}")
        config = node_config(args.dir, node, identities(args.dir), listen=listen,
                             connect=connect, keys=KeySpace(args.prefix),
                             certs_path=args.certs_path,
                             robots_see_odometry=args.robots_see_odometry)
    except ValueError as exc:
        return _fail(exc)
    text = dumps(config, node)
    if str(args.output) == "-":
        sys.stdout.write(text)
        return 0
    output = args.output or args.dir / f"{name}.json5"
    output.write_text(text)
    print(f"{node.role} {name}: {output}")
    return 0
