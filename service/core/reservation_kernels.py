"""The loops of :func:`service.core.reservations.plan` (numba): the conflicting sample pairs
(a uniform grid instead of a k-d tree), and per robot the unsafe windows, safe intervals, the
SIPP search and priority inheritance, over flat arrays. The comparisons are those of the
Python loops they replace (:mod:`service.core.reservations`' method), in the same order, so
the same timings come out (compared on 17,169 plans of ``bench fleet-traffic`` runs); robots
are indices (``rank``: the order of their ids, which breaks ties between equal windows as
sorting by id did)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SAME_WAY = 0.7  # cosine between two directions above which they go the same way


@njit(cache=True)
def conflicts(points: np.ndarray, tangent: np.ndarray, narrow: np.ndarray, owner: np.ndarray,
              radius: np.ndarray, parked: np.ndarray, margin: float, crossing: np.ndarray,
              head_on: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per sample ``u`` (CSR: ``start[u]:start[u + 1]``, ascending) the samples ``other`` of
    the other robots it conflicts with: closer than ``r_a + r_b + margin``, plus the larger of
    the two samples' ``crossing`` margins [m] where the two cross; not both parked;
    ``close``: without the crossing margin; ``passable``: head-on (the cosine between the two
    directions below the lower of the two samples' ``head_on``) where neither is narrow;
    ``crosses``: the two cross (neither the same way nor head-on). Each pair ``u < v`` is
    found once, from ``u`` (in ascending order) among the later samples of the cells round
    its own in a grid of cells as wide as the largest such gap; each row lists its earlier
    others first (the pairs by ``u``), then its later ones (that list's transpose): the plan
    reads the others' timings in memory order."""
    n = points.shape[0]
    reach = 2.0 * radius.max() + margin + crossing.max()
    x0, y0 = points[:, 0].min(), points[:, 1].min()
    nx = int((points[:, 0].max() - x0) / reach) + 1
    ny = int((points[:, 1].max() - y0) / reach) + 1
    cell = np.empty(n, dtype=np.int64)
    first = np.zeros(nx * ny + 1, dtype=np.int64)
    for u in range(n):
        cell[u] = int((points[u, 1] - y0) / reach) * nx + int((points[u, 0] - x0) / reach)
        first[cell[u] + 1] += 1
    first = np.cumsum(first)
    fill = first[:-1].copy()
    by_cell = np.empty(n, dtype=np.int64)  # ascending in each cell: a route's samples together
    for u in range(n):
        by_cell[fill[cell[u]]] = u
        fill[cell[u]] += 1
    x, y = points[by_cell, 0].copy(), points[by_cell, 1].copy()  # in cell order
    tx, ty = tangent[by_cell, 0].copy(), tangent[by_cell, 1].copy()
    own, thin, cross, cone = owner[by_cell], narrow[by_cell], crossing[by_cell], head_on[by_cell]
    rad, still = radius[own], parked[own]
    size = 0  # the candidate pairs: at most as many found
    for c in range(nx * ny):
        gy, gx = c // nx, c % nx
        for hy in range(max(gy - 1, 0), min(gy + 2, ny)):
            for hx in range(max(gx - 1, 0), min(gx + 2, nx)):
                size += (first[c + 1] - first[c]) * (first[hy * nx + hx + 1] - first[hy * nx + hx])
    pu = np.empty(size // 2, dtype=np.int64)  # the pairs u < v, by u
    pv = np.empty(size // 2, dtype=np.int64)
    flags = np.empty(size // 2, dtype=np.int8)  # 1: close, 2: passable, 4: crosses
    count = np.zeros(n + 1, dtype=np.int64)
    earlier = np.zeros(n, dtype=np.int64)  # per sample: its others before it
    after = first[:-1].copy()  # per cell: its first sample after the current u
    found = 0
    far = (reach + 1e-9) ** 2  # no pair beyond (squared)
    for u in range(n):
        gy, gx = cell[u] // nx, cell[u] % nx
        ou, xp, yp, txp, typ = owner[u], points[u, 0], points[u, 1], tangent[u, 0], tangent[u, 1]
        for hy in range(max(gy - 1, 0), min(gy + 2, ny)):
            for hx in range(max(gx - 1, 0), min(gx + 2, nx)):
                d = hy * nx + hx
                lo = after[d]
                while lo < first[d + 1] and by_cell[lo] <= u:
                    lo += 1
                after[d] = lo
                for q in range(lo, first[d + 1]):
                    ex, ey = xp - x[q], yp - y[q]
                    d2 = ex * ex + ey * ey
                    if d2 >= far or own[q] == ou or (parked[ou] and still[q]):
                        continue
                    gap = math.sqrt(d2)
                    cos = txp * tx[q] + typ * ty[q]
                    near = radius[ou] + rad[q] + margin
                    lim = min(head_on[u], cone[q])
                    crosses = lim < cos < SAME_WAY
                    if gap >= near + (max(crossing[u], cross[q]) if crosses else 0.0):
                        continue
                    v = by_cell[q]
                    pu[found], pv[found] = u, v
                    flags[found] = (gap < near) + 2 * (cos < lim and not narrow[u]
                                                       and not thin[q]) + 4 * crosses
                    count[u + 1] += 1
                    count[v + 1] += 1
                    earlier[v] += 1
                    found += 1
    start = np.cumsum(count)
    other = np.empty(2 * found, dtype=np.int64)
    kind = np.empty(2 * found, dtype=np.int8)
    fill = start[:n].copy()
    for f in range(found):  # the earlier others of each v, by u: ascending
        v = pv[f]
        other[fill[v]], kind[fill[v]] = pu[f], flags[f]
        fill[v] += 1
    for v in range(n):  # the later ones of each u: the transpose, by v ascending
        for k in range(start[v], start[v] + earlier[v]):
            u = other[k]
            other[fill[u]], kind[fill[u]] = v, kind[k]
            fill[u] += 1
    return start, other, (kind & 1) != 0, (kind & 2) != 0, (kind & 4) != 0


@njit(cache=True)
def _root(parent: np.ndarray, u: int) -> int:
    """Union-find: the root of ``u``'s set (halving the path on the way)."""
    while parent[u] != u:
        parent[u] = parent[parent[u]]
        u = parent[u]
    return u


@njit(cache=True)
def boxes(offset: np.ndarray, s: np.ndarray, confined: np.ndarray, start: np.ndarray,
          other: np.ndarray, crossed: np.ndarray, longest: float
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Crossing boxes (:mod:`service.core.reservations`): the samples where two routes cross
    (``crossed`` conflicts of :func:`conflicts`) are the seeds; seeds joined by such a
    conflict, or next to each other along a route, make a crossing, and a crossing all of
    whose seeds are ``confined`` is a box (one reaching into open space, as a crossing in a
    wide hall does, is none). A route's stretch in a box runs from its first seed there to
    its last; two routes that cross in a box (a seed conflict between them) are partners
    there, and every sample of one's stretch conflicts with every sample of the other's: the
    box is one place for them, unless one of the two stretches is longer than ``longest``
    [m] (crossings chained: that route keeps the conflicts sample by sample). Returns those
    pairs ``(u, v)`` (each once) and, per route, whether it stands in a box with a partner
    now (its first sample is in its stretch)."""
    n = offset[-1]
    routes = offset.size - 1
    inside = np.zeros(routes, dtype=np.bool_)
    some = False  # a crossing with both samples confined: else there is no box
    for u in range(n):
        if confined[u]:
            for e in range(start[u], start[u + 1]):
                some |= crossed[e] and confined[other[e]]
    if not some:
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64), inside
    parent = np.arange(n)
    seed = np.zeros(n, dtype=np.bool_)
    links = 0
    for u in range(n):
        for e in range(start[u], start[u + 1]):
            v = other[e]
            if crossed[e]:
                seed[u] = True
                links += 1
                a, b = _root(parent, u), _root(parent, v)
                if a != b:
                    parent[max(a, b)] = min(a, b)
    owner = np.empty(n, dtype=np.int64)
    for r in range(routes):
        owner[offset[r]:offset[r + 1]] = r
        for g in range(offset[r], offset[r + 1] - 1):
            if seed[g] and seed[g + 1]:
                a, b = _root(parent, g), _root(parent, g + 1)
                if a != b:
                    parent[max(a, b)] = min(a, b)
    box = np.full(n, -1, dtype=np.int64)  # compact box ids
    count = 0
    for u in range(n):
        if seed[u]:
            root = _root(parent, u)
            if box[root] < 0:
                box[root] = count
                count += 1
            box[u] = box[root]
    lo = np.full((routes, count), -1, dtype=np.int64)  # each route's stretch per box
    hi = np.full((routes, count), -1, dtype=np.int64)
    wide = np.zeros(count, dtype=np.bool_)  # a seed in open space: no box
    for u in range(n):
        if seed[u]:
            r, c = owner[u], box[u]
            wide[c] |= not confined[u]
            if lo[r, c] < 0:
                lo[r, c] = u
            hi[r, c] = u
    for r in range(routes):
        for c in range(count):
            if lo[r, c] >= 0 and (wide[c] or s[hi[r, c]] - s[lo[r, c]] > longest):
                lo[r, c] = -1
    keys = np.empty(links, dtype=np.int64)  # (box, lower route, higher route), encoded
    k = 0
    for u in range(n):
        if not seed[u]:
            continue
        for e in range(start[u], start[u + 1]):
            v = other[e]
            if crossed[e] and owner[u] < owner[v]:
                keys[k] = (box[u] * routes + owner[u]) * routes + owner[v]
                k += 1
    pairs = np.unique(keys[:k])
    kept = np.ones(pairs.size, dtype=np.bool_)
    size = 0
    for p, key in enumerate(pairs):
        c, a, b = key // (routes * routes), key // routes % routes, key % routes
        if lo[a, c] < 0 or lo[b, c] < 0:
            kept[p] = False
            continue
        size += (hi[a, c] - lo[a, c] + 1) * (hi[b, c] - lo[b, c] + 1)
        for r in (a, b):
            inside[r] |= lo[r, c] == offset[r]
    eu = np.empty(size, dtype=np.int64)
    ev = np.empty(size, dtype=np.int64)
    k = 0
    for key in pairs[kept]:
        c, a, b = key // (routes * routes), key // routes % routes, key % routes
        for u in range(lo[a, c], hi[a, c] + 1):
            for v in range(lo[b, c], hi[b, c] + 1):
                eu[k], ev[k] = u, v
                k += 1
    return eu, ev, inside


@njit(cache=True)
def clear_of(px: np.ndarray, py: np.ndarray, centres: np.ndarray, gaps: np.ndarray,
             ok: np.ndarray) -> None:
    """``ok[iy, ix] = False`` where the grid point ``(px[ix], py[iy])`` (ascending, evenly
    spaced) is nearer than ``gaps[c]`` [m] to one of the points ``centres`` ``(m, 2)``."""
    step = px[1] - px[0] if px.size > 1 else 1.0
    cx, cy = centres[:, 0], centres[:, 1]
    for c in range(cx.size):
        gap = gaps[c]
        lo_x = max(int((cx[c] - gap - px[0]) / step) - 1, 0)
        hi_x = min(int((cx[c] + gap - px[0]) / step) + 2, px.size)
        lo_y = max(int((cy[c] - gap - py[0]) / step) - 1, 0)
        hi_y = min(int((cy[c] + gap - py[0]) / step) + 2, py.size)
        for iy in range(lo_y, hi_y):
            for ix in range(lo_x, hi_x):
                if ok[iy, ix] and np.hypot(px[ix] - cx[c], py[iy] - cy[c]) < gap:
                    ok[iy, ix] = False


@njit(cache=True, inline="always")
def _before(a: float, b: float, r: int, a2: float, b2: float, r2: int) -> bool:
    """``(a, b, r) < (a2, b2, r2)`` as tuples."""
    if a != a2:
        return a < a2
    if b != b2:
        return b < b2
    return r < r2


@njit(cache=True)
def timing(i: int, offset: np.ndarray, s: np.ndarray, narrow: np.ndarray,
           no_wait: np.ndarray, owner: np.ndarray, speed: np.ndarray, delay: np.ndarray,
           brake: np.ndarray, ends: np.ndarray, rank: np.ndarray, at_rest: np.ndarray,
           start: np.ndarray, other: np.ndarray, close: np.ndarray, passable: np.ndarray,
           arrive: np.ndarray, leave: np.ndarray, time_margin: float, time_growth: float,
           wait_min: float, out_arrive: np.ndarray, out_leave: np.ndarray,
           pushed: np.ndarray) -> tuple[int, int, int, bool, bool, float]:
    """Route ``i``'s earliest timing through the safe intervals between the reservations
    ``arrive``/``leave`` (NaN: none) of the others, written to ``out_arrive``/``out_leave``
    (its samples); ``pushed[r]``: it waits where robot ``r`` passes it head-on. Returns
    ``(reach, wait, blocker, passage, feasible, release)`` (-1: none)."""
    off = offset[i]
    n = offset[i + 1] - off
    lo_all = start[off]
    m_all = start[off + n] - lo_all
    # the unsafe windows per sample, and the head-on passes (who is pushed)
    ua = np.empty(m_all)
    ub = np.empty(m_all)
    ur = np.empty(m_all, dtype=np.int64)
    uo = np.empty(m_all, dtype=np.int64)
    ustart = np.zeros(n + 1, dtype=np.int64)
    pk = np.empty(m_all, dtype=np.int64)
    po = np.empty(m_all, dtype=np.int64)
    pa = np.empty(m_all)
    pb = np.empty(m_all)
    npush = 0
    nu = 0
    for k in range(n):
        g = off + k
        ustart[k] = nu
        for e in range(start[g], start[g + 1]):
            o = other[e]
            lo, hi = arrive[o], leave[o]
            if math.isnan(lo):
                continue
            standing = lo == -math.inf and not math.isinf(hi)
            if not close[e] and (standing or k == 0):
                continue
            if math.isinf(hi) and at_rest[o] and not narrow[g]:
                continue  # standing for ever in open space: driven around
            a = lo - (time_margin + time_growth * max(lo, 0.0))
            b = hi + time_margin + time_growth * max(hi, 0.0)
            r = owner[o]
            if passable[e]:
                pk[npush], po[npush], pa[npush], pb[npush] = k, r, a, b
                npush += 1
            elif not (k == 0 and a <= 0.0):
                j = nu  # insertion into this sample's sorted windows
                while j > ustart[k] and _before(a, b, rank[r], ua[j - 1], ub[j - 1],
                                                 ur[j - 1]):
                    ua[j], ub[j], ur[j], uo[j] = ua[j - 1], ub[j - 1], ur[j - 1], uo[j - 1]
                    j -= 1
                ua[j], ub[j], ur[j], uo[j] = a, b, rank[r], r
                nu += 1
    ustart[n] = nu
    # safe intervals (start, end, opened by, ended by)
    sa = np.empty(nu + n)
    sd = np.empty(nu + n)
    so = np.empty(nu + n, dtype=np.int64)
    se = np.empty(nu + n, dtype=np.int64)
    sstart = np.zeros(n + 1, dtype=np.int64)
    ns = 0
    for k in range(n):
        sstart[k] = ns
        t, opened = 0.0, -1
        for e in range(ustart[k], ustart[k + 1]):
            if ua[e] > t:
                sa[ns], sd[ns], so[ns], se[ns] = t, ua[e], opened, uo[e]
                ns += 1
            if ub[e] >= t:
                t, opened = ub[e], uo[e]
        if not math.isinf(t):
            sa[ns], sd[ns], so[ns], se[ns] = t, math.inf, opened, -1
            ns += 1
    sstart[n] = ns
    # SIPP along the route
    sp = max(speed[i], 1e-3)
    dl = delay[i]
    waitable = np.empty(n, dtype=np.bool_)
    for k in range(n):
        waitable[k] = s[off + k] >= brake[i] - 1e-9 and not no_wait[off + k]
    best = np.full(ns, math.inf)
    parent = np.full(ns, -1, dtype=np.int64)
    depart = np.zeros(ns)
    best[0] = 0.0
    last = 0
    for k in range(n - 1):
        step = (s[off + k + 1] - s[off + k]) / sp
        reached = False
        for x in range(sstart[k], sstart[k + 1]):
            e = best[x]
            if math.isinf(e):
                continue
            begin = max(e, dl) if k == 0 else e
            latest = sd[x] if waitable[k] else begin
            # the intervals of the next sample it can reach (sorted, disjoint): from the
            # first ending after it could get there to the last starting before it must go
            y0 = sstart[k + 1] + np.searchsorted(sd[sstart[k + 1]:sstart[k + 2]], begin + step)
            for y in range(y0, sstart[k + 2]):
                if sa[y] - step > latest + 1e-6:
                    break
                t = max(begin + step, sa[y])
                if t - step > latest or t > sd[y] or t >= best[y]:
                    continue
                best[y], parent[y], depart[y] = t, x, t - step
                reached = True
        if not reached:
            break
        last = k + 1
    # where it ends
    k_end, j_end, feasible = 0, sstart[0], False
    if last == n - 1:
        k_end, feasible = last, True
        j_end = -1
        for x in range(sstart[last], sstart[last + 1]):
            if not math.isinf(best[x]) and (j_end < 0 or best[x] < best[j_end]):
                j_end = x
    else:
        for k in range(last, -1, -1):
            j = -1
            if waitable[k] or k == 0:
                for x in range(sstart[k], sstart[k + 1]):
                    if not math.isinf(best[x]) and sd[x] == math.inf and \
                            (j < 0 or best[x] < best[j]):
                        j = x
            if j >= 0:
                k_end, j_end, feasible = k, j, True
                break
    arr = out_arrive[off:off + n]
    lea = out_leave[off:off + n]
    arr[:] = math.nan
    lea[:] = math.nan
    arr[k_end] = best[j_end]
    lea[k_end] = math.inf if (k_end < n - 1 or ends[i]) else arr[k_end]
    j = j_end
    for k in range(k_end, 0, -1):
        lea[k - 1] = depart[j]
        j = parent[j]
        arr[k - 1] = best[j]
    # its first wait, speed modulation, the robot it waits for
    stops = k_end + 1 if k_end < n - 1 else k_end
    wait = -1
    for k in range(stops):
        ready = max(arr[k], dl) if k == 0 else max(arr[k], 0.0)
        if lea[k] - ready > wait_min:
            wait = k
            break
    if wait < 0 and not feasible:
        wait = k_end
    release = 0.0
    if wait > 0 and not math.isinf(lea[wait]) and \
            _modulate(s[off:off + n], narrow[off:off + n], no_wait[off:off + n], dl, sa, sd,
                      sstart, arr, lea, wait):
        release = lea[wait]
    blocker = -1
    if wait >= 0:
        if not feasible and wait == k_end:
            blocker = se[j_end]
        else:
            for nxt in range(wait + 1, n):
                if ustart[nxt] == ustart[nxt + 1]:
                    continue
                t = arr[nxt]
                top = -1
                for only_before in (True, False):
                    for e in range(ustart[nxt], ustart[nxt + 1]):
                        if only_before and (math.isnan(t) or ub[e] > t + 1e-9):
                            continue
                        if top < 0 or ub[e] > ub[top] or (ub[e] == ub[top] and ur[e] > ur[top]):
                            top = e
                    if top >= 0:
                        break
                blocker = uo[top]
                break
    passage = wait >= 0 and wait + 1 < n and (narrow[off + wait + 1] or no_wait[off + wait + 1])
    # who it waits in the way of: head-on passes where it waits
    nr = k_end + 1
    pushed[:] = False
    for e in range(npush):
        k = pk[e]
        if k >= nr:
            continue
        ready = max(arr[k], dl) if k == 0 else arr[k]
        if lea[k] - ready > wait_min and pa[e] <= lea[k] and pb[e] >= ready:
            pushed[po[e]] = True
    return k_end, wait, blocker, passage, feasible, release


@njit(cache=True)
def _modulate(s: np.ndarray, narrow: np.ndarray, no_wait: np.ndarray, delay: float,
              sa: np.ndarray, sd: np.ndarray, sstart: np.ndarray, arrive: np.ndarray,
              leave: np.ndarray, wait: int) -> bool:
    """Speed modulation (see :mod:`service.core.reservations`): the wait at ``wait`` spread
    over the way there, in place of ``arrive``/``leave``, where every sample on the way is safe
    for that long and none is narrow or a place it must not wait; else ``False``."""
    for k in range(wait + 1):
        if narrow[k] or no_wait[k]:
            return False
    begin = min(delay, leave[wait])
    rate = (leave[wait] - begin) / max(s[wait], 1e-9)
    slow_arrive = begin + s[:wait + 1] * rate
    slow_arrive[0] = 0.0
    slow_leave = np.empty(wait + 1)
    slow_leave[:wait] = slow_arrive[1:]
    slow_leave[wait] = leave[wait]
    for k in range(wait + 1):
        ok = False
        for x in range(sstart[k], sstart[k + 1]):
            if sa[x] <= slow_arrive[k] + 1e-9 and slow_leave[k] <= sd[x] + 1e-9:
                ok = True
                break
        if not ok:
            return False
    arrive[:wait + 1] = slow_arrive
    leave[:wait + 1] = slow_leave
    return True


@njit(cache=True)
def plan(order: np.ndarray, offset: np.ndarray, s: np.ndarray, narrow: np.ndarray,
         no_wait: np.ndarray, owner: np.ndarray, speed: np.ndarray, delay: np.ndarray,
         brake: np.ndarray, ends: np.ndarray, parked: np.ndarray, rank: np.ndarray,
         start: np.ndarray, other: np.ndarray, close: np.ndarray, passable: np.ndarray,
         time_margin: float, time_growth: float, wait_min: float, replan_budget: float
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every route of ``order`` (the moving ones, highest priority first) timed in turn with
    priority inheritance (both kinds: :mod:`service.core.reservations`). Returns the order
    finally planned, each sample's planned ``arrive``/``leave`` (per route: its own samples),
    and per route ``(reach, wait, blocker, passage, feasible, promoted)`` as ints and its
    ``release`` [s]."""
    routes = offset.size - 1
    size = offset[routes]
    arrive = np.full(size, math.nan)
    leave = np.full(size, math.nan)
    at_rest = np.zeros(size, dtype=np.bool_)
    for r in range(routes):
        if ends[r]:
            at_rest[offset[r + 1] - 1] = True
        if parked[r]:
            arrive[offset[r]:offset[r + 1]] = -math.inf
            leave[offset[r]:offset[r + 1]] = math.inf
            at_rest[offset[r]:offset[r + 1]] = True
        else:
            arrive[offset[r]], leave[offset[r]] = -math.inf, delay[r]
    order = order.copy()
    count = order.size
    out_arrive = np.full(size, math.nan)
    out_leave = np.full(size, math.nan)
    result = np.zeros((routes, 6), dtype=np.int64)
    release = np.zeros(routes)
    pushed = np.zeros(routes, dtype=np.bool_)
    budget = replan_budget * count
    at = 0
    while at < count:
        i = order[at]
        reach, wait, blocker, passage, feasible, rel = timing(
            i, offset, s, narrow, no_wait, owner, speed, delay, brake, ends, rank, at_rest,
            start, other, close, passable, arrive, leave, time_margin, time_growth, wait_min,
            out_arrive, out_leave, pushed)
        budget -= 1
        first = -1
        for p in range(at):
            if pushed[order[p]]:
                first = p
                break
        back, lifted = -1, -1
        if first >= 0 and result[i, 5] == 0 and first + 1 < at and \
                budget >= count - first - 1:
            back, lifted = first + 1, i  # it waits where a higher robot passes: right after it
        elif wait >= 0 and not passage and blocker >= 0 and not parked[blocker] and \
                result[i, 5] == 0 and result[blocker, 5] == 0 and budget >= count - at:
            for p in range(at + 1, count):  # it waits for a robot not planned yet (where
                if order[p] == blocker:     # that one stands now): that one goes first
                    back, lifted = at, blocker
                    break
        if back >= 0:
            result[lifted, 5] = 1
            p = back
            while order[p] != lifted:
                p += 1
            order[back + 1:p + 1] = order[back:p].copy()
            order[back] = lifted
            for p in range(back, count):
                j = order[p]
                arrive[offset[j]:offset[j + 1]] = math.nan
                leave[offset[j]:offset[j + 1]] = math.nan
                arrive[offset[j]], leave[offset[j]] = -math.inf, delay[j]
            at = back
            continue
        result[i, 0], result[i, 1], result[i, 2] = reach, wait, blocker
        result[i, 3], result[i, 4] = passage, feasible
        release[i] = rel
        a = offset[i]
        arrive[a:a + reach + 1] = out_arrive[a:a + reach + 1]
        leave[a:a + reach + 1] = out_leave[a:a + reach + 1]
        at += 1
    return order, out_arrive, out_leave, result, release
