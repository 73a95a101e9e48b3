"""Bearer-token authentication and scopes of the HTTP API (docs/security.md).

* :func:`authenticator_for` decides the mode from the settings (protected mode: a service on a
  non-loopback address with no tokens refuses to start, unless ``FUSIONNAV_AUTH=off``).
* :class:`Authenticator` checks ``Authorization: Bearer <token>`` against the SHA-256 hashes of
  the token file (re-read when the file changes, at most once a second), comparing every hash in
  constant time. Tokens are never logged; only the token's name is.
* :func:`require` is the per-route dependency (``dependencies=[require("maps:read")]``); it is a
  FastAPI ``Security`` dependency, so the OpenAPI document lists the scopes of each operation.
* :class:`AuthMiddleware` answers 401 to a POST/PUT/PATCH without a valid token *before* its
  body is read, so an anonymous client cannot make the service buffer large bodies. Every such
  route of the service is protected.

Missing or invalid token: ``401 UNAUTHORIZED`` with ``WWW-Authenticate: Bearer``; a valid token
without the route's scope: ``403 FORBIDDEN`` naming the scope (RFC 6750 ``error`` attributes).
"""

from __future__ import annotations

import hmac
import ipaddress
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fastapi import Request, Security
from fastapi.security import HTTPBearer
from starlette.datastructures import Headers
from starlette.types import ASGIApp, Receive, Scope, Send

from schemas import ErrorCode
from service.settings import Settings
from service.tokens import SCOPES, TokenEntry, TokenFileError, read_tokens, token_digest

from .errors import ServiceError, problem_response

log = logging.getLogger(__name__)

REALM = 'Bearer realm="fusionnav"'
RELOAD_INTERVAL = 1.0
"""Seconds between two checks of the token file for changes."""
MAX_TOKEN_CHARS = 512
_BODY_METHODS = frozenset({"POST", "PUT", "PATCH"})


class AuthConfigError(ValueError):
    """The settings do not allow the service to start (one line saying what to do)."""


@dataclass(frozen=True)
class Principal:
    """Who makes a request: the token's ``name`` and ``scopes`` (``open`` without auth)."""

    name: str
    scopes: frozenset[str]


OPEN = Principal("(open)", frozenset(SCOPES))


def is_loopback(host: str) -> bool:
    """``127.0.0.0/8``, ``::1`` or ``localhost``; anything else (``0.0.0.0``, a name) is not."""
    if host.strip("[]").lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _unauthorized(detail: str, error: str | None = None) -> ServiceError:
    challenge = REALM if error is None else f'{REALM}, error="{error}"'
    return ServiceError(ErrorCode.UNAUTHORIZED, detail, field="authorization",
                        headers={"WWW-Authenticate": challenge})


class Authenticator:
    """The tokens of ``path`` (``None``: the service runs open and lets everyone in)."""

    def __init__(self, path: Path | None) -> None:
        self.path = path
        self._entries: list[TokenEntry] = []
        self._stamp: tuple[int, int] | None = None
        self._checked = 0.0
        if path is not None:
            self._load()

    @property
    def enabled(self) -> bool:
        return self.path is not None

    @property
    def names(self) -> list[str]:
        return [e.name for e in self._entries]

    def _load(self) -> None:
        assert self.path is not None
        entries = read_tokens(self.path)
        stat = os.stat(self.path)
        self._entries = entries
        self._stamp = (stat.st_mtime_ns, stat.st_size)

    def _refresh(self) -> None:
        """Re-read the file when it changed; a broken or missing file keeps the tokens read
        last (and is logged), so a bad edit does not lock everybody out or let anybody in."""
        now = time.monotonic()
        if now - self._checked < RELOAD_INTERVAL:
            return
        self._checked = now
        assert self.path is not None
        try:
            stat = os.stat(self.path)
            if (stat.st_mtime_ns, stat.st_size) != self._stamp:
                before = len(self._entries)
                self._load()
                log.info("token file %s reloaded: %d token(s), %d before", self.path,
                         len(self._entries), before)
        except (OSError, TokenFileError) as exc:
            log.error("token file not reloaded, keeping the %d token(s) read before: %s",
                      len(self._entries), exc)

    def authenticate(self, authorization: str | None) -> Principal:
        """The principal of an ``Authorization`` header value; raises the 401 otherwise."""
        if self.path is None:
            return OPEN
        if not authorization:
            raise _unauthorized("this endpoint needs an 'Authorization: Bearer <token>' header")
        scheme, _, token = authorization.strip().partition(" ")
        token = token.strip()
        if scheme.lower() != "bearer" or not token:
            raise _unauthorized("the Authorization header must be 'Bearer <token>'",
                                "invalid_request")
        self._refresh()
        digest = token_digest(token[:MAX_TOKEN_CHARS])
        match = None
        for entry in self._entries:  # every hash compared: the time does not depend on which
            if hmac.compare_digest(entry.digest, digest):
                match = entry
        if match is None or len(token) > MAX_TOKEN_CHARS:
            raise _unauthorized("the bearer token is not valid (unknown or revoked)",
                                "invalid_token")
        return Principal(match.name, match.scopes)


def authenticator_for(settings: Settings) -> Authenticator:
    """The authenticator the settings ask for; :class:`AuthConfigError` when the service must
    not start (protected mode, or a token file that cannot be read)."""
    host, exposed = settings.host, not is_loopback(settings.host)
    if settings.auth == "off":
        if exposed:
            log.warning("authentication is off (FUSIONNAV_AUTH=off) on %s: anyone who can reach "
                        "the port may upload maps and drive robots", host)
        return Authenticator(None)
    path = settings.api_tokens_file
    how = ("create one with 'fusionnav token create --name NAME --scopes all --file FILE' and "
           "set FUSIONNAV_API_TOKENS_FILE=FILE, or set FUSIONNAV_AUTH=off to run open")
    if path is None:
        if settings.auth == "on":
            raise AuthConfigError(f"FUSIONNAV_AUTH=on but no FUSIONNAV_API_TOKENS_FILE: {how}")
        if exposed:
            raise AuthConfigError(f"refusing to listen on {host} without API tokens: {how}")
        log.info("HTTP authentication off: open on loopback %s (no FUSIONNAV_API_TOKENS_FILE)",
                 host)
        return Authenticator(None)
    try:
        auth = Authenticator(path)
    except (OSError, TokenFileError) as exc:
        raise AuthConfigError(f"FUSIONNAV_API_TOKENS_FILE: {exc}") from None
    if not auth.names:
        if exposed:
            raise AuthConfigError(f"refusing to listen on {host}: the token file {path} has no "
                                  f"tokens; {how}")
        log.warning("the token file %s has no tokens: every protected endpoint answers 401 "
                    "until one is added", path)
    log.info("HTTP authentication on: %d bearer token(s) from %s", len(auth.names), path)
    return auth


class BearerAuth(HTTPBearer):
    """The ``bearer`` security scheme of the OpenAPI document, requiring ``scopes``; as a
    dependency it authenticates the request with the app's :class:`Authenticator`
    (``app.state.auth``) and answers the caller if it holds every one of ``scopes``, 403
    otherwise. One dependency rather than a scope check over a scheme dependency: FastAPI
    solves each dependency per request, and the second was a measurable share of a plan's
    event-loop time (``bench http``)."""

    def __init__(self, scopes: tuple[str, ...]) -> None:
        super().__init__(
            scheme_name="bearer", bearerFormat="opaque token (fnav_...)", auto_error=False,
            description="A token of the service's token file (fusionnav token create). "
                        "Required unless the service runs open (loopback without tokens, or "
                        "FUSIONNAV_AUTH=off).")
        self.scopes = scopes

    # FastAPI's HTTPBearer answers credentials; as our dependency it answers the Principal
    async def __call__(self, request: Request) -> Principal:  # type: ignore[override]
        return self.check(request)

    def check(self, request: Request) -> Principal:
        """The caller if it holds every one of ``scopes``; raises the 401 or 403 otherwise."""
        auth: Authenticator = request.app.state.auth
        if not auth.enabled:
            return OPEN  # every scope; no header parsed
        principal = auth.authenticate(request.headers.get("authorization"))
        missing = [s for s in self.scopes if s not in principal.scopes]
        if missing:
            log.info("token %r denied: lacks scope %s", principal.name, ", ".join(missing))
            raise ServiceError(
                ErrorCode.FORBIDDEN,
                f"the token {principal.name!r} lacks the scope {', '.join(missing)} this "
                f"endpoint needs (it has {', '.join(sorted(principal.scopes)) or 'none'})",
                field="authorization",
                headers={"WWW-Authenticate": f'{REALM}, error="insufficient_scope", '
                                             f'scope="{" ".join(missing)}"'})
        return principal


def _bearer(scopes: tuple[str, ...]) -> BearerAuth:
    unknown = set(scopes) - set(SCOPES)
    if unknown:
        raise ValueError(f"unknown scope(s) {sorted(unknown)}")
    return BearerAuth(scopes)


def require(*scopes: str) -> Any:
    """The route dependency requiring ``scopes`` (each one of :data:`SCOPES`)."""
    return Security(_bearer(scopes), scopes=list(scopes))


def checked_in_route(*scopes: str) -> tuple[BearerAuth, dict[str, Any]]:
    """For a hot route with no dependency at all (FastAPI solves each per request, about a tenth
    of a plan's event-loop time): the check it calls first (``BearerAuth.check(request)``) and
    the ``openapi_extra`` declaring ``scopes`` as :func:`require` does."""
    bearer = _bearer(scopes)
    return bearer, {"security": [{bearer.scheme_name: list(scopes)}]}


class AuthMiddleware:
    """401 for a body-carrying request without a valid token, before the body is read."""

    def __init__(self, app: ASGIApp, auth: Authenticator) -> None:
        self.app = app
        self.auth = auth

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and self.auth.enabled and scope["method"] in _BODY_METHODS:
            try:
                self.auth.authenticate(Headers(scope=scope).get("authorization"))
            except ServiceError as exc:
                response = problem_response(exc.code, exc.detail, field=exc.field,
                                            headers={**exc.headers, "Connection": "close"})
                await response(scope, receive, send)
                return
        await self.app(scope, receive, send)
