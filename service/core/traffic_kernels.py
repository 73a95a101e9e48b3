"""Numba kernels of the traffic rule (:mod:`service.core.traffic`): the stretches of every robot
of an update resampled in one call, and the conflicts, hold distances and obstructions of all
pairs of one update in one call each, over the stretches packed end to end (robot ``i``'s
samples are rows ``off[i]:off[i + 1]``; its stretch for the partner radius ``radii[r]`` is the
first ``length[r, i]`` of them, its route the first ``route[i]``).

Every comparison is the one the rule's docstring states, computed in the same floating-point
order as the numpy it replaces (``sqrt(dx * dx + dy * dy)`` where that was ``cdist``,
``hypot`` where it was ``np.hypot``), so the decisions are the same to the last bit;
``tests/test_traffic_batch.py`` checks them against a per-pair reference. They release the GIL
(``nogil``): the rule's update runs beside the control loop (:mod:`service.control.fleet`), which
steps robots meanwhile.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

NONE, PASSAGE_K, CROSSING_K, HEAD_ON_K = 0, 1, 2, 3
"""Conflict kinds as the kernels return them."""
_SAME_WAY = 0.7  # cosine between two directions above which they are the same way
_HEAD_ON = -0.95  # cosine below which they meet head-on (within about 18 degrees)
_PRUNE = 1e-9  # [m] slack of the bounding-box tests that skip point pairs (never a close one)


@njit(cache=True, nogil=True)
def resample(start: np.ndarray, path: np.ndarray, path_off: np.ndarray, length: np.ndarray,
             route_length: float, spacing: float, reach: np.ndarray, speed: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                        np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every robot's polyline (``start[i]``, then ``path[path_off[i]:path_off[i + 1]]``)
    sampled every ``spacing`` [m] up to ``length[i]`` [m] (segments shorter than 1e-9 m
    dropped; one sample, tangent ``(1, 0)``, when none is left). Returns the samples ``points``
    ``(N, 2)``, their distance ``s`` along it and unit ``tangent`` ``(N, 2)``, the offsets
    ``off`` ``(n + 1,)``, per robot the samples within ``route_length`` [m] (``route``) and
    how many lie within ``reach[i]`` [m] (``end``, at least 1); per sample its arrival time
    ``t`` at ``speed[i]`` [m/s] (``s / speed``) and its robot (``owner``), and per robot its
    ``goal`` ``(n, 2)``: its path's last point, else its start."""
    n = start.shape[0]
    m = path.shape[0]
    seg_a = np.empty((m, 2))  # the kept segments of every robot: from seg_a along seg_u
    seg_u = np.empty((m, 2))
    starts = np.empty(m + n)  # each robot's segment starts along its polyline, then its total
    first = np.empty(n + 1, dtype=np.int64)  # robot i's segments: first[i]:first[i + 1]
    count = np.empty(n, dtype=np.int64)
    routes = np.empty(n, dtype=np.int64)
    kept = 0
    for i in range(n):
        first[i] = kept
        total = 0.0
        px, py = start[i, 0], start[i, 1]
        for k in range(path_off[i], path_off[i + 1]):
            dx, dy = path[k, 0] - px, path[k, 1] - py
            d = math.hypot(dx, dy)
            if d > 1e-9:
                seg_a[kept, 0], seg_a[kept, 1] = px, py
                seg_u[kept, 0], seg_u[kept, 1] = dx / d, dy / d
                starts[kept + i] = total
                total += d
                kept += 1
            px, py = path[k, 0], path[k, 1]
        starts[kept + i] = total
        if kept == first[i]:
            count[i] = routes[i] = 1
        else:
            count[i] = math.ceil((min(length[i], total) + 1e-9) / spacing)
            routes[i] = math.ceil((min(route_length, total) + 1e-9) / spacing)
    first[n] = kept
    off = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        off[i + 1] = off[i] + count[i]
    points = np.empty((off[n], 2))
    s = np.empty(off[n])
    t = np.empty(off[n])
    owner = np.empty(off[n], dtype=np.int64)
    tangent = np.empty((off[n], 2))
    end = np.empty(n, dtype=np.int64)
    goal = start.copy()
    for i in range(n):
        o, f, segments = off[i], first[i], first[i + 1] - first[i]
        owner[o:off[i + 1]] = i
        if path_off[i + 1] > path_off[i]:
            goal[i, 0], goal[i, 1] = path[path_off[i + 1] - 1, 0], path[path_off[i + 1] - 1, 1]
        within = 0
        if segments == 0:
            points[o, 0], points[o, 1] = start[i, 0], start[i, 1]
            s[o] = 0.0
            t[o] = 0.0 / speed[i]
            tangent[o, 0], tangent[o, 1] = 1.0, 0.0
            end[i] = 1
            continue
        b = f + i  # robot i's segment starts: starts[b:b + segments + 1]
        g = 0  # the segment of the current sample: the last whose start is <= it (clipped)
        for j in range(count[i]):
            sj = j * spacing
            while g + 1 < segments and starts[b + g + 1] <= sj:
                g += 1
            along = sj - starts[b + g]
            points[o + j, 0] = seg_a[f + g, 0] + seg_u[f + g, 0] * along
            points[o + j, 1] = seg_a[f + g, 1] + seg_u[f + g, 1] * along
            tangent[o + j, 0], tangent[o + j, 1] = seg_u[f + g, 0], seg_u[f + g, 1]
            s[o + j] = sj
            t[o + j] = sj / speed[i]
            if sj <= reach[i]:
                within += 1
        end[i] = max(within, 1)
    return points, s, tangent, off, routes, end, t, owner, goal


CHUNK = 8
"""Samples per box of :func:`chunk_boxes`."""


@njit(cache=True, nogil=True)
def chunk_boxes(points: np.ndarray, tangent: np.ndarray, off: np.ndarray, used: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The bounding boxes ``(B, 8)`` of every ``CHUNK`` samples of each robot's first
    ``used[i]`` rows from ``off[i]`` (its last box: what is left): ``x_lo, y_lo, x_hi, y_hi``
    of ``points``, then the same of their ``tangent``; and the offsets ``(n + 1,)`` of each
    robot's boxes."""
    n = used.shape[0]
    first = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        first[i + 1] = first[i] + (used[i] + CHUNK - 1) // CHUNK
    out = np.empty((first[n], 8))
    for i in range(n):
        for c in range(first[i + 1] - first[i]):
            k0 = off[i] + c * CHUNK
            box = out[first[i] + c]
            box[0], box[1], box[2], box[3] = points[k0, 0], points[k0, 1], points[k0, 0], \
                points[k0, 1]
            box[4], box[5], box[6], box[7] = tangent[k0, 0], tangent[k0, 1], tangent[k0, 0], \
                tangent[k0, 1]
            for k in range(k0 + 1, min(k0 + CHUNK, off[i] + used[i])):
                box[0], box[1] = min(box[0], points[k, 0]), min(box[1], points[k, 1])
                box[2], box[3] = max(box[2], points[k, 0]), max(box[3], points[k, 1])
                box[4], box[5] = min(box[4], tangent[k, 0]), min(box[5], tangent[k, 1])
                box[6], box[7] = max(box[6], tangent[k, 0]), max(box[7], tangent[k, 1])
    return out, first


@njit(cache=True, inline="always")
def _lowest_product(a_lo: float, a_hi: float, b_lo: float, b_hi: float) -> float:
    return min(a_lo * b_lo, a_lo * b_hi, a_hi * b_lo, a_hi * b_hi)


@njit(cache=True, nogil=True, inline="always")
def conflict(ax: float, ay: float, pa: np.ndarray, sa: np.ndarray, ta: np.ndarray,
             ua: np.ndarray, na: np.ndarray, boxes_a: np.ndarray, bx: float, by: float,
             pb: np.ndarray, sb: np.ndarray, tb: np.ndarray, ub: np.ndarray,
             boxes_b: np.ndarray, gap: float, same_window: float, crossing_window: float
             ) -> tuple[int, float, float]:
    """The conflict of the stretches of robots ``a`` (at ``ax, ay``: samples ``pa``, their
    ``sa`` [m], ``ta`` [s], tangents ``ua``, narrow ``na``, the :func:`chunk_boxes` of its
    rows) and ``b`` (the same but narrow), whose footprints touch closer than ``gap`` [m]: its
    kind and the first conflicting ``s`` of each (module docstring of
    :mod:`service.core.traffic`). ``same_window`` [s]: the time window of robots going the
    same way, ``crossing_window`` [s] that of the others. Only the samples of boxes that come
    within ``gap`` of each other are compared."""
    if math.hypot(ax - bx, ay - by) >= sa[-1] + sb[-1] + gap:
        return NONE, 0.0, 0.0  # too far apart for their stretches to meet
    reach = gap + _PRUNE
    far = reach * reach  # beyond this squared distance no pair is closer than gap
    passage = window = False
    head_on = True
    pa_min = pb_min = wa_min = wb_min = np.inf
    window_max = max(same_window, crossing_window) + _PRUNE
    na_boxes = (pa.shape[0] + CHUNK - 1) // CHUNK
    nb_boxes = (pb.shape[0] + CHUNK - 1) // CHUNK
    bx_lo, by_lo, bx_hi, by_hi = np.inf, np.inf, -np.inf, -np.inf  # b's whole stretch
    for cb in range(nb_boxes):
        bx_lo, by_lo = min(bx_lo, boxes_b[cb, 0]), min(by_lo, boxes_b[cb, 1])
        bx_hi, by_hi = max(bx_hi, boxes_b[cb, 2]), max(by_hi, boxes_b[cb, 3])
    for ca in range(na_boxes):
        i0, i1 = ca * CHUNK, min((ca + 1) * CHUNK, pa.shape[0])
        p = boxes_a[ca]
        if p[0] - reach > bx_hi or bx_lo - reach > p[2] or p[1] - reach > by_hi or \
                by_lo - reach > p[3]:
            continue  # these samples are far from all of b's
        narrow_here = False
        for i in range(i0, i1):
            narrow_here = narrow_here or na[i]
        for cb in range(nb_boxes):
            j0, j1 = cb * CHUNK, min((cb + 1) * CHUNK, pb.shape[0])
            # nothing left to find here: the minima found are lower, and no passage (which
            # would outrank a crossing) or head-on-ness (which one pair more could end) is open
            if sa[i0] >= (pa_min if passage else wa_min) and \
                    sb[j0] >= (pb_min if passage else wb_min) and \
                    (passage or (not narrow_here and not head_on)):
                continue
            q = boxes_b[cb]
            if p[0] - reach > q[2] or q[0] - reach > p[2] or p[1] - reach > q[3] or \
                    q[1] - reach > p[3]:
                continue
            # a passage needs a narrow sample meeting the other going the other way (a
            # negative cosine, bounded below over the boxes' tangents), any other conflict
            # times within the longer window
            opposite = narrow_here and _lowest_product(p[4], p[6], q[4], q[6]) + \
                _lowest_product(p[5], p[7], q[5], q[7]) <= _PRUNE
            timely = not passage and max(ta[i0] - tb[j1 - 1], tb[j0] - ta[i1 - 1]) <= window_max
            if not (opposite or timely):
                continue
            for i in range(i0, i1):
                x, y = pa[i, 0], pa[i, 1]
                if x < q[0] - reach or x > q[2] + reach or y < q[1] - reach or y > q[3] + reach:
                    continue
                for j in range(j0, j1):
                    dx, dy = x - pb[j, 0], y - pb[j, 1]
                    d2 = dx * dx + dy * dy
                    if d2 > far or math.sqrt(d2) >= gap:
                        continue
                    cos = ua[i, 0] * ub[j, 0] + ua[i, 1] * ub[j, 1]
                    if na[i] and cos < 0.0:
                        passage = True
                        pa_min, pb_min = min(pa_min, sa[i]), min(pb_min, sb[j])
                        break  # b's further samples lie further along: no lower minimum
                    elif not passage:
                        limit = same_window if cos > _SAME_WAY else crossing_window
                        if abs(ta[i] - tb[j]) <= limit:
                            window = True
                            wa_min, wb_min = min(wa_min, sa[i]), min(wb_min, sb[j])
                            head_on = head_on and cos < _HEAD_ON
                            if not (head_on or na[i]):
                                break  # nor a passage nor the end of head-on-ness here
    if passage:
        return PASSAGE_K, pa_min, pb_min
    if window:
        return (HEAD_ON_K if head_on else CROSSING_K), wa_min, wb_min
    return NONE, 0.0, 0.0


@njit(cache=True, nogil=True)
def conflicts(xy: np.ndarray, radius: np.ndarray, speed: np.ndarray, rank: np.ndarray,
              off: np.ndarray, points: np.ndarray, s: np.ndarray, t: np.ndarray,
              tangent: np.ndarray, narrow: np.ndarray, length: np.ndarray, pairs: np.ndarray,
              margin: float, crossing_window: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`conflict` of every pair ``(i, j)`` of ``pairs`` ``(P, 2)``: each robot's stretch
    for the other's radius (``rank[i]``: the row of ``radii`` of robot ``i``'s radius), ``gap``
    their radii plus ``margin`` [m], the same-way window half the gap at the faster one's
    ``speed`` [m/s]. Returns per pair its kind and the two first conflicting ``s`` [m]."""
    p = pairs.shape[0]
    kind = np.zeros(p, dtype=np.int64)
    s_a = np.zeros(p)
    s_b = np.zeros(p)
    used = length[0].copy()  # the longest stretch of each robot
    for r in range(1, length.shape[0]):
        used = np.maximum(used, length[r])
    box, first = chunk_boxes(points, tangent, off, used)
    for q in range(p):
        i, j = pairs[q, 0], pairs[q, 1]
        gap = radius[i] + radius[j] + margin
        same = 0.5 * gap / max(speed[i], speed[j], 1e-3)
        a0, a1 = off[i], off[i] + length[rank[j], i]
        b0, b1 = off[j], off[j] + length[rank[i], j]
        kind[q], s_a[q], s_b[q] = conflict(
            xy[i, 0], xy[i, 1], points[a0:a1], s[a0:a1], t[a0:a1], tangent[a0:a1],
            narrow[rank[j], a0:a1], box[first[i]:first[i + 1]], xy[j, 0], xy[j, 1],
            points[b0:b1], s[b0:b1], t[b0:b1], tangent[b0:b1], box[first[j]:first[j + 1]],
            gap, same, crossing_window)
    return kind, s_a, s_b


@njit(cache=True, nogil=True)
def boxes(points: np.ndarray, off: np.ndarray, length: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """The bounding box ``lo, hi`` ``(n, 2)`` of the first ``length[i]`` samples of each robot."""
    n = length.shape[0]
    lo = np.empty((n, 2))
    hi = np.empty((n, 2))
    for i in range(n):
        seg = points[off[i]:off[i] + length[i]]
        for d in range(2):
            lo[i, d] = seg[:, d].min()
            hi[i, d] = seg[:, d].max()
    return lo, hi


@njit(cache=True, nogil=True)
def overlapping(lo: np.ndarray, hi: np.ndarray, radius: np.ndarray, margin: float
                ) -> np.ndarray:
    """The pairs ``(i, j)``, ``i < j`` in order, whose boxes ``lo, hi`` come closer than their
    ``radius`` sum plus ``margin`` [m] along both axes, ``(P, 2)``."""
    n = lo.shape[0]
    out = np.empty((n * (n - 1) // 2, 2), dtype=np.int64)
    p = 0
    for i in range(n):
        for j in range(i + 1, n):
            gap = radius[i] + radius[j] + margin
            if lo[i, 0] - gap > hi[j, 0] or lo[j, 0] - gap > hi[i, 0] or \
                    lo[i, 1] - gap > hi[j, 1] or lo[j, 1] - gap > hi[i, 1]:
                continue
            out[p, 0], out[p, 1] = i, j
            p += 1
    return out[:p]


@njit(cache=True, nogil=True)
def hold(points: np.ndarray, s: np.ndarray, route: np.ndarray, gap: float) -> float:
    """How far [m] along a stretch (``points``, their ``s``) a footprint drives before it comes
    within ``gap`` [m] of a ``route`` ``(m, 2)`` (of those of its points within the stretch's
    box grown by ``gap``); 0 when it is there at the first sample, ``s[-1]`` when never."""
    scratch = np.empty((2, route.shape[0]), dtype=np.int64)
    return _hold(points, s, route, gap, scratch[0], scratch[1])


@njit(cache=True, inline="always")
def _hold(points: np.ndarray, s: np.ndarray, route: np.ndarray, gap: float, near: np.ndarray,
          here: np.ndarray) -> float:
    """:func:`hold` with ``near`` and ``here``, two scratch arrays of at least the route's
    length (one allocation for all the holds of an update)."""
    lo_x, lo_y = points[:, 0].min() - gap, points[:, 1].min() - gap
    hi_x, hi_y = points[:, 0].max() + gap, points[:, 1].max() + gap
    m = 0
    for k in range(route.shape[0]):
        x, y = route[k, 0], route[k, 1]
        if lo_x <= x <= hi_x and lo_y <= y <= hi_y:
            near[m] = k
            m += 1
    if m == 0:
        return float(s[-1])
    for k in range(m):
        if math.hypot(route[near[k], 0] - points[0, 0], route[near[k], 1] - points[0, 1]) < gap:
            return 0.0
    reach = gap + _PRUNE
    for c0 in range(0, points.shape[0], CHUNK):  # CHUNK samples at a time, in order
        c1 = min(c0 + CHUNK, points.shape[0])
        x_lo, y_lo = points[c0:c1, 0].min() - reach, points[c0:c1, 1].min() - reach
        x_hi, y_hi = points[c0:c1, 0].max() + reach, points[c0:c1, 1].max() + reach
        h = 0  # the route's points near these samples
        for k in range(m):
            x, y = route[near[k], 0], route[near[k], 1]
            if x_lo <= x <= x_hi and y_lo <= y <= y_hi:
                here[h] = near[k]
                h += 1
        for i in range(c0, c1):
            x, y = points[i, 0], points[i, 1]
            for k in range(h):
                dx, dy = x - route[here[k], 0], y - route[here[k], 1]
                if math.sqrt(dx * dx + dy * dy) < gap:
                    return float(s[i])
    return float(s[-1])


@njit(cache=True, nogil=True)
def holds(radius: np.ndarray, rank: np.ndarray, off: np.ndarray, points: np.ndarray,
          s: np.ndarray, length: np.ndarray, route: np.ndarray, losers: np.ndarray,
          winners: np.ndarray, margin: float) -> np.ndarray:
    """:func:`hold` of each loser's stretch (for its winner's radius) against its winner's
    route (``route[i]``: its first samples), the gap their radii plus ``margin`` [m]."""
    out = np.empty(losers.shape[0])
    scratch = np.empty((2, route.max() if route.shape[0] else 0), dtype=np.int64)
    for q in range(losers.shape[0]):
        a, b = losers[q], winners[q]
        a0, a1 = off[a], off[a] + length[rank[b], a]
        out[q] = _hold(points[a0:a1], s[a0:a1], points[off[b]:off[b] + route[b]],
                       radius[a] + radius[b] + margin, scratch[0], scratch[1])
    return out


@njit(cache=True, nogil=True)
def obstructions(still: np.ndarray, others: np.ndarray, other_radius: np.ndarray,
                 other_rank: np.ndarray, radius: np.ndarray, off: np.ndarray,
                 points: np.ndarray, length: np.ndarray, self_index: np.ndarray,
                 margin: float) -> np.ndarray:
    """For each robot ``a`` of ``still`` and each robot ``b`` at ``others[b]`` (footprint
    ``other_radius[b]``, radius row ``other_rank[b]``; ``self_index[b]``: its row among the
    stretches, -1 for none), whether ``b``'s footprint stands within ``margin`` [m] on ``a``'s
    stretch for ``b``'s radius (``hypot``), ``(len(still), len(others))``. Only the robots
    within the bounding box of ``a``'s stretch (grown by the largest gap) are compared, and of
    its samples only the ``CHUNK`` at a time whose box comes within the gap of ``b``."""
    out = np.zeros((still.shape[0], others.shape[0]), dtype=np.bool_)
    if others.shape[0] == 0:
        return out
    used = length[0].copy()  # the longest stretch of each robot
    for r in range(1, length.shape[0]):
        used = np.maximum(used, length[r])
    box, first = chunk_boxes(points, points, off, used)
    widest = other_radius.max() + margin + _PRUNE
    near = np.empty(others.shape[0], dtype=np.int64)
    for q in range(still.shape[0]):
        a = still[q]
        lo_x, lo_y, hi_x, hi_y = np.inf, np.inf, -np.inf, -np.inf  # a's whole stretch
        for c in range(first[a], first[a + 1]):
            lo_x, lo_y = min(lo_x, box[c, 0]), min(lo_y, box[c, 1])
            hi_x, hi_y = max(hi_x, box[c, 2]), max(hi_y, box[c, 3])
        reach = radius[a] + widest
        m = 0
        for b in range(others.shape[0]):
            bx, by = others[b, 0], others[b, 1]
            if self_index[b] != a and lo_x - reach <= bx <= hi_x + reach and \
                    lo_y - reach <= by <= hi_y + reach:
                near[m] = b
                m += 1
        for k in range(m):
            b = near[k]
            gap = radius[a] + other_radius[b]
            gap = gap + margin
            reach = gap + _PRUNE
            bx, by = others[b, 0], others[b, 1]
            k1 = off[a] + length[other_rank[b], a]
            for c in range(first[a], first[a + 1]):
                c0 = off[a] + (c - first[a]) * CHUNK
                if c0 >= k1:
                    break
                p = box[c]
                if bx < p[0] - reach or bx > p[2] + reach or by < p[1] - reach or \
                        by > p[3] + reach:
                    continue
                hit = False
                for i in range(c0, min(c0 + CHUNK, k1)):
                    if math.hypot(points[i, 0] - bx, points[i, 1] - by) < gap:
                        hit = True
                        break
                if hit:
                    out[q, b] = True
                    break
    return out


@njit(cache=True, nogil=True)
def through(narrow: np.ndarray, begin: np.ndarray, stop: np.ndarray) -> np.ndarray:
    """Per run ``begin[q]:stop[q]`` of ``narrow``: up to and including its first wide sample
    (all of it when there is none), as a count."""
    out = np.empty(begin.shape[0], dtype=np.int64)
    for q in range(begin.shape[0]):
        out[q] = stop[q] - begin[q]
        for k in range(begin[q], stop[q]):
            if not narrow[k]:
                out[q] = k - begin[q] + 1
                break
    return out


@njit(cache=True, nogil=True)
def unknown(known: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """The entries of ``idx`` whose ``known`` value is still NaN, in order."""
    out = np.empty(idx.shape[0], dtype=np.int64)
    m = 0
    for q in range(idx.shape[0]):
        if np.isnan(known[idx[q]]):
            out[m] = idx[q]
            m += 1
    return out[:m]


@njit(cache=True, nogil=True)
def narrow_flags(points: np.ndarray, tangent: np.ndarray, idx: np.ndarray, owner: np.ndarray,
                 radius: np.ndarray, goal: np.ndarray, clear: np.ndarray, other_radius: float,
                 margin: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For the samples ``idx`` (sample ``p`` of robot ``owner[p]``, of footprint ``radius[i]``
    [m] bound for ``goal[i]``, with static clearance ``clear[p]`` [m]): whether each is closer
    to a static obstacle than ``radius + 2 other_radius + margin``, and of those near the goal
    (within twice ``radius + other_radius + margin``) their rows and the points that far to
    either side across the path (where a partner of ``other_radius`` may find room to pass)."""
    m = idx.shape[0]
    close = np.empty(m, dtype=np.bool_)
    rows = np.empty(m, dtype=np.int64)
    k = 0
    for q in range(m):
        p = idx[q]
        i = owner[p]
        close[q] = clear[p] < radius[i] + 2.0 * other_radius + margin
        side = radius[i] + other_radius + margin
        if close[q] and math.hypot(points[p, 0] - goal[i, 0],
                                   points[p, 1] - goal[i, 1]) < 2.0 * side:
            rows[k] = q
            k += 1
    left = np.empty((k, 2))
    right = np.empty((k, 2))
    for r in range(k):
        q = rows[r]
        p = idx[q]
        side = radius[owner[p]] + other_radius + margin
        nx, ny = -tangent[p, 1] * side, tangent[p, 0] * side
        left[r, 0], left[r, 1] = points[p, 0] + nx, points[p, 1] + ny
        right[r, 0], right[r, 1] = points[p, 0] - nx, points[p, 1] - ny
    return close, rows[:k], left, right


@njit(cache=True, nogil=True)
def apart(points: np.ndarray, circles: np.ndarray, skip: int, margin: float) -> np.ndarray:
    """Whether each of ``points`` ``(p, 2)`` is farther than ``margin`` [m] from the footprint
    of every one of ``circles`` ``(k, 3)`` (``x, y, radius``) but row ``skip`` (-1: none):
    ``sqrt(dx * dx + dy * dy) - radius > margin``, as ``cdist`` computes it, ``(p,)``."""
    out = np.ones(points.shape[0], dtype=np.bool_)
    for i in range(points.shape[0]):
        x, y = points[i, 0], points[i, 1]
        for k in range(circles.shape[0]):
            if k == skip:
                continue
            dx, dy = x - circles[k, 0], y - circles[k, 1]
            if not math.sqrt(dx * dx + dy * dy) - circles[k, 2] > margin:
                out[i] = False
                break
    return out


@njit(cache=True, nogil=True)
def neighbours(xy: np.ndarray, radius: np.ndarray, speed: np.ndarray, stale: np.ndarray,
               pairs: np.ndarray, reach: float, horizon: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """Of the candidate ``pairs`` ``(P, 2)`` of robots (at ``xy`` ``(n, 2)`` [m], footprint
    ``radius`` [m], ``speed`` [m/s], ``stale``), taken both ways, those where the second may
    come within ``reach`` [m] of the first in ``horizon`` [s] (``hypot(d) - radius - speed
    horizon <= reach``) and is not a stale robot overlapping the first's footprint: robot
    ``i``'s are ``near[start[i]:start[i + 1]]``, sorted. Returns ``start`` ``(n + 1,)`` and
    ``near``."""
    n = xy.shape[0]
    p = pairs.shape[0]
    keep = np.zeros((p, 2), dtype=np.bool_)  # pair q kept as (i, j), as (j, i)
    count = np.zeros(n + 1, dtype=np.int64)
    for q in range(p):
        for w in range(2):
            i, j = pairs[q, w], pairs[q, 1 - w]
            d = math.hypot(xy[j, 0] - xy[i, 0], xy[j, 1] - xy[i, 1])
            if d - radius[j] - speed[j] * horizon <= reach and \
                    not (stale[j] and d < radius[j] + radius[i]):
                keep[q, w] = True
                count[i + 1] += 1
    start = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        start[i + 1] = start[i] + count[i + 1]
    near = np.empty(start[n], dtype=np.int64)
    fill = start[:n].copy()
    for q in range(p):
        for w in range(2):
            if keep[q, w]:
                i = pairs[q, w]
                near[fill[i]] = pairs[q, 1 - w]
                fill[i] += 1
    for i in range(n):
        near[start[i]:start[i + 1]].sort()
    return start, near
