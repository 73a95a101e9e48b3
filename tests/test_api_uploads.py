"""Map uploads: every format gives the same id; malformed and oversize bodies get 4xx problems."""

from __future__ import annotations

import base64
import json
import re
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest

from client.errors import PlanRejected
from client.http import PlannerClient, occupancy_of
from schemas import PROBLEM_MEDIA_TYPE
from service.core import GridMap
from service.core.mapfiles import read_scen, save_map
from service.store import content_id
from tests.apikit import TEST_LIMITS, app_client, binary_grid

RES, ORIGIN = 0.25, (-2.0, 1.5)
QUERY = {"resolution": RES, "origin_x": ORIGIN[0], "origin_y": ORIGIN[1]}


@pytest.fixture(scope="module")
def client() -> Iterator[PlannerClient]:
    with app_client() as c:
        yield c


def _post(client: PlannerClient, **kwargs) -> httpx.Response:  # noqa: ANN003
    return client._http.post("/v1/maps", **kwargs)


def _problem(response: httpx.Response, status: int, code: str,
             field: str | None = None) -> dict:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == PROBLEM_MEDIA_TYPE
    body = response.json()
    assert (body["status"], body["code"]) == (status, code)
    if field is not None:
        assert body["field"] == field, body
    return body


def _octet(grid: GridMap, **params: object) -> dict:
    return {"content": grid.data.tobytes(), "headers": {"content-type":
                                                        "application/octet-stream"},
            "params": {"width": grid.width, "height": grid.height, **QUERY, **params}}


def test_every_format_gives_the_same_id(client: PlannerClient, tmp_path: Path) -> None:
    grid = binary_grid()
    want = content_id(grid)
    for suffix in (".yaml", ".png", ".pgm", ".map"):
        save_map(grid, tmp_path / f"m{suffix}")
    listed = {"width": grid.width, "height": grid.height, "resolution": RES,
              "origin": {"x": ORIGIN[0], "y": ORIGIN[1]}}
    ids = {
        "grid (binary)": client.upload_map(grid).id,
        "binary": _post(client, **_octet(grid)).json()["id"],
        "json list": _post(client, json={**listed,
                                         "data": grid.data.ravel().tolist()}).json()["id"],
        "json base64": _post(client, json={**listed, "data_base64": base64.b64encode(
            grid.data.tobytes()).decode()}).json()["id"],
        "yaml + pgm": client.upload_map_file(tmp_path / "m.yaml").id,
        "yaml path": client.upload_map(str(tmp_path / "m.yaml")).id,
        "png": client.upload_map_file(tmp_path / "m.png", resolution=RES, origin=ORIGIN).id,
        "pgm": client.upload_map_file(tmp_path / "m.pgm", resolution=RES, origin=ORIGIN).id,
        "movingai": client.upload_map_file(tmp_path / "m.map", resolution=RES, origin=ORIGIN).id,
        "format part": _post(client, params=QUERY, files={"file": ("blob", (tmp_path / "m.map")
                                                                  .read_bytes())},
                             data={"format": "map"}).json()["id"],
    }
    assert set(ids.values()) == {want}, ids
    stored = client.get_map(want)
    assert (stored.width, stored.height, stored.resolution) == (32, 24, RES)
    assert (stored.origin.x, stored.origin.y) == ORIGIN
    assert len(client.list_maps()) == 1


def test_shipped_movingai_map_plans_to_the_optimal_length(movingai_dir: Path) -> None:
    """A* through the service reproduces the MovingAI scenario's optimal length."""
    scenario = read_scen(movingai_dir / "den312d.map.scen")[-1]
    with app_client(max_map_cells=10_000, max_body_bytes=1 << 20) as big:
        info = big.upload_map_file(movingai_dir / "den312d.map")
        assert (info.width, info.height, info.resolution, info.name) == (
            65, 81, 1.0, "den312d.map")
        (sx, sy), (gx, gy) = scenario.start_cell, scenario.goal_cell
        got = big.plan((sx + 0.5, sy + 0.5), (gx + 0.5, gy + 0.5), map_id=info.id,
                       planner="astar")
    assert got.raw_length == pytest.approx(scenario.optimal_length, rel=1e-6)


def test_file_name_is_the_default_name_and_name_overrides(client: PlannerClient,
                                                          tmp_path: Path) -> None:
    grid = binary_grid(seed=9)
    save_map(grid, tmp_path / "depot.map")
    assert client.upload_map_file(tmp_path / "depot.map", resolution=RES,
                                  origin=ORIGIN).name == "depot.map"
    other = binary_grid(seed=10)
    assert client.upload_map(other, name="yard").name == "yard"
    json_named = occupancy_of(binary_grid(seed=11), name="from json")
    assert client.upload_map(json_named).name == "from json"
    assert client.upload_map(occupancy_of(binary_grid(seed=12), name="a"), name="b").name == "b"


# ----------------------------------------------------------------------- malformed
@pytest.mark.parametrize(("kwargs", "code", "field"), [
    ({"params": {"width": 4, "resolution": 1}}, "VALIDATION_ERROR", "height"),
    ({"params": {"width": 0, "height": 4, "resolution": 1}}, "VALIDATION_ERROR", "width"),
    ({"params": {"width": "wide", "height": 4, "resolution": 1}}, "VALIDATION_ERROR", "width"),
    ({"params": {"width": 4, "height": 4, "resolution": "nan"}}, "VALIDATION_ERROR",
     "resolution"),
    ({"params": {"width": 4, "height": 4, "resolution": -1}}, "VALIDATION_ERROR", "resolution"),
    ({"params": {"width": 4, "height": 4, "resolution": 1, "origin_x": "inf"}},
     "VALIDATION_ERROR", "origin_x"),
    ({"params": {"width": 4, "height": 5, "resolution": 1}}, "INVALID_MAP", "data"),
    ({"params": {"width": 4, "height": 4, "resolution": 1}, "content": bytes([127] * 16)},
     "INVALID_MAP", "data"),
    ({"params": {"width": 10**6, "height": 10**6, "resolution": 1}}, "MAP_TOO_LARGE", "width"),
])
def test_bad_binary_uploads(client: PlannerClient, kwargs: dict, code: str, field: str) -> None:
    request = {"content": bytes(16), "headers": {"content-type": "application/octet-stream"},
               **kwargs}
    status = {"VALIDATION_ERROR": 422, "INVALID_MAP": 422, "MAP_TOO_LARGE": 413}[code]
    _problem(_post(client, **request), status, code, field)


@pytest.mark.parametrize(("body", "field"), [
    ({"width": 2, "height": 2, "resolution": 1, "data": [0, 0, 0]}, "data"),
    ({"width": 2, "height": 2, "resolution": 1, "data": [0, 0, 0, 300]}, "data.3"),
    ({"width": 2, "height": 2, "resolution": 1, "data_base64": "@@@@"}, "data_base64"),
    ({"width": 2, "height": 2, "resolution": 1, "data_base64": "AAA="}, "data_base64"),
    ({"width": 2, "height": 2, "resolution": 0, "data": [0] * 4}, "resolution"),
    ({"width": 2.5, "height": 2, "resolution": 1, "data": [0] * 4}, "width"),
    ({"width": 2, "height": 2, "resolution": 1, "data": [0] * 4, "extra": 1}, "extra"),
    ({"width": 2, "height": 2, "resolution": 1, "data": "0000"}, "data"),
    ([1, 2, 3], "body"),
])
def test_bad_json_uploads(client: PlannerClient, body: object, field: str) -> None:
    _problem(_post(client, json=body), 422, "VALIDATION_ERROR", field)


def test_json_upload_rejects_query_geometry_and_bad_origin(client: PlannerClient) -> None:
    body = {"width": 1, "height": 1, "resolution": 1, "data": [0]}
    _problem(_post(client, json=body, params={"resolution": 2}), 422, "VALIDATION_ERROR",
             "resolution")
    _problem(_post(client, json={**body, "origin": {"yaw": 1.0}}), 422, "INVALID_MAP",
             "origin.yaw")
    _problem(_post(client, content=b'{"width": 1,', headers={"content-type": "application/json"}),
             422, "VALIDATION_ERROR", "body")


def test_bad_file_uploads(client: PlannerClient, tmp_path: Path) -> None:
    save_map(binary_grid(), tmp_path / "m.yaml")
    yaml_bytes = (tmp_path / "m.yaml").read_bytes()
    cases = [
        ({"files": {"file": ("m.png", b"\x89PNG\r\n\x1a\n garbage")}}, "INVALID_MAP", "image"),
        ({"files": {"file": ("m.yaml", yaml_bytes)}}, "INVALID_MAP", "image"),
        ({"files": {"file": ("m.yaml", b"image: [unclosed"),
                    "image": ("m.pgm", b"P5")}}, "INVALID_MAP", None),
        ({"files": {"file": ("m.txt", b"hello")}}, "INVALID_MAP", "suffix"),
        ({"files": {"file": ("m.map", b"type octile\nheight 2\nwidth 2\nmap\n..\n")}},
         "INVALID_MAP", None),
        ({"files": {"image": ("m.pgm", b"P5")}}, "VALIDATION_ERROR", "file"),
        ({"files": {"file": ("m.map", b"x")}, "data": {"colour": "red"}}, "VALIDATION_ERROR",
         "colour"),
        ({"files": {"image": ("m.pgm", b"P5")}, "data": {"file": "text"}}, "VALIDATION_ERROR",
         "file"),
        ({"files": {"file": ("", b"type octile")}}, "VALIDATION_ERROR", None),
    ]
    for kwargs, code, field in cases:
        problem = _problem(_post(client, **kwargs), 422, code, field)
        assert problem["detail"], kwargs


def test_malformed_multipart_and_unsupported_media(client: PlannerClient) -> None:
    broken = _post(client, content=b"--xyz\r\nnot a part",
                   headers={"content-type": "multipart/form-data; boundary=xyz"})
    assert 400 <= broken.status_code < 500
    assert broken.headers["content-type"] == PROBLEM_MEDIA_TYPE
    _problem(_post(client, content=b"hello", headers={"content-type": "text/plain"}), 415,
             "UNSUPPORTED_MEDIA_TYPE", "content-type")
    _problem(_post(client, content=b"hello"), 415, "UNSUPPORTED_MEDIA_TYPE")


# ------------------------------------------------------------------------ oversize
def test_oversize_bodies_are_413_before_and_while_reading(client: PlannerClient) -> None:
    limit = TEST_LIMITS["max_body_bytes"]
    big = bytes(limit + 1)
    declared = _post(client, content=big, headers={"content-type": "application/octet-stream"},
                     params={"width": 1, "height": limit + 1, "resolution": 1})
    _problem(declared, 413, "PAYLOAD_TOO_LARGE", "body")

    def chunks() -> Iterator[bytes]:  # no Content-Length: chunked transfer
        for _ in range(5):
            yield bytes(limit // 4)

    streamed = _post(client, content=chunks(), headers={"content-type": "application/json"})
    _problem(streamed, 413, "PAYLOAD_TOO_LARGE", "body")
    plan = client._http.post("/v1/plan", content=json.dumps({"pad": "x" * limit}),
                             headers={"content-type": "application/json"})
    _problem(plan, 413, "PAYLOAD_TOO_LARGE")


def test_maps_above_the_cell_limit_are_413(client: PlannerClient, tmp_path: Path) -> None:
    grid = GridMap(np.zeros((80, 80), dtype=np.int8), 0.5)  # 6400 > 5000 cells
    with pytest.raises(PlanRejected) as exc:
        client.upload_map(grid)
    assert (exc.value.code, exc.value.status) == ("MAP_TOO_LARGE", 413)
    save_map(grid, tmp_path / "wide.png")
    with pytest.raises(PlanRejected) as exc:
        client.upload_map_file(tmp_path / "wide.png")
    assert (exc.value.code, exc.value.field) == ("MAP_TOO_LARGE", "image")  # from its header
    body = {"width": 80, "height": 80, "resolution": 1,
            "data_base64": base64.b64encode(bytes(6400)).decode()}
    _problem(_post(client, json=body), 413, "MAP_TOO_LARGE", "data")


def png_declaring(width: int, height: int) -> bytes:
    """A PNG whose header declares ``width x height`` RGBA pixels, with one short IDAT: a bomb's
    header without the bomb (decoding it would fail on the missing rows)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data)))

    header = struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header)
            + chunk(b"IDAT", zlib.compress(bytes(1000))) + chunk(b"IEND", b""))


def test_a_png_bomb_is_refused_from_its_header_before_any_decoding(
        client: PlannerClient, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """7990 x 7990 pixels (62 M: under Pillow's limit and the core's 64 M, over the service's
    max_map_cells) are 413 naming the part's header field, and no pixel is decoded: Pillow's
    ``load`` is never called (the attack's 248 KB PNG cost ~700 MB and 3 s to decode)."""
    from PIL import ImageFile

    loads: list[object] = []
    real_load = ImageFile.ImageFile.load
    monkeypatch.setattr(ImageFile.ImageFile, "load",
                        lambda img: (loads.append(img), real_load(img))[1])
    save_map(binary_grid(), tmp_path / "m.yaml")
    bombs = [
        ({"file": ("bomb.png", png_declaring(7990, 7990))}, "image"),
        ({"file": ("bomb.pgm", b"P5\n7990 7990\n255\n" + bytes(100))}, "image"),
        ({"file": ("m.yaml", (tmp_path / "m.yaml").read_bytes()),
          "image": ("m.pgm", png_declaring(7990, 7990))}, "image"),
        ({"file": ("bomb.map", b"type octile\nheight 7990\nwidth 7990\nmap\n..\n")}, "height"),
    ]
    for files, field in bombs:
        problem = _problem(_post(client, files=files), 413, "MAP_TOO_LARGE", field)
        assert "7990x7990" in problem["detail"] and "header" in problem["detail"], problem
    assert loads == []
    ok = _post(client, files={"file": ("m.yaml", (tmp_path / "m.yaml").read_bytes()),
                              "image": ("m.pgm", (tmp_path / "m.pgm").read_bytes())})
    assert ok.status_code == 201 and loads  # the spy sees real decodes


@pytest.mark.parametrize(("resolution", "origin"), [(1e308, 0.0), (5e-324, 0.0), (1e-4, 0.0),
                                                    (101.0, 0.0), (0.25, 1e308), (0.25, -2e6)])
def test_resolution_and_origin_are_bounded_on_every_upload_path(
        client: PlannerClient, tmp_path: Path, resolution: float, origin: float) -> None:
    """1 mm to 100 m per cell and |origin| <= 1e6 m, whether in a JSON body, the query of a
    binary or file upload, the values of a ROS YAML file, or an inline map of a plan (1e308,
    5e-324 and an origin of 1e308 gave meaningless 200 plans)."""
    grid = binary_grid()
    field = "resolution" if origin == 0.0 else "origin"
    body = {"width": grid.width, "height": grid.height, "resolution": resolution,
            "origin": {"x": origin, "y": 0.0}, "data": grid.data.ravel().tolist()}
    json_field = "resolution" if field == "resolution" else "origin.x"
    _problem(_post(client, json=body), 422, "VALIDATION_ERROR", json_field)
    plan = client._http.post("/v1/plan", json={"map": body, "start": {"x": 0, "y": 0},
                                               "goal": {"x": 1, "y": 1}})
    _problem(plan, 422, "VALIDATION_ERROR", f"map.{json_field}")
    query = {"resolution": resolution, "origin_x": origin}
    query_field = "resolution" if field == "resolution" else "origin_x"
    _problem(_post(client, **_octet(grid, **query)), 422, "VALIDATION_ERROR", query_field)
    save_map(grid, tmp_path / "m.png")
    _problem(_post(client, files={"file": ("m.png", (tmp_path / "m.png").read_bytes())},
                   params=query), 422, "VALIDATION_ERROR", query_field)
    save_map(grid, tmp_path / "m.yaml")
    text = (tmp_path / "m.yaml").read_text()
    doc = re.sub(r"resolution: .*", f"resolution: {resolution!r}", text) if field == "resolution" \
        else re.sub(r"origin: .*", f"origin: [{origin!r}, 0.0, 0.0]", text)
    _problem(_post(client, files={"file": ("m.yaml", doc.encode()),
                                  "image": ("m.pgm", (tmp_path / "m.pgm").read_bytes())}),
             422, "INVALID_MAP", field)


def test_the_bounds_themselves_are_accepted(client: PlannerClient) -> None:
    grid = binary_grid()
    for resolution, origin in ((0.001, 1e6), (100.0, -1e6)):
        body = {"width": grid.width, "height": grid.height, "resolution": resolution,
                "origin": {"x": origin, "y": origin}, "data": grid.data.ravel().tolist()}
        assert _post(client, json=body).status_code == 201


def test_map_numbers_must_be_json_numbers(client: PlannerClient) -> None:
    body = {"width": 2, "height": 1, "resolution": 1, "data": [0, 0]}
    assert _post(client, json=body).status_code == 201
    for bad, field in (({"width": "2"}, "width"), ({"resolution": True}, "resolution"),
                       ({"origin": {"x": "1"}}, "origin.x"), ({"height": True}, "height")):
        _problem(_post(client, json={**body, **bad}), 422, "VALIDATION_ERROR", field)
