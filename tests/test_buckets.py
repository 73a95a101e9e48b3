"""The monotone bucket queue of the exact searches (service.core.buckets), driven directly."""

from __future__ import annotations

import numpy as np
import pytest

from service.core import buckets

SHIFT = 4  # buckets of 16 cost units
SPAN = 64  # the ring covers more than this; pushes farther ahead wait on the overflow


def queue(f0: int) -> dict[str, object]:
    heads = buckets.ring(SPAN, SHIFT)
    pool = np.empty((1024, 3), dtype=np.int64)
    return {"heads": heads, "pool": pool, "cursor": f0 >> SHIFT, "free": -1, "top": 0,
            "live": 0, "over": -1, "omin": buckets.NEVER}


def push(q: dict, f: int, node: int) -> None:
    q["free"], q["top"], q["live"], q["over"], q["omin"] = buckets.insert(
        q["heads"], q["pool"], f, node, SHIFT, q["cursor"], q["free"], q["top"], q["live"],
        q["over"], q["omin"])


def drain(q: dict, state: np.ndarray) -> list[tuple[int, list[int]]]:
    """Every refill until the queue is empty: ``(F, nodes put on the lane)``."""
    lane = np.empty(1024, dtype=np.int64)
    out = []
    while True:
        nl, f, q["cursor"], q["free"], q["live"], q["over"], q["omin"] = buckets.refill(
            q["heads"], q["pool"], lane, state, SHIFT, q["cursor"], q["free"], q["live"],
            q["over"], q["omin"])
        if nl == 0:
            return out
        out.append((int(f), [int(v) for v in lane[:nl]]))


def test_a_lower_f_later_in_the_bucket_sends_the_lane_back() -> None:
    """One bucket (16..31) holding F 20, 17, 20, 18: its list is walked newest first (18, 20,
    17, 20), so the lane takes 18 before it meets 17; the refills still come out by F."""
    q = queue(16)
    for f, node in ((20, 1), (17, 2), (20, 3), (18, 4)):
        push(q, f, node)
    state = np.zeros(8, dtype=np.uint8)
    got = drain(q, state)
    assert [(f, sorted(nodes)) for f, nodes in got] == [(17, [2]), (18, [4]), (20, [1, 3])]
    assert q["live"] == 0


def test_closed_nodes_are_dropped() -> None:
    q = queue(16)
    for f, node in ((20, 1), (17, 2), (20, 3)):
        push(q, f, node)
    state = np.zeros(8, dtype=np.uint8)
    state[2] = buckets.CLOSED
    state[3] = buckets.CLOSED
    assert drain(q, state) == [(20, [1])]


@pytest.mark.parametrize("seed", range(5))
def test_refills_come_out_in_f_order_like_a_sort(seed: int) -> None:
    """Random pushes over five ring spans (the farther ones through the overflow) and some
    closed nodes: the refills give every open node once, grouped by F, lowest F first."""
    rng = np.random.default_rng(seed)
    f0 = 1000
    n = 300
    fs = f0 + rng.integers(0, 5 * SPAN, n)
    state = np.where(rng.random(n) < 0.2, buckets.CLOSED, 0).astype(np.uint8)
    q = queue(f0)
    for node, f in enumerate(fs):
        push(q, int(f), node)
    got = drain(q, state)
    expected: dict[int, list[int]] = {}
    for node in np.argsort(fs, kind="stable"):
        if state[node] != buckets.CLOSED:
            expected.setdefault(int(fs[node]), []).append(int(node))
    assert [(f, sorted(nodes)) for f, nodes in got] == sorted(
        (f, sorted(nodes)) for f, nodes in expected.items())
    assert q["live"] == 0 and q["over"] == -1
