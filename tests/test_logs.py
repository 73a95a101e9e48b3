"""The logs of ``fusionnav serve`` hold no secrets: a token in a query string (which the service
refuses: tokens go in ``Authorization``) never reaches the access log, on a real process."""

from __future__ import annotations

import logging

import pytest

from service.api.logs import PathsOnly, log_config
from tests.livekit import wait_for
from tests.test_e2e_navigation import Service

SECRET = "fn_s3cr3t-token-in-the-url"


def test_the_access_log_of_a_real_service_holds_paths_without_queries() -> None:
    svc = Service(extra=("--log-level", "info"))
    try:
        refused = svc.http.post(f"/v1/plan?access_token={SECRET}&x=1", json={})
        assert refused.status_code == 422  # open on loopback: the body is what is wrong
        assert svc.http.get(f"/healthz?token={SECRET}").status_code == 200
        wait_for(lambda: '"GET /healthz HTTP/1.1" 200' in svc.proc.output(), 10, "the log line")
        logged = svc.proc.output()
        assert '"POST /v1/plan HTTP/1.1" 422' in logged
        assert SECRET not in logged and "access_token" not in logged
    finally:
        svc.close()


@pytest.mark.parametrize("target", ["/v1/plan?access_token=abc", "/v1/live?token=abc&a=b"])
def test_paths_only_cuts_every_query(target: str) -> None:
    record = logging.LogRecord("uvicorn.access", logging.INFO, "", 0, '%s - "%s %s HTTP/%s" %d',
                               ("127.0.0.1:5", "GET", target, "1.1", 200), None)
    assert PathsOnly().filter(record)
    assert "abc" not in record.getMessage() and target.split("?")[0] in record.getMessage()
    assert log_config("info")["loggers"]["uvicorn.access"]["filters"] == ["paths_only"]
