"""The ``fusionnav`` command line. Each subcommand lives in its own module of this package and
exposes ``register(subparsers)``; heavy imports happen inside the handlers, not here."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

SUBCOMMANDS = ("plan", "simulate", "serve", "sim", "router", "certs", "token")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fusionnav",
        description="fusionnav: improved A* planning over HTTP, DWA control over Zenoh.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in SUBCOMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run the chosen subcommand's handler (``args.handler(args) -> int``)."""
    args = build_parser().parse_args(argv)
    return int(args.handler(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
