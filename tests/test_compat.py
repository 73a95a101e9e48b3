"""Forward compatibility of the wire contract (schemas.WireModel): a client reads answers of a
newer service that added fields (top level and nested) over HTTP, Zenoh and the live feed,
while the service keeps rejecting unknown fields in what it receives (a 422 naming the field, a
robot payload counted as bad)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from client.errors import InvalidResponse, PlanRejected, ProblemError
from client.http import PlannerClient
from client.inprocess import InProcessTransport
from client.robot_link import RobotLink
from link.codec import JSON, CodecError, decode, encode
from link.config import ZenohSettings, free_tcp_port, open_session
from link.keys import KeySpace
from schemas import PROBLEM_MEDIA_TYPE, PlanResponse, Point2D
from schemas.live import LiveFrame, LiveLimits, LivePose, LiveRobot
from schemas.robot import (
    Goal,
    NavEvent,
    NavigationStatus,
    NavState,
    Odometry,
    Pose2D,
    RobotDetail,
    Vector3,
    VelocityCommand,
)
from service.api import create_app
from service.api.control import create_robot_app
from service.control import ControlPlane
from service.settings import Settings
from tests.apikit import walled_grid

from .tlskit import wait_until

KEYS = KeySpace()
ADDED = "added_in_a_newer_version"


def newer(value: Any) -> Any:
    """``value`` (parsed JSON) as a newer service would send it: every object carries one more
    field, itself an object (the wire models have no free-form mappings, so every JSON object
    is a model's)."""
    if isinstance(value, dict):
        return {**{k: newer(v) for k, v in value.items()}, ADDED: {"nested": [1, "two"]}}
    if isinstance(value, list):
        return [newer(v) for v in value]
    return value


def newer_json(message: Any) -> bytes:
    return json.dumps(newer(json.loads(encode(message)))).encode()


class NewerService(httpx.BaseTransport):
    """The real app behind ``inner``, its JSON answers (problems too) with added fields."""

    def __init__(self, inner: httpx.BaseTransport) -> None:
        self.inner = inner

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        response = self.inner.handle_request(request)
        media = response.headers.get("content-type", "")
        if "json" not in media:
            return response
        return httpx.Response(response.status_code, headers={"content-type": media},
                              content=json.dumps(newer(json.loads(response.read()))).encode())


@pytest.fixture
def app_transport() -> Iterator[InProcessTransport]:
    transport = InProcessTransport(create_app(Settings(store="memory")))
    try:
        yield transport
    finally:
        transport.close()


def test_an_old_http_client_reads_a_newer_services_answers(
        app_transport: InProcessTransport) -> None:
    with PlannerClient("http://t", transport=NewerService(app_transport)) as client:
        assert client.health().status == "ok"
        assert wait_until(lambda: client.ready().ready)
        info = client.upload_map(walled_grid(), name="w")
        assert [m.id for m in client.list_maps()] == [info.id]
        assert client.get_map(info.id).name == "w"
        plan = client.plan((0.05, 0.05), (2.55, 1.55), map_id=info.id)
        assert (plan.path[-1].x, plan.path[-1].y) == pytest.approx((2.55, 1.55))
        assert plan.stats.smoothed.length == pytest.approx(plan.smoothed_length)
        assert ADDED not in plan.model_dump()  # dropped, not kept
        with pytest.raises(PlanRejected) as exc:  # a problem with extension members
            client.plan((0.05, 0.05), (1.05, 1.05), map_id=info.id)
        assert (exc.value.code, exc.value.field) == ("GOAL_OCCUPIED", "goal")


def test_an_answer_missing_a_known_field_is_still_invalid() -> None:
    body = {"id": "m1", "width": 3, "height": 2, "resolution": 0.1,  # no origin
            "created_at": "2026-12-15T03:00:00Z", "stored_bytes": 10}
    transport = httpx.MockTransport(lambda r: httpx.Response(200, json=newer(body)))
    with PlannerClient("http://t", transport=transport) as client, \
            pytest.raises(InvalidResponse, match="origin"):
        client.get_map("m1")


def test_an_error_code_the_client_does_not_know_keeps_its_code_detail_and_field() -> None:
    body = {"type": "urn:fusionnav:problem:robot-too-shy", "title": "Robot too shy",
            "status": 409, "detail": "r1 will not move with people around", "field": "goal",
            "code": "ROBOT_TOO_SHY"}
    transport = httpx.MockTransport(lambda r: httpx.Response(
        409, content=json.dumps(newer(body)), headers={"content-type": PROBLEM_MEDIA_TYPE}))
    with PlannerClient("http://t", transport=transport) as client, \
            pytest.raises(ProblemError) as exc:
        client.get_map("m1")
    assert (exc.value.code, exc.value.status, exc.value.field, exc.value.detail) == (
        "ROBOT_TOO_SHY", 409, "goal", body["detail"])


def _status(**changes: Any) -> NavigationStatus:
    fields: dict[str, Any] = dict(
        robot_id="r1", session_id="s1", seq=3, stamp=1.0, state=NavState.FOLLOWING,
        goal=Goal(x=2.0, y=1.0, theta=0.5), current_key_point=1, waypoints=4,
        key_point=Point2D(x=1.0, y=1.0), elapsed=2.0, travelled=0.7,
        events=[NavEvent(stamp=0.5, kind="planned", message="4 waypoints")])
    return NavigationStatus(**{**fields, **changes})


def test_an_old_http_client_reads_a_newer_robot_detail_at_every_depth() -> None:
    grid_path = [Point2D(x=0.5, y=0.5), Point2D(x=1.5, y=0.5)]
    stats = {"length": 1.0, "turns": 0, "turning_angle": 0.0, "min_clearance": 0.5}
    plan = PlanResponse(planner="astar", map_id="m1", path=grid_path, key_points=grid_path,
                        smoothed=grid_path, raw_length=1.0, smoothed_length=1.0, length=1.0,
                        min_clearance=0.5, stats={k: stats for k in ("path", "key_points",
                                                                      "smoothed")},
                        expanded=2, fallback=False, planning_time_ms=0.1, search_time_ms=0.05,
                        postprocess_time_ms=0.05)
    detail = RobotDetail(
        robot_id="r1", online=True, map_id="m1", navigation=_status(), plan=plan,
        odometry=Odometry(seq=1, stamp=1.0, pose=Pose2D(x=0.5, y=0.5, theta=0.0)),
        odometry_age=0.1, path=grid_path)
    body = newer_json(detail)
    assert body.count(ADDED.encode()) == 20  # one an object, down to plan.stats.path
    transport = httpx.MockTransport(lambda r: httpx.Response(
        200, content=body, headers={"content-type": "application/json"}))
    with PlannerClient("http://t", transport=transport) as client:
        assert client.get_robot("r1") == detail


@pytest.mark.parametrize("body, field", [
    ({"robot_radus": 0.2}, "robot_radus"),                 # a typo at the top level
    ({"options": {"robot_radus": 0.2}}, "options.robot_radus"),  # and nested
])
def test_the_service_still_rejects_unknown_request_fields(
        app_transport: InProcessTransport, body: dict, field: str) -> None:
    with httpx.Client(transport=app_transport, base_url="http://t") as http:
        map_id = PlannerClient(http=http).upload_map(walled_grid()).id
        request = {"map_id": map_id, "start": {"x": 0.05, "y": 0.05},
                   "goal": {"x": 2.55, "y": 1.55}, **body}
        answer = http.post("/v1/plan", json=request)
    assert answer.status_code == 422
    problem = answer.json()
    assert problem["code"] == "VALIDATION_ERROR"
    assert problem["field"] == field
    assert [e["type"] for e in problem["errors"]] == ["extra_forbidden"]


def test_the_codec_ignores_unknown_fields_unless_told_to_forbid_them() -> None:
    status = _status()
    payload = newer_json(status)
    assert decode(payload, NavigationStatus) == status
    with pytest.raises(CodecError, match=ADDED):
        decode(payload, NavigationStatus, unknown="forbid")
    with pytest.raises(CodecError, match="goal"):  # a known field is still checked
        decode(newer_json(status).replace(b'"x": 2.0', b'"x": "far"'), NavigationStatus)


def test_a_live_frame_of_a_newer_service_is_read() -> None:
    robot = LiveRobot(robot_id="r1", online=True, odom_age=0.1, obstacles=[(1.0, 2.0, 0.3)],
                      pose=LivePose(x=1.0, y=2.0, theta=0.1, v=0.2, omega=0.0),
                      limits=LiveLimits(max_speed=0.5, min_speed=0.0, max_yaw_rate=1.0))
    frame = LiveFrame(seq=4, stamp=1.0, robots=[robot])
    assert LiveFrame.from_json(newer_json(frame)) == frame


def test_an_old_robot_follows_a_newer_services_commands(sessions) -> None:
    robot, service = sessions
    status: list[NavigationStatus] = []
    with RobotLink(robot, "r1") as link:
        watch = robot.declare_subscriber(KEYS.status("r1"), lambda s: status.append(
            decode(s.payload.to_bytes(), NavigationStatus)))
        pub = service.declare_publisher(KEYS.cmd_vel("r1"), encoding=JSON)
        status_pub = service.declare_publisher(KEYS.status("r1"), encoding=JSON)
        # both subscribers must be known to the service's session before it puts
        assert wait_until(lambda: pub.matching_status.matching
                          and status_pub.matching_status.matching)
        pub.put(newer_json(VelocityCommand(seq=1, stamp=time.time(), source="svc",
                                           linear=Vector3(x=0.3), angular=Vector3(z=-0.2))))
        status_pub.put(newer_json(_status()))
        assert wait_until(lambda: link.counters.accepted == 1 and len(status) == 1)
        watch.undeclare()
        cmd = link.command()
        assert (cmd.linear_x, cmd.angular_z, link.counters.invalid) == (0.3, -0.2, 0)
        assert status == [_status()]


def test_the_service_rejects_robot_payloads_with_unknown_fields() -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with ControlPlane(ZenohSettings(listen=endpoint)) as plane, \
            open_session(ZenohSettings(connect=endpoint)) as peer:
        good = Odometry(seq=1, stamp=time.time(), pose=Pose2D(x=2.0, y=1.0, theta=0.0))
        assert wait_until(lambda: (peer.put(KEYS.odom("r1"), encode(good)),
                                   plane.registry.get("r1"))[1] is not None)
        rec = plane.registry.get("r1")
        assert rec is not None and rec.odometry() is not None
        typo = json.loads(encode(good.model_copy(update={"seq": 2})))
        typo["pose"]["thetta"] = 0.5
        peer.put(KEYS.odom("r1"), json.dumps(typo).encode(), encoding=JSON)
        assert wait_until(lambda: (rec.odometry(), plane.registry.faults.snapshot()[0])[1]
                          == {("r1", "odom"): 1})
        assert rec.odometry().seq == 1  # the payload with the typo was not taken


def test_an_old_http_client_reads_a_newer_services_robots() -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    transport = InProcessTransport(create_robot_app(Settings(store="memory",
                                                             zenoh_listen=endpoint)))
    try:
        with open_session(ZenohSettings(connect=endpoint)) as peer, \
                PlannerClient("http://t", transport=NewerService(transport)) as client:
            odom = Odometry(seq=1, stamp=time.time(), pose=Pose2D(x=2.0, y=1.0, theta=0.0))
            assert wait_until(lambda: (peer.put(KEYS.odom("r1"), encode(odom)),
                                       client.list_robots())[1] != [], 10)
            assert client.get_robot("r1").odometry == odom
    finally:
        transport.close()
