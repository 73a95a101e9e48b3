"""``fusionnav token``: create, list and revoke API tokens in the token file (docs/security.md).

``create`` prints the new token once, on standard output alone (so ``TOKEN=$(fusionnav token
create ...)`` works), and appends only its SHA-256 to the file; nothing can print it again.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")

ENV_FILE = "FUSIONNAV_API_TOKENS_FILE"


def register(sub: argparse._SubParsersAction) -> None:
    from service.tokens import SCOPES

    parser = sub.add_parser(
        "token", help="create, list or revoke API tokens",
        description="Manage the token file of the HTTP API: one 'name:sha256hex:scopes' line "
                    f"per token. Scopes: {', '.join(SCOPES)}; 'all' stands for every scope.")
    actions = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    file_help = f"the token file (default: ${ENV_FILE})"

    create = actions.add_parser(
        "create", help="create a token, print it once and append its hash",
        description="Create a random token, print it once on standard output and append its "
                    "hash to the token file (created with mode 0600 when missing).")
    create.add_argument("--name", required=True, help="the token's name (shown in logs)")
    create.add_argument("--scopes", required=True, nargs="+", metavar="SCOPE",
                        help="scopes, space- or comma-separated, or 'all'")
    create.add_argument("--file", type=Path, help=file_help)
    create.set_defaults(handler=run_create)

    listing = actions.add_parser("list", help="list the tokens' names and scopes")
    listing.add_argument("--file", type=Path, help=file_help)
    listing.set_defaults(handler=run_list)

    revoke = actions.add_parser("revoke", help="delete a token's line from the file")
    revoke.add_argument("--name", required=True, help="the token to revoke")
    revoke.add_argument("--file", type=Path, help=file_help)
    revoke.set_defaults(handler=run_revoke)


def _file(args: argparse.Namespace) -> Path | None:
    path = args.file or (Path(os.environ[ENV_FILE]) if os.environ.get(ENV_FILE) else None)
    if path is None:
        print(f"fusionnav token: give --file or set {ENV_FILE}", file=sys.stderr)
    return path


def _on_file(args: argparse.Namespace, verb: str, action: Callable[[Path], T],
             errors: tuple[type[Exception], ...]) -> tuple[Path, T] | None:
    """The token file and what ``action`` returns on it; ``None``, after saying why, when no
    file is given or ``action`` raises one of ``errors``."""
    path = _file(args)
    if path is None:
        return None
    try:
        return path, action(path)
    except errors as exc:
        print(f"fusionnav token {verb}: {exc}", file=sys.stderr)
        return None


def run_create(args: argparse.Namespace) -> int:
    from service.tokens import append_token

    done = _on_file(args, "create", lambda path: append_token(path, args.name, args.scopes),
                    (ValueError, OSError))  # TokenFileError is a ValueError
    if done is None:
        return 2
    path, token = done
    print(token)
    print(f"token {args.name!r} added to {path}; it is shown only now. Use it as "
          "'Authorization: Bearer <token>' or FUSIONNAV_TOKEN=<token>.", file=sys.stderr)
    return 0


def run_list(args: argparse.Namespace) -> int:
    from service.tokens import SCOPES, TokenFileError, read_tokens

    done = _on_file(args, "list", read_tokens, (TokenFileError,))
    if done is None:
        return 2
    for entry in done[1]:
        print(f"{entry.name}\t{','.join(s for s in SCOPES if s in entry.scopes)}")
    return 0


def run_revoke(args: argparse.Namespace) -> int:
    from service.tokens import TokenFileError, remove_token

    if _on_file(args, "revoke", lambda path: remove_token(path, args.name),
                (TokenFileError,)) is None:
        return 2
    print(f"token {args.name!r} revoked (a running service notices within a second)",
          file=sys.stderr)
    return 0
