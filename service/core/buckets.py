"""A monotone bucket queue for the exact searches (classic A*, exact jump point search).

With a consistent heuristic the ``F`` of the nodes an exact A* pops never decreases, and a push
never has an ``F`` below the one being expanded, nor more than ``span`` cost units above it
(``span``: the largest ``F`` increase of one edge). So the open list is a LIFO *lane* of the nodes
whose ``F`` equals the current one, plus a ring of ``heads.size`` buckets of ``2**shift`` cost
units each (``heads.size * 2**shift > span``: the ring never wraps onto a live bucket), every
bucket a singly linked list of entries ``(F, node, next)`` in the rows of ``pool``. A push of a
higher ``F`` costs O(1); when the lane runs dry the cursor walks to the next non-empty bucket and
moves the entries of its lowest ``F`` (exact: ``F`` is an integer) onto the lane, leaving those of
a higher ``F`` in the bucket, in one pass over the bucket's list. The order is exactly A*'s
(lowest ``F`` first); ties are depth-first along equal ``F``. Stale entries (of a node since
reached by a shorter path) are left in place and dropped when their node is found closed. Spent
rows go to a free list, so ``pool`` holds about the open list, not every push.

The queue's counters live in the kernel's int64 state vector at :data:`CURSOR` .. :data:`FCUR`;
a kernel keeps them in locals (:func:`load`, :func:`save`) and passes them through :func:`insert`
and :func:`refill`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

CLOSED = 3
"""The cell state "closed" of the kernels (service.core.search)."""

NLANE = 1
"""Slot of the kernels' state vector: the lane's length."""
CURSOR, FREE, TOP, LIVE, OVER, OMIN, FCUR = 8, 9, 10, 11, 12, 13, 14
"""Slots of the kernels' state vector: bucket cursor (absolute bucket number), free-list head,
first never-used pool row, entries in the ring, overflow-list head, the overflow's lowest
bucket, the current ``F``."""
SLOTS = 15
"""Length of a state vector that holds a bucket queue."""
NEVER = 1 << 62
"""``omin`` of an empty overflow."""
_u = np.uint64


def ring(span: int, shift: int) -> np.ndarray:
    """The empty bucket heads of a ring covering at least ``span`` cost units (pushes farther
    ahead wait on the overflow list)."""
    n = 1
    while n << shift <= span + (1 << shift):
        n <<= 1
    return np.full(n, -1, dtype=np.int32)


def start(st: np.ndarray, lane: np.ndarray, node: int, f0: int, shift: int) -> None:
    """Counters of a queue whose lane holds only the start ``node`` (its ``F`` is ``f0``), the
    lane's length in ``st[nlane]``."""
    lane[0] = node
    st[NLANE] = 1
    st[CURSOR] = f0 >> shift
    st[FREE] = -1
    st[TOP] = 0
    st[LIVE] = 0
    st[OVER] = -1
    st[OMIN] = NEVER
    st[FCUR] = f0


def grown(pool: np.ndarray) -> np.ndarray:
    """``pool`` with twice the rows (the used rows kept)."""
    return np.concatenate([pool, np.empty_like(pool)])


@njit(cache=True, nogil=True, inline="always")
def _place(heads: np.ndarray, pool: np.ndarray, e: int, b: int, cursor: int, live: int,
           over: int, omin: int) -> tuple[int, int, int]:
    """Link the filled row ``e`` (of bucket ``b``) into the ring when ``b`` is less than a lap
    ahead of the cursor, else onto the overflow list; returns the new ``(live, over, omin)``."""
    if b - cursor < heads.shape[0]:
        slot = b & (heads.shape[0] - 1)
        pool[_u(e), 2] = heads[_u(slot)]
        heads[_u(slot)] = e
        return live + 1, over, omin
    pool[_u(e), 2] = over
    return live, e, min(omin, b)


@njit(cache=True, nogil=True, inline="always")
def insert(heads: np.ndarray, pool: np.ndarray, f: int, node: int, shift: int, cursor: int,
           free: int, top: int, live: int, over: int,
           omin: int) -> tuple[int, int, int, int, int]:
    """Push ``node`` at ``F = f`` (not below the current ``F``); the caller made room for it
    (``top < pool.shape[0]``). Into the ring when its bucket is less than a lap ahead of the
    cursor, else onto the overflow list. Returns the new ``(free, top, live, over, omin)``."""
    if free >= 0:
        e = free
        free = pool[_u(e), 2]
    else:
        e = top
        top += 1
    pool[_u(e), 0] = f
    pool[_u(e), 1] = node
    live, over, omin = _place(heads, pool, e, f >> shift, cursor, live, over, omin)
    return free, top, live, over, omin


@njit(cache=True, nogil=True)
def _migrate(heads: np.ndarray, pool: np.ndarray, shift: int, cursor: int, live: int,
             over: int) -> tuple[int, int, int]:
    """Move the overflow entries less than a lap ahead of ``cursor`` into the ring; returns the
    new ``(live, over, omin)``."""
    e = over
    over = -1
    omin = NEVER
    while e >= 0:
        nxt = pool[_u(e), 2]
        live, over, omin = _place(heads, pool, e, pool[_u(e), 0] >> shift, cursor, live, over,
                                  omin)
        e = nxt
    return live, over, omin


@njit(cache=True, nogil=True)
def refill(heads: np.ndarray, pool: np.ndarray, lane: np.ndarray, state: np.ndarray,
           shift: int, cursor: int, free: int, live: int, over: int,
           omin: int) -> tuple[int, int, int, int, int, int, int]:
    """Move the open entries of the lowest ``F`` onto the (empty) lane. Returns ``(lane length,
    F, cursor, free, live, over, omin)``; lane length 0: the queue holds no open node. The
    overflow joins the ring when the cursor reaches its lowest bucket, or when the ring is empty
    (the cursor then jumps there)."""
    mask = heads.shape[0] - 1
    while live > 0 or over >= 0:
        if live == 0:
            cursor = max(cursor, omin)
        if cursor >= omin:
            live, over, omin = _migrate(heads, pool, shift, cursor, live, over)
        slot = cursor & mask
        e = heads[_u(slot)]
        if e < 0:
            cursor += 1
            continue
        # one pass: the entries of the lowest F seen so far go onto the lane, the higher ones
        # stay in the bucket; a lower F (rare: a bucket spans several F) sends the lane back
        heads[_u(slot)] = -1
        keep = -1
        fmin = pool[_u(e), 0]
        nl = 0
        while e >= 0:
            nxt = pool[_u(e), 2]
            f = pool[_u(e), 0]
            if f > fmin:
                pool[_u(e), 2] = keep
                keep = e
            else:
                if f < fmin:
                    for q in range(nl):  # rows: the free list holds the ones they left
                        r = free
                        free = pool[_u(r), 2]
                        pool[_u(r), 0] = fmin
                        pool[_u(r), 1] = lane[_u(q)]
                        pool[_u(r), 2] = keep
                        keep = r
                    live += nl
                    nl = 0
                    fmin = f
                j = pool[_u(e), 1]
                if state[_u(j)] != CLOSED:
                    lane[_u(nl)] = j
                    nl += 1
                pool[_u(e), 2] = free
                free = e
                live -= 1
            e = nxt
        heads[_u(slot)] = keep
        if nl > 0:
            return nl, fmin, cursor, free, live, over, omin
    return 0, 0, cursor, free, live, over, omin


@njit(cache=True, nogil=True, inline="always")
def save(st: np.ndarray, cursor: int, free: int, top: int, live: int, over: int, omin: int,
         fcur: int) -> None:
    """Store a kernel's queue counters back into its state vector."""
    st[CURSOR], st[FREE], st[TOP], st[LIVE] = cursor, free, top, live
    st[OVER], st[OMIN], st[FCUR] = over, omin, fcur


@njit(cache=True, nogil=True, inline="always")
def load(st: np.ndarray) -> tuple[int, int, int, int, int, int, int]:
    """A kernel's queue counters ``(cursor, free, top, live, over, omin, fcur)`` from its state
    vector (:func:`save` stores them back)."""
    return st[CURSOR], st[FREE], st[TOP], st[LIVE], st[OVER], st[OMIN], st[FCUR]
