"""Key-point selection (paper section 2.3) on a grid path.

Readings of the paper chosen here:

* "No obstacle within the preset safe distance of the segment L(P1, P3)": the segment is free
  on the *inflated* grid (:func:`~service.core.lineofsight.segment_is_free`: exact supercover,
  corners included) *and* its exact distance to every obstacle square is at least the safe
  distance ``robot_radius + safety_margin`` (:class:`~service.core.metrics.SafeDistance`). The
  first alone is not enough on coarse grids, where a segment through free cells can still graze
  an obstacle corner. Both tests are exact, never sampled.
* Collinear nodes ("the angle is zero") are removed first with an exact test: P2 goes when P1, P2,
  P3 are collinear *and* P1 -> P2, P2 -> P3 point the same way (a reversal is a turn). Repeated
  points are dropped as well.
* Turning points, iteration order (anchor-based greedy, the paper's triple slid along the path):
  with anchor A (initially the start) and the next two remaining nodes B, C, drop B when the
  segment A-C is free (the anchor stays and C's successor is tried next), otherwise keep B and
  make it the anchor. The collinear rule is applied once more to the kept nodes (a kept node can
  become collinear with its new neighbours). Each check walks from C back towards A: a cut
  corner is usually met near B, i.e. near C's end, so blocked checks stop early.

Output: a subsequence of the input (first and last kept). When the input polyline is free and
keeps the safe distance, as every search path on the exactly inflated grid does (see
:mod:`service.core.grid`), so does every output segment: each is either a checked segment or a
union of input segments on one line.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .lineofsight import as_blocked, as_points, drop_collinear, segment_free_xy
from .metrics import NO_SAFETY, SafeDistance, keeps_distance


@njit(cache=True)
def _drop_turning_points(blocked: np.ndarray, pts: np.ndarray, idx: np.ndarray,
                         occ: np.ndarray, dist: np.ndarray, res: float,
                         radius: float) -> np.ndarray:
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
        ax, ay, bx, by = pts[nxt, 0], pts[nxt, 1], pts[anchor, 0], pts[anchor, 1]
        if not (segment_free_xy(blocked, ax, ay, bx, by)
                and keeps_distance(occ, dist, res, radius, ax, ay, bx, by)):
            anchor = idx[j]
            out[k] = anchor
            k += 1
    out[k] = idx[m - 1]
    return out[: k + 1].copy()


@njit(cache=True)
def key_point_indices(blocked: np.ndarray, pts: np.ndarray, occ: np.ndarray, dist: np.ndarray,
                      res: float, radius: float) -> np.ndarray:
    """Indices into ``pts`` of the key points (see the module docstring)."""
    idx = drop_collinear(pts, np.arange(pts.shape[0]))
    idx = _drop_turning_points(blocked, pts, idx, occ, dist, res, radius)
    return drop_collinear(pts, idx)


def select_key_points(blocked: np.ndarray, points: np.ndarray,
                      safety: SafeDistance = NO_SAFETY) -> np.ndarray:
    """Key points ``(K, 2)`` of the grid-coordinate path ``points`` ``(N, 2)`` on ``blocked``;
    a turning point is dropped only when the new segment is free and keeps ``safety``."""
    pts = as_points(points)
    if len(pts) <= 2:
        return pts.copy()
    return np.asarray(pts[key_point_indices(as_blocked(blocked), pts, *safety.kernel_args())])


def warmup() -> None:
    """Compile (or load from cache) the kernels on a tiny input."""
    select_key_points(np.zeros((3, 3), dtype=np.bool_),
                      np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0], [2.0, 2.0]]))
