"""Grid A*: the exact classic search and the paper's improved A* (section 2), in one numba kernel.

Move model (both modes): 8-connected over the free cells of ``blocked[cy, cx]`` (True = not
traversable, already inflated); an orthogonal step costs 1 cell, a diagonal step sqrt(2); a
diagonal step is allowed only when both orthogonal cells it passes between are free (no corner
cutting), which is the MovingAI ``octile`` model.

Costs are fixed-point integers: an orthogonal step costs 195025, a diagonal one 275807
(275807 / 195025 is a continued-fraction convergent of sqrt(2), off by 9.3e-12). Two paths of
equal true length ``a + b sqrt(2)`` have equal integer costs (same ``a`` and ``b``), and the
approximation error is far below the smallest gap between distinct lengths of paths shorter than
~10^5 diagonal steps, so the integer order is the true order: classic A* is exactly optimal and
its ties are exact ties (float sums would break them by rounding noise).

Classic A* (``directions=8, heuristic_factor=0``): octile heuristic ``H`` (admissible and
consistent), no node re-opening. Open list: the monotone bucket queue of
:mod:`service.core.buckets` (with a consistent ``H`` the popped ``F`` never decreases): a LIFO
"lane" of the nodes whose ``F`` equals the one being expanded, and a ring of buckets of
``2**_SHIFT`` cost units for the higher ones, each a linked list; stale entries are skipped when
popped (lazy deletion). Tie-breaking (deterministic): the lowest ``F`` first; equal ``F``
depth-first (a successor whose ``F`` equals its parent's goes onto the lane and is expanded
next, last generated first). ``F`` is an exact int64 (no saturation). Measured against the
4-ary heap it replaced: the same expansions, ~20 % less CPU on random 1000x1000 maps. The
kernel, :func:`astar_chunk`, keeps the cell states and ``G`` in one padded array
(:func:`~service.core.cells.padded_costs`), so that an expansion reads each neighbour once and
finds the improving successors without a branch per neighbour; exact jump point search
(:mod:`service.core.jps`) runs on the same queue in :func:`exact_chunk`. The move model and the
cell helpers both use live in :mod:`service.core.cells`.

Weighted A* (:func:`weighted_chunk`, ``F = G + w H``, run by :mod:`service.core.jps` on
scattered maps) expands like :func:`astar_chunk` on the same padded cost array, on the heap
below (``F`` is not monotone), optionally with the map's dead ends closed from the start
(:mod:`service.core.deadends`).

The improved modes keep the heap: a 4-ary min-heap of int64 keys ``F << b | index`` (``b`` =
bits of the padded cell count) with lazy deletion, plus the lane when ``k = 0``; heap ties go
to the lowest padded index. Keys saturate at ``2**(63 - b)`` cost units (``F`` below ~45
million cells on a 1000x1000 map, at least ~170 thousand cells on the largest maps).

Improved A* (paper 2.2 and 2.4; readings chosen here):

* Reduced directions. The bearing from node ``n`` to the goal is snapped to the nearest of the
  8 grid directions (``k * 45`` degrees, counter-clockwise from +x); ``directions=5`` expands that
  direction and the two on each side (the 5 directions nearest to the bearing by angle, i.e.
  every direction within 90 degrees of the snapped bearing), ``directions=3`` that direction and
  its two neighbours (within 45 degrees). The bearing of two integer offsets can never lie
  exactly halfway between two grid directions (``tan(22.5 deg)`` is irrational), so no tie rule
  is needed.
* Completeness fallback. Every node expanded with pruned directions is deferred: it joins a
  second 4-ary heap keyed by its own ``F`` (same key packing). Whenever the open list (heap and
  lane) is empty before the goal is reached, the deferred node with the lowest ``F`` has its
  pruned-away directions generated (relaxed like ordinary successors) and leaves the deferred
  heap, and the pruned search resumes; the outcome then reports ``fallback=True``. The search
  fails only when both heaps are empty, i.e. after every reachable cell was closed with all 8
  directions generated, so it is complete. With ``fallback=False`` an empty open list raises
  ``NoPathFound``.
* Adaptive weight. ``F = G + w(n) H`` with the paper's ``w = |(d + r) / R|`` (``d`` and ``R`` are
  both the start-goal distance) read as ``w(n) = 1 + k r(n) / R``: ``r(n)`` the Euclidean distance
  from ``n`` to the goal, ``R`` the Euclidean start-goal distance, ``k = heuristic_factor``
  (paper: 1), ``w = 1`` when ``R = 0``. ``H`` is the octile distance; ``w H`` is rounded to the
  integer cost unit. Heap ties as in classic A*; the lane is used only with ``k = 0`` (with
  ``k > 0`` successors may have a lower ``F`` than their parent). Closed nodes are never
  re-opened, so neither pruning nor ``k > 0`` guarantees the optimal length.

Cancellation: the kernels are resumable. They run at most ``CHUNK`` units of work (expansions,
or deferred nodes re-opened) per call, keeping their whole state (queue, counters) in arrays
owned by :func:`astar_grid`, which checks the :class:`CancelToken` before every call. A
cancelled token raises :class:`PlanningCancelled`, an expired one :class:`PlanningTimeout`; the
reaction time is one chunk (a few milliseconds).

Memory: one padded ``uint8`` cell-state array (blocked / free / open / closed) is built per call
(a border of blocked cells spares bounds checks); ``g``, the parent directions, the lane and the
deferred heap are ``np.empty`` and only written where the search goes, so a short search on a
large map touches few pages. The exact kernel keeps ``g`` and its bucket entries in int32 while
``F`` stays an expansion's reach below the int32 range, and widens them to int64 in place beyond
(:func:`run_exact`). The heap and the bucket pool start small and double when needed.
Classic A* visits only the allowed moves to cells not closed (two neighbour masks built
without branches, then the set bits in turn).

Measured and not used (issue 23, round 10: the kernel alone, A/B in one process against a copy,
min and median CPU of 5-11 alternating runs, 4 random 1000x1000 maps, load 6-11). The expansions
are already exact A*'s minimum: with the lane's depth-first ties only 58 of random-1000's
363,823 expanded nodes (22 of 398,039 on random-1000/2) have the optimum's ``F``; every other has
a lower ``F``, which any exact A* with the octile heuristic expands, so tie-breaking has nothing
left to win. An expansion costs ~60 ns CPU on 200x200 and 1000x1000 maps alike (not
memory-bound). Within noise (+-3 %): the 8 neighbour reads unrolled with the offsets as locals
(0.97-1.03x), a cell encoding whose bits are "not blocked" and "not closed" (0.98-1.02x),
``error_model="numpy"`` with ``fastmath`` (0.99-1.0x), the row by an integer multiply and shift
instead of :func:`~service.core.cells.row_of` (0.97-1.0x), buckets of ``2**10`` cost units
(0.93-1.0x). Slower: buckets of ``2**12`` and ``2**14`` units (1.02-1.07x, 1.14-1.19x: a bucket
holding several ``F`` is read again for each), the successor's ``F`` computed before its
relaxation (1.01-1.03x), a relaxation and push without branches (1.25-1.29x).

Measured in round 11 (issue 23; the kernel alone, in one process against copies, median CPU of
9 alternating runs, the 4 random 1000x1000 maps of ``bench planners``, load 5-7): pyastar2d
(the C++ peer) pops 128-138 thousand nodes on these maps (its problem is easier: diagonals
cost 1 and may cut corners) against our 348-398 thousand expansions, which every exact A* with
the octile heuristic makes (above), so the gap is the cost per expansion (~55 ns against its
~150 ns per pop). Paid: walls, ``G`` and closed cells in one array with the improving
successors found without branches (:func:`astar_chunk`): 0.80-0.89x (the one array with the
old branch per successor: 0.94-0.98x). Within noise (+-3 %): pruning the successors the parent
dominates (a cell the parent reaches in one legal step can never be improved: identical
expansions, 1.01-1.03x); a FIFO per distinct ``F`` increment (there are five; each FIFO is
sorted because ``F`` is monotone) instead of the bucket ring (0.99-1.01x); no parent
directions (the path traced from ``G`` instead). Not an option:
bidirectional A* (MM, ``max(F, 2G)`` per side) would expand 1.09-1.19x as many nodes on these
maps (counted from two Dijkstra fields).

Shared by the kernels (round 13): the expansion on the padded cost array
(:func:`~service.core.cells._improving`, :func:`~service.core.cells._take`), the heap's pop
check, key and weighted ``F`` (:func:`_heap_top`, :func:`_key`, :func:`_weighted_f`), the jumps
(:func:`~service.core.jumps._jump` and its neighbours); all inlined, kernel CPU as before.
Not shared: the bucket push (lane or ring), the bucket kernels' next node with the counters in
one tuple, and a jump point's relaxation as helpers. An inlined helper that takes arrays and
branches kept a reference-count increment and decrement per array and call (3-7 more pairs in
the kernels' LLVM IR): 1.38-1.95x the CPU of exact A*, 1.6-1.7x exact jps, 1.2-1.3x weighted
jps (random 1000x1000 maps, min of 5-7, load 20-36).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import buckets
from .cancel import CancelToken
from .cells import (
    _BLOCKED,
    _CLOSED,
    _COST,
    _DIAG,
    _DX,
    _DY,
    _LOWEST,
    _MOVES,
    _OPEN,
    _close,
    _improving,
    _octile,
    _relax,
    _take,
    _u,
    goal_xy,
    padded_costs,
    padded_state,
    row_of,
)
from .deadends import dead_ends, padded_costs_without
from .errors import InvalidOptions, NoPathFound, PlanningCancelled, PlanningTimeout
from .jumps import _aim, _directions, _h, _jump, _reach

DIRECTION_COUNTS = (8, 5, 3)
CHUNK = 1 << 16
"""Units of work per kernel call between two cancel-token checks."""

_TAN_22_5 = math.sqrt(2.0) - 1.0
_SHIFT = 8  # classic A*'s buckets: 256 cost units (1/762 of a cell)
_SPAN = 2 * _DIAG  # the largest F increase of one step (cost + H change)
_I32_MAX = (1 << 31) - 1
_I64_MAX = (1 << 62) - 1  # F of int64 costs: far beyond any path
_MASK5 = np.array([sum(1 << ((k + d) % 8) for d in range(-2, 3)) for k in range(8)], dtype=np.int64)
_MASK3 = np.array([sum(1 << ((k + d) % 8) for d in range(-1, 2)) for k in range(8)], dtype=np.int64)
_FOUND, _EXHAUSTED, _CONTINUE, _GROW, _WIDEN = 0, 1, 2, 3, 4
# slots of the int64 state vector shared by the kernel calls
_SIZE, _NLANE, _EXPANDED, _NDEFERRED, _FALLBACK = 0, buckets.NLANE, 2, 3, 4


@dataclass(frozen=True)
class SearchOutcome:
    """``cells``: ``(N, 2)`` int64 ``(cx, cy)``, start first, goal last; ``expanded``: nodes
    popped and closed; ``fallback``: the pruned search had to re-open pruned directions."""

    cells: np.ndarray
    expanded: int
    fallback: bool


@njit(cache=True, nogil=True)
def _nearest_direction(dx: int, dy: int) -> int:
    """Index of the grid direction nearest by angle to the offset ``(dx, dy) != (0, 0)``."""
    ax, ay = abs(dx), abs(dy)
    if ay <= _TAN_22_5 * ax:
        return 0 if dx > 0 else 4
    if ax <= _TAN_22_5 * ay:
        return 2 if dy > 0 else 6
    if dx > 0:
        return 1 if dy > 0 else 7
    return 3 if dy > 0 else 5


@njit(cache=True, nogil=True)
def _sector_mask(dx: int, dy: int, directions: int) -> int:
    """Bit mask of the directions kept towards the goal offset ``(dx, dy)``."""
    k = _nearest_direction(dx, dy)
    return int(_MASK5[k] if directions == 5 else _MASK3[k])


@njit(cache=True, nogil=True, inline="always")
def _push(heap: np.ndarray, size: int, key: int) -> int:
    """Insert ``key`` into the 4-ary min-heap ``heap[:size]``; returns the new size."""
    pos = size
    while pos > 0:
        up = (pos - 1) >> 2
        if key >= heap[_u(up)]:
            break
        heap[_u(pos)] = heap[_u(up)]
        pos = up
    heap[_u(pos)] = key
    return size + 1


@njit(cache=True, nogil=True, inline="always")
def _pop(heap: np.ndarray, size: int) -> int:
    """Remove the root of the 4-ary min-heap (read ``heap[0]`` first); returns the new size."""
    size -= 1
    last = heap[_u(size)]
    pos = 0
    c = 1
    while c < size:
        m = c
        mv = heap[_u(c)]
        if c + 3 < size:  # a full family: select the minimum without branches
            v = heap[_u(c + 1)]
            m = c + 1 if v < mv else m
            mv = min(v, mv)
            v = heap[_u(c + 2)]
            m = c + 2 if v < mv else m
            mv = min(v, mv)
            v = heap[_u(c + 3)]
            m = c + 3 if v < mv else m
            mv = min(v, mv)
        else:
            for q in range(c + 1, size):
                v = heap[_u(q)]
                m = q if v < mv else m
                mv = min(v, mv)
        if mv >= last:
            break
        heap[_u(pos)] = mv
        pos = m
        c = 4 * m + 1
    heap[_u(pos)] = last
    return size


@njit(cache=True, nogil=True, inline="always")
def _key_bits(ibits: int) -> tuple[int, int]:
    """The index mask of a heap key ``F << ibits | index`` and the largest ``F`` it holds."""
    return (1 << ibits) - 1, (1 << (63 - ibits)) - 1


@njit(cache=True, nogil=True, inline="always")
def _key(f: int, i: int, ibits: int) -> int:
    """The heap key of node ``i`` at ``F = f`` (at most :func:`_key_bits`' largest)."""
    return (f << ibits) | i


@njit(cache=True, nogil=True, inline="always")
def _heap_top(heap: np.ndarray, size: int, imask: int) -> tuple[int, int]:
    """Whether a heap kernel pops next (continue: the node at the root returned) or stops
    (exhausted: nothing open; grow: no room for the 8 pushes of an expansion)."""
    if size == 0:
        return _EXHAUSTED, -1
    if size + 8 > heap.shape[0]:
        return _GROW, -1
    return _CONTINUE, heap[0] & imask


@njit(cache=True, nogil=True, inline="always")
def _weighted_f(g: int, h: int, w: float, fmax: int) -> int:
    """``F = G + w H`` in cost units (``w H`` rounded down), saturated at ``fmax``."""
    return min(g + int(min(w * float(h), float(fmax))), fmax)


@njit(cache=True, nogil=True)
def _priority(g: int, adx: int, ady: int, hfac: float, inv_r: float, fmax: int) -> int:
    """``F = G + w H`` in cost units, ``w = 1 + hfac r / R`` (``inv_r = 1 / R``), saturated."""
    h = _octile(adx, ady)
    if hfac == 0.0:
        return min(g + h, fmax)
    return _weighted_f(g, h, 1.0 + hfac * math.sqrt(float(adx * adx + ady * ady)) * inv_r, fmax)


@njit(cache=True, nogil=True)
def _search_chunk(state: np.ndarray, g: np.ndarray, parent: np.ndarray, heap: np.ndarray,
                  lane: np.ndarray, deferred: np.ndarray, st: np.ndarray, off: np.ndarray,
                  goal: int, wp: int, directions: int, hfac: float, inv_r: float,
                  allow_fallback: bool, budget: int, ibits: int) -> int:
    """Run at most ``budget`` units of work; returns a status code (found, exhausted, continue,
    grow the heap). The search state lives in the arrays; its counters in ``st``.

    Each unit of work picks a closed node ``i`` and a direction mask: either the next expansion
    (lane first, then the heap) with its pruned mask, or, once both are empty, a deferred node
    with the complement of its mask (the fallback). Successors that keep ``i``'s plain F go onto
    the LIFO lane, the others into the heap."""
    gx, gy, _ = goal_xy(goal, wp)
    cap = heap.shape[0]
    lcap = lane.shape[0]
    imask, fmax = _key_bits(ibits)
    size, nl, expanded, nd = st[_SIZE], st[_NLANE], st[_EXPANDED], st[_NDEFERRED]
    done = 0
    status = _CONTINUE
    while done < budget:
        if size + 8 > cap or nl + 8 > lcap:
            status = _GROW
            break
        if nl > 0 or size > 0:
            if nl > 0:
                nl -= 1
                i = lane[_u(nl)]
            else:
                i = heap[0] & imask
                size = _pop(heap, size)
            if not _close(state, i):
                continue  # stale entry (lazy deletion)
            expanded += 1
            done += 1
            if i == goal:
                status = _FOUND
                break
            y = i // wp
            x = i - y * wp
            if directions == 8:
                mask = 255
            else:
                mask = _sector_mask(gx - x, gy - y, directions)
                fd = _priority(g[_u(i)], abs(gx - x), abs(gy - y), hfac, inv_r, fmax)
                nd = _push(deferred, nd, _key(fd, i, ibits))
        elif directions != 8 and allow_fallback and nd > 0:
            # the pruned search exhausted: re-open the pruned directions of the deferred node
            # with the lowest F
            st[_FALLBACK] = 1
            i = deferred[0] & imask
            nd = _pop(deferred, nd)
            done += 1
            y = i // wp
            x = i - y * wp
            mask = 255 ^ _sector_mask(gx - x, gy - y, directions)
        else:
            status = _EXHAUSTED
            break
        nb = 0
        for k in range(8):
            if state[_u(i + off[k])] != _BLOCKED:
                nb |= 1 << k
        ok = _MOVES[nb] & mask
        gi = g[_u(i)]
        fi = gi + _octile(abs(gx - x), abs(gy - y))
        for k in range(8):
            if not (ok >> k) & 1:
                continue
            j = i + off[k]
            if state[_u(j)] == _CLOSED:
                continue
            ng = gi + _COST[k]
            if not _relax(state, g, parent, j, ng, k):
                continue
            f = _priority(ng, abs(gx - x - _DX[k]), abs(gy - y - _DY[k]), hfac, inv_r, fmax)
            if hfac == 0.0 and f == fi:
                lane[_u(nl)] = j
                nl += 1
            else:
                size = _push(heap, size, _key(f, j, ibits))
    st[_SIZE], st[_NLANE], st[_EXPANDED], st[_NDEFERRED] = size, nl, expanded, nd
    return status


@njit(cache=True, nogil=True)
def astar_chunk(costs: np.ndarray, parent: np.ndarray, lane: np.ndarray, heads: np.ndarray,
                pool: np.ndarray, st: np.ndarray, off: np.ndarray, goal: int, wp: int,
                shift: int, budget: int, limit: int) -> int:
    """Classic A* (``F = G + H``) on the padded cost array ``costs``
    (:func:`~service.core.cells.padded_costs`: walls, ``G`` and closed cells in one array) and
    the bucket queue of :mod:`service.core.buckets` (buckets of ``2**shift`` cost units), the
    parent direction in ``parent``. At most ``budget`` expansions; returns found / exhausted /
    continue / grow the pool / widen.

    An expansion reads each neighbour once: the value tells whether it is a wall (for the
    corner rule) and whether ``G`` through the expanded node improves on it (a cell not reached
    holds the dtype's maximum, a wall and a closed cell values below every step cost), so the
    successors that improve come out as a bit mask with no branch per neighbour, and the loop
    over them relaxes without a test (issue 23, round 11: 0.80-0.89x the CPU of the earlier
    kernel, which read a cell state and ``G`` per neighbour and branched on each relaxation).

    ``costs`` and the pool hold costs up to ``limit``; one expansion raises ``F`` by at most
    :data:`_SPAN`, and every node expanded has the current ``F``, so a lane whose ``F`` is within
    that of ``limit`` returns "widen" before its first expansion (the caller then copies
    ``costs`` and the pool into int64 arrays and resumes)."""
    gx, gy, inv_wp = goal_xy(goal, wp)
    cap = pool.shape[0]
    nl = st[_NLANE]
    cursor, free, top, live, over, omin, fcur = buckets.load(st)
    done = 0
    status = _CONTINUE
    while done < budget:
        if top + 8 > cap:
            status = _GROW
            break
        if nl == 0:
            nl, fcur, cursor, free, live, over, omin = buckets.refill(
                heads, pool, lane, costs, shift, cursor, free, live, over, omin)
            if nl == 0:
                status = _EXHAUSTED
                break
            if fcur > limit - _SPAN:
                status = _WIDEN
                break
        nl -= 1
        i = lane[_u(nl)]
        gi = costs[_u(i)]
        if not _close(costs, i):
            continue  # stale entry (lazy deletion)
        done += 1
        if i == goal:
            status = _FOUND
            break
        y = row_of(i, inv_wp)
        dx, dy = gx - (i - y * wp), gy - y
        ok = _improving(costs, i, gi, off)
        while ok:
            k = _LOWEST[_u(ok)]
            ok &= ok - 1
            j, ng, h = _take(costs, parent, off, i, gi, k, dx, dy)
            f = ng + h
            if f == fcur:
                lane[_u(nl)] = j
                nl += 1
            else:
                free, top, live, over, omin = buckets.insert(
                    heads, pool, f, j, shift, cursor, free, top, live, over, omin)
    st[_NLANE] = nl
    st[_EXPANDED] += done
    buckets.save(st, cursor, free, top, live, over, omin, fcur)
    return status


@njit(cache=True, nogil=True)
def weighted_chunk(costs: np.ndarray, parent: np.ndarray, heap: np.ndarray, st: np.ndarray,
                   off: np.ndarray, goal: int, wp: int, weight: float, budget: int, ibits: int,
                   limit: int) -> int:
    """Weighted A* (``F = G + w H``, Pohl 1970; closed nodes never re-opened, so the path costs
    at most ``w`` times the optimum: Likhachev et al. 2003, ARA*) on :func:`astar_chunk`'s padded
    cost array and the 4-ary heap (``F << ibits | index``, lazy deletion, ties to the lowest
    index; ``F`` is not monotone, so no bucket queue). Expansions as :func:`astar_chunk`'s. At
    most ``budget`` expansions; returns found / exhausted / continue / grow the heap / widen
    (the next node's ``G`` within a step of ``limit``, before it is popped)."""
    gx, gy, inv_wp = goal_xy(goal, wp)
    imask, fmax = _key_bits(ibits)
    size = st[_SIZE]
    done = 0
    status = _CONTINUE
    while done < budget:
        status, i = _heap_top(heap, size, imask)
        if status != _CONTINUE:
            break
        gi = costs[_u(i)]
        if gi > limit - _DIAG:  # (a closed node's value is below every step cost)
            status = _WIDEN
            break
        size = _pop(heap, size)
        if not _close(costs, i):
            continue  # stale entry (lazy deletion)
        done += 1
        if i == goal:
            status = _FOUND
            break
        y = row_of(i, inv_wp)
        dx, dy = gx - (i - y * wp), gy - y
        ok = _improving(costs, i, gi, off)
        while ok:
            k = _LOWEST[_u(ok)]
            ok &= ok - 1
            j, ng, h = _take(costs, parent, off, i, gi, k, dx, dy)
            size = _push(heap, size, _key(_weighted_f(ng, h, weight, fmax), j, ibits))
    st[_SIZE] = size
    st[_EXPANDED] += done
    return status


@njit(cache=True, nogil=True)
def exact_chunk(state: np.ndarray, g: np.ndarray, parent: np.ndarray, dirs: np.ndarray,
                table: np.ndarray | None, lane: np.ndarray, heads: np.ndarray, pool: np.ndarray,
                st: np.ndarray, goal: int, wp: int, shift: int, budget: int, limit: int,
                reach: int) -> int:
    """Exact jump point search (``F = G + H``) on the bucket queue of
    :mod:`service.core.buckets` (buckets of ``2**shift`` cost units): the jump points of
    :mod:`service.core.jumps` (on the jump ``table``, or scanning when it is None), the parent
    node in ``parent``, the direction in ``dirs``. At most ``budget`` expansions; returns found /
    exhausted / continue / grow the pool / widen.

    ``g`` and the pool hold costs up to ``limit``; one expansion raises ``F`` by at most
    ``reach``, and every node expanded has the current ``F``, so a lane whose ``F`` is within
    ``reach`` of ``limit`` returns "widen" before its first expansion (the caller then copies
    ``g`` and the pool into int64 arrays and resumes).

    ``table is None`` is decided when numba compiles: ``None`` (typed ``none``) and an array
    give two machine-code kernels, each with the other's branch pruned away (numba's dead-branch
    pruning of ``is None`` tests on arguments). The jumps' helpers are inlined: a plain call of
    a helper that takes arrays costs a reference-count increment and decrement per array."""
    gx, gy, inv_wp = goal_xy(goal, wp)
    cap = pool.shape[0]
    nl = st[_NLANE]
    cursor, free, top, live, over, omin, fcur = buckets.load(st)
    done = 0
    status = _CONTINUE
    while done < budget:
        if top + 8 > cap:
            status = _GROW
            break
        if nl == 0:
            nl, fcur, cursor, free, live, over, omin = buckets.refill(
                heads, pool, lane, state, shift, cursor, free, live, over, omin)
            if nl == 0:
                status = _EXHAUSTED
                break
            if fcur > limit - reach:
                status = _WIDEN
                break
        nl -= 1
        i = lane[_u(nl)]
        if not _close(state, i):
            continue  # stale entry (lazy deletion)
        done += 1
        if i == goal:
            status = _FOUND
            break
        y = row_of(i, inv_wp)
        aim = _aim(gx - (i - y * wp), gy - y)
        mask = _directions(state, table, i, dirs[_u(i)], wp, aim)
        gi = g[_u(i)]
        while mask:  # the jumps along the successor directions, in turn
            k = _LOWEST[_u(mask)]
            mask &= mask - 1
            j, n = _jump(state, table, i, k, wp, goal, aim)
            if j < 0 or state[_u(j)] == _CLOSED:
                continue
            ng = gi + n * _COST[_u(k)]
            if _reach(state, g, parent, dirs, j, ng, i, k):
                f = ng + _h(j, wp, inv_wp, gx, gy)
                if f == fcur:
                    lane[_u(nl)] = j
                    nl += 1
                else:
                    free, top, live, over, omin = buckets.insert(
                        heads, pool, f, j, shift, cursor, free, top, live, over, omin)
    st[_NLANE] = nl
    st[_EXPANDED] += done
    buckets.save(st, cursor, free, top, live, over, omin, fcur)
    return status


@njit(cache=True, nogil=True)
def _trace(parent: np.ndarray, off: np.ndarray, start: int, goal: int, wp: int) -> np.ndarray:
    """Cells ``(cx, cy)`` (unpadded) from start to goal, following the parent directions."""
    n = 1
    i = goal
    while i != start:
        i -= off[parent[i]]
        n += 1
    out = np.empty((n, 2), dtype=np.int64)
    i = goal
    for m in range(n - 1, -1, -1):
        y = i // wp
        out[m, 0] = i - y * wp - 1
        out[m, 1] = y - 1
        if m > 0:
            i -= off[parent[i]]
    return out


def _grown(stack: np.ndarray, used: int) -> np.ndarray:
    """``stack`` with room for at least 8 more entries (doubled when nearly full)."""
    if used + 8 <= stack.size:
        return stack
    return np.concatenate([stack[:used], np.empty(max(used, 8), stack.dtype)])


def _check_token(cancel: CancelToken | None, expanded: int) -> None:
    if cancel is None:
        return
    if cancel.cancelled:
        raise PlanningCancelled(f"search cancelled after {expanded} expansions", field="cancel")
    if cancel.expired:
        raise PlanningTimeout(f"search ran past its time budget after {expanded} expansions",
                              field="time_budget")


def run_chunks(chunk: Callable[[], int], grow: Callable[[], None], st: np.ndarray,
               cancel: CancelToken | None, widen: Callable[[], None] | None = None) -> int:
    """Call the kernel ``chunk`` until it returns found or exhausted (returned), checking the
    token before every call and calling ``grow`` when the kernel asks for room, ``widen`` when
    it asks for int64 costs."""
    while True:
        _check_token(cancel, int(st[_EXPANDED]))
        status = chunk()
        if status == _GROW:
            grow()
        elif status == _WIDEN and widen is not None:
            widen()
        elif status != _CONTINUE:
            return int(status)


def _exact_queue(st: np.ndarray, lane: np.ndarray, s: int, s_cell: tuple[int, int],
                 t_cell: tuple[int, int], span: int, shift: int, reach: int
                 ) -> tuple[type[np.signedinteger], int, np.ndarray, np.ndarray]:
    """The start of an exact search from ``s`` on a bucket queue whose ring covers ``span``
    cost units (``reach``: the largest ``F`` increase of one expansion): the cost dtype and the
    largest cost it holds (int32 while the whole search fits, :data:`_I32_MAX` less one so that
    a cell not reached stays above every ``G``), the ring's heads and the pool, the start alone
    on the lane."""
    h0 = _octile(abs(t_cell[0] - s_cell[0]), abs(t_cell[1] - s_cell[1]))
    narrow = h0 + reach <= _I32_MAX - 1
    cost = np.int32 if narrow else np.int64
    buckets.start(st, lane, s, h0, shift)
    return (cost, _I32_MAX - 1 if narrow else _I64_MAX, buckets.ring(span, shift),
            np.empty((1 << 10, 3), dtype=cost))


def run_exact(state: np.ndarray, parent: np.ndarray, dirs: np.ndarray, table: np.ndarray | None,
              lane: np.ndarray, st: np.ndarray, s_cell: tuple[int, int],
              t_cell: tuple[int, int], s: int, t: int, wp: int, span: int, shift: int,
              reach: int, cancel: CancelToken | None) -> int:
    """Run :func:`exact_chunk` (exact jump points) from ``s`` to the end on a ring covering
    ``span`` cost units; returns found or exhausted. ``reach``: the largest ``F`` increase of one
    expansion.

    ``G`` and the queue's entries start as int32 (half the memory traffic of int64: 19 -> 15.5
    ms CPU on random-1000, measured on classic A*) and are widened to int64 in place once ``F``
    comes within ``reach`` of the int32 range (paths longer than about 11,000 cells), so the
    costs stay exact."""
    cost, limit, heads, pool = _exact_queue(st, lane, s, s_cell, t_cell, span, shift, reach)
    g = np.empty(state.size, dtype=cost)
    g[s] = 0

    def chunk() -> int:
        return int(exact_chunk(state, g, parent, dirs, table, lane, heads, pool, st, t, wp,
                               shift, CHUNK, limit, reach))

    def grow() -> None:
        nonlocal pool
        pool = buckets.grown(pool)

    def widen() -> None:
        nonlocal g, pool, limit
        g, pool, limit = g.astype(np.int64), pool.astype(np.int64), _I64_MAX

    return run_chunks(chunk, grow, st, cancel, widen)


def _improved(state: np.ndarray, g: np.ndarray, parent: np.ndarray, lane: np.ndarray,
              st: np.ndarray, off: np.ndarray, s_cell: tuple[int, int], t_cell: tuple[int, int],
              s: int, t: int, wp: int, directions: int, k: float, fallback: bool,
              cancel: CancelToken | None) -> int:
    """Run :func:`_search_chunk` (the heaps) to the end; returns found or exhausted."""
    n = state.size
    deferred = np.empty(n if directions != 8 else 1, dtype=np.int64)
    heap = np.empty(1 << 10, dtype=np.int64)
    ibits = max(1, int(n - 1).bit_length())
    dist = math.hypot(t_cell[0] - s_cell[0], t_cell[1] - s_cell[1])
    inv_r = 1.0 / dist if dist > 0 else 0.0
    lane[0] = s
    st[_NLANE] = 1

    def chunk() -> int:
        return int(_search_chunk(state, g, parent, heap, lane, deferred, st, off, t, wp,
                                 int(directions), k, inv_r, bool(fallback), CHUNK, ibits))

    def grow() -> None:
        nonlocal heap, lane
        heap, lane = _grown(heap, int(st[_SIZE])), _grown(lane, int(st[_NLANE]))

    return run_chunks(chunk, grow, st, cancel)


def astar_grid(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int], *,
               directions: int = 8, heuristic_factor: float = 0.0, fallback: bool = True,
               cancel: CancelToken | None = None) -> SearchOutcome:
    """A* over ``blocked[cy, cx]`` from cell ``start`` to cell ``goal`` (``(cx, cy)``, both free
    and inside; checked by the caller). ``directions`` 8 / 5 / 3 and ``heuristic_factor`` ``k`` as
    in the module docstring (8 and 0: classic exact A*). Raises :class:`NoPathFound`,
    :class:`PlanningCancelled` or :class:`PlanningTimeout`."""
    if directions not in DIRECTION_COUNTS:
        raise InvalidOptions(f"directions must be one of {DIRECTION_COUNTS}, got {directions!r}",
                             field="direction_mode", value=directions)
    k = float(heuristic_factor)
    if not math.isfinite(k) or k < 0:
        raise InvalidOptions(f"heuristic_factor must be a finite number >= 0, got "
                             f"{heuristic_factor!r}", field="heuristic_factor",
                             value=heuristic_factor)
    s_cell = (int(start[0]), int(start[1]))
    t_cell = (int(goal[0]), int(goal[1]))
    if directions == 8 and k == 0.0:
        return exact_astar(blocked, s_cell, t_cell, cancel)
    state, wp = padded_state(blocked)
    n, s, t, off, parent, lane, st = _search_arrays(state, wp, s_cell, t_cell)
    g = np.empty(n, dtype=np.int64)
    g[s] = 0
    status = _improved(state, g, parent, lane, st, off, s_cell, t_cell, s, t, wp,
                       directions, k, fallback, cancel)
    if status == _EXHAUSTED:
        detail = (" (the pruned search exhausted; fallback is off)"
                  if directions != 8 and not fallback else "")
        raise no_path(s_cell, t_cell, detail)
    cells = _trace(parent, off, s, t, wp)
    return SearchOutcome(cells=cells, expanded=int(st[_EXPANDED]), fallback=bool(st[_FALLBACK]))


def _search_arrays(state: np.ndarray, wp: int, s_cell: tuple[int, int], t_cell: tuple[int, int]
                   ) -> tuple[int, int, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A search's start: the padded indices of ``s_cell`` and ``t_cell``, the neighbour offsets,
    the parent, lane and statistics arrays, the start opened in ``state``."""
    n = state.size
    s = (s_cell[1] + 1) * wp + s_cell[0] + 1
    t = (t_cell[1] + 1) * wp + t_cell[0] + 1
    state[s] = _OPEN
    return (n, s, t, _DY * wp + _DX, np.empty(n, dtype=np.int8),
            np.empty(n + 8, dtype=np.int32), np.zeros(buckets.SLOTS, dtype=np.int64))


def exact_astar(blocked: np.ndarray, s_cell: tuple[int, int], t_cell: tuple[int, int],
                cancel: CancelToken | None, dead: np.ndarray | None = None) -> SearchOutcome:
    """Classic exact A* (:func:`astar_chunk` on the bucket queue) over ``blocked[cy, cx]`` from
    cell ``s_cell`` to ``t_cell``: :func:`astar_grid`'s exact mode, also run by
    :func:`~service.core.jps.jps_grid` on scattered maps, there skipping ``dead`` (as
    :func:`weighted_astar`; the same optimal length). Costs in int32 while the search fits (as
    :func:`run_exact`), widened in place beyond. Raises :class:`NoPathFound`,
    :class:`PlanningCancelled` or :class:`PlanningTimeout`."""
    wp, s, t, off = _padded_endpoints(blocked, s_cell, t_cell)
    parent = np.empty((blocked.shape[0] + 2) * wp, dtype=np.int8)
    lane = np.empty(parent.size + 8, dtype=np.int32)
    st = np.zeros(buckets.SLOTS, dtype=np.int64)
    cost, limit, heads, pool = _exact_queue(st, lane, s, s_cell, t_cell, _SPAN, _SHIFT, _SPAN)
    costs = (padded_costs(blocked, cost)[0] if dead is None
             else padded_costs_without(dead, wp, s, t, cost))
    costs[s] = 0

    def chunk() -> int:
        return int(astar_chunk(costs, parent, lane, heads, pool, st, off, t, wp, _SHIFT, CHUNK,
                               limit))

    def grow() -> None:
        nonlocal pool
        pool = buckets.grown(pool)

    def widen() -> None:
        nonlocal costs, pool, limit
        costs, pool, limit = _widened(costs), pool.astype(np.int64), _I64_MAX

    if run_chunks(chunk, grow, st, cancel, widen) == _EXHAUSTED:
        raise no_path(s_cell, t_cell)
    return SearchOutcome(cells=_trace(parent, off, s, t, wp), expanded=int(st[_EXPANDED]),
                         fallback=False)


def weighted_astar(blocked: np.ndarray, s_cell: tuple[int, int], t_cell: tuple[int, int],
                   weight: float, cancel: CancelToken | None,
                   dead: np.ndarray | None = None) -> SearchOutcome:
    """Weighted A* (:func:`weighted_chunk`, ``F = G + weight H``, ``weight >= 1``) over
    ``blocked[cy, cx]`` from cell ``s_cell`` to ``t_cell``: a path costing at most ``weight``
    times the optimum, run by :func:`~service.core.jps.jps_grid` on scattered maps. ``dead``:
    ``blocked``'s :func:`~service.core.deadends.dead_ends` (never entered but on the chains
    from the endpoints: the same paths, fewer expansions), or None. Costs in int32, widened in
    place when ``G`` nears the int32 range. Raises :class:`NoPathFound`,
    :class:`PlanningCancelled` or :class:`PlanningTimeout`."""
    wp, s, t, off = _padded_endpoints(blocked, s_cell, t_cell)
    if dead is None:
        costs, _ = padded_costs(blocked, np.int32)
    else:
        costs = padded_costs_without(dead, wp, s, t, np.int32)
    costs[s] = 0
    parent = np.empty(costs.size, dtype=np.int8)
    heap = np.empty(1 << 10, dtype=np.int64)
    heap[0] = s  # F of the start only orders it against nothing
    st = np.zeros(buckets.SLOTS, dtype=np.int64)
    st[_SIZE] = 1
    ibits = max(1, int(costs.size - 1).bit_length())
    limit = _I32_MAX - 1

    def chunk() -> int:
        return int(weighted_chunk(costs, parent, heap, st, off, t, wp, float(weight), CHUNK,
                                  ibits, limit))

    def grow() -> None:
        nonlocal heap
        heap = _grown(heap, int(st[_SIZE]))

    def widen() -> None:
        nonlocal costs, limit
        costs, limit = _widened(costs), _I64_MAX

    if run_chunks(chunk, grow, st, cancel, widen) == _EXHAUSTED:
        raise no_path(s_cell, t_cell)
    return SearchOutcome(cells=_trace(parent, off, s, t, wp), expanded=int(st[_EXPANDED]),
                         fallback=False)


def _padded_endpoints(blocked: np.ndarray, s_cell: tuple[int, int], t_cell: tuple[int, int]
                      ) -> tuple[int, int, int, np.ndarray]:
    """The padded row width of ``blocked``, the padded indices of ``s_cell`` and ``t_cell`` and
    the 8 neighbour offsets."""
    wp = blocked.shape[1] + 2
    return (wp, (s_cell[1] + 1) * wp + s_cell[0] + 1, (t_cell[1] + 1) * wp + t_cell[0] + 1,
            _DY * wp + _DX)


def _widened(costs: np.ndarray) -> np.ndarray:
    """A padded cost array (:func:`~service.core.cells.padded_costs`) as int64, the cells not
    reached at int64's maximum."""
    unseen = costs == np.iinfo(costs.dtype).max
    out = costs.astype(np.int64)
    out[unseen] = np.iinfo(np.int64).max
    return out


def no_path(s_cell: tuple[int, int], t_cell: tuple[int, int], detail: str = "") -> NoPathFound:
    """The error of a search that found no path from ``s_cell`` to ``t_cell``."""
    return NoPathFound(f"no path from cell {s_cell} to cell {t_cell}{detail}", field="goal",
                       value=(s_cell, t_cell))


def warmup() -> None:
    """Compile (or load from the numba cache) every kernel on a tiny grid, exercising all modes
    and the fallback (weighted A* with and without dead ends), and the int64 variants of the
    exact and the weighted kernel on a long corridor, so that the first real plan pays no
    JIT."""
    trap = np.zeros((5, 5), dtype=bool)
    trap[1:4, 3] = True
    trap[3, 1:4] = True
    for directions, k in ((8, 0.0), (5, 1.0), (3, 1.0)):
        astar_grid(trap, (2, 2), (4, 4), directions=directions, heuristic_factor=k)
    astar_grid(corridor(), (0, 0), (_WIDE_CELLS - 1, 0))  # the exact kernel on int64 costs
    for dead in (None, dead_ends(trap)):
        weighted_astar(trap, (2, 2), (4, 4), 1.2, None, dead)
    weighted_astar(corridor(), (0, 0), (_WIDE_CELLS - 1, 0), 1.2, None)  # widened to int64


_WIDE_CELLS = 12_000
"""A corridor this long starts the exact kernels on int64 costs (2**31 units: 11,011 cells)."""


def corridor() -> np.ndarray:
    """One free row of :data:`_WIDE_CELLS` cells, for the warm-ups of the int64 kernels."""
    return np.zeros((1, _WIDE_CELLS), dtype=bool)
