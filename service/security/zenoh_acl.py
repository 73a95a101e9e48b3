"""Zenoh configurations for mutual TLS and access control, made from a certificate directory.

Every node gets a JSON5 file with its TLS endpoints (only ``tls`` links are allowed:
``transport/link/protocols``), its certificate and key, the authority that verifies the other
side, and mutual TLS on. The router's and the service's files also hold the
``access_control`` block (Zenoh enforces it on the node whose configuration has it, on the
messages that cross that node's links; subjects are matched by the common name of the
certificate the other side presented), with everything not allowed denied:

=======================  =========  =====================================  ========================
subject (common names)   flow       messages                               key expressions
=======================  =========  =====================================  ========================
robot ``R``              ingress    put                                    ``P/robots/R/odom``,
                                                                           ``P/robots/R/obstacles``
robot ``R``              ingress    liveliness_token                       ``P/robots/R``
robot ``R``              ingress    declare_subscriber                     ``P/robots/R/cmd_vel``
robot ``R``              egress     put                                    ``P/robots/R/cmd_vel``
every robot              ingress    declare_liveliness_subscriber,         ``P/services/*``
                                    liveliness_query
every robot              egress     liveliness_token                       ``P/services/*``
every robot              egress     declare_subscriber                     ``P/robots/*/odom``,
                                                                           ``P/robots/*/obstacles``
every service            ingress    put                                    ``P/robots/*/cmd_vel``,
                                                                           ``P/robots/*/status``,
                                                                           ``P/robots/*/route``
every service            ingress    declare_subscriber                     ``P/robots/*/odom``,
                                                                           ``P/robots/*/obstacles``,
                                                                           ``P/robots/*/status``,
                                                                           ``P/robots/*/route``
every service            egress     put                                    the same
every service            egress     declare_subscriber                     ``P/robots/*/cmd_vel``,
                                                                           ``P/robots/*/status``,
                                                                           ``P/robots/*/route``
every service            ingress    liveliness_token                       ``P/services/*``,
                                                                           ``P/leases/*/*``
every service            ingress    declare_liveliness_subscriber,         ``P/robots/*``,
                                    liveliness_query                       ``P/services/*``,
                                                                           ``P/leases/*/*``
every service            egress     liveliness_token                       the same
every router             both       every message                          ``P/**``
=======================  =========  =====================================  ========================

(``P`` is the key space prefix, ``fusionnav`` by default.) So robot ``R`` may publish only
its own odometry and obstacles, declare only its own liveliness token, subscribe only to its
own commands and learn which services are alive; only services may command robots and publish
their status and route ahead; replicas of the service hear each other's statuses, routes and
lease tokens (scale-out: every replica's traffic rule sees the routes of the robots the others
drive). Robots do not receive the routes.
The egress ``declare_subscriber`` rules forward the subscriptions of the other side: a Zenoh
publisher stops sending once it learns that nothing matches its key, so without them a robot's
odometry publisher, or the service's command publisher, falls silent after its first message.
With ``robots_see_odometry`` every robot may also subscribe to ``P/robots/*/odom`` and receive
it (``fusionnav sim`` senses the other simulated robots from their odometry; real robots have
sensors and do not need it).

The robots are the certificates of role ``robot`` found in the directory: a new robot needs
its certificate issued, the router's and service's files written again and those nodes
restarted (Zenoh reads access control only at start).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from link.keys import KeySpace

from .certs import CertError, Identity, Role, ca_files

ALL_MESSAGES = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                "liveliness_token", "liveliness_query", "declare_liveliness_subscriber")
WATCH = ["declare_liveliness_subscriber", "liveliness_query"]
DEFAULT_ENDPOINT = "tls/localhost:7447"
MODES: dict[Role, str] = {"router": "router", "service": "peer", "robot": "client"}
"""The session mode a role's file names (fusionnav's own settings override it at run time)."""


def _rule(rule_id: str, flow: str, messages: Sequence[str], key_exprs: Sequence[str]) -> dict:
    flows = ["ingress", "egress"] if flow == "both" else [flow]
    return {"id": rule_id, "permission": "allow", "flows": flows, "messages": list(messages),
            "key_exprs": list(key_exprs)}


def access_control(identities: Sequence[Identity], keys: KeySpace | None = None, *,
                   robots_see_odometry: bool = False) -> dict:
    """The ``access_control`` block for the certificates ``identities`` (deny by default; see
    the module's table); ``robots_see_odometry`` lets every robot read every robot's odometry
    (``fusionnav sim`` senses the other simulated robots that way)."""
    keys = keys or KeySpace()
    robots = [i.name for i in identities if i.role == "robot"]
    services = [i.name for i in identities if i.role == "service"]
    routers = [i.name for i in identities if i.role == "router"]
    rules: list[dict] = []
    subjects: list[dict] = []
    policies: list[dict] = []

    def policy(subject_id: str, names: Sequence[str], new_rules: list[dict]) -> None:
        if not names:
            return
        rules.extend(new_rules)
        subjects.append({"id": subject_id, "cert_common_names": list(names)})
        policies.append({"id": subject_id, "rules": [r["id"] for r in new_rules],
                         "subjects": [subject_id]})

    for rid in robots:
        policy(f"robot-{rid}", [rid], [
            _rule(f"robot-{rid}-publishes", "ingress", ["put"],
                  [keys.odom(rid), keys.obstacles(rid)]),
            _rule(f"robot-{rid}-token", "ingress", ["liveliness_token"], [keys.robot_alive(rid)]),
            _rule(f"robot-{rid}-subscribes", "ingress", ["declare_subscriber"],
                  [keys.cmd_vel(rid)]),
            _rule(f"robot-{rid}-commanded", "egress", ["put"], [keys.cmd_vel(rid)]),
        ])
    sensed = [keys.odom("*"), keys.obstacles("*")]
    robot_rules = [
        _rule("robots-watch-services", "ingress", WATCH, [keys.service_alive("*")]),
        _rule("robots-see-services", "egress", ["liveliness_token"], [keys.service_alive("*")]),
        _rule("robots-see-listeners", "egress", ["declare_subscriber"], sensed),
    ]
    if robots_see_odometry:
        robot_rules += [
            _rule("robots-subscribe-odometry", "ingress", ["declare_subscriber"],
                  [keys.odom("*")]),
            _rule("robots-receive-odometry", "egress", ["put"], [keys.odom("*")]),
        ]
    policy("robots", robots, robot_rules)
    status, route = keys.status("*"), keys.route("*")
    tokens = [keys.robot_alive("*"), keys.service_alive("*"), keys.lease_alive("*", "*")]
    own_tokens = [keys.service_alive("*"), keys.lease_alive("*", "*")]
    policy("services", services, [
        _rule("services-publish", "ingress", ["put"], [keys.cmd_vel("*"), status, route]),
        _rule("services-subscribe", "ingress", ["declare_subscriber"], [*sensed, status, route]),
        _rule("services-receive", "egress", ["put"], [*sensed, status, route]),
        _rule("services-see-listeners", "egress", ["declare_subscriber"],
              [keys.cmd_vel("*"), status, route]),
        _rule("services-tokens", "ingress", ["liveliness_token"], own_tokens),
        _rule("services-watch", "ingress", WATCH, tokens),
        _rule("services-see-tokens", "egress", ["liveliness_token"], tokens),
    ])
    policy("routers", routers, [
        _rule("routers-route", "both", ALL_MESSAGES, [f"{keys.prefix}/**"]),
    ])
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def node_config(directory: Path, node: Identity, identities: Sequence[Identity], *,
                listen: Sequence[str] = (), connect: Sequence[str] = (),
                keys: KeySpace | None = None, certs_path: Path | None = None,
                robots_see_odometry: bool = False) -> dict:
    """The Zenoh configuration of ``node`` (one of ``identities``, all from ``directory``).

    listen, connect: ``tls/host:port`` endpoints (other protocols are refused).
    certs_path: where ``directory`` is seen by the node (e.g. a container's mount), default
        ``directory`` itself (absolute).
    robots_see_odometry: see :func:`access_control`.
    """
    for endpoint in (*listen, *connect):
        if not endpoint.startswith("tls/"):
            raise CertError(f"endpoint {endpoint!r} is not a tls/ endpoint")
    if node.role != "router" and not (listen or connect):
        raise CertError(f"a {node.role} needs an endpoint to listen on or connect to")
    root = Path(certs_path) if certs_path is not None else directory.resolve()
    ca_cert = root / ca_files(directory)[0].name
    cert, key = str(root / node.certificate.name), str(root / node.private_key.name)
    tls = {"root_ca_certificate": str(ca_cert), "enable_mtls": True,
           "connect_certificate": cert, "connect_private_key": key,
           "listen_certificate": cert, "listen_private_key": key,
           "verify_name_on_connect": True, "close_link_on_expiration": True}
    config: dict = {
        "mode": MODES[node.role],
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": list(connect)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"link": {"protocols": ["tls"], "tls": tls}},
    }
    if node.role in ("router", "service"):
        config["access_control"] = access_control(identities, keys,
                                                  robots_see_odometry=robots_see_odometry)
    return config


def dumps(config: dict, node: Identity) -> str:
    """``config`` as a JSON5 document with a header naming its node."""
    header = (f"// Zenoh configuration of {node.role} {node.name!r}, written by "
              f"'fusionnav certs zenoh-config'.\n// Mutual TLS only; see docs/security.md.\n")
    return header + json.dumps(config, indent=2) + "\n"
