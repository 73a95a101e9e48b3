"""Fused per-point loops of the DWA step (numba): each replaces a chain of numpy passes over the
``(n, T)`` rollout arrays, with the same floating-point operations in the same order (so the
same results), and no temporaries. numpy's own ``sin``, ``cos`` and ``arctan2`` (whose values
differ from libm's in the last bits) stay outside the loops, which take their results."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _cell(stride: int, height: int, ox: float, oy: float, res: float, x: float,
          y: float) -> tuple[int, float]:
    """Flat index in the padded lookup of the cell centre nearest to world ``(x, y)`` and the
    distance [m] to it: ``g = (p - origin) / res - 0.5`` the continuous cell coordinates, the
    nearest centre clipped to the one-cell padding (``stride`` columns, ``height`` rows without
    the padding)."""
    gx = (x - ox) / res - 0.5
    gy = (y - oy) / res - 0.5
    ix = min(max(np.rint(gx), -1.0), stride - 2.0)
    iy = min(max(np.rint(gy), -1.0), float(height))
    dx = gx - ix
    dy = gy - iy
    return (int(iy) + 1) * stride + int(ix) + 1, math.sqrt(dx * dx + dy * dy) * res


@njit(cache=True)
def lookup(values: np.ndarray, stride: int, height: int, ox: float, oy: float, res: float,
           x: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:
    """``out[i] = values[cell(i)] - |p_i - cell(i)|`` for the 1-D world points ``x``, ``y``
    (``values``: the flat padded lookup, see :func:`_cell`)."""
    lookup_into(values, stride, height, ox, oy, res, x, y, out, np.empty(x.size))


@njit(cache=True)
def lookup_into(values: np.ndarray, stride: int, height: int, ox: float, oy: float, res: float,
                x: np.ndarray, y: np.ndarray, out: np.ndarray, flat: np.ndarray) -> None:
    """:func:`lookup` with its cell indices in the caller's ``flat`` (float64, ``x.size``):
    :func:`_cell`'s values, the index kept a float (exact) so that the first loop has no
    float-to-integer conversion and vectorises (a third faster than with int64 indices)."""
    hi_x, hi_y = stride - 2.0, float(height)
    for i in range(x.size):  # vectorises: no gather, no conversion in this loop
        gx = (x[i] - ox) / res - 0.5
        gy = (y[i] - oy) / res - 0.5
        ix = min(max(np.rint(gx), -1.0), hi_x)
        iy = min(max(np.rint(gy), -1.0), hi_y)
        dx = gx - ix
        dy = gy - iy
        flat[i] = (iy + 1.0) * stride + ix + 1.0
        out[i] = math.sqrt(dx * dx + dy * dy) * res
    for i in range(x.size):
        out[i] = values[int(flat[i])] - out[i]


@njit(cache=True)
def segment_clear(values: np.ndarray, stride: int, height: int, ox: float, oy: float,
                  res: float, ax: float, ay: float, bx: float, by: float, n: int,
                  margin: float, radius: float) -> bool:
    """Whether :func:`lookup` less ``margin`` stays at least ``radius`` at the ``n >= 2``
    evenly spaced points from ``a`` to ``b`` (``numpy.linspace``'s points), stopping at the
    first that does not."""
    step = 1.0 / (n - 1)
    for i in range(n):
        s = 1.0 if i == n - 1 else i * step + 0.0
        flat, offset = _cell(stride, height, ox, oy, res, ax + s * (bx - ax), ay + s * (by - ay))
        if values[flat] - offset - margin < radius:
            return False
    return True


@njit(cache=True)
def in_sight(values: np.ndarray, stride: int, height: int, ox: float, oy: float, res: float,
             obs: np.ndarray, ax: float, ay: float, bx: float, by: float,
             radius: float) -> bool:
    """Whether a disc of ``radius`` [m] slides from ``a`` to ``b`` clear of the static bound
    (:func:`segment_clear` at points every half cell, the half spacing subtracted) and of the
    circles ``x, y, r`` of ``obs`` ``(m, >= 3)`` (:func:`circles_clear`)."""
    length = np.hypot(bx - ax, by - ay)
    n = max(2, math.ceil(length / (0.5 * res)) + 1)
    spacing = length / (n - 1)
    if not segment_clear(values, stride, height, ox, oy, res, ax, ay, bx, by, n,
                         0.5 * spacing, radius):
        return False
    return obs.shape[0] == 0 or circles_clear(obs, ax, ay, bx, by, radius)


@njit(cache=True)
def advance_key_point(path: np.ndarray, index: int, anchor: np.ndarray, px: float, py: float,
                      switching_radius: float, values: np.ndarray, stride: int, height: int,
                      ox: float, oy: float, res: float, obs: np.ndarray, radius: float) -> int:
    """The loop of :meth:`~.tracking.KeyPointTracker.advance` for a robot at ``(px, py)``:
    from key point ``index`` of ``path`` ``(N, 2)`` on, the next one takes over while the
    robot is within ``switching_radius`` of the current one (``anchor`` becomes it) or the
    next one is :func:`in_sight` (``anchor`` becomes the robot's position); returns the
    index, ``anchor`` ``(2,)`` written in place when it changed."""
    last = path.shape[0] - 1
    while index < last:
        gx, gy = path[index, 0], path[index, 1]
        if np.hypot(gx - px, gy - py) <= switching_radius:
            anchor[0], anchor[1] = gx, gy
        elif in_sight(values, stride, height, ox, oy, res, obs, px, py, path[index + 1, 0],
                      path[index + 1, 1], radius):
            anchor[0], anchor[1] = px, py
        else:
            break
        index += 1
    return index


@njit(cache=True, nogil=True)
def grid_clearance(clr: np.ndarray, occupied: np.ndarray, ox: float, oy: float, res: float,
                   px: np.ndarray, py: np.ndarray, out: np.ndarray) -> None:
    """:meth:`~service.core.grid.GridMap.clearance_at` of the world points ``px``, ``py``
    into ``out``, one loop with the same floating-point operations in the same order (the
    array version spends most of its time on numpy call overhead for the few dozen points the
    traffic rule asks at a time)."""
    h, w = clr.shape
    for i in range(px.size):
        x, y = px[i], py[i]
        out[i] = 0.0
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        cx, cy = np.floor((x - ox) / res), np.floor((y - oy) / res)  # floats: no overflow
        if not (0.0 <= cx < w and 0.0 <= cy < h) or occupied[int(cy), int(cx)]:
            continue
        gx = min(max((x - ox) / res - 0.5, 0.0), w - 1.0)
        gy = min(max((y - oy) / res - 0.5, 0.0), h - 1.0)
        x0, y0 = min(math.floor(gx), max(w - 2, 0)), min(math.floor(gy), max(h - 2, 0))
        x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
        fx, fy = gx - x0, gy - y0
        c00, c10 = min(clr[y0, x0], 1e9), min(clr[y0, x1], 1e9)
        c01, c11 = min(clr[y1, x0], 1e9), min(clr[y1, x1], 1e9)
        out[i] = (c00 * (1 - fx) * (1 - fy) + c10 * fx * (1 - fy)
                  + c01 * (1 - fx) * fy + c11 * fx * fy)


@njit(cache=True)
def circles_in_reach(obs: np.ndarray, vs: np.ndarray, t: np.ndarray, ux: np.ndarray,
                     uy: np.ndarray, x0: float, y0: float, band: float, uu: np.ndarray,
                     inv_uu: np.ndarray, kept: np.ndarray) -> None:
    """The distance [m] from every rollout point (``vs.size * ws.size`` rows, ``v`` major, of
    ``T`` points, from ``(x0, y0)``: :func:`arcs`) to the nearest sensed circle ``x, y, r, vx,
    vy`` of ``obs`` ``(m, 5)`` at that point's time is this and :func:`lower_to_circles_kept`,
    which writes it where a circle is nearer than ``band`` [m] (the caller's "far enough").
    Culling is exact and in two stages; this is the first: ``kept[c]`` whether circle
    ``c``'s swept segment over the horizon comes within ``band`` plus the farthest rollout
    point from the robot; ``uu``, ``inv_uu`` ``(nw, T)``: ``|u|^2`` of every unit-speed
    displacement and its inverse (0 for ``u = 0``), for :func:`lower_to_circles_kept`."""
    nv, nw, nt, m = vs.size, ux.shape[0], t.size, obs.shape[0]
    speed = max(abs(vs[0]), abs(vs[nv - 1]))
    horizon = t[nt - 1]
    uu_max = 0.0
    for j in range(nw):
        for k in range(nt):
            u = ux[j, k] * ux[j, k] + uy[j, k] * uy[j, k]
            uu[j, k] = u
            inv_uu[j, k] = 1.0 / u if u > 0 else 0.0
            uu_max = max(uu_max, u)
    limit = band + speed * math.sqrt(uu_max)
    for c in range(m):
        ox, oy, r, vx, vy = obs[c, 0], obs[c, 1], obs[c, 2], obs[c, 3], obs[c, 4]
        rx, ry = x0 - ox, y0 - oy  # the swept segment's distance to the robot
        dx, dy = vx * horizon, vy * horizon
        dd = dx * dx + dy * dy
        s = min(max((rx * dx + ry * dy) / (dd if dd > 0 else 1.0), 0.0), 1.0)
        ex, ey = rx - s * dx, ry - s * dy
        kept[c] = not math.sqrt(ex * ex + ey * ey) - r > limit


@njit(cache=True)
def lower_to_circles_kept(obs: np.ndarray, kept: np.ndarray, vs: np.ndarray, t: np.ndarray,
                          ux: np.ndarray, uy: np.ndarray, x0: float, y0: float, band: float,
                          uu: np.ndarray, inv_uu: np.ndarray, active: np.ndarray,
                          out: np.ndarray) -> None:
    """The second culling stage of :func:`circles_in_reach` and the distances: for the
    ``kept`` circles, in their order, the ``active`` rows of ``out`` lowered in place. The
    points of one ``omega`` column ``j`` at one time ``t_k`` lie on the segment ``v u_jk``,
    ``v`` in ``[vs[0], vs[-1]]`` (relative to the robot), so with the circle's centre ``q``
    relative to the robot the squared distance is ``v^2 |u|^2 - 2 v u.q + |q|^2``: a circle
    farther than ``band`` from the whole segment is left out for that column (exact), the
    remaining (column, circle) pairs are evaluated per rollout point (columns without an
    ``active`` row are left out: nothing to write). The numpy version's
    floating-point operations in the same order (so the same values), and no temporaries."""
    nv, nw, nt, m = vs.size, ux.shape[0], t.size, obs.shape[0]
    v_lo, v_hi = vs[0], vs[nv - 1]
    columns = np.zeros(nw, dtype=np.bool_)  # the yaw rates with an active row
    for row in range(active.size):
        columns[row % nw] = columns[row % nw] or active[row]
    for c in range(m):
        if not kept[c]:
            continue
        ox, oy, r, vx, vy = obs[c, 0], obs[c, 1], obs[c, 2], obs[c, 3], obs[c, 4]
        reach = band + r
        reach2 = reach * reach
        for k in range(nt):
            qx = ox - x0 + t[k] * vx
            qy = oy - y0 + t[k] * vy
            qq = qx * qx + qy * qy
            for j in range(nw):
                if not columns[j]:
                    continue
                dot = qx * ux[j, k] + qy * uy[j, k]
                s = min(max(dot * inv_uu[j, k], v_lo), v_hi)
                ex, ey = qx - s * ux[j, k], qy - s * uy[j, k]
                if not ex * ex + ey * ey <= reach2:
                    continue
                u = uu[j, k]
                for i in range(nv):
                    row = i * nw + j
                    if not active[row]:
                        continue
                    v = vs[i]
                    d = math.sqrt(max(v * v * u - 2.0 * v * dot + qq, 0.0)) - r
                    if d < out[row, k]:
                        out[row, k] = d


@njit(cache=True)
def lower_to_circles(field: np.ndarray, ox: float, oy: float, res: float,
                     circles: np.ndarray, reach: float) -> None:
    """The loop of :meth:`~.costmap.StaticClearance.with_circles` in place: every cell of
    the padded ``field`` (rows and columns offset by the one-cell padding) within ``radius +
    reach`` [m] of a circle ``(x, y, radius)`` of ``circles`` ``(k, 3)``, along each axis, is
    lowered to its exact distance to that circle, ``max(hypot(c - p) - radius, 0)`` (the numpy
    version's operations; a circle with a coordinate that is not finite is skipped)."""
    h, w = field.shape[0] - 2, field.shape[1] - 2
    for c in range(circles.shape[0]):
        x, y, r = circles[c, 0], circles[c, 1], circles[c, 2]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(r)):
            continue
        ext = r + reach
        c0 = max(math.ceil((x - ext - ox) / res - 0.5), 0)
        c1 = min(math.floor((x + ext - ox) / res - 0.5), w - 1)
        r0 = max(math.ceil((y - ext - oy) / res - 0.5), 0)
        r1 = min(math.floor((y + ext - oy) / res - 0.5), h - 1)
        for row in range(r0, r1 + 1):
            cy = oy + (row + 0.5) * res - y
            for col in range(c0, c1 + 1):
                d = max(math.hypot(ox + (col + 0.5) * res - x, cy) - r, 0.0)
                if d < field[row + 1, col + 1]:
                    field[row + 1, col + 1] = d


@njit(cache=True)
def heading_points(x: np.ndarray, y: np.ndarray, gx: float, gy: float, scale: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The first half of :class:`~.critics.HeadingCritic`'s scores of the rollouts ``x``,
    ``y`` ``(n, T)`` towards the key point ``(gx, gy)``, ``scale`` the switching radius [m]:
    per rollout the point it is judged at (``k``: its end, or its point nearest to the key
    point when that one is within ``scale``), the offsets ``dy``, ``dx`` from there to the key
    point and the weight of its angle (the distance over ``scale`` where it passes, else 1).
    The bearing ``arctan2(dy, dx)`` is numpy's (its own implementation, not libm's)."""
    n = x.shape[0]
    k = np.empty(n, dtype=np.int64)
    dy, dx, weight = np.empty(n), np.empty(n), np.empty(n)
    heading_points_into(x, y, gx, gy, scale, np.arange(n), np.ones(1, dtype=np.bool_), k,
                        dy, dx, weight)
    return k, dy, dx, weight


@njit(cache=True)
def heading_points_into(x: np.ndarray, y: np.ndarray, gx: float, gy: float, scale: float,
                        rows: np.ndarray, near: np.ndarray, k: np.ndarray, dy: np.ndarray,
                        dx: np.ndarray, weight: np.ndarray) -> None:
    """:func:`heading_points` of the ``rows`` (indices) into the caller's ``k`` (int64),
    ``dy``, ``dx``, ``weight`` ``(n,)``; ``near`` ``(m,)`` bool: row ``i`` is searched only
    if ``near[i % m]`` (the caller knows that no point of the others comes within ``scale``
    of the key point: each is judged at its end, unsearched)."""
    nt, m = x.shape[1], near.size
    for i in rows:
        best, index = np.inf, 0  # the first point nearest to the key point
        for p in range(nt if near[i % m] else 0):
            ex = gx - x[i, p]
            ey = gy - y[i, p]
            d = ex * ex + ey * ey
            if d < best:
                best = d
                index = p
        passes = best < scale * scale
        k[i] = index if passes else nt - 1
        dy[i], dx[i] = gy - y[i, k[i]], gx - x[i, k[i]]
        weight[i] = (math.sqrt(best) / scale if scale > 0 else 1.0) if passes else 1.0


@njit(cache=True)
def heading_finish(bearing: np.ndarray, k: np.ndarray, weight: np.ndarray, w: np.ndarray,
                   t: np.ndarray, theta0: float) -> np.ndarray:
    """The second half: ``1 - weight |angle| / pi``, the angle between the ``bearing`` and
    the heading ``theta0 + w t[k]`` wrapped to ``[-pi, pi)``."""
    out = np.empty(bearing.size)
    heading_finish_into(bearing, k, weight, w, t, theta0, np.arange(bearing.size), out)
    return out


@njit(cache=True)
def heading_finish_into(bearing: np.ndarray, k: np.ndarray, weight: np.ndarray, w: np.ndarray,
                        t: np.ndarray, theta0: float, rows: np.ndarray, out: np.ndarray) -> None:
    """:func:`heading_finish` of the ``rows`` (indices) into the caller's ``out`` ``(n,)``."""
    turn = 2.0 * np.pi
    for i in rows:
        a = bearing[i] - (theta0 + w[i] * t[k[i]]) + np.pi
        # a % turn is a itself there (fmod is exact; -0.0 becomes 0.0, and both less pi
        # are -pi): the modulo's libm call only for the angles that wrap
        diff = (a if 0.0 <= a < turn else a % turn) - np.pi
        out[i] = 1.0 - weight[i] * abs(diff) / np.pi


@njit(cache=True)
def clearance_scores(clearance: np.ndarray, band: float, cap: float) -> np.ndarray:
    """:class:`~.critics.ClearanceCritic`'s scores: per row of ``clearance`` ``(n, T)`` the
    mean of the share of the horizon before its first point below ``band`` and its smallest
    value beyond ``band``, capped at ``cap`` and divided by it."""
    out = np.empty(clearance.shape[0])
    for i in range(out.size):
        out[i] = clearance_score(clearance, i, band, cap)
    return out


@njit(cache=True, inline="always")
def clearance_score(clearance: np.ndarray, i: int, band: float, cap: float) -> float:
    """:func:`clearance_scores` of row ``i``."""
    low = clearance[i, 0]
    for k in range(1, clearance.shape[1]):
        low = min(low, clearance[i, k])
    return clearance_score_of(clearance, i, band, cap, low)


@njit(cache=True, inline="always")
def clearance_score_of(clearance: np.ndarray, i: int, band: float, cap: float,
                       low: float) -> float:
    """:func:`clearance_score` of row ``i`` whose smallest value is ``low``."""
    free = first_below(clearance, i, band)
    capped = min(max(low - band, 0.0), cap) / cap
    return float(0.5 * (free / clearance.shape[1] + capped))


@njit(cache=True, inline="always")
def first_below(a: np.ndarray, i: int, threshold: float) -> int:
    """The index of the first value of row ``i`` of ``a`` ``(n, T)`` below ``threshold``,
    ``T`` when there is none."""
    for k in range(a.shape[1]):
        if a[i, k] < threshold:
            return k
    return int(a.shape[1])


@njit(cache=True)
def path_scores(x: np.ndarray, y: np.ndarray, ax: float, ay: float, gx: float, gy: float,
                cap: float) -> np.ndarray:
    """:class:`~.critics.PathAlignCritic`'s scores: ``1 - min(d, cap) / cap`` with ``d`` the
    distance of each rollout's end point (last column of ``x``, ``y``) to the segment ``a ->
    g`` (the clamped projection onto the segment)."""
    out = np.empty(x.shape[0])
    path_scores_into(x, y, ax, ay, gx, gy, cap, np.arange(x.shape[0]), out)
    return out


@njit(cache=True)
def path_scores_into(x: np.ndarray, y: np.ndarray, ax: float, ay: float, gx: float, gy: float,
                     cap: float, rows: np.ndarray, out: np.ndarray) -> None:
    """:func:`path_scores` of the ``rows`` (indices) into the caller's ``out`` ``(n,)``."""
    nt = x.shape[1]
    dx, dy = gx - ax, gy - ay
    dd = dx * dx + dy * dy
    for i in rows:
        rx, ry = x[i, nt - 1] - ax, y[i, nt - 1] - ay
        s = min(max((rx * dx + ry * dy) / (dd if dd > 0 else 1.0), 0.0), 1.0)
        ex, ey = rx - s * dx, ry - s * dy
        out[i] = 1.0 - min(math.sqrt(ex * ex + ey * ey), cap) / cap


@njit(cache=True)
def arcs(vs: np.ndarray, ws: np.ndarray, t: np.ndarray, sin_h: np.ndarray, cos_h: np.ndarray,
         c0: float, s0: float, x0: float, y0: float
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The arithmetic of :func:`~.rollout.rollout` around numpy's trigonometry (``sin_h``,
    ``cos_h`` of ``w t / 2`` ``(nw, T)``, ``c0``, ``s0`` of the start heading): the unit-speed
    displacements ``ux``, ``uy`` ``(nw, T)``, every sample's ``v``, ``w`` ``(n,)`` (``v``
    major) and its points ``x``, ``y`` ``(n, T)`` from ``(x0, y0)``; the numpy version's
    operations."""
    nv, nw, nt = vs.size, ws.size, t.size
    ux, uy = np.empty((nw, nt)), np.empty((nw, nt))
    v, w = np.empty(nv * nw), np.empty(nv * nw)
    x, y = np.empty((nv * nw, nt)), np.empty((nv * nw, nt))
    arcs_into(vs, ws, t, sin_h, cos_h, c0, s0, x0, y0, ux, uy, v, w, x, y)
    return ux, uy, v, w, x, y


@njit(cache=True)
def arcs_into(vs: np.ndarray, ws: np.ndarray, t: np.ndarray, sin_h: np.ndarray,
              cos_h: np.ndarray, c0: float, s0: float, x0: float, y0: float, ux: np.ndarray,
              uy: np.ndarray, v: np.ndarray, w: np.ndarray, x: np.ndarray, y: np.ndarray
              ) -> None:
    """:func:`arcs` into the caller's ``ux``, ``uy``, ``v``, ``w``, ``x``, ``y``."""
    nv, nw = vs.size, ws.size
    arc_units_into(ws, t, sin_h, cos_h, c0, s0, ux, uy)
    for i in range(nv):
        for j in range(nw):
            arc_into(vs, ws, i, j, ux, uy, x0, y0, v, w, x, y)


@njit(cache=True)
def arc_units_into(ws: np.ndarray, t: np.ndarray, sin_h: np.ndarray, cos_h: np.ndarray,
                   c0: float, s0: float, ux: np.ndarray, uy: np.ndarray) -> None:
    """The unit-speed displacements ``ux``, ``uy`` ``(nw, T)`` of :func:`arcs`."""
    for j in range(ws.size):
        scale = 2.0 / ws[j] if ws[j] != 0.0 else 1.0
        for k in range(t.size):
            chord = sin_h[j, k] * scale if ws[j] != 0.0 else t[k]
            ux[j, k] = chord * (c0 * cos_h[j, k] - s0 * sin_h[j, k])
            uy[j, k] = chord * (s0 * cos_h[j, k] + c0 * sin_h[j, k])


@njit(cache=True, inline="always")
def arc_into(vs: np.ndarray, ws: np.ndarray, i: int, j: int, ux: np.ndarray, uy: np.ndarray,
             x0: float, y0: float, v: np.ndarray, w: np.ndarray, x: np.ndarray,
             y: np.ndarray) -> int:
    """Sample ``(vs[i], ws[j])`` of :func:`arcs` into its row of ``v`` .. ``y``; returns the
    row."""
    row = i * ws.size + j
    v[row], w[row] = vs[i], ws[j]
    for k in range(ux.shape[1]):
        x[row, k] = vs[i] * ux[j, k] + x0
        y[row, k] = vs[i] * uy[j, k] + y0
    return row


@njit(cache=True)
def _block_sum(a: np.ndarray, lo: int, n: int) -> float:
    """numpy's sum of a block ``a[lo:lo + n]``, ``n <= 128``: eight running sums (a plain
    loop below 8 values)."""
    if n < 8:
        res = -0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return float(res)


@njit(cache=True)
def pairwise_sum(a: np.ndarray) -> float:
    """The sum of the 1-D ``a`` in numpy's order, so that a kernel's sum equals
    ``ndarray.sum`` to the bit: ``0.0 +`` the pairwise sum, halves (the first a multiple of 8
    long) down to blocks of at most 128 (:func:`_block_sum`). Without recursion (numba's
    cache does not load a self-recursive function safely): an explicit post-order stack."""
    todo = np.empty((128, 3), dtype=np.int64)  # lo, n, halves summed (1) or to split (0)
    sums = np.empty(128)
    top, filled = 0, 0
    todo[0, 0], todo[0, 1], todo[0, 2] = 0, a.size, 0
    while top >= 0:
        lo, n, done = todo[top, 0], todo[top, 1], todo[top, 2]
        top -= 1
        if n <= 128:
            sums[filled] = _block_sum(a, lo, n)
            filled += 1
        elif done:
            filled -= 1
            sums[filled - 1] = sums[filled - 1] + sums[filled]
        else:
            half = n // 2
            half -= half % 8
            todo[top + 1, 0], todo[top + 1, 1], todo[top + 1, 2] = lo, n, 1
            todo[top + 2, 0], todo[top + 2, 1], todo[top + 2, 2] = lo + half, n - half, 0
            todo[top + 3, 0], todo[top + 3, 1], todo[top + 3, 2] = lo, half, 0
            top += 3
    return 0.0 + float(sums[0])


@njit(cache=True)
def add_normalised(total: np.ndarray, scores: np.ndarray, weight: float,
                   rows: np.ndarray) -> None:
    """``total[rows] += weight * scores[rows] / sum(scores[rows])`` in place (zero where that
    sum is not positive: the critic cannot tell), the controller's normalisation of one
    critic's scores over the admissible ``rows`` with numpy's operations (its sum:
    :func:`pairwise_sum`)."""
    m = rows.size
    picked = np.empty(m)
    for i in range(m):
        picked[i] = scores[rows[i]]
    s = pairwise_sum(picked)
    for i in range(m):
        part = picked[i] / s if s > 0 else 0.0
        total[rows[i]] += weight * part


@njit(cache=True)
def any_near(clearance: np.ndarray, points: int, radius: float, half: float,
             v: np.ndarray) -> bool:
    """Whether any of the first ``points`` of a row of ``clearance`` ``(n, T)`` is below
    ``radius + half |v|`` of its row (the test of
    :meth:`~.controller.DWAController._refine`, which most steps pass without a point)."""
    for i in range(clearance.shape[0]):
        limit = radius + half * abs(v[i])
        for k in range(points):
            if clearance[i, k] < limit:
                return True
    return False


@njit(cache=True)
def circles_clear(obs: np.ndarray, ax: float, ay: float, bx: float, by: float,
                  radius: float) -> bool:
    """Whether every circle ``x, y, r`` of ``obs`` ``(m, >= 3)`` keeps at least ``radius``
    from the segment ``a -> b`` (the circle's edge), stopping at the first that does not
    (the clamped projection onto the segment)."""
    dx, dy = bx - ax, by - ay
    dd = dx * dx + dy * dy
    for c in range(obs.shape[0]):
        rx, ry = obs[c, 0] - ax, obs[c, 1] - ay
        s = min(max((rx * dx + ry * dy) / (dd if dd > 0 else 1.0), 0.0), 1.0)
        ex, ey = rx - s * dx, ry - s * dy
        if not math.sqrt(ex * ex + ey * ey) - obs[c, 2] >= radius:
            return False
    return True


@njit(cache=True)
def best_admissible(total: np.ndarray, admissible: np.ndarray) -> int:
    """``numpy.argmax`` of ``total`` with the samples not ``admissible`` at ``-inf``: the
    first highest (the first NaN, were there one)."""
    best = total[0] if admissible[0] else -np.inf
    index = 0
    if math.isnan(best):
        return 0
    for i in range(1, total.size):
        value = total[i] if admissible[i] else -np.inf
        if not value <= best:
            best = value
            index = i
            if math.isnan(best):
                break
    return index


@njit(cache=True)
def choose(scores: np.ndarray, weights: np.ndarray, admissible: np.ndarray) -> int:
    """The winning sample: every critic's ``scores`` (row ``i`` of ``(k, n)``, weight
    ``weights[i]``) normalised over the ``admissible`` samples and summed
    (:func:`add_normalised`, critic by critic), then :func:`best_admissible`."""
    total = np.zeros(scores.shape[1])
    rows = np.flatnonzero(admissible)
    for i in range(scores.shape[0]):
        add_normalised(total, scores[i], weights[i], rows)
    return best_admissible(total, admissible)
