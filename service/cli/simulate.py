"""``fusionnav simulate``: placeholder until its owner lands the real command."""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("simulate", help="simulate the DWA robot (not implemented yet)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    print("fusionnav simulate: not implemented yet", file=sys.stderr)
    return 2
