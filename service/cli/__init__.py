"""The ``fusionnav`` command line. Each subcommand lives in its own module of this package and
exposes ``register(subparsers)``; heavy imports happen inside the handlers, not here."""

from __future__ import annotations

import argparse
import functools
import importlib
import sys
from collections.abc import Callable, Sequence
from typing import Any, cast

SUBCOMMANDS = ("plan", "simulate", "serve", "sim", "replay", "router", "certs", "token")


class DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, ``(default: X)``, unless its help already says what the
    default is (``default`` in the text) or there is nothing to show (``None``, a flag's
    ``False``)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "default" in text.lower() or any(action.default is nothing for nothing in (
                None, False, argparse.SUPPRESS)):
            return text
        return super()._get_help_string(action)


def show_defaults(parser: argparse.ArgumentParser) -> None:
    """Give ``parser`` and its subcommands, at any depth, the :class:`DefaultsFormatter` (mixed
    into a formatter of their own, e.g. ``RawTextHelpFormatter``)."""
    own = cast(type[argparse.HelpFormatter], parser.formatter_class)
    if not issubclass(own, DefaultsFormatter):
        mixed: Any = (DefaultsFormatter if own is argparse.HelpFormatter else
                      type(f"Defaults{own.__name__}", (DefaultsFormatter, own), {}))
        parser.formatter_class = mixed
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for command in action.choices.values():
                show_defaults(command)


Handler = Callable[[argparse.Namespace], int]


def one_line_errors(command: str) -> Callable[[Handler], Handler]:
    """Decorate the handler of ``fusionnav COMMAND``: a ``ValueError`` it raises (bad input, an
    option's value; also an ``InputError``, which names its ``field``) becomes one line on stderr,
    ``fusionnav COMMAND: [field: ]message``, and exit status 2, not a traceback."""

    def decorate(handler: Handler) -> Handler:
        @functools.wraps(handler)
        def run(args: argparse.Namespace) -> int:
            try:
                return handler(args)
            except ValueError as exc:
                field = getattr(exc, "field", None)
                print(f"fusionnav {command}: {f'{field}: ' if field else ''}{exc}",
                      file=sys.stderr)
                return 2
        return run
    return decorate


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fusionnav",
        description="fusionnav: improved A* planning over HTTP, DWA control over Zenoh.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in SUBCOMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    show_defaults(parser)  # every --help shows the defaults
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run the chosen subcommand's handler (``args.handler(args) -> int``)."""
    args = build_parser().parse_args(argv)
    return int(args.handler(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
