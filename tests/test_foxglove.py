"""Foxglove, live and recorded, against a real ``fusionnav serve`` (``FUSIONNAV_FOXGLOVE_PORT``,
``FUSIONNAV_RECORD_DIR``) and a ``fusionnav sim`` robot: a WebSocket client speaking the
Foxglove protocol (``foxglove.sdk.v1``) decodes one message of each channel; the session's MCAP
reads back with the ``mcap`` package; the recordings routes refuse unknown names and path
traversal; slow and vanished viewers (SSE and Foxglove) leave the control loop on time."""

from __future__ import annotations

import base64
import json
import math
import re
import socket
import struct
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from websockets.sync.client import connect

from tests.livekit import LiveService, wait_for

pytestmark = pytest.mark.timeout(300)

START, GOAL = (1.0, 1.0, 0.0), (10.0, 1.0)
TOPICS = {"/r1/map": "foxglove.Grid", "/r1/tf": "foxglove.FrameTransforms",
          "/r1/odom": "foxglove.Odometry", "/r1/scene": "foxglove.SceneUpdate",
          "/r1/cmd_vel": "fusionnav.VelocityCommand"}


def decoder(schema_name: str, encoding: str, schema: bytes) -> Callable[[bytes], object]:
    """Bytes -> message for a Foxglove channel: protobuf from its FileDescriptorSet, or JSON."""
    if encoding == "jsonschema":
        return json.loads
    files = descriptor_pb2.FileDescriptorSet.FromString(schema)
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name)).FromString


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveService]:
    svc = LiveService(tmp_path_factory.mktemp("foxglove"), foxglove=True, record=True)
    try:
        svc.add_robot("r1", START)
        yield svc
    finally:
        svc.close()


@pytest.fixture(scope="module")
def navigated(service: LiveService) -> dict:
    """r1 driven to the goal while a Foxglove client decodes every channel; returns the
    decoded messages (first of each topic) and the robot's final detail."""
    service.navigate("r1", GOAL)
    decoded = foxglove_messages(service.foxglove_port, set(TOPICS))  # type: ignore[arg-type]
    detail = service.wait_state("r1", {"succeeded", "failed"})
    return {"messages": decoded, "detail": detail}


def foxglove_messages(port: int, topics: set[str], timeout: float = 30) -> dict[str, tuple]:
    """Subscribe to ``topics`` and return ``{topic: (schema name, decoded first message)}``."""
    found: dict[str, tuple] = {}
    with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"],
                 open_timeout=10) as ws:
        assert ws.subprotocol == "foxglove.sdk.v1"
        assert json.loads(ws.recv(timeout=10))["op"] == "serverInfo"
        channels: dict[int, dict] = {}
        subscriptions: dict[int, dict] = {}
        deadline = time.monotonic() + timeout
        while len(found) < len(topics):
            assert time.monotonic() < deadline, f"only got {sorted(found)}"
            msg = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
            if isinstance(msg, str):
                body = json.loads(msg)
                if body["op"] == "advertise":
                    new = [c for c in body["channels"] if c["topic"] in topics]
                    for c in new:
                        sub_id = len(subscriptions) + 1
                        channels[c["id"]] = c
                        subscriptions[sub_id] = c
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": s, "channelId": c["id"]} for s, c in subscriptions.items()
                        if c in new]}))
                continue
            assert msg[0] == 0x01  # message data
            sub_id, _stamp = struct.unpack_from("<IQ", msg, 1)
            c = subscriptions[sub_id]
            if c["topic"] in found:
                continue
            schema = (base64.b64decode(c["schema"]) if c["schemaEncoding"] == "protobuf"
                      else c["schema"].encode())
            decode = decoder(c["schemaName"], c["schemaEncoding"], schema)
            found[c["topic"]] = (c["schemaName"], decode(bytes(msg[13:])))
    return found


def test_live_server_publishes_every_kind(service: LiveService, navigated: dict) -> None:
    msgs = navigated["messages"]
    assert {t: name for t, (name, _) in msgs.items()} == TOPICS
    grid = msgs["/r1/map"][1]
    assert (grid.column_count, grid.cell_size.x, grid.frame_id) == (120, 0.1, "map")
    cells = np.frombuffer(grid.data, dtype=np.int8).reshape(80, 120)
    assert np.array_equal(cells, service.grid.data)  # rows from the origin, OccupancyGrid
    tf = msgs["/r1/tf"][1].transforms[0]
    assert (tf.parent_frame_id, tf.child_frame_id) == ("map", "r1/base_link")
    assert 0.5 < tf.translation.x < 10.5 and 0.5 < tf.translation.y < 7.5
    odom = msgs["/r1/odom"][1]
    assert odom.body_frame_id == "r1/base_link"
    assert odom.pose.position.x == pytest.approx(tf.translation.x, abs=1.5)
    ids = {e.id for e in msgs["/r1/scene"][1].entities}
    assert {"footprint", "path", "key_points", "goal", "obstacles"} <= ids
    footprint = next(e for e in msgs["/r1/scene"][1].entities if e.id == "footprint")
    assert footprint.frame_id == "r1/base_link"
    assert footprint.cylinders[0].size.x == pytest.approx(0.4)  # 2 x the robot radius
    cmd = msgs["/r1/cmd_vel"][1]
    assert set(cmd) >= {"linear", "angular", "seq", "stamp"} and cmd["source"].startswith("svc-")


def recording_of(service: LiveService) -> Path:
    listing = wait_for(lambda: [r for r in service.http.get("/v1/robots/r1/recordings")
                                .json()["recordings"] if r["complete"]], 10, "a recording")
    assert len(listing) == 1
    name = listing[0]["name"]
    assert name.startswith("r1-") and name.endswith("Z.mcap")
    response = service.http.get(f"/v1/robots/r1/recordings/{name}")
    assert response.status_code == 200
    assert response.headers["content-type"] == "application/octet-stream"
    path = service.work / name
    path.write_bytes(response.content)
    assert path.stat().st_size == listing[0]["size"]
    return path


def test_recording_reads_back_and_follows_the_trajectory(service: LiveService,
                                                         navigated: dict) -> None:
    detail = navigated["detail"]
    assert detail["navigation"]["state"] == "succeeded"
    path = recording_of(service)
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None  # a complete file with its index
        channels = {c.topic: summary.schemas[c.schema_id].name
                    for c in summary.channels.values()}
        assert channels == TOPICS
        counts = {summary.channels[i].topic: n
                  for i, n in summary.statistics.channel_message_counts.items()}
        decoders: dict[int, Callable[[bytes], object]] = {}
        poses = []
        for schema, channel, message in reader.iter_messages(topics=["/r1/tf"]):
            if channel.id not in decoders:
                decoders[channel.id] = decoder(schema.name, schema.encoding, schema.data)
            t = decoders[channel.id](message.data).transforms[0].translation
            poses.append((t.x, t.y))
    assert counts["/r1/map"] == 1
    assert counts["/r1/tf"] == counts["/r1/odom"] == counts["/r1/scene"] >= 20
    assert counts["/r1/cmd_vel"] >= counts["/r1/tf"] - 1
    trajectory = np.array([(p["x"], p["y"]) for p in detail["trajectory"]])
    recorded = np.array(poses)
    assert np.hypot(*(recorded[0] - START[:2])) < 0.3
    assert np.hypot(*(recorded[-1] - GOAL)) < 0.4  # within the goal tolerance
    nearest = np.min(np.hypot(*(recorded[:, None, :] - trajectory[None, :, :]).T), axis=0)
    assert float(nearest.max()) < 0.15  # every recorded pose lies on the driven trajectory
    travelled = float(np.sum(np.hypot(*np.diff(recorded, axis=0).T)))
    assert travelled == pytest.approx(detail["navigation"]["travelled"], rel=0.1)


def raw_get(port: int, target: str) -> tuple[int, bytes]:
    """GET ``target`` exactly as written (no client-side ``..`` normalisation)."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(f"GET {target} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".encode())
        data = b""
        while chunk := s.recv(65536):
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    return int(head.split()[1]), body


def test_recordings_refuse_unknown_names_and_traversal(service: LiveService,
                                                       navigated: dict) -> None:
    (service.record_dir / "secret.mcap").write_bytes(b"not yours")  # type: ignore[operator]
    (service.record_dir / "r1" / "notes.mcap").write_bytes(b"not yours")  # type: ignore[operator]
    missing = service.http.get("/v1/robots/r1/recordings/r1-20000101T000000.000Z.mcap")
    assert missing.status_code == 404 and missing.json()["code"] == "RECORDING_NOT_FOUND"
    for name in ("%2e%2e", "notes.mcap", "r1-..mcap",
                 "r2-20000101T000000.000Z.mcap", "r1-20000101T000000.000Z.mcap%00.txt"):
        status, body = raw_get(service.port, f"/v1/robots/r1/recordings/{name}")
        assert status == 422, (name, status)
        assert json.loads(body)["field"] == "name" and b"not yours" not in body
    for target in ("/v1/robots/r1/recordings/../../secret.mcap",
                   "/v1/robots/r1/recordings/..%2F..%2Fsecret.mcap",
                   "/v1/robots/..%2Fsecret.mcap/recordings"):
        status, body = raw_get(service.port, target)
        assert status in (404, 422), (target, status)
        assert b"not yours" not in body
    names = [r["name"] for r in service.http.get("/v1/robots/r1/recordings").json()[
        "recordings"]]
    assert "notes.mcap" not in names
    assert service.http.get("/v1/robots/nobody/recordings").json() == {
        "enabled": True, "recordings": []}


def test_slow_and_vanished_viewers_do_not_disturb_control(service: LiveService,
                                                          navigated: dict) -> None:
    """Three SSE clients that never read (tiny receive buffers), one that leaves at once and a
    Foxglove client that subscribes to everything and never reads, while r1 drives back."""
    stalled = []
    for _ in range(3):
        s = socket.socket()
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1024)
        s.connect(("127.0.0.1", service.port))
        s.sendall(b"GET /v1/live HTTP/1.1\r\nHost: x\r\nAccept: text/event-stream\r\n\r\n")
        stalled.append(s)
    gone = socket.create_connection(("127.0.0.1", service.port))
    gone.sendall(b"GET /v1/live HTTP/1.1\r\nHost: x\r\n\r\n")
    gone.close()
    try:
        with connect(f"ws://127.0.0.1:{service.foxglove_port}",
                     subprotocols=["foxglove.sdk.v1"]) as ws:
            ws.recv(timeout=10)
            advertised = json.loads(ws.recv(timeout=10))["channels"]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": i + 1, "channelId": c["id"]} for i, c in enumerate(advertised)]}))
            service.navigate("r1", START[:2])
            detail = service.wait_state("r1", {"succeeded", "failed"})
            metrics = service.http.get("/metrics").text
    finally:
        for s in stalled:
            s.close()
    nav = detail["navigation"]
    assert nav["state"] == "succeeded"  # a control loop blocked by a viewer would not arrive
    # a loose bound, not a timing margin: a feed that held the loop up would miss most periods
    assert nav["missed_periods"] < len(detail["trajectory"]) / 10
    assert "fusionnav_live_viewers 3\n" in metrics  # the stalled ones; the one that left not
    assert re.search(r"^fusionnav_live_frames_dropped \d+$", metrics, re.M)
    wait_for(lambda: "fusionnav_live_viewers 0\n" in service.http.get("/metrics").text, 10,
             "the viewers that left to be unsubscribed")
    assert len(detail["trajectory"]) > 20
    assert math.isfinite(nav["travelled"]) and nav["travelled"] > 8
