"""``fusionnav sim``: placeholder until its owner lands the real command."""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("sim", help="run the Zenoh robot simulator (not implemented yet)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    print("fusionnav sim: not implemented yet", file=sys.stderr)
    return 2
