"""``fusionnav plan``: placeholder, replaced shortly by the real command."""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("plan", help="plan a path on a map file (not implemented yet)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    print("fusionnav plan: not implemented yet", file=sys.stderr)
    return 2
