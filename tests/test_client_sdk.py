"""The client SDK: public names, the same methods sync and async, the error tree, the robot calls
and wait(), uploads off the event loop."""

from __future__ import annotations

import inspect
import json
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import anyio
import httpx
import pytest

import client
from client import errors
from client.http import AsyncPlannerClient, PlannerClient
from link.config import free_tcp_port
from schemas import ErrorCode
from schemas.errors import problem_type
from schemas.robot import NavigationStatus, RobotDetail, RobotSummary
from service.api import create_app
from service.core.mapfiles import save_map
from service.settings import Settings
from tests.apikit import walled_grid


def _problem(code: str, status: int, **headers: str) -> httpx.Response:
    body = {"type": problem_type(code), "title": code, "status": status, "detail": "d",
            "code": code}
    return httpx.Response(status, json=body, headers={
        "content-type": "application/problem+json", **headers})


def _sync(handler: Callable[[httpx.Request], httpx.Response]) -> PlannerClient:
    return PlannerClient("http://mock", transport=httpx.MockTransport(handler), token="")


def _status(seq: int, state: str, session: str = "s1") -> dict:
    return NavigationStatus(robot_id="r1", session_id=session, seq=seq, stamp=float(seq),
                            state=state, goal={"x": 1.0, "y": 2.0}, current_key_point=0,
                            waypoints=3, elapsed=0.1 * seq,
                            travelled=0.0).model_dump(mode="json")


def _robot(status: dict | None) -> dict:
    return RobotDetail(robot_id="r1", online=True, navigation=status).model_dump(mode="json")


def _summary(status: dict | None) -> dict:
    return RobotSummary(robot_id="r1", online=True, navigation=status).model_dump(mode="json")


# ------------------------------------------------------------------------ public names
def test_all_lists_importable_public_names() -> None:
    assert {"PlannerClient", "AsyncPlannerClient", "FusionNavError", "ProblemError",
            "PlanRejected", "TooManyRequests", "RobotLink"} <= set(client.__all__)
    for name in client.__all__:
        assert getattr(client, name) is not None, name
    for name in ("FusionNavError", "ServiceUnreachable", "InvalidResponse", "WaitTimeout",
                 "ProblemError", "NotFound", "InvalidRequest", "PlanningFailed",
                 "Unauthorized", "Forbidden", "TooManyRequests", "NotReady"):
        assert issubclass(getattr(client, name), client.FusionNavError), name
    assert client.PlanRejected is client.ProblemError
    with pytest.raises(AttributeError):
        client.NoSuchThing  # noqa: B018


def test_sync_and_async_clients_have_the_same_methods() -> None:
    def methods(cls: type) -> dict[str, inspect.Signature]:
        return {name: inspect.signature(fn) for name, fn in vars(cls).items()
                if callable(fn) and not name.startswith("_") and name not in ("close", "aclose")}

    sync, asynchronous = methods(PlannerClient), methods(AsyncPlannerClient)
    assert set(sync) == set(asynchronous)
    assert {"list_robots", "get_robot", "navigate", "cancel", "wait", "plan"} <= set(sync)
    for name, signature in sync.items():
        other = asynchronous[name]
        assert [(p.name, p.kind, p.default) for p in signature.parameters.values()] == [
            (p.name, p.kind, p.default) for p in other.parameters.values()], name
        assert inspect.iscoroutinefunction(getattr(AsyncPlannerClient, name)), name


# -------------------------------------------------------------------------- error tree
def test_every_error_code_has_its_class() -> None:
    assert set(errors.BY_CODE) | {"INTERNAL_ERROR"} >= {c.value for c in ErrorCode}
    expected = {"ROBOT_NOT_FOUND": errors.NotFound, "INVALID_MAP": errors.InvalidRequest,
                "GOAL_OCCUPIED": errors.PlanningFailed, "UNAUTHORIZED": errors.Unauthorized,
                "FORBIDDEN": errors.Forbidden, "TOO_MANY_REQUESTS": errors.TooManyRequests,
                "NOT_READY": errors.NotReady, "NO_ODOMETRY": errors.NotReady,
                "INTERNAL_ERROR": errors.ProblemError}
    for code, cls in expected.items():
        status = 429 if code == "TOO_MANY_REQUESTS" else 400
        with pytest.raises(errors.ProblemError) as exc:
            _sync(lambda r, code=code, status=status: _problem(code, status)).health()
        assert type(exc.value) is cls, code
        assert (exc.value.code, exc.value.detail, exc.value.problem.code) == (code, "d", code)


def test_too_many_requests_carries_retry_after() -> None:
    with pytest.raises(errors.TooManyRequests) as exc:
        _sync(lambda r: _problem("TOO_MANY_REQUESTS", 429, **{"retry-after": "3"})).plan(
            (0, 0), (1, 1), map_id="m")
    assert exc.value.retry_after == 3.0 and exc.value.status == 429


def test_answers_that_are_not_problems_pick_a_class_by_status() -> None:
    with pytest.raises(errors.NotReady) as exc:
        _sync(lambda r: httpx.Response(503, text="maintenance")).list_maps()
    assert (exc.value.code, exc.value.problem) == ("HTTP_503", None)
    with pytest.raises(errors.ProblemError) as other:
        _sync(lambda r: httpx.Response(502, text="bad gateway")).list_maps()
    assert type(other.value) is errors.ProblemError


def test_malformed_success_bodies_are_invalid_responses() -> None:
    for body in (b'{"robots": [{"robot_id": "a b"}]}', b"<html>", b""):
        with pytest.raises(errors.InvalidResponse) as exc:
            _sync(lambda r, body=body: httpx.Response(200, content=body)).list_robots()
        assert exc.value.status == 200


def test_no_service_is_service_unreachable() -> None:
    url = f"http://127.0.0.1:{free_tcp_port()}"  # nothing listens there
    with PlannerClient(url, timeout=5) as sync, pytest.raises(errors.ServiceUnreachable) as exc:
        sync.health()
    assert isinstance(exc.value.__cause__, httpx.ConnectError)
    assert "GET /healthz" in str(exc.value)
    assert isinstance(exc.value, httpx.TransportError)  # what callers caught before
    assert exc.value.request.url.path == "/healthz"

    async def main() -> None:
        async with AsyncPlannerClient(url, timeout=5) as c:
            with pytest.raises(errors.ServiceUnreachable):
                await c.list_robots()

    anyio.run(main)


# ------------------------------------------------------------------------- robot calls
class FakeRobotService:
    """Answers the robot endpoints from a script of statuses (one per GET of the robot)."""

    def __init__(self, statuses: list[dict | None]) -> None:
        self.statuses = statuses
        self.requests: list[httpx.Request] = []

    def __call__(self, request: httpx.Request) -> httpx.Response:
        self.requests.append(request)
        path = request.url.path
        if path == "/v1/robots":
            return httpx.Response(200, json={"robots": [_summary(self.statuses[0])]})
        if path.endswith("/navigate"):
            return httpx.Response(202, json={"robot_id": "r1", "session_id": "s1",
                                             "status": _status(0, "following"),
                                             "plan": None, "path": []})
        if path.endswith("/cancel"):
            return httpx.Response(200, json=_summary(_status(9, "cancelled")))
        status = self.statuses.pop(0) if len(self.statuses) > 1 else self.statuses[0]
        return httpx.Response(200, json=_robot(status))


def test_navigate_sends_the_goal_and_options_as_given() -> None:
    fake = FakeRobotService([None])
    with _sync(fake) as c, pytest.raises(errors.InvalidResponse):
        c.navigate("r1", (1.0, 2.0, 0.5), map_id="m1", controller={"max_speed": 0.4},
                   options={"robot_radius": 0.2})  # the fake's plan is null: not a PlanResponse
    body = json.loads(fake.requests[-1].content)
    assert fake.requests[-1].url.path == "/v1/robots/r1/navigate"
    assert body == {"map_id": "m1", "goal": {"x": 1.0, "y": 2.0, "theta": 0.5},
                    "planner": "improved_astar", "controller": {"max_speed": 0.4},
                    "options": {"robot_radius": 0.2}}


def test_list_get_cancel_are_typed() -> None:
    fake = FakeRobotService([_status(1, "following")])
    with _sync(fake) as c:
        [summary] = c.list_robots()
        assert summary.navigation is not None and summary.navigation.state == "following"
        assert c.get_robot("r1").navigation.seq == 1
        assert c.cancel("r1").navigation.state == "cancelled"
        c.get_robot("a/b")
    assert fake.requests[-1].url.raw_path == b"/v1/robots/a%2Fb"  # one path segment


def test_wait_reports_each_new_status_until_the_navigation_ends() -> None:
    script = [None, _status(1, "following"), _status(1, "following"), _status(2, "recovering"),
              _status(0, "following", "s2"), _status(5, "succeeded", "s2")]
    seen: list[tuple[str, int, str]] = []
    with _sync(FakeRobotService(script)) as c:
        final = c.wait("r1", timeout=10, poll_interval=0.001,
                       on_status=lambda s: seen.append((s.session_id, s.seq, s.state)))
    assert (final.session_id, final.state) == ("s2", "succeeded")
    assert seen == [("s1", 1, "following"), ("s1", 2, "recovering"), ("s2", 0, "following"),
                    ("s2", 5, "succeeded")]


def test_wait_times_out_with_the_last_status() -> None:
    with _sync(FakeRobotService([_status(1, "following")])) as c:
        with pytest.raises(errors.WaitTimeout) as exc:
            c.wait("r1", timeout=0.05, poll_interval=0.01)
    assert isinstance(exc.value, TimeoutError) and exc.value.last.seq == 1
    assert "still following" in str(exc.value)


def test_async_wait_awaits_a_coroutine_callback() -> None:
    script = [_status(1, "following"), _status(2, "failed")]
    seen: list[int] = []

    async def record(status: NavigationStatus) -> None:
        await anyio.sleep(0)
        seen.append(status.seq)

    async def main() -> NavigationStatus:
        transport = httpx.MockTransport(FakeRobotService(script))
        async with AsyncPlannerClient("http://mock", transport=transport) as c:
            return await c.wait("r1", timeout=10, poll_interval=0.001, on_status=record)

    assert anyio.run(main).state == "failed" and seen == [1, 2]


# ---------------------------------------------------------------- uploads off the loop
@pytest.fixture
def reads(monkeypatch: pytest.MonkeyPatch,
          tmp_path: Path) -> Iterator[list[threading.Thread]]:
    """The threads that read files under ``tmp_path`` with ``Path.read_bytes``."""
    threads: list[threading.Thread] = []
    original = Path.read_bytes

    def read_bytes(self: Path) -> bytes:
        if self.is_relative_to(tmp_path):
            threads.append(threading.current_thread())
        return original(self)

    monkeypatch.setattr(Path, "read_bytes", read_bytes)
    yield threads


def test_async_uploads_read_and_encode_off_the_event_loop(tmp_path: Path,
                                                          reads: list[threading.Thread],
                                                          monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    import client.http as http_module

    encoders: list[threading.Thread] = []
    original = http_module.occupancy_of

    def occupancy_of(grid, name=None):  # noqa: ANN001, ANN202
        encoders.append(threading.current_thread())
        return original(grid, name)

    monkeypatch.setattr(http_module, "occupancy_of", occupancy_of)
    map_file = save_map(walled_grid(), tmp_path / "walled.yaml")[0]
    app = create_app(Settings(store="memory"))

    async def main() -> threading.Thread:
        async with app.router.lifespan_context(app):
            async with AsyncPlannerClient("http://t", transport=httpx.ASGITransport(app)) as c:
                info = await c.upload_map_file(map_file)
                assert (await c.upload_map(map_file)).id == info.id
                await c.plan((0.05, 0.05), (2.55, 1.55), map=walled_grid())
        return threading.current_thread()

    loop_thread = anyio.run(main)
    assert len(reads) >= 4 and encoders  # YAML + image, twice; one inline map
    assert loop_thread not in reads and loop_thread not in encoders
