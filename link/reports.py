"""A robot's obstacle report (``SensedObstacles`` JSON) decoded straight into one array.

The control plane decodes every report when it arrives (tens of range returns, 10-20 times a
second per robot) and steps on the array: no ``SensedObstacle`` model per return in the Zenoh
callback, and no array built from those models in the control loop (about 50 us of the loop per
60-circle report before).

:func:`decode_obstacles` accepts exactly what ``SensedObstacles`` does with
``unknown="forbid"``: its fast path parses the JSON (pydantic-core's parser, no models) and
takes a report only when it is plainly valid (known top-level fields with the right types, every
circle an object of exactly ``x, y, radius, vx, vy`` given as finite JSON numbers, the radius >=
0; that the values are numbers is checked on the payload's bytes, not value by value); anything
else (a missing optional field, a bad value, NaN, invalid JSON) goes to the model, which accepts
it (a report the fast path was not sure of) or raises the model's own field-named
:class:`~link.codec.CodecError`, as before.
"""

from __future__ import annotations

import functools
import itertools
import math
import operator
from dataclasses import dataclass

import numpy as np
import pydantic_core

from schemas.robot import SensedObstacle, SensedObstacles

from .codec import decode

FIELDS = ("x", "y", "radius", "vx", "vy")
"""The columns of :attr:`ObstacleReport.circles`, a ``SensedObstacle``'s fields in order."""
TOP = frozenset(SensedObstacles.model_fields)
MAX_OBSTACLES = 10_000
"""``SensedObstacles.obstacles``' ``max_length``."""
MAX_FRAME = 64
"""``SensedObstacles.frame_id``'s ``max_length``."""
_circle = operator.itemgetter(*FIELDS)
_NUMBERS = frozenset((float, int))


@dataclass(frozen=True, eq=False)
class ObstacleReport:
    """A valid ``SensedObstacles``: ``seq``, ``stamp`` [s], ``frame_id`` and ``circles``
    ``(n, 5)`` float64 (read-only), one row ``x, y, radius, vx, vy`` per obstacle."""

    seq: int
    stamp: float
    frame_id: str
    circles: np.ndarray

    @functools.cached_property
    def obstacles(self) -> list[SensedObstacle]:
        """The circles as models (made when first read: the control loop reads the array)."""
        return [SensedObstacle(x=x, y=y, radius=r, vx=vx, vy=vy)
                for x, y, r, vx, vy in self.circles.tolist()]


def obstacle_report(seq: int, stamp: float, circles: np.ndarray, frame_id: str = "map"
                    ) -> ObstacleReport:
    """A report of ``circles`` ``(n, 5)``, or ``(n, 3)`` (``x, y, radius``: standing still,
    e.g. a ROS 2 scan's returns)."""
    circles = np.asarray(circles, dtype=float)
    if circles.ndim == 2 and circles.shape[1] == 3:
        circles = np.hstack([circles, np.zeros((len(circles), 2))])
    circles = circles.reshape(-1, len(FIELDS))
    circles.flags.writeable = False
    return ObstacleReport(seq, float(stamp), frame_id, circles)


def decode_obstacles(payload: bytes) -> ObstacleReport:
    """``payload`` (JSON ``SensedObstacles``, unknown fields forbidden) as a report; raises
    ``CodecError`` naming the field, as ``decode(payload, SensedObstacles, unknown="forbid")``."""
    report = _fast(payload)
    if report is not None:
        return report
    model = decode(payload, SensedObstacles, unknown="forbid")
    return obstacle_report(model.seq, model.stamp, np.array(
        [(o.x, o.y, o.radius, o.vx, o.vy) for o in model.obstacles], dtype=float),
        model.frame_id)


def _fast(payload: bytes) -> ObstacleReport | None:
    """The report when ``payload`` is plainly valid (module docstring), else ``None``."""
    try:
        data = pydantic_core.from_json(payload, allow_inf_nan=False)
    except ValueError:
        return None
    if type(data) is not dict or not TOP.issuperset(data) or "stamp" not in data:
        return None
    seq, stamp = data.get("seq", 0), data["stamp"]
    frame, items = data.get("frame_id", "map"), data.get("obstacles", [])
    if (type(seq) is not int or seq < 0 or type(stamp) not in _NUMBERS
            or type(frame) is not str or len(frame) > MAX_FRAME
            or type(items) is not list or len(items) > MAX_OBSTACLES):
        return None
    # Every circle's value a JSON number, without looking at each: the payload has the quotes,
    # 't's and 'l's of its keys and frame id only (a string value adds quotes, true a 't',
    # false and null an 'l'; so does a repeated key or an escaped character, to no harm)
    text = "".join(data) + ("frame_id" in data) * f'""{frame}'
    quotes = 2 * (len(FIELDS) * len(items) + len(data))
    if (payload.count(b'"') != quotes + text.count('"') or payload.count(b"t") != text.count("t")
            or payload.count(b"l") != text.count("l")):
        return None
    try:
        if not math.isfinite(stamp) or set(map(len, items)) - {len(FIELDS)}:
            return None  # a circle with a field missing (maybe a default) or one more
        circles = np.fromiter(itertools.chain.from_iterable(map(_circle, items)), dtype=float,
                              count=len(FIELDS) * len(items)).reshape(-1, len(FIELDS))
    except (KeyError, TypeError, ValueError, OverflowError):  # not the fields; a huge integer
        return None
    if not (np.isfinite(circles).all() and (circles[:, 2] >= 0).all()):
        return None
    return obstacle_report(seq, stamp, circles, frame)
