"""Key-point selection (paper section 2.3) on a grid path.

Readings of the paper chosen here:

* "No obstacle within the preset safe distance of the segment L(P1, P3)" is
  :func:`~service.core.lineofsight.segment_is_free` on the *inflated* grid: the safe distance is
  the inflation radius ``robot_radius + safety_margin``, already baked into ``blocked``. The test
  is exact (supercover, corners included), never sampled.
* Collinear nodes ("the angle is zero") are removed first with an exact test: P2 goes when P1, P2,
  P3 are collinear *and* P1 -> P2, P2 -> P3 point the same way (a reversal is a turn). Repeated
  points are dropped as well.
* Turning points, iteration order (anchor-based greedy, the paper's triple slid along the path):
  with anchor A (initially the start) and the next two remaining nodes B, C, drop B when the
  segment A-C is free (the anchor stays and C's successor is tried next), otherwise keep B and
  make it the anchor. The collinear rule is applied once more to the kept nodes (a kept node can
  become collinear with its new neighbours). Each check walks from C back towards A: a cut
  corner is usually met near B, i.e. near C's end, so blocked checks stop early.

Output: a subsequence of the input (first and last kept). When the input polyline is free, as
every search path is, every output segment is free: each is either a checked segment or a union
of input segments on one line.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .lineofsight import as_blocked, as_points, orient_sign, segment_free_xy


@njit(cache=True, inline="always")
def _sign(v: float) -> int:
    return 1 if v > 0.0 else (-1 if v < 0.0 else 0)


@njit(cache=True)
def drop_collinear(pts: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Indices ``idx`` (into ``pts``) without repeated points and without interior nodes lying
    straight on (same direction) between the last kept node and their successor."""
    n = idx.shape[0]
    dedup = np.empty(n, dtype=np.int64)
    m = 0
    for k in range(n):
        i = idx[k]
        if m == 0 or pts[i, 0] != pts[dedup[m - 1], 0] or pts[i, 1] != pts[dedup[m - 1], 1]:
            dedup[m] = i
            m += 1
    if m <= 2:
        return dedup[:m].copy()
    out = np.empty(m, dtype=np.int64)
    out[0] = dedup[0]
    k = 1
    for j in range(1, m - 1):
        a = out[k - 1]
        b = dedup[j]
        c = dedup[j + 1]
        straight = (
            orient_sign(pts[a, 0], pts[a, 1], pts[b, 0], pts[b, 1], pts[c, 0], pts[c, 1]) == 0
            and _sign(pts[b, 0] - pts[a, 0]) == _sign(pts[c, 0] - pts[b, 0])
            and _sign(pts[b, 1] - pts[a, 1]) == _sign(pts[c, 1] - pts[b, 1])
        )
        if not straight:
            out[k] = b
            k += 1
    out[k] = dedup[m - 1]
    return out[: k + 1].copy()


@njit(cache=True)
def _drop_turning_points(blocked: np.ndarray, pts: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Anchor-based greedy of the module docstring over the nodes ``idx``."""
    m = idx.shape[0]
    if m <= 2:
        return idx.copy()
    out = np.empty(m, dtype=np.int64)
    out[0] = idx[0]
    k = 1
    anchor = idx[0]
    for j in range(1, m - 1):
        nxt = idx[j + 1]
        if not segment_free_xy(blocked, pts[nxt, 0], pts[nxt, 1], pts[anchor, 0], pts[anchor, 1]):
            anchor = idx[j]
            out[k] = anchor
            k += 1
    out[k] = idx[m - 1]
    return out[: k + 1].copy()


@njit(cache=True)
def key_point_indices(blocked: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Indices into ``pts`` of the key points (see the module docstring)."""
    idx = drop_collinear(pts, np.arange(pts.shape[0]))
    idx = _drop_turning_points(blocked, pts, idx)
    return drop_collinear(pts, idx)


def select_key_points(blocked: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Key points ``(K, 2)`` of the grid-coordinate path ``points`` ``(N, 2)`` on ``blocked``."""
    pts = as_points(points)
    if len(pts) <= 2:
        return pts.copy()
    return pts[key_point_indices(as_blocked(blocked), pts)]


def warmup() -> None:
    """Compile (or load from cache) the kernels on a tiny input."""
    select_key_points(np.zeros((3, 3), dtype=np.bool_),
                      np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0], [2.0, 2.0]]))
