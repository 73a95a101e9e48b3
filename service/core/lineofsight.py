"""Exact line of sight on a blocked grid (supercover rule).

Points are continuous GRID coordinates: cell ``(cx, cy)`` is the closed square
``[cx - 1/2, cx + 1/2] x [cy - 1/2, cy + 1/2]`` (centres are integers) and ``blocked[cy, cx]``.
A segment is *free* when every cell whose closed square it touches is free, including cells met
only at a corner or along an edge, and cells outside the map count as blocked. This is the
search's "no corner cutting" rule: every 8-connected step whose two orthogonal neighbours are free
is a free segment, so a raw search path is free by construction. With the inflation radius baked
into ``blocked`` (see :meth:`GridMap.blocked`), "free" is the paper's "no obstacle within the safe
distance" (sections 2.3 and 2.5).

Exactness, no sampling anywhere: segments between cell centres (all search output and key
points) are walked in integer arithmetic only (a supercover DDA). Other endpoints take a column
sweep whose rounded line equation only *proposes* candidate rows (widened by a margin larger than
its rounding error); every blocked candidate is then decided exactly: comparisons with cell
boundaries are exact in floating point and the sign of the orientation determinant of the
segment and a cell corner comes from an adaptive exact predicate (a floating-point filter, then
error-free transformations, after Shewchuk 1997). So the answer is exact for any finite endpoints.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_SPLITTER = 134217729.0  # 2**27 + 1, Dekker's split of a float64
_ERRBOUND = 3.3306690738754716e-16  # (3 + 16 eps) eps, Shewchuk's ccwerrboundA
_MARGIN = 1e-6  # [cells] > rounding error of the line equation for coordinates below 2**26


@njit(cache=True, nogil=True, inline="always")
def _two_sum(a: float, b: float) -> tuple[float, float]:
    x = a + b
    bv = x - a
    av = x - bv
    return x, (a - av) + (b - bv)


@njit(cache=True, nogil=True, inline="always")
def _two_diff(a: float, b: float) -> tuple[float, float]:
    x = a - b
    bv = a - x
    av = x + bv
    return x, (a - av) + (bv - b)


@njit(cache=True, nogil=True, inline="always")
def _split(a: float) -> tuple[float, float]:
    c = _SPLITTER * a
    hi = c - (c - a)
    return hi, a - hi


@njit(cache=True, nogil=True, inline="always")
def _two_product(a: float, b: float) -> tuple[float, float]:
    x = a * b
    ahi, alo = _split(a)
    bhi, blo = _split(b)
    err = ((x - ahi * bhi) - alo * bhi) - ahi * blo
    return x, alo * blo - err


@njit(cache=True, nogil=True)
def _grow(e: np.ndarray, n: int, b: float) -> int:
    """Add ``b`` to the nonoverlapping expansion ``e[:n]`` in place (Shewchuk's Grow-Expansion)."""
    q = b
    for i in range(n):
        q, t = _two_sum(q, e[i])
        e[i] = t
    e[n] = q
    return n + 1


@njit(cache=True, nogil=True)
def _orient_exact(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> int:
    """Exact sign of ``(b - a) x (c - a)`` for any finite floats."""
    ux, uxl = _two_diff(bx, ax)
    vy, vyl = _two_diff(cy, ay)
    uy, uyl = _two_diff(by, ay)
    vx, vxl = _two_diff(cx, ax)
    if uxl == 0.0 and vyl == 0.0 and uyl == 0.0 and vxl == 0.0:
        p, pl = _two_product(ux, vy)
        q, ql = _two_product(uy, vx)
        if pl == 0.0 and ql == 0.0:  # both products exact: compare them
            return 1 if p > q else (-1 if p < q else 0)
    e = np.empty(16)
    n = 0
    left = (ux, uxl)
    right = (vy, vyl)
    for i in range(2):
        for j in range(2):
            hi, lo = _two_product(left[i], right[j])
            n = _grow(e, n, lo)
            n = _grow(e, n, hi)
    left = (uy, uyl)
    right = (vx, vxl)
    for i in range(2):
        for j in range(2):
            hi, lo = _two_product(left[i], right[j])
            n = _grow(e, n, -lo)
            n = _grow(e, n, -hi)
    for i in range(n - 1, -1, -1):
        if e[i] != 0.0:
            return 1 if e[i] > 0.0 else -1
    return 0


@njit(cache=True, nogil=True)
def orient_sign(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> int:
    """Exact sign (+1 left, -1 right, 0 on the line) of point c against the line a -> b, for
    finite floats whose products neither overflow nor underflow (|values| in 1e-60..1e60)."""
    left = (bx - ax) * (cy - ay)
    right = (by - ay) * (cx - ax)
    det = left - right
    if left > 0.0:
        if right <= 0.0:
            return 1 if det > 0.0 else (-1 if det < 0.0 else 0)
        total = left + right
    elif left < 0.0:
        if right >= 0.0:
            return 1 if det > 0.0 else (-1 if det < 0.0 else 0)
        total = -left - right
    else:
        return _orient_exact(ax, ay, bx, by, cx, cy)
    bound = _ERRBOUND * total
    if det > bound:
        return 1
    if det < -bound:
        return -1
    return _orient_exact(ax, ay, bx, by, cx, cy)


@njit(cache=True, nogil=True)
def segment_touches_box(ax: float, ay: float, bx: float, by: float,
                        x0: float, y0: float, x1: float, y1: float) -> bool:
    """Exactly: does the closed segment a-b meet the closed box [x0, x1] x [y0, y1]?
    Separating axes: x, y and the segment's normal."""
    if max(ax, bx) < x0 or min(ax, bx) > x1 or max(ay, by) < y0 or min(ay, by) > y1:
        return False
    s = orient_sign(ax, ay, bx, by, x0, y0)
    if s == 0:
        return True
    for qx, qy in ((x1, y0), (x1, y1), (x0, y1)):
        if orient_sign(ax, ay, bx, by, qx, qy) != s:
            return True
    return False


@njit(cache=True, nogil=True)
def segment_touches_cell(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> bool:
    """Exactly: does the closed segment a-b meet the closed square of the cell centred at
    ``(cx, cy)`` (side 1)?"""
    return segment_touches_box(ax, ay, bx, by, cx - 0.5, cy - 0.5, cx + 0.5, cy + 0.5)


@njit(cache=True, nogil=True)
def _blocked_touched(blocked: np.ndarray, swap: bool, ax: float, ay: float, bx: float, by: float,
                     c: int, r: int, ncols: int, nrows: int) -> bool:
    """Cell (c, r) of the (possibly transposed) frame is blocked or outside, and exactly touched."""
    if 0 <= c < ncols and 0 <= r < nrows:
        if not (blocked[c, r] if swap else blocked[r, c]):
            return False
    return segment_touches_cell(ax, ay, bx, by, float(c), float(r))


@njit(cache=True, nogil=True)
def _walk_integral(blocked: np.ndarray, ax: int, ay: int, bx: int,
                   by: int) -> tuple[int, int, int]:
    """:func:`first_blocked_cell` for cell-centre endpoints inside the map, in integers only.

    Mirrored so that the major axis runs along +x' and the minor along +y' (0 <= Y <= X),
    column c' = 0..X covers x' in [c' - 1/2, c' + 1/2] clipped to [0, X], over which the line
    rises from ylo to yhi; rows ceil(ylo - 1/2) .. floor(yhi + 1/2) are touched. With the
    numerators L = 2X ylo - X and U = 2X yhi + X (non-decreasing along the walk), the first
    row is the least r with 2X r >= L and the last the greatest with 2X r <= U.
    """
    if ax == bx and ay == by:  # a cell centre touches its own cell only
        return (1, ax, ay) if blocked[ay, ax] else (0, 0, 0)
    swap = abs(by - ay) > abs(bx - ax)
    if swap:
        ax, ay = ay, ax
        bx, by = by, bx
    sx = 1 if bx >= ax else -1
    sy = 1 if by >= ay else -1
    big_x = (bx - ax) * sx
    big_y = (by - ay) * sy
    two_x = 2 * big_x
    two_y = 2 * big_y
    t = big_y  # (2c + 1) Y
    r_lo = 0
    lo_thr = 0  # 2X r_lo
    r_hi = 0
    hi_thr = two_x  # 2X (r_hi + 1)
    for c in range(big_x + 1):
        lo_num = t - two_y - big_x if c > 0 else -big_x
        hi_num = t + big_x if c < big_x else two_x * big_y + big_x
        t += two_y
        while lo_thr < lo_num:
            r_lo += 1
            lo_thr += two_x
        while hi_thr <= hi_num:
            r_hi += 1
            hi_thr += two_x
        x = ax + sx * c
        for r in range(r_lo, r_hi + 1):
            y = ay + sy * r
            if blocked[x, y] if swap else blocked[y, x]:
                return (1, y, x) if swap else (1, x, y)
    return 0, 0, 0


@njit(cache=True, nogil=True)
def first_blocked_cell(blocked: np.ndarray, ax: float, ay: float, bx: float,
                       by: float) -> tuple[int, int, int]:
    """Walk the segment from a to b: ``(0, 0, 0)`` when it is free, ``(1, cx, cy)`` with the
    first blocked cell it touches (in walking order), ``(2, 0, 0)`` when an endpoint is not
    strictly inside the map (the segment then touches an outside cell) or is NaN."""
    h, w = blocked.shape
    # With both endpoints strictly inside the map rectangle the whole segment is, so it touches
    # no outside cell; an endpoint on or beyond the border touches one.
    if not (-0.5 < ax < w - 0.5 and -0.5 < bx < w - 0.5
            and -0.5 < ay < h - 0.5 and -0.5 < by < h - 0.5):
        return 2, 0, 0
    if ax == np.floor(ax) and ay == np.floor(ay) and bx == np.floor(bx) and by == np.floor(by):
        return _walk_integral(blocked, int(ax), int(ay), int(bx), int(by))
    swap = abs(by - ay) > abs(bx - ax)
    if swap:  # sweep along the major axis: transpose the frame (the touch test is symmetric)
        ax, ay = ay, ax
        bx, by = by, bx
        ncols, nrows = h, w
    else:
        ncols, nrows = w, h
    dx = bx - ax
    slope = (by - ay) / dx if dx != 0.0 else 0.0
    xmin = min(ax, bx)
    xmax = max(ax, bx)
    # touched columns: c - 1/2 <= xmax and c + 1/2 >= xmin, made exact after rounding
    c_first = int(np.ceil(xmin - 0.5))
    while c_first - 0.5 >= xmin:
        c_first -= 1
    while c_first + 0.5 < xmin:
        c_first += 1
    c_last = int(np.floor(xmax + 0.5))
    while c_last - 0.5 > xmax:
        c_last -= 1
    while c_last + 1 - 0.5 <= xmax:
        c_last += 1
    step = 1
    if ax > bx:  # walk from a towards b
        c_first, c_last = c_last, c_first
        step = -1
    c = c_first
    while True:
        xa = max(xmin, c - 0.5)
        xb = min(xmax, c + 0.5)
        if dx != 0.0:
            ya = ay + (xa - ax) * slope
            yb = ay + (xb - ax) * slope
            ylo = min(ya, yb)
            yhi = max(ya, yb)
        else:
            ylo = min(ay, by)
            yhi = max(ay, by)
        # Row r is touched iff ylo - 1/2 <= r <= yhi + 1/2. The rounded ylo, yhi are off by less
        # than _MARGIN (coordinates are inside the map, below 2**26), so widening by it gives
        # every touched row; each blocked candidate is then decided exactly.
        for r in range(int(np.ceil(ylo - 0.5 - _MARGIN)), int(np.floor(yhi + 0.5 + _MARGIN)) + 1):
            if _blocked_touched(blocked, swap, ax, ay, bx, by, c, r, ncols, nrows):
                return (1, r, c) if swap else (1, c, r)
        if c == c_last:
            return 0, 0, 0
        c += step


@njit(cache=True, nogil=True)
def segment_free_xy(blocked: np.ndarray, ax: float, ay: float, bx: float, by: float) -> bool:
    """Kernel of :func:`segment_is_free` on scalars (callable from other numba kernels)."""
    return first_blocked_cell(blocked, ax, ay, bx, by)[0] == 0


@njit(cache=True, nogil=True)
def segments_free_kernel(blocked: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(a.shape[0], dtype=np.bool_)
    for i in range(a.shape[0]):
        out[i] = segment_free_xy(blocked, a[i, 0], a[i, 1], b[i, 0], b[i, 1])
    return out


def frozen(arr: np.ndarray, dtype: type) -> np.ndarray:
    """A read-only C-contiguous view (or copy) of ``arr``: every kernel is compiled (and warmed
    up) once, for read-only arrays, whether callers pass writable arrays or a GridMap's."""
    out: np.ndarray = np.ascontiguousarray(arr, dtype=dtype).view()
    out.flags.writeable = False
    return out


def as_blocked(blocked: np.ndarray) -> np.ndarray:
    arr = frozen(blocked, np.bool_)
    if arr.ndim != 2:
        raise ValueError(f"blocked must be a 2-D boolean grid, got shape {arr.shape}")
    return arr


def as_points(points: np.ndarray) -> np.ndarray:
    """``(N, 2)`` float64 read-only points for the kernels."""
    return frozen(np.asarray(points, dtype=np.float64).reshape(-1, 2), np.float64)


def segment_is_free(blocked: np.ndarray, a: tuple[float, float] | np.ndarray,
                    b: tuple[float, float] | np.ndarray) -> bool:
    """True when the segment a -> b (grid coordinates) touches no blocked or outside cell."""
    return bool(segment_free_xy(as_blocked(blocked), float(a[0]), float(a[1]),
                                float(b[0]), float(b[1])))


def segments_are_free(blocked: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Batch :func:`segment_is_free`: ``a``, ``b`` are ``(N, 2)``; returns ``(N,)`` bool."""
    pa = as_points(a)
    pb = as_points(b)
    if pa.shape != pb.shape:
        raise ValueError(f"a and b must have the same shape, got {pa.shape} and {pb.shape}")
    return segments_free_kernel(as_blocked(blocked), pa, pb)


def polyline_is_free(blocked: np.ndarray, points: np.ndarray) -> bool:
    """Every segment of the polyline ``points`` ``(N, 2)`` is free (a single point: its cells)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) == 1:
        return segment_is_free(blocked, p[0], p[0])
    return bool(segments_are_free(blocked, p[:-1], p[1:]).all())


@njit(cache=True, nogil=True, inline="always")
def _sign(v: float) -> int:
    return 1 if v > 0.0 else (-1 if v < 0.0 else 0)


@njit(cache=True, nogil=True)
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


def warmup() -> None:
    """Compile (or load from cache) the kernels on a tiny input."""
    grid = np.zeros((3, 3), dtype=np.bool_)
    grid[1, 1] = True
    segments_are_free(grid, np.array([[0.0, 0.0], [0.0, 0.0]]), np.array([[2.0, 0.0], [0.3, 1.7]]))
    orient_sign(0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
