"""HTTP authentication: the token file, protected mode, 401/403 per scope, the OpenAPI security
declarations and the ``fusionnav token`` command."""

from __future__ import annotations

import logging
import os
import re
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from client.http import PlannerClient
from client.inprocess import InProcessTransport
from schemas import PROBLEM_MEDIA_TYPE
from service.api import auth as auth_module
from service.api import create_app
from service.api.auth import AuthConfigError, authenticator_for, is_loopback
from service.api.routes import viewer
from service.api.routes.robots import router as robots_router
from service.cli import main as cli_main
from service.settings import Settings
from service.tokens import (
    SCOPES,
    TokenFileError,
    append_token,
    parse_tokens,
    read_tokens,
    remove_token,
    token_digest,
)
from tests.apikit import TEST_LIMITS, wait_ready, walled_grid

ROUTE_SCOPES = {
    ("get", "/v1/maps"): "maps:read", ("post", "/v1/maps"): "maps:write",
    ("get", "/v1/maps/{map_id}"): "maps:read", ("get", "/v1/maps/{map_id}.png"): "maps:read",
    ("delete", "/v1/maps/{map_id}"): "maps:write", ("post", "/v1/plan"): "plan",
    ("get", "/metrics"): "metrics", ("get", "/v1/robots"): "robots:read",
    ("get", "/v1/robots/{robot_id}"): "robots:read",
    ("post", "/v1/robots/{robot_id}/navigate"): "robots:drive",
    ("post", "/v1/robots/{robot_id}/cancel"): "robots:drive",
    ("get", "/v1/live"): "robots:read",
    ("get", "/v1/robots/{robot_id}/recordings"): "robots:read",
    ("get", "/v1/robots/{robot_id}/recordings/{name}"): "robots:read",
}


@pytest.fixture(scope="module")
def token_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("auth") / "tokens"


@pytest.fixture(scope="module")
def tokens(token_file: Path) -> dict[str, str]:
    return {"full": append_token(token_file, "full", ["all"]),
            "reader": append_token(token_file, "reader", ["maps:read"]),
            "robots": append_token(token_file, "robots", ["robots:read"])}


@pytest.fixture(scope="module")
def http(token_file: Path, tokens: dict[str, str]) -> Iterator[httpx.Client]:
    """The app with the robot and viewer routes (no Zenoh: they answer 503 once authorised)."""
    settings = Settings(store="memory", api_tokens_file=token_file, **TEST_LIMITS)
    routers = [robots_router, viewer.recordings_router, viewer.live_router]
    transport = InProcessTransport(create_app(settings, extra_routers=routers))
    client = httpx.Client(transport=transport, base_url="http://t")
    try:
        wait_ready(PlannerClient("http://t", http=client))
        yield client
    finally:
        client.close()
        transport.close()


def _bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def _problem(response: httpx.Response, status: int, code: str) -> dict:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == PROBLEM_MEDIA_TYPE
    body = response.json()
    assert (body["status"], body["code"]) == (status, code)
    return body


# ------------------------------------------------------------------------ token file
def test_token_file_lines_are_parsed_and_bad_lines_named(tmp_path: Path) -> None:
    digest = "ab" * 32
    entries = parse_tokens(f"# comment\n\nci:{digest}:maps:read,plan\nops:{digest}:all\n")
    assert [(e.name, sorted(e.scopes)) for e in entries] == [
        ("ci", ["maps:read", "plan"]), ("ops", sorted(SCOPES))]
    assert entries[0].digest == bytes.fromhex(digest)
    for text, reason, line in [(f"ci:{digest}", "expected name:sha256hex", 2),
                               (f"ci:{digest[:-1]}:plan", "64 lowercase hex", 2),
                               (f"ci:{digest}:plan,steer", "unknown scope(s) steer", 2),
                               (f"ci:{digest}:", "no scope", 2),
                               (f"c i:{digest}:plan", "invalid token name", 2),
                               (f"ci:{digest}:plan\nci:{digest}:plan", "appears twice", 3)]:
        with pytest.raises(TokenFileError, match=re.escape(reason)) as exc:
            parse_tokens("# header\n" + text, "tokens.txt")
        assert f"tokens.txt line {line}:" in str(exc.value)


def test_append_token_stores_only_the_hash(tmp_path: Path) -> None:
    path = tmp_path / "tokens"
    first = append_token(path, "a", ["plan", "maps:read"])
    second = append_token(path, "b", ["metrics"])
    assert first != second and first.startswith("fnav_") and len(first) >= 40
    assert (path.stat().st_mode & 0o777) == 0o600
    text = path.read_text()
    assert first not in text and token_digest(first).hex() in text
    assert [(e.name, e.digest) for e in read_tokens(path)] == [
        ("a", token_digest(first)), ("b", token_digest(second))]
    with pytest.raises(TokenFileError, match="already has a token named 'a'"):
        append_token(path, "a", ["plan"])
    remove_token(path, "a")
    assert [e.name for e in read_tokens(path)] == ["b"]
    with pytest.raises(TokenFileError, match="no token named 'a'"):
        remove_token(path, "a")


def test_token_cli_prints_the_token_once(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "tokens"
    assert cli_main(["token", "create", "--name", "ci", "--scopes", "maps:read,plan",
                     "metrics", "--file", str(path)]) == 0
    out = capsys.readouterr()
    token = out.out.strip()
    assert token.startswith("fnav_") and "\n" not in token and token not in out.err
    assert [(e.name, e.digest, sorted(e.scopes)) for e in read_tokens(path)] == [
        ("ci", token_digest(token), ["maps:read", "metrics", "plan"])]
    assert cli_main(["token", "list", "--file", str(path)]) == 0
    assert capsys.readouterr().out == "ci\tmaps:read,plan,metrics\n"
    assert cli_main(["token", "create", "--name", "x", "--scopes", "fly",
                     "--file", str(path)]) == 2
    assert "unknown scope(s) fly" in capsys.readouterr().err
    assert cli_main(["token", "revoke", "--name", "ci", "--file", str(path)]) == 0
    assert read_tokens(path) == []


# --------------------------------------------------------------------- protected mode
def test_loopback_addresses() -> None:
    assert all(map(is_loopback, ["127.0.0.1", "127.8.0.1", "::1", "[::1]", "localhost"]))
    assert not any(map(is_loopback, ["0.0.0.0", "::", "10.0.0.5", "robots.example.com"]))


def test_protected_mode_refuses_an_exposed_service_without_tokens(tmp_path: Path) -> None:
    with pytest.raises(AuthConfigError) as exc:
        authenticator_for(Settings(host="0.0.0.0"))
    line = str(exc.value)
    assert "\n" not in line and "fusionnav token create" in line and "FUSIONNAV_AUTH=off" in line
    empty = tmp_path / "empty"
    empty.write_text("# no tokens yet\n")
    with pytest.raises(AuthConfigError, match="has no tokens"):
        authenticator_for(Settings(host="0.0.0.0", api_tokens_file=empty))
    with pytest.raises(AuthConfigError, match="FUSIONNAV_AUTH=on"):
        authenticator_for(Settings(auth="on"))
    with pytest.raises(AuthConfigError, match="cannot read the token file"):
        authenticator_for(Settings(api_tokens_file=tmp_path / "missing"))
    bad = tmp_path / "bad"
    bad.write_text("ci:xyz:plan\n")
    with pytest.raises(AuthConfigError, match="line 1"):
        authenticator_for(Settings(api_tokens_file=bad))
    assert not authenticator_for(Settings(host="0.0.0.0", auth="off")).enabled
    assert not authenticator_for(Settings()).enabled  # loopback, no tokens: open
    assert authenticator_for(Settings(api_tokens_file=empty)).enabled


def test_the_log_says_whether_authentication_is_on(tmp_path: Path,
                                                   caplog: pytest.LogCaptureFixture) -> None:
    tokens = tmp_path / "tokens"
    append_token(tokens, "ops", ["all"])
    with caplog.at_level(logging.INFO, logger="service.api.auth"):
        authenticator_for(Settings())
        authenticator_for(Settings(api_tokens_file=tokens))
    assert "authentication off: open on loopback 127.0.0.1" in caplog.text
    assert f"authentication on: 1 bearer token(s) from {tokens}" in caplog.text


def test_serve_refuses_to_start_exposed_without_tokens(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FUSIONNAV_")}
    done = subprocess.run(
        [sys.executable, "-m", "service.cli", "serve", "--host", "0.0.0.0", "--port", "0",
         "--data-dir", str(tmp_path)], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "refusing to listen on 0.0.0.0" in done.stderr
    assert list(tmp_path.iterdir()) == []  # nothing opened


# ------------------------------------------------------------------- 401 and 403
def test_health_readiness_and_openapi_stay_open(http: httpx.Client) -> None:
    for path in ("/healthz", "/readyz", "/openapi.json", "/docs"):
        assert http.get(path).status_code == 200, path


@pytest.mark.parametrize(("method", "path"), sorted(ROUTE_SCOPES))
def test_every_protected_route_needs_a_token(http: httpx.Client, method: str,
                                              path: str) -> None:
    url = path.format(map_id="m1", robot_id="r1", name="n.mcap")
    missing = http.request(method, url)
    body = _problem(missing, 401, "UNAUTHORIZED")
    assert missing.headers["www-authenticate"] == 'Bearer realm="fusionnav"'
    assert body["field"] == "authorization"
    bad = http.request(method, url, headers=_bearer("fnav_not-a-token"))
    _problem(bad, 401, "UNAUTHORIZED")
    assert 'error="invalid_token"' in bad.headers["www-authenticate"]
    basic = http.request(method, url, headers={"Authorization": "Basic dXNlcjpwdw=="})
    _problem(basic, 401, "UNAUTHORIZED")


@pytest.mark.parametrize(("method", "path"), sorted(ROUTE_SCOPES))
def test_a_token_without_the_scope_is_forbidden(http: httpx.Client, tokens: dict[str, str],
                                                 method: str, path: str) -> None:
    scope = ROUTE_SCOPES[(method, path)]
    holder = {"maps:read": "reader", "robots:read": "robots"}.get(scope)
    other = "robots" if holder == "reader" or holder is None else "reader"
    response = http.request(method, path.format(map_id="m1", robot_id="r1", name="n.mcap"),
                            headers=_bearer(tokens[other]))
    body = _problem(response, 403, "FORBIDDEN")
    assert f"lacks the scope {scope}" in body["detail"] and repr(other) in body["detail"]
    assert f'scope="{scope}"' in response.headers["www-authenticate"]
    if holder is not None:  # the holder of exactly this scope gets past auth
        allowed = http.request(method, path.format(map_id="m1", robot_id="r1", name="n.mcap"),
                               headers=_bearer(tokens[holder]))
        assert allowed.status_code not in (401, 403)


def test_a_full_scope_token_uses_every_map_and_plan_call(http: httpx.Client,
                                                         tokens: dict[str, str]) -> None:
    client = PlannerClient("http://t", http=http, token=tokens["full"])
    info = client.upload_map(walled_grid())
    assert info.id in [m.id for m in client.list_maps()]
    plan = client.plan((0.05, 0.05), (2.55, 1.55), map_id=info.id)
    assert plan.smoothed_length > 0
    assert "fusionnav_plans_total" in client.metrics()
    robots = http.get("/v1/robots", headers=_bearer(tokens["full"]))
    _problem(robots, 503, "NOT_READY")  # authorised; Zenoh is not part of this app


def test_anonymous_bodies_are_refused_before_they_are_read(http: httpx.Client) -> None:
    huge = b"\0" * (2 * TEST_LIMITS["max_body_bytes"])
    response = http.post("/v1/maps", content=huge,
                         headers={"content-type": "application/octet-stream"})
    _problem(response, 401, "UNAUTHORIZED")  # not 413: the body was never read


def test_new_and_revoked_tokens_apply_without_a_restart(
        http: httpx.Client, token_file: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(auth_module, "RELOAD_INTERVAL", 0.0)
    late = append_token(token_file, "late", ["maps:read"])
    assert http.get("/v1/maps", headers=_bearer(late)).status_code == 200
    remove_token(token_file, "late")
    time.sleep(0.01)  # a new mtime even on coarse clocks (the size differs anyway)
    _problem(http.get("/v1/maps", headers=_bearer(late)), 401, "UNAUTHORIZED")


def test_tokens_are_never_logged(http: httpx.Client, tokens: dict[str, str],
                                 caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.DEBUG):
        http.get("/v1/maps", headers=_bearer(tokens["robots"]))
        http.get("/v1/maps", headers=_bearer(tokens["reader"]))
        http.get("/v1/maps", headers=_bearer("fnav_wrong-guess"))
    assert "'robots' denied" in caplog.text
    for secret in (*tokens.values(), "fnav_wrong-guess"):
        assert secret not in caplog.text


# ------------------------------------------------------------------------- OpenAPI
def test_openapi_declares_the_scheme_scopes_and_answers(http: httpx.Client) -> None:
    doc = http.get("/openapi.json").json()
    scheme = doc["components"]["securitySchemes"]["bearer"]
    assert (scheme["type"], scheme["scheme"]) == ("http", "bearer")
    for path, operations in doc["paths"].items():
        for method, op in operations.items():
            scope = ROUTE_SCOPES.get((method, path))
            if scope is None:
                assert "security" not in op, (method, path)
                continue
            assert op["security"] == [{"bearer": [scope]}], (method, path)
            assert {"401", "403"} <= set(op["responses"]), (method, path)
            for status in ("401", "403"):
                assert op["responses"][status]["content"] == {
                    PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}}
    assert {(m, p) for p, ops in doc["paths"].items() for m in ops} >= set(ROUTE_SCOPES)
