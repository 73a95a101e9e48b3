"""A short Schemathesis run in process (ASGI), auth on, with a full-scope token: every answer is
documented (status, media type, body schema), no 5xx. The longer run against a real server is
in docs/security.md ("Fuzzing the API")."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

schemathesis = pytest.importorskip("schemathesis")

from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from schemathesis.config import SchemathesisConfig  # noqa: E402

from link.config import free_tcp_port  # noqa: E402
from service.api.control import create_robot_app  # noqa: E402
from service.settings import Settings  # noqa: E402
from service.tokens import append_token  # noqa: E402
from tests.apikit import TEST_LIMITS  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def token_and_schema(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, object]]:
    tokens = tmp_path_factory.mktemp("st") / "tokens"
    token = append_token(tokens, "fuzz", ["all"])
    app = create_robot_app(Settings(  # Zenoh on loopback, no peers: robots are unknown
        store="memory", api_tokens_file=tokens, zenoh_listen=f"tcp/127.0.0.1:{free_tcp_port()}",
        **TEST_LIMITS))
    config = SchemathesisConfig.from_path(str(ROOT / "schemathesis.toml"))
    yield token, schemathesis.openapi.from_asgi("/openapi.json", app, config=config)
    from schemathesis.python.asgi import shutdown_lifespans

    shutdown_lifespans()


def test_every_answer_is_documented(token_and_schema: tuple[str, object]) -> None:
    token, api = token_and_schema
    headers = {"Authorization": f"Bearer {token}"}
    operations = [result.ok() for result in api.get_all_operations()]
    assert len(operations) >= 13
    for operation in operations:
        streams = operation.path == "/v1/live"  # each call reads a stream of frames at 10 Hz

        @given(case=operation.as_strategy())
        @settings(max_examples=2 if streams else 12, deadline=None,
                  phases=[Phase.explicit, Phase.generate],
                  suppress_health_check=list(HealthCheck), database=None)
        def check(case: schemathesis.Case) -> None:
            case.call_and_validate(headers=headers)

        check()
