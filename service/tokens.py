"""API tokens and the token file (``FUSIONNAV_API_TOKENS_FILE``); no web framework here.

The file holds one token per line, ``name:sha256hex:scope,scope``, e.g.::

    # fusionnav API tokens (fusionnav token create appends here)
    ci-planner:9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08:maps:read,plan

``name`` labels the token in logs and errors (letters, digits, ``._@-``); ``sha256hex`` is the
SHA-256 of the token's UTF-8 bytes in lowercase hex; the scopes are a comma-separated subset of
:data:`SCOPES`. Blank lines and lines starting with ``#`` are ignored; names are unique.

Why a line format: ``fusionnav token create`` adds a token by appending one line, revoking one is
deleting its line, the file reads well as a Docker or Kubernetes secret and in a diff, and it
needs no parser library. Only hashes are stored: the file lets nobody in. Tokens are 256 random
bits, so a plain SHA-256 (not a slow password hash) is enough to make the hash useless to an
attacker.
"""

from __future__ import annotations

import hashlib
import os
import re
import secrets
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

SCOPES = ("maps:read", "maps:write", "plan", "robots:read", "robots:drive", "metrics")
"""Every scope: read / upload and delete maps, plan, read robots, drive robots, read metrics."""

TOKEN_PREFIX = "fnav_"
"""Every generated token starts with it, so secret scanners and people can recognise one."""

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._@-]{0,63}$")
_HASH = re.compile(r"^[0-9a-f]{64}$")


class TokenFileError(ValueError):
    """The token file cannot be read or has an invalid line (``str()`` says where and why)."""


@dataclass(frozen=True)
class TokenEntry:
    """One line of the token file: the token's ``name``, SHA-256 ``digest`` and ``scopes``."""

    name: str
    digest: bytes
    scopes: frozenset[str]


def token_digest(token: str) -> bytes:
    """The SHA-256 of ``token`` (its UTF-8 bytes)."""
    return hashlib.sha256(token.encode("utf-8", "surrogatepass")).digest()


def new_token() -> str:
    """A fresh random token: the prefix and 32 random bytes, URL-safe base64 (48 characters)."""
    return TOKEN_PREFIX + secrets.token_urlsafe(32)


def check_name(name: str) -> str:
    if not _NAME.match(name):
        raise ValueError(f"invalid token name {name!r}: 1-64 letters, digits or '._@-', "
                         "starting with a letter or digit")
    return name


def parse_scopes(text: str | Iterable[str]) -> frozenset[str]:
    """Scopes from ``"maps:read,plan"`` or a list; ``all`` stands for every scope."""
    items = text.split(",") if isinstance(text, str) else list(text)
    scopes = {s.strip() for item in items for s in item.split(",") if s.strip()}
    if "all" in scopes:
        scopes = (scopes - {"all"}) | set(SCOPES)
    unknown = sorted(scopes - set(SCOPES))
    if unknown:
        raise ValueError(f"unknown scope(s) {', '.join(unknown)}; choose from "
                         f"{', '.join(SCOPES)} or all")
    if not scopes:
        raise ValueError(f"no scope given; choose from {', '.join(SCOPES)} or all")
    return frozenset(scopes)


def format_line(name: str, digest: bytes, scopes: Iterable[str]) -> str:
    """The token file line of one token (scopes in :data:`SCOPES` order)."""
    chosen = set(scopes)
    return f"{name}:{digest.hex()}:{','.join(s for s in SCOPES if s in chosen)}"


def parse_tokens(text: str, source: str = "token file") -> list[TokenEntry]:
    """The entries of a token file's text; :class:`TokenFileError` names the first bad line."""
    entries: list[TokenEntry] = []
    names: set[str] = set()
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split(":", 2)
        try:
            if len(parts) != 3:
                raise ValueError("expected name:sha256hex:scope,scope")
            name, digest, scopes = (p.strip() for p in parts)
            check_name(name)
            if not _HASH.match(digest):
                raise ValueError("the hash must be 64 lowercase hex digits (SHA-256)")
            if name in names:
                raise ValueError(f"token name {name!r} appears twice")
            entries.append(TokenEntry(name, bytes.fromhex(digest), parse_scopes(scopes)))
            names.add(name)
        except ValueError as exc:
            raise TokenFileError(f"{source} line {number}: {exc}") from None
    return entries


def read_tokens(path: Path) -> list[TokenEntry]:
    """The entries of the token file at ``path``."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise TokenFileError(f"cannot read the token file {path}: {exc}") from None
    return parse_tokens(text, str(path))


def append_token(path: Path, name: str, scopes: Iterable[str]) -> str:
    """Create a token named ``name`` with ``scopes``, append its hash to the file at ``path``
    (created with mode 0600 when missing) and return the token: the only time it exists in
    clear."""
    check_name(name)
    chosen = parse_scopes(list(scopes))
    if path.exists() and any(e.name == name for e in read_tokens(path)):
        raise TokenFileError(f"{path} already has a token named {name!r} (fusionnav token "
                             "revoke removes it)")
    token = new_token()
    line = format_line(name, token_digest(token), chosen) + "\n"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
    try:
        if os.fstat(fd).st_size == 0:
            line = "# fusionnav API tokens: name:sha256hex:scopes (docs/security.md)\n" + line
        else:
            with open(path, "rb") as existing:
                existing.seek(-1, os.SEEK_END)
                if existing.read(1) != b"\n":
                    line = "\n" + line
        os.write(fd, line.encode())
    finally:
        os.close(fd)
    return token


def remove_token(path: Path, name: str) -> None:
    """Delete the line of token ``name`` (the file is replaced atomically, mode kept)."""
    kept, found = [], False
    for line in read_lines(path):
        if not line.strip().startswith("#") and line.split(":", 1)[0].strip() == name:
            found = True
        else:
            kept.append(line)
    if not found:
        raise TokenFileError(f"{path} has no token named {name!r}")
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, path.stat().st_mode & 0o777)
    with os.fdopen(fd, "w", encoding="utf-8") as out:
        out.write("".join(kept))
    os.replace(tmp, path)


def read_lines(path: Path) -> list[str]:
    """The token file's lines, checked (:func:`read_tokens`), with their line ends."""
    read_tokens(path)
    return path.read_text(encoding="utf-8").splitlines(keepends=True)
