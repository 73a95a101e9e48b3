"""link.reports: an obstacle report decoded into one array accepts and refuses exactly what the
``SensedObstacles`` model does (unknown fields forbidden), with the model's field-named errors."""

from __future__ import annotations

import numpy as np
import pytest

from link.codec import CodecError, decode, encode
from link.reports import _fast, decode_obstacles, obstacle_report
from schemas.robot import SensedObstacle, SensedObstacles


def model_view(payload: bytes) -> tuple[int, float, str, list[tuple[float, ...]]] | str:
    """What the model makes of ``payload``: its fields, or its error."""
    try:
        m = decode(payload, SensedObstacles, unknown="forbid")
    except CodecError as exc:
        return str(exc)
    return m.seq, m.stamp, m.frame_id, [(o.x, o.y, o.radius, o.vx, o.vy) for o in m.obstacles]


def report_view(payload: bytes) -> tuple[int, float, str, list[tuple[float, ...]]] | str:
    try:
        r = decode_obstacles(payload)
    except CodecError as exc:
        return str(exc)
    return r.seq, r.stamp, r.frame_id, [tuple(c) for c in r.circles.tolist()]


CIRCLE = '{"x":1.5,"y":-2,"radius":0.25,"vx":0.0,"vy":0.5}'
PAYLOADS = [
    '{"seq":3,"stamp":1700000000.5,"frame_id":"map","obstacles":[' + CIRCLE + ',' + CIRCLE + ']}',
    '{"stamp":1}',  # every default
    '{"stamp":1,"obstacles":[]}',
    '{"stamp":1,"obstacles":[{"x":1,"y":2}]}',  # the circle's defaults: the model's path
    '{"stamp":1,"obstacles":[{"x":1,"y":2,"radius":0.1,"vx":0,"vy":0,"vz":0}]}',  # unknown
    '{"stamp":1,"obstacles":[{"x":1,"y":2,"radius":0.1,"vx":0,"z":0}]}',  # 5 keys, one wrong
    '{"stamp":1,"obstacles":[{"x":1,"y":"2","radius":0.1,"vx":0,"vy":0}]}',  # a string
    '{"stamp":1,"obstacles":[{"x":1,"y":true,"radius":0.1,"vx":0,"vy":0}]}',  # a boolean
    '{"stamp":1,"obstacles":[{"x":1,"y":null,"radius":0.1,"vx":0,"vy":0}]}',
    '{"stamp":1,"obstacles":[{"x":NaN,"y":2,"radius":0.1,"vx":0,"vy":0}]}',
    '{"stamp":1,"obstacles":[{"x":Infinity,"y":2,"radius":0.1,"vx":0,"vy":0}]}',
    '{"stamp":1,"obstacles":[{"x":1e400,"y":2,"radius":0.1,"vx":0,"vy":0}]}',
    '{"stamp":1,"obstacles":[{"x":1' + "0" * 400 + ',"y":2,"radius":0.1,"vx":0,"vy":0}]}',
    '{"stamp":1,"obstacles":[{"x":1,"y":2,"radius":-0.1,"vx":0,"vy":0}]}',
    '{"stamp":1,"obstacles":[{"x":1,"y":2,"radius":0.1,"vx":0,"vy":0,"x":3}]}',  # repeated
    '{"stamp":1,"obstacles":[[1,2,0.1,0,0]]}',
    '{"stamp":1,"obstacles":{}}',
    '{"stamp":NaN}',
    '{"stamp":"1"}',
    '{"seq":1}',  # no stamp
    '{"seq":-1,"stamp":1}',
    '{"seq":2.0,"stamp":1}',
    '{"seq":true,"stamp":1}',
    '{"stamp":1,"frame_id":"' + "m" * 65 + '"}',
    '{"stamp":1,"frame_id":"odom"}',  # decodes: the registry refuses the frame
    '{"stamp":1,"frame_id":7}',
    '{"stamp":1,"extra":0}',
    '{"stamp":1,"obstacles":[{"x":[1],"y":2,"radius":0.1,"vx":0,"vy":0}]}',
    '{"stamp":1,"obstacles":[{"x":{},"y":2,"radius":0.1,"vx":0,"vy":0}]}',
    '{"stamp":1,"obstacles":[{"\\u0078":1,"y":2,"radius":0.1,"vx":0,"vy":0}]}',  # "x" escaped
    '{"stamp":1,"obstacles":[5]}',
    '{"stamp":1,"obstacles":["abcde"]}',
    '{"stamp":1,"stamp":2}',
    '{"stamp":1,"frame_id":"true"}',
    '{"stamp":1,"frame_id":"a\\"b"}',
    '{"stamp":1e400}',
    '[]',
    '{"stamp":1,',
    '',
]


@pytest.mark.parametrize("text", PAYLOADS)
def test_accepts_and_refuses_what_the_model_does(text: str) -> None:
    payload = text.encode()
    assert report_view(payload) == model_view(payload)


def test_not_utf8_is_refused_as_by_the_model() -> None:
    payload = b'{"stamp":1,"frame_id":"\xff"}'
    assert report_view(payload) == model_view(payload)
    assert isinstance(model_view(payload), str)


def test_errors_name_the_field() -> None:
    bad = ('{"stamp":1,"obstacles":[' + (CIRCLE + ",") * 3
           + '{"x":NaN,"y":2,"radius":0.1,"vx":0,"vy":0}]}')
    with pytest.raises(CodecError, match=r"'obstacles', 3, 'x'.*finite"):
        decode_obstacles(bad.encode())
    with pytest.raises(CodecError, match=r"extra_forbidden', 'loc': \('obstacles', 0, 'vz'\)"):
        decode_obstacles(b'{"stamp":1,"obstacles":[{"x":1,"y":2,"vz":0}]}')


def test_a_big_report_takes_the_array_path() -> None:
    rng = np.random.default_rng(7)
    values = rng.normal(size=(10_000, 5)) * 20
    values[:, 2] = np.abs(values[:, 2])
    msg = SensedObstacles(seq=9, stamp=1.7e9, obstacles=[
        SensedObstacle(x=x, y=y, radius=r, vx=vx, vy=vy) for x, y, r, vx, vy in values.tolist()])
    payload = encode(msg)
    fast = _fast(payload)  # what a robot sends (every field written) skips the models
    assert fast is not None
    np.testing.assert_array_equal(fast.circles, values)
    assert (fast.seq, fast.stamp, fast.frame_id) == (9, 1.7e9, "map")
    assert report_view(payload) == model_view(payload)
    with pytest.raises(ValueError):
        fast.circles[0, 0] = 1.0  # shared by the readers: read-only
    one_more = payload.replace(b'"obstacles":[', b'"obstacles":[' + CIRCLE.encode() + b",")
    assert _fast(one_more) is None
    with pytest.raises(CodecError, match="too_long"):
        decode_obstacles(one_more)


def test_a_scan_of_points_reads_as_still_circles() -> None:
    report = obstacle_report(4, 2.5, np.array([[1.0, 2.0, 0.1]]))
    assert report.circles.tolist() == [[1.0, 2.0, 0.1, 0.0, 0.0]]
    assert report.obstacles == [SensedObstacle(x=1.0, y=2.0, radius=0.1)]
    assert obstacle_report(1, 0.0, np.empty((0, 3))).circles.shape == (0, 5)
